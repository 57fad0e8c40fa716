"""Paper 1's human side (Fig. 1): synthetic sEMG -> activation -> Hill muscles -> joint impedance.

    python diagrams/muscle_chain.py --out results/muscle_chain [--duration 18] [--config FILE]
        [--max-wall-s S]

Writes metrics.json, semg.png, muscles.png, joint_impedance.png and diagram.svg into --out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from exo_drake.cli_support import (
    add_wall_budget_option,
    figures_or_warning,
    load_scenario,
    prepare_out,
    run_main,
    stop_unless_finished,
    wall_budget,
)
from exo_drake.figures import Panel, plot_panels
from exo_drake.human.arm_chain import HumanArmParams
from exo_drake.experiments.muscle_chain import build_muscle_chain
from exo_drake.human.semg import MUSCLES, cocontraction_profile
from exo_drake.stats import correlation
from exo_drake.simulation import (
    DEFAULT_MAX_WALL_S,
    find_logs,
    only_what_was_computed,
    simulate,
    write_diagram_svg,
    write_json,
)

JOINTS = ("shoulder", "elbow")


def _window_mean(x, rows, name, warnings):
    """Column means of ``x[rows]``, or None (with a warning naming the window) when it is empty."""
    if not np.any(rows):
        warnings.append(f"{name}: no samples in the window; not computed")
        return None
    return x[rows].mean(axis=0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--duration", type=float, default=18.0,
                        help="seconds; the tight phase (tight_s) must end inside it")
    parser.add_argument("--config", type=Path, help="YAML file of HumanArmParams fields")
    add_wall_budget_option(parser)
    args = parser.parse_args(argv)
    prepare_out(args.out)
    if not args.duration > 0 or not np.isfinite(args.duration):
        raise ValueError(f"--duration={args.duration} must be a positive number of seconds")
    max_wall_s = wall_budget(args, DEFAULT_MAX_WALL_S)
    params = load_scenario(HumanArmParams, args.config)
    if args.duration <= params.tight_s[1]:
        raise ValueError(f"--duration={args.duration} must exceed the end of the tight phase, "
                         f"tight_s={tuple(params.tight_s)}: the relaxed/tight comparison needs "
                         f"both phases")
    built = build_muscle_chain(params, args.duration)
    print(f"muscle chain: simulating {args.duration:.1f} s of sEMG at {params.fs:g} Hz")
    result = simulate(built.diagram, args.duration, progress=True, max_wall_s=max_wall_s)
    logs = find_logs(built, result.context)
    t = logs["envelope"].sample_times()
    data = {k: log.data().T for k, log in logs.items()}
    profile = cocontraction_profile(t, params.tight_s, params.relaxed_level, params.tight_level)
    tight = (t >= params.tight_s[0]) & (t <= params.tight_s[1])
    settled = t > 1.0
    warnings = []
    corr = [correlation(data["activation"][settled, i], profile[settled, i]) for i in range(4)]
    metrics = only_what_was_computed({
        "status": result.status,
        "message": result.message,
        "duration_s": result.final_time_s,
        "wall_time_s": result.wall_time_s,
        "realtime_factor": result.realtime_factor,
        "envelope_profile_correlation": dict(zip(MUSCLES, corr)),
        "stiffness_mean_tight_Nm_per_rad": _window_mean(data["stiffness"], tight, "tight phase",
                                                        warnings),
        "stiffness_mean_relaxed_Nm_per_rad": _window_mean(data["stiffness"], ~tight & settled,
                                                          "relaxed phase", warnings),
        "sti_mean_tight_Nm": _window_mean(data["sti"], tight, "tight phase", []),
        "sti_mean_relaxed_Nm": _window_mean(data["sti"], ~tight & settled, "relaxed phase", []),
        "warnings": warnings,
    }, result)
    out = args.out
    write_json(out / "metrics.json", metrics)
    if result.status == "interrupted":
        stop_unless_finished({"the run": metrics}, out / "metrics.json")
    figures_or_warning(_figures, out, params, t, data)
    write_diagram_svg(built.diagram, out / "diagram.svg")
    print(f"{result.status}: wrote {out}/metrics.json and figures; realtime factor "
          f"{result.realtime_factor:.1f}")
    stop_unless_finished({"the run": metrics}, out / "metrics.json")
    return 0


def _figures(out, params, t, data):
    shade = tuple(params.tight_s)
    plot_panels(out / "semg.png", t, [
        Panel("Raw sEMG (synthetic)", "mV", [(m, data["raw_semg"][:, i]) for i, m in
                                              enumerate(MUSCLES)], shade=shade),
        Panel("Normalised envelope u", "-", [(m, data["envelope"][:, i]) for i, m in
                                              enumerate(MUSCLES)], shade=shade),
        Panel("Activation a, eq (1)", "-", [(m, data["activation"][:, i]) for i, m in
                                             enumerate(MUSCLES)], shade=shade),
    ], "sEMG processing and activation (Li et al. 2017, Fig. 1)")
    plot_panels(out / "muscles.png", t, [
        Panel("Muscle-tendon force, eq (2)", "N", [(m, data["muscle_force"][:, i]) for i, m in
                                                   enumerate(MUSCLES)], shade=shade),
        Panel("Prescribed joint motion", "rad", [(j, data["joint_angle"][:, i]) for i, j in
                                                 enumerate(JOINTS)]),
    ], "Hill muscles under the prescribed motion")
    plot_panels(out / "joint_impedance.png", t, [
        Panel("Net joint torque, eq (9)", "N m", [(j, data["joint_torque"][:, i]) for i, j in
                                                   enumerate(JOINTS)], shade=shade),
        Panel("Stiffness trend index, eq (10)", "N m", [(j, data["sti"][:, i]) for i, j in
                                                          enumerate(JOINTS)], shade=shade),
        Panel("Joint stiffness K_l, eq (11)", "N m/rad", [(j, data["stiffness"][:, i]) for i, j
                                                           in enumerate(JOINTS)], shade=shade),
        Panel("Joint viscosity C_l, eq (12)", "N m s/rad", [(j, data["viscosity"][:, i]) for i, j
                                                              in enumerate(JOINTS)], shade=shade),
    ], "Human joint impedance from sEMG (analogue of Figs. 7-8)")


if __name__ == "__main__":
    sys.exit(run_main(main))
