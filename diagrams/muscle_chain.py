"""Paper 1's human side (Fig. 1): synthetic sEMG -> activation -> Hill muscles -> joint impedance.

    python diagrams/muscle_chain.py --out results/muscle_chain [--duration 18] [--config FILE]

Writes metrics.json, semg.png, muscles.png, joint_impedance.png and diagram.svg into --out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from exo_drake.cli_support import load_scenario, run_main, prepare_out
from exo_drake.figures import Panel, plot_panels
from exo_drake.human.arm_chain import HumanArmParams
from exo_drake.experiments.muscle_chain import build_muscle_chain
from exo_drake.human.semg import MUSCLES, cocontraction_profile
from exo_drake.simulation import simulate, write_diagram_svg, write_json

JOINTS = ("shoulder", "elbow")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--duration", type=float, default=18.0)
    parser.add_argument("--config", type=Path, help="YAML file of HumanArmParams fields")
    args = parser.parse_args(argv)
    prepare_out(args.out)
    if args.duration <= 0:
        raise ValueError(f"--duration={args.duration} must be positive")
    params = load_scenario(HumanArmParams, args.config)
    built = build_muscle_chain(params, args.duration)
    print(f"muscle chain: simulating {args.duration:.1f} s of sEMG at {params.fs:g} Hz")
    result = simulate(built.diagram, args.duration, progress=True)
    if not result.ok:
        raise RuntimeError(f"simulation {result.status}: {result.message}")
    logs = {k: v.FindLog(result.context) for k, v in built.loggers.items()}
    t = logs["envelope"].sample_times()
    data = {k: log.data().T for k, log in logs.items()}
    profile = cocontraction_profile(t, params.tight_s, params.relaxed_level, params.tight_level)
    tight = (t >= params.tight_s[0]) & (t <= params.tight_s[1])
    settled = t > 1.0
    corr = [float(np.corrcoef(data["activation"][settled, i], profile[settled, i])[0, 1])
            for i in range(4)]
    metrics = {
        "duration_s": result.final_time_s,
        "wall_time_s": result.wall_time_s,
        "realtime_factor": result.realtime_factor,
        "envelope_profile_correlation": dict(zip(MUSCLES, corr)),
        "stiffness_mean_tight_Nm_per_rad": data["stiffness"][tight].mean(axis=0),
        "stiffness_mean_relaxed_Nm_per_rad": data["stiffness"][~tight & settled].mean(axis=0),
        "sti_mean_tight_Nm": data["sti"][tight].mean(axis=0),
        "sti_mean_relaxed_Nm": data["sti"][~tight & settled].mean(axis=0),
    }
    out = args.out
    write_json(out / "metrics.json", metrics)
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
    write_diagram_svg(built.diagram, out / "diagram.svg")
    print(f"wrote {out}/metrics.json and figures; realtime factor {result.realtime_factor:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
