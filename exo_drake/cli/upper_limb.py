"""Li et al. 2017 Section V: sEMG-driven adaptive impedance control of the upper-limb exoskeleton.

Writes into --out: scenario.yaml (every field of the resolved scenario: --config reruns it),
metrics.json (with its provenance), timeseries.csv and timeseries.sto (the logged signals; OpenSim
coordinates r_shoulder_elev, r_elbow_flex in degrees), stiffness.png, tracking.png, errors.png,
torques.png, z2_estimate.png, diagram.svg and (unless --no-html) recording.html; with the active
human (human_model: active) also cuffs.png and muscles.png. The loop's diagram (diagram.svg, one
system per block) is compiled into one fast system for the run (exo_drake.compiler: the same
trajectories); --modular simulates the diagram itself. recording.html is drawn from the run's
logs afterwards (exo_drake.robot.replay).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from exo_drake.cli.common import (
    claim_out,
    command_parser,
    run_bytes,
    load_config,
    parse,
    write_results,
    write_scenario,
)
from exo_drake.cli_support import (
    figures_or_warning,
    stop_unless_finished,
    wall_budget,
)
from exo_drake.experiments.session_semg import with_recording
from exo_drake.figures import Panel, plot_panels
from exo_drake.human.emg_files import parse_channel_map
from exo_drake.compiler.built import simulate_compiled
from exo_drake.recording import make_meshcat
from exo_drake.robot.plants import human_arm_params
from exo_drake.robot.replay import LoggedLimb, record_logged_motion
from exo_drake.simulation import find_logs, simulate, write_diagram_svg
from exo_drake.experiments.upper_limb import (
    LOG_PERIOD_S,
    TORQUE_PER_AMP_NM,
    UpperLimbScenario,
    build_upper_limb,
    initial_context,
    metrics,
)
from exo_drake.timeseries import per_joint, write_timeseries

JOINTS = ("shoulder", "elbow")


def build_parser(prog=None):
    """The options of ``exo-drake upper-limb`` (and ``diagrams/upper_limb.py``)."""
    parser = command_parser(__doc__, prog, config=UpperLimbScenario, html=True)
    parser.add_argument("--duration", type=float, help="seconds (default: the scenario's)")
    parser.add_argument("--modular", action="store_true",
                        help="simulate the diagram itself, one system per block, instead of "
                             "compiling it")
    parser.add_argument("--emg", type=Path, metavar="FILE",
                        help="play this recording (CSV or C3D) as the sEMG the robot reads")
    parser.add_argument("--emg-channels", metavar="MUSCLE=COLUMN,...",
                        help="which column is which muscle (default: columns named as the "
                             "muscles)")
    parser.add_argument("--emg-mvc-file", type=Path, metavar="FILE",
                        help="an MVC trial of the same channels (default: the recording's own "
                             "peak envelope)")
    return parser


def main(argv=None, prog=None):
    """Runs the experiment; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    scenario = load_config(UpperLimbScenario, args.config)
    if args.duration is not None:
        if not args.duration > 0:
            raise ValueError(f"--duration={args.duration} must be positive")
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    scenario = dataclasses.replace(scenario, max_wall_s=wall_budget(args, scenario.max_wall_s))
    if args.emg is not None:
        channels = parse_channel_map(args.emg_channels) if args.emg_channels else None
        scenario = with_recording(scenario, args.emg.resolve(), channels,
                                  mvc_file=args.emg_mvc_file.resolve() if args.emg_mvc_file
                                  else "")
    elif args.emg_channels or args.emg_mvc_file:
        raise ValueError("--emg-channels and --emg-mvc-file need --emg FILE")
    claim_out(args.out, args.overwrite,
              run_bytes(scenario.duration_s, LOG_PERIOD_S, TIMESERIES_COLUMNS))
    modular = build_upper_limb(scenario)
    out = args.out
    write_scenario(out, scenario, record)
    print(f"upper limb (Section V): simulating {scenario.duration_s:.1f} s")
    options = {"progress": True, "max_wall_s": scenario.max_wall_s,
               "context": initial_context(modular, scenario)}
    if args.modular:
        built, result = modular, simulate(modular.diagram, scenario.duration_s, **options)
    else:
        built, result, why = simulate_compiled(modular, scenario.duration_s,
                                               block_s=LOG_PERIOD_S, **options)
        if why:
            print(f"the compiled run stopped ({why}); simulated the diagram itself instead")
    m = metrics(built, result, scenario)
    logs = find_logs(built, result.context)
    write_results(out / "metrics.json", m, record)
    write_timeseries(out, "timeseries", logs["state"].sample_times(), columns(logs),
                     "upper_limb_section_v")
    if result.status == "interrupted":
        stop_unless_finished({"the run": m}, out / "metrics.json")
    figures_or_warning(_figures, out, scenario, logs)
    write_diagram_svg(modular.diagram, out / "diagram.svg")
    if not args.no_html:
        _record(out / "recording.html", scenario, logs)
    rms = m.get("rms_error_last5s_rad")
    summary = (f"RMS error (last 5 s) shoulder {rms[0]:.3f}, elbow {rms[1]:.3f} rad; "
               if rms is not None else "")
    print(f"{result.status}: {summary}realtime factor {m['realtime_factor']:.2f}; wrote {out}")
    stop_unless_finished({"the run": m}, out / "metrics.json")
    return 0


