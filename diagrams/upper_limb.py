"""Li et al. 2017 Section V: sEMG-driven adaptive impedance control of the upper-limb exoskeleton.

    python diagrams/upper_limb.py --out DIR [--duration S] [--config FILE] [--no-html] [--modular]

Writes metrics.json, stiffness.png, tracking.png, errors.png, torques.png, z2_estimate.png,
diagram.svg and (unless --no-html) recording.html into DIR; with the active human
(``human_model: active``) also cuffs.png and muscles.png. The robot's 1 kHz chain runs as one
fused update (``exo_drake.control.fused``: the same trajectories, faster); ``--modular`` builds
one system per block instead (what diagram.svg then shows block by block).
"""

from __future__ import annotations

import dataclasses
import sys

from exo_drake.cli_support import (
    experiment_parser,
    figures_or_warning,
    load_scenario,
    prepare_out,
    run_main,
    stop_unless_finished,
    wall_budget,
)
from exo_drake.figures import Panel, plot_panels
from exo_drake.recording import make_meshcat, start_recording, write_recording
from exo_drake.simulation import find_logs, simulate, write_diagram_svg, write_json
from exo_drake.experiments.upper_limb import (
    TORQUE_PER_AMP_NM,
    UpperLimbScenario,
    build_upper_limb,
    initial_context,
    metrics,
)

JOINTS = ("shoulder", "elbow")


def main(argv=None):
    parser = experiment_parser(__doc__, "diagrams/upper_limb.yaml")
    parser.add_argument("--duration", type=float, help="seconds (default: the scenario's)")
    parser.add_argument("--modular", action="store_true",
                        help="one system per block instead of the fused fast path")
    args = parser.parse_args(argv)
    prepare_out(args.out)
    scenario = load_scenario(UpperLimbScenario, args.config)
    if args.duration is not None:
        if not args.duration > 0:
            raise ValueError(f"--duration={args.duration} must be positive")
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    scenario = dataclasses.replace(scenario, max_wall_s=wall_budget(args, scenario.max_wall_s))
    meshcat = None if args.no_html else (
        make_meshcat(camera_xyz=(0.8, -1.1, -0.1), target_xyz=(0.2, 0.0, -0.3))
        if scenario.human_model == "active" else make_meshcat())
    built = build_upper_limb(scenario, meshcat=meshcat, fast=not args.modular)
    if meshcat is not None:
        start_recording(built.systems["visualizer"])
    print(f"upper limb (Section V): simulating {scenario.duration_s:.1f} s")
    result = simulate(built.diagram, scenario.duration_s, progress=True,
                      context=initial_context(built, scenario), max_wall_s=scenario.max_wall_s)
    m = metrics(built, result, scenario)
    out = args.out
    write_json(out / "metrics.json", m)
    if result.status == "interrupted":
        stop_unless_finished({"the run": m}, out / "metrics.json")
    figures_or_warning(_figures, out, scenario, built, result)
    write_diagram_svg(built.diagram, out / "diagram.svg")
    if meshcat is not None:
        write_recording(built.systems["visualizer"], meshcat, out / "recording.html")
    rms = m.get("rms_error_last5s_rad")
    summary = (f"RMS error (last 5 s) shoulder {rms[0]:.3f}, elbow {rms[1]:.3f} rad; "
               if rms is not None else "")
    print(f"{result.status}: {summary}realtime factor {m['realtime_factor']:.2f}; wrote {out}")
    stop_unless_finished({"the run": m}, out / "metrics.json")
    return 0


def _figures(out, scenario, built, result):
    logs = find_logs(built, result.context)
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


if __name__ == "__main__":
    sys.exit(run_main(main))
