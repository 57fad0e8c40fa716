"""Zhang et al. 2022 Section 4: four lower-limb controllers on the same plant, gait and model error.

    python diagrams/lower_limb.py --out DIR [--cycles N] [--config FILE] [--no-html]

Writes metrics.json, comparison.md, tracking_hip.png, tracking_knee.png, errors.png, torques.png,
diagram.svg and (unless --no-html) recording.html (the RBF-FVI run) into DIR.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from exo_drake.cli_support import experiment_parser, load_scenario, run_main
from exo_drake.figures import Panel, plot_panels
from exo_drake.experiments.lower_limb import (
    LowerLimbScenario,
    build_lower_limb,
    initial_context,
    metrics,
)
from exo_drake.recording import make_meshcat, start_recording, write_recording
from exo_drake.simulation import simulate, write_diagram_svg, write_json
from exo_drake.control.variable_impedance import CONTROLLERS

PAPER_MAX_ERROR_DEG = {"torque_feedback": (7.8, 15.1), "impedance": (4.3, None),
                       "fvi": (3.2, 9.2), "rbf_fvi": (2.4, 2.2)}
LABELS = {"torque_feedback": "torque feedback", "impedance": "impedance", "fvi": "FVI",
          "rbf_fvi": "RBF-FVI"}


def comparison_table(results: dict) -> str:
    lines = ["# Section 4 comparison: maximum tracking error (deg)", "",
             "| controller | hip (here) | hip (paper) | knee (here) | knee (paper) | "
             "RMS hip / knee (here) | mean abs interaction torque hip / knee (N m) | "
             "safety stops |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for kind in CONTROLLERS:
        m = results[kind]
        ph, pk = PAPER_MAX_ERROR_DEG[kind]
        lines.append(
            f"| {LABELS[kind]} | {m['max_error_deg'][0]:.2f} | {ph if ph else 'n/a'} | "
            f"{m['max_error_deg'][1]:.2f} | {pk if pk else 'n/a'} | "
            f"{m['rms_error_deg'][0]:.2f} / {m['rms_error_deg'][1]:.2f} | "
            f"{m['mean_abs_interaction_torque_Nm'][0]:.2f} / "
            f"{m['mean_abs_interaction_torque_Nm'][1]:.2f} | {m['safety_stops']} |")
    order = sorted(CONTROLLERS, key=lambda k: max(results[k]["max_error_deg"]))
    lines += ["", "Ordering by the larger of the two maximum errors (best first): "
              + ", ".join(LABELS[k] for k in order) + ".",
              "Paper's ordering: RBF-FVI, FVI, impedance, torque feedback."]
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = experiment_parser(__doc__, "diagrams/lower_limb.yaml")
    parser.add_argument("--cycles", type=int, help="gait cycles (default: the scenario's)")
    args = parser.parse_args(argv)
    s = load_scenario(LowerLimbScenario, args.config)
    if args.cycles is not None:
        if args.cycles < 1:
            raise ValueError(f"--cycles={args.cycles} must be at least 1")
        s = dataclasses.replace(s, cycles=args.cycles)
    out = args.out
    results, logs = {}, {}
    for kind in CONTROLLERS:
        record = kind == "rbf_fvi" and not args.no_html
        meshcat = make_meshcat(camera_xyz=(0.3, -2.2, -0.4), target_xyz=(0.2, 0.0, -0.45)) \
            if record else None
        built = build_lower_limb(s, kind, meshcat=meshcat)
        if record:
            start_recording(built.systems["visualizer"])
        print(f"lower limb, {LABELS[kind]}: simulating {s.cycles} cycles ({s.duration_s:.1f} s)")
        result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
        results[kind] = metrics(built, result)
        logs[kind] = {k: v.FindLog(result.context) for k, v in built.loggers.items()}
        if record:
            write_recording(built.systems["visualizer"], meshcat, out / "recording.html")
        if kind == "rbf_fvi":
            write_diagram_svg(built.diagram, out / "diagram.svg")
        m = results[kind]
        print(f"  {m['status']}: max error hip {m['max_error_deg'][0]:.2f}, knee "
              f"{m['max_error_deg'][1]:.2f} deg; realtime factor {m['realtime_factor']:.2f}")
    write_json(out / "metrics.json", {"scenario": dataclasses.asdict(s), **results})
    (out / "comparison.md").write_text(comparison_table(results))
    t = logs["rbf_fvi"]["state"].sample_times()
    desired = np.rad2deg(logs["rbf_fvi"]["desired"].data()[:2]).T
    sign = np.array([1.0, -1.0])   # knee flexion = -theta2
    for j, joint in enumerate(("hip", "knee")):
        series = [("human (desired)", sign[j] * desired[:, j])] + [
            (LABELS[k], sign[j] * np.rad2deg(logs[k]["state"].data()[j])) for k in CONTROLLERS]
        plot_panels(out / f"tracking_{joint}.png", t, [Panel(
            f"{joint} flexion", "deg", series,
            styles=[{"color": "k", "linestyle": "--", "linewidth": 2}])],
            f"{joint.capitalize()} trajectory tracking (analogue of Fig. {8 if j == 0 else 10})")
    plot_panels(out / "errors.png", t, [
        Panel(f"{joint} error (exoskeleton - human)", "deg", [
            (LABELS[k], np.rad2deg(logs[k]["state"].data()[j] - logs[k]["desired"].data()[j]))
            for k in CONTROLLERS]) for j, joint in enumerate(("hip", "knee"))],
        "Tracking errors (analogue of Figs. 9 and 11)")
    plot_panels(out / "torques.png", t, [
        Panel(f"{joint}: RBF-FVI", "N m", [
            ("exoskeleton torque", logs["rbf_fvi"]["exo_torque"].data()[j]),
            ("human-machine interaction torque",
             logs["rbf_fvi"]["interaction_torque"].data()[j])])
        for j, joint in enumerate(("hip", "knee"))],
        "Exoskeleton and interaction torques (analogue of Figs. 16-17)")
    print(f"wrote {out}")
    failed = [k for k in CONTROLLERS if results[k]["status"] != "ok"]
    if failed:
        raise RuntimeError(f"runs that did not finish: {failed} (see {out / 'metrics.json'})")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