def _record(path, s: UpperLimbScenario, logs):
    """The run drawn from its logs: the exoskeleton and, with the active human, the human's arm
    and its intended pose as a ghost."""
    t, q = logs["state"].sample_times(), logs["state"].data()[:2]
    if s.human_model != "active":
        return record_logged_motion(make_meshcat(), t, [LoggedLimb(s.plant_params(), "combined",
                                                                   q)], path)
    arm = human_arm_params()
    return record_logged_motion(
        make_meshcat(camera_xyz=(0.8, -1.1, -0.1), target_xyz=(0.2, 0.0, -0.3)), t,
        [LoggedLimb(s.plant_params(exo_only=True), "exo", q),
         LoggedLimb(arm, "human", logs["human_state"].data()[:2]),
         LoggedLimb(arm, "ghost", logs["desired"].data()[:2], name="intended")], path)


TIMESERIES_COLUMNS = 20
"""Columns of the time series at most (``columns``, the active human's included): the disk
space a run needs is estimated with it before the run starts."""


def columns(logs) -> list:
    """The logged signals as ``timeseries`` columns: exoskeleton angles and velocities, the
    desired angles, commanded and applied torques, the stiffness that reaches the reference
    model and, with the active human, the human's angles, muscle torque, the cuff (interaction)
    torque and the true stiffness."""
    state, desired = logs["state"].data(), logs["desired"].data()
    cols = (per_joint(JOINTS, "angle", "rad", state[:2], "{}", degrees=True)
            + per_joint(JOINTS, "velocity", "rad_s", state[2:4])
            + per_joint(JOINTS, "desired_angle", "rad", desired[:2], "{}_desired", degrees=True)
            + per_joint(JOINTS, "torque_command", "Nm", logs["torque_command"].data(),
                        "{}_commanded_moment")
            + per_joint(JOINTS, "applied_torque", "Nm", logs["applied_torque"].data(),
                        "{}_moment")
            + per_joint(JOINTS, "stiffness", "Nm_per_rad", logs["stiffness"].data(),
                        "{}_stiffness"))
    optional = [("human_state", "human_angle", "rad", "{}_human", True),
                ("human_muscle_torque", "human_muscle_torque", "Nm", "{}_human_moment", False),
                ("cuff_torque", "interaction_torque", "Nm", "{}_interaction_moment", False),
                ("true_stiffness", "true_stiffness", "Nm_per_rad", "{}_true_stiffness", False)]
    for log, quantity, unit, sto, degrees in optional:
        if log in logs:
            cols += per_joint(JOINTS, quantity, unit, logs[log].data()[:2], sto, degrees)
    return cols


