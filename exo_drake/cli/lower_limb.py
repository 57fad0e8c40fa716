"""Zhang et al. 2022 Sections 4-5 with a human who acts: four controllers, the stops, the currents.

Runs the four controllers on the same active human (strength-limited leg strapped to the
exoskeleton), then, with RBF-FVI, the exoskeleton unloaded (no human), the deliberate over-range
test (the human asks for a larger hip range) and an emergency stop. Writes into --out:
scenario.yaml (every field of the resolved scenario: --config reruns it), metrics.json (with its
provenance), timeseries_<run>.csv and timeseries_<run>.sto for each run (<run>: a controller, or
unloaded, overrange, estop; OpenSim coordinates hip_flexion_r, knee_angle_r in degrees, the knee
negative in flexion; the controller's stiffness, damping and inertia per joint among them),
comparison.md, tracking_hip.png, tracking_knee.png, errors.png,
torques.png (Figs 16-17), currents.png (Figs 14-15, point S), gains.png, diagram.svg and (unless
--no-html) recording_<controller>.html, drawn from the run's logs (``exo_drake.robot.replay``).
Each loop's diagram (diagram.svg, one system per block) is compiled into one fast system for its
run (``exo_drake.compiler``: the same trajectories); ``--modular`` simulates the diagram itself.
"""

from __future__ import annotations

import dataclasses

import numpy as np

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
    partial_results_on_interrupt,
    stop_unless_finished,
    wall_budget,
)
from exo_drake.compiler.built import simulate_compiled
from exo_drake.control.variable_impedance import CONTROLLERS, GAIN_NAMES
from exo_drake.experiments.lower_limb import (
    LOG_PERIOD_S,
    SAFE_INTERACTION_TORQUE_NM,
    LowerLimbScenario,
    build_lower_limb,
    initial_context,
    metrics,
)
from exo_drake.figures import Panel, plot_panels
from exo_drake.robot.safety import motor_current
from exo_drake.recording import make_meshcat
from exo_drake.robot.plants import human_leg_params, lower_limb_exo_params, lower_limb_params
from exo_drake.robot.replay import LoggedLimb, record_logged_motion
from exo_drake.simulation import find_logs, simulate, write_diagram_svg, write_whole
from exo_drake.timeseries import per_joint, write_timeseries

PAPER_MAX_ERROR_DEG = {"torque_feedback": (7.8, 15.1), "impedance": (4.3, None),
                       "fvi": (3.2, 9.2), "rbf_fvi": (2.4, 2.2)}
PAPER_MEAN_INTERACTION_NM = (3.215, 2.374)
"""Section 5.2, hardware, RBF-FVI: mean interaction torque of hip and knee."""
LABELS = {"torque_feedback": "torque feedback", "impedance": "impedance", "fvi": "FVI",
          "rbf_fvi": "RBF-FVI"}
OVERRANGE_INTENT_SCALE = [1.6, 1.0]
"""The over-range test: the hip's excursion about its mean amplified by 1.6 (to ~51 deg of
flexion, past Section 5.1's 40 deg + 2 deg margin)."""
ESTOP_AT_S = 2.0
JOINTS = ("hip", "knee")


def _paper(x):
    return f"{x}" if x is not None else "n/a"


def _pair(m, key) -> str:
    """'hip / knee' of a per-joint metric, 'n/a' where the run did not compute it."""
    v = m.get(key)
    return f"{v[0]:.2f} / {v[1]:.2f}" if v is not None else "n/a"


def _one(m, key, j) -> str:
    v = m.get(key)
    return f"{v[j]:.2f}" if v is not None else "n/a"