def _figures(out, scenario, logs):
    t = logs["state"].sample_times()
    q, qd = logs["state"].data()[:2].T, logs["desired"].data()[:2].T
    shade = tuple(scenario.human.tight_s)
    k = logs["stiffness"].data().T
    truth = logs["true_stiffness"].data().T if "true_stiffness" in logs else None
    k11 = logs["eq11_stiffness"].data().T if "eq11_stiffness" in logs else None
    eq18 = scenario.stiffness_source == "eq18"
    label = "K_J = J^T K_P J, eq (18)" if eq18 else "K_l from sEMG, eq (11)"
    plot_panels(out / "stiffness.png", t, [
        Panel(f"Stiffness of joint {i + 1} ({j})", "N m/rad",
              [(f"{label} (reaches the reference model)", k[:, i])]
              + ([("K_l of eq (11)", k11[:, i])] if k11 is not None and eq18 else [])
              + ([("true: -d tau / d q of the simulated muscles", truth[:, i])]
                 if truth is not None else []), shade=shade) for i, j in enumerate(JOINTS)],
        "Human joint stiffness: estimated and true (analogue of Figs. 7-8)")
    if truth is not None:
        cuff = logs["cuff_torque"].data().T
        plot_panels(out / "cuffs.png", t, [
            Panel("Cuff interaction torque (on the exoskeleton's joints)", "N m",
                  [(j, cuff[:, i]) for i, j in enumerate(JOINTS)], shade=shade)],
            "Human-exoskeleton interaction through the cuffs")
        names = scenario.human.muscles.names
        u, a = logs["excitation"].data().T, logs["human_activation"].data().T
        a_hat = logs["estimated_activation"].data().T
        plot_panels(out / "muscles.png", t, [
            Panel(f"{name}", "", [("excitation u", u[:, i]), ("true activation a", a[:, i]),
                                  ("activation from sEMG", a_hat[:, i])], shade=shade)
            for i, name in enumerate(names)],
            "The human's muscle excitations and activations, and the robot's sEMG estimate")
    plot_panels(out / "tracking.png", t, [
        Panel(f"Joint {i + 1} ({j})", "rad", [("desired q_d", qd[:, i]), ("actual q", q[:, i])],
              styles=[{"linestyle": "--", "color": "k"}, {"color": "C0"}])
        for i, j in enumerate(JOINTS)], "Trajectory tracking (analogue of Figs. 9-10)")
    plot_panels(out / "errors.png", t, [
        Panel("Tracking error q - q_d", "rad", [(j, q[:, i] - qd[:, i]) for i, j in
                                                 enumerate(JOINTS)])],
        "Tracking errors (analogue of Fig. 11)")
    tau = logs["torque_command"].data().T
    applied = logs["applied_torque"].data().T
    plot_panels(out / "torques.png", t, [
        Panel("Commanded torque tau", "N m", [(j, tau[:, i]) for i, j in enumerate(JOINTS)]),
        Panel("Torque after the deadzone D(tau)", "N m", [(j, applied[:, i]) for i, j in
                                                           enumerate(JOINTS)]),
        Panel(f"Motor current (tau / {TORQUE_PER_AMP_NM} N m/A)", "A",
              [(j, tau[:, i] / TORQUE_PER_AMP_NM) for i, j in enumerate(JOINTS)]),
    ], "Motor torques and currents (analogue of Fig. 12)")
    z2 = logs["z2_estimate"].data().T
    plot_panels(out / "z2_estimate.png", t, [
        Panel("Observer-based estimate of z2", "rad/s", [(j, z2[:, i]) for i, j in
                                                          enumerate(JOINTS)])],
        "Estimated state z2 (analogue of Fig. 13)")