def comparison_table(results: dict) -> str:
    lines = ["# Sections 4-5 with an active human", "",
             "Maximum exoskeleton-human error (deg, the paper's measure), human against its "
             "intent, RMS torques, the exoskeleton torque's chatter (RMS above 5 Hz) and mean "
             "|interaction torque| (true strap torque), per joint (hip / knee); n/a where a run "
             "stopped before it could be computed.", "",
             "| controller | status | max error hip (paper) | max error knee (paper) | "
             "human vs intent | RMS exo torque (N m) | exo torque chatter (N m) | "
             "RMS human torque (N m) | mean abs interaction (N m) | stops |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for kind in CONTROLLERS:
        m = results[kind]
        ph, pk = PAPER_MAX_ERROR_DEG[kind]
        stops = ", ".join(f"{e['cause']} (joint {e['joint']}, {e['time_s']:.3f} s)"
                          for e in m["safety_events"]) or "none"
        lines.append(
            f"| {LABELS[kind]} | {m['status']} | {_one(m, 'max_error_deg', 0)} ({_paper(ph)}) | "
            f"{_one(m, 'max_error_deg', 1)} ({_paper(pk)}) | "
            f"{_pair(m, 'max_error_to_intent_deg')} | {_pair(m, 'rms_exo_torque_Nm')} | "
            f"{_pair(m, 'chatter_rms_Nm')} | {_pair(m, 'rms_human_torque_Nm')} | "
            f"{_pair(m, 'mean_abs_interaction_torque_Nm')} | {stops} |")
    lines += ["", f"Paper (hardware, RBF-FVI): mean interaction torque "
              f"{PAPER_MEAN_INTERACTION_NM[0]} / {PAPER_MEAN_INTERACTION_NM[1]} N m.", ""]
    finished = [k for k in CONTROLLERS if results[k]["status"] == "ok"]
    for j, joint in enumerate(JOINTS):
        order = sorted(finished, key=lambda k: results[k]["max_error_deg"][j])
        lines.append(f"Ordering at the {joint} by maximum error (best first, finished runs): "
                     + ", ".join(LABELS[k] for k in order) + ".")
    lines += ["Paper's ordering: RBF-FVI, FVI, impedance, torque feedback.", "",
              "Gain ranges over the run ([min, max], hip / knee):", "",
              "| controller | " + " | ".join(GAIN_NAMES) + " |",
              "| --- |" + " --- |" * len(GAIN_NAMES)]
    for kind in finished:
        r = results[kind]["gain_ranges"]
        lines.append(f"| {LABELS[kind]} | " + " | ".join(
            f"{r[g][0][0]:.3g}..{r[g][0][1]:.3g} / {r[g][1][0]:.3g}..{r[g][1][1]:.3g}"
            for g in GAIN_NAMES) + " |")
    return "\n".join(lines) + "\n"


def _run(s, kind, out=None, record=False, compiled=True):
    """One controller's run (compiled unless ``compiled`` is False) and, with ``record``, its
    recording drawn from the logs: (the built loop that ran, its metrics, its logs)."""
    built = build_lower_limb(s, kind)
    options = {"context": initial_context(built, s), "max_wall_s": s.max_wall_s}
    if compiled:
        built, result, why = simulate_compiled(built, s.duration_s, block_s=LOG_PERIOD_S,
                                               **options)
        if why:
            print(f"  the compiled run stopped ({why}); simulated the diagram itself instead")
    else:
        result = simulate(built.diagram, s.duration_s, **options)
    logs = find_logs(built, result.context)
    if record and result.status != "interrupted" and logs["state"].num_samples() > 1:
        _record(out / f"recording_{kind}.html", s, logs)
    return built, metrics(built, result), logs


def _record(path, s: LowerLimbScenario, logs):
    """The run drawn from its logs: the exoskeleton and the human's leg, and the leg's intent
    (or the gait) as a ghost."""
    t, q = logs["state"].sample_times(), logs["state"].data()[:2]
    intended = logs["intent" if "intent" in logs else "desired"].data()[:2]
    if s.human_model == "kinematic":
        limbs = [LoggedLimb(lower_limb_params(), "combined", q)]
    else:
        limbs = [LoggedLimb(lower_limb_exo_params(), "exo", q)]
        if "human_state" in logs:
            limbs.append(LoggedLimb(human_leg_params(), "human", logs["human_state"].data()[:2]))
    limbs.append(LoggedLimb(human_leg_params(), "ghost", intended, name="intended"))
    return record_logged_motion(make_meshcat(camera_xyz=(1.0, -1.3, -0.15),
                                             target_xyz=(0.15, 0.0, -0.4)), t, limbs, path)


def build_parser(prog=None):
    """The options of ``exo-drake lower-limb`` (and ``diagrams/lower_limb.py``)."""
    parser = command_parser(__doc__, prog, config=LowerLimbScenario, html=True)
    parser.add_argument("--cycles", type=int, help="gait cycles (default: the scenario's)")
    parser.add_argument("--modular", action="store_true",
                        help="simulate the diagrams themselves, one system per block, instead "
                             "of compiling them")
    return parser


IMPEDANCE_COLUMNS = (("K", "impedance_stiffness", "Nm_per_rad", "{}_stiffness"),
                     ("B", "impedance_damping", "Nms_per_rad", "{}_damping"),
                     ("M", "impedance_inertia", "kgm2", "{}_inertia"),
                     ("f", "compensation_torque", "Nm", "{}_compensation_moment"))
"""The controller's logged gains a run's time series carries (``GAIN_NAMES`` entry, quantity,
unit, OpenSim label): the variable impedance K, B, M (zero for torque feedback, which has none)
and RBF-FVI's compensation torque f (zero for the others). The PID gains, whose units differ
between torque feedback and the impedance family, are in ``metrics.json``'s gain_ranges."""

TIMESERIES_COLUMNS = 12 + 2 * len(IMPEDANCE_COLUMNS) + 8
"""Columns of one run's time series at most (``columns``: the fixed ones, the impedance, the
optional ones): the disk space the comparison needs (every controller and the three Section 5
variants) is estimated with it before the first run."""


def columns(logs) -> list:
    """One run's logged signals as ``timeseries`` columns: exoskeleton angles and velocities,
    the desired gait, the torque applied to the exoskeleton, the true and the estimated
    interaction (strap) torque, the controller's impedance (stiffness, damping, inertia) and
    compensation torque (``IMPEDANCE_COLUMNS``), the safety supervisor's torque where it runs
    and, with the active human, the human's angles, torque and intent."""
    state = logs["state"].data()
    gains = logs["gains"].data().reshape(len(GAIN_NAMES), 2, -1)      # (gain, joint, sample)
    cols = (per_joint(JOINTS, "angle", "rad", state[:2], "{}", degrees=True)
            + per_joint(JOINTS, "velocity", "rad_s", state[2:4])
            + per_joint(JOINTS, "desired_angle", "rad", logs["desired"].data()[:2],
                        "{}_desired", degrees=True)
            + per_joint(JOINTS, "exo_torque", "Nm", logs["exo_torque"].data(), "{}_moment")
            + per_joint(JOINTS, "interaction_torque", "Nm", logs["interaction_torque"].data(),
                        "{}_interaction_moment")
            + per_joint(JOINTS, "measured_interaction_torque", "Nm",
                        logs["measured_interaction_torque"].data(),
                        "{}_measured_interaction_moment"))
    for gain, quantity, unit, sto in IMPEDANCE_COLUMNS:
        cols += per_joint(JOINTS, quantity, unit, gains[GAIN_NAMES.index(gain)], sto)
    optional = [("safe_torque", "safe_torque", "Nm", "{}_safe_moment", False),
                ("human_state", "human_angle", "rad", "{}_human", True),
                ("human_torque", "human_torque", "Nm", "{}_human_moment", False),
                ("intent", "intent_angle", "rad", "{}_intent", True)]
    for log, quantity, unit, sto, degrees in optional:
        if log in logs:
            cols += per_joint(JOINTS, quantity, unit, logs[log].data()[:2], sto, degrees)
    return cols


def main(argv=None, prog=None):
    """Runs the comparison; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    s = load_config(LowerLimbScenario, args.config)
    if args.cycles is not None:
        if args.cycles < 1:
            raise ValueError(f"--cycles={args.cycles} must be at least 1")
        s = dataclasses.replace(s, cycles=args.cycles)
    s = dataclasses.replace(s, max_wall_s=wall_budget(args, s.max_wall_s))
    out = args.out
    claim_out(args.out, args.overwrite,
              run_bytes(s.duration_s, LOG_PERIOD_S, TIMESERIES_COLUMNS, runs=len(CONTROLLERS) + 3))
    write_scenario(out, s, record)
    results, logs, section5 = {}, {}, {}

    def write_metrics():
        write_results(out / "metrics.json", {"scenario": dataclasses.asdict(s), **results,
                                             "section5": section5}, record)

    def keep(name, run_logs):
        logs[name] = run_logs
        write_timeseries(out, f"timeseries_{name}", run_logs["state"].sample_times(),
                         columns(run_logs), f"lower_limb_{name}")

    def stop_if_interrupted(name, m):
        if m["status"] == "interrupted":
            write_metrics()
            stop_unless_finished({name: m}, out / "metrics.json")

    with partial_results_on_interrupt(write_metrics, out / "metrics.json"):
        for kind in CONTROLLERS:
            print(f"lower limb, {LABELS[kind]}: simulating {s.cycles} cycles "
                  f"({s.duration_s:.1f} s)")
            _, results[kind], run_logs = _run(s, kind, out, record=not args.no_html,
                                              compiled=not args.modular)
            keep(kind, run_logs)
            stop_if_interrupted(kind, results[kind])
            if kind == "rbf_fvi":
                write_diagram_svg(build_lower_limb(s, kind).diagram, out / "diagram.svg")
            m = results[kind]
            err = m.get("max_error_deg")
            err = f"max error hip {err[0]:.2f}, knee {err[1]:.2f} deg; " if err is not None else ""
            print(f"  {m['status']}: {err}stops {m['safety_stops']}; realtime factor "
                  f"{m['realtime_factor']:.2f}")

        if s.human_model == "active":
            print("Section 5 (RBF-FVI): unloaded, over-range, emergency stop")
            variants = {
                "unloaded": dataclasses.replace(s, human_model="none"),
                "overrange": dataclasses.replace(s, human=dataclasses.replace(
                    s.human, intent_scale=OVERRANGE_INTENT_SCALE)),
                "estop": dataclasses.replace(s, estop_at_s=min(ESTOP_AT_S, s.duration_s / 2)),
            }
            for name, v in variants.items():
                _, section5[name], run_logs = _run(v, "rbf_fvi", compiled=not args.modular)
                keep(name, run_logs)
                stop_if_interrupted(f"section 5 {name}", section5[name])
            section5["estop"]["estop_at_s"] = variants["estop"].estop_at_s
            section5["safe_interaction_torque_Nm"] = SAFE_INTERACTION_TORQUE_NM
            for name in ("overrange", "estop"):
                m = section5[name]
                stops = [(e["cause"], e["joint"], round(e["time_s"], 3))
                         for e in m["safety_events"]]
                peak = m.get("max_abs_interaction_torque_Nm")
                peak = f", max |interaction| {np.max(peak):.2f} N m" if peak is not None else ""
                print(f"  {name}: {m['status']}, stops {stops}{peak}")
    write_metrics()
    write_whole(out / "comparison.md", comparison_table(results))
    figures_or_warning(_figures, out, s, logs, section5)
    print(f"wrote {out}")
    stop_unless_finished(results | {f"section 5 {k}": m for k, m in section5.items()
                                    if isinstance(m, dict)}, out / "metrics.json")
    return 0


def _figures(out, s, logs, section5):
    t = logs["rbf_fvi"]["state"].sample_times()
    sign = np.array([1.0, -1.0])   # knee flexion = -theta2
    human = "human_state" if "human_state" in logs["rbf_fvi"] else "desired"
    for j, joint in enumerate(JOINTS):
        gait = ("desired gait", sign[j] * np.rad2deg(logs["rbf_fvi"]["desired"].data()[j]))
        dashed = {"color": "k", "linestyle": "--", "linewidth": 2}
        plot_panels(out / f"tracking_{joint}.png", t, [
            Panel(f"{joint} flexion of the human leg", "deg", [gait] + [
                (LABELS[k], sign[j] * np.rad2deg(logs[k][human].data()[j])) for k in CONTROLLERS],
                styles=[dashed]),
            Panel(f"{joint} flexion of the exoskeleton", "deg", [gait] + [
                (LABELS[k], sign[j] * np.rad2deg(logs[k]["state"].data()[j]))
                for k in CONTROLLERS], styles=[dashed])],
            f"{joint.capitalize()}: human and exoskeleton (analogue of Fig. {8 if j == 0 else 10})")
    plot_panels(out / "errors.png", t, [
        Panel(f"{joint} error (exoskeleton - human)", "deg", [
            (LABELS[k], np.rad2deg(logs[k]["state"].data()[j] - logs[k][human].data()[j]))
            for k in CONTROLLERS]) for j, joint in enumerate(JOINTS)],
        "Tracking errors (analogue of Figs. 9 and 11)")
    rb = logs["rbf_fvi"]
    panels = []
    for j, joint in enumerate(JOINTS):
        series = [("exoskeleton torque", rb["exo_torque"].data()[j]),
                  ("interaction torque (straps, true)", rb["interaction_torque"].data()[j]),
                  ("interaction torque (robot's estimate)",
                   rb["measured_interaction_torque"].data()[j])]
        if "human_torque" in rb:
            series.insert(0, ("human torque", rb["human_torque"].data()[j]))
        panels.append(Panel(f"{joint}: RBF-FVI", "N m", series, hlines=[
            (PAPER_MEAN_INTERACTION_NM[j], "paper: mean interaction (hardware)")]))
    plot_panels(out / "torques.png", t, panels,
                "Human, exoskeleton and interaction torques (analogue of Figs. 16-17)")
    panels = []
    g = rb["gains"].data().reshape(len(GAIN_NAMES), 2, -1)
    for i, name in enumerate(GAIN_NAMES):
        panels.append(Panel(f"RBF-FVI {name}", "", [(f"{jn}", g[i, j]) for j, jn in
                                                     enumerate(JOINTS)]))
    plot_panels(out / "gains.png", t, panels, "RBF-FVI impedance and PID gains over the run")
    if section5:
        panels = []
        for j, joint in enumerate(JOINTS):
            series = [(label, motor_current(s.safety, run["safe_torque"].data()[j]))
                      for label, run in (("unloaded (no human)", logs["unloaded"]),
                                         ("loaded (human strapped)", rb),
                                         ("over-range test", logs["overrange"]))]
            marks = [(e["time_s"], float(np.interp(e["time_s"], t, series[2][1])), "S")
                     for e in section5["overrange"]["safety_events"] if e["joint"] == j]
            panels.append(Panel(f"{joint} motor current (RBF-FVI)", "A", series,
                                hlines=[(s.safety.current_limit_A, "4 A threshold")],
                                marks=marks))
        plot_panels(out / "currents.png", t, panels,
                    "Motor current unloaded, loaded and in the over-range test "
                    "(analogue of Figs. 14-15)")
