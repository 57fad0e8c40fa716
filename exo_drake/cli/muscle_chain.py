"""Paper 1's human side (Fig. 1): synthetic sEMG -> activation -> Hill muscles -> joint impedance.

Writes into --out: scenario.yaml (every HumanArmParams field: --config with the same --duration
reruns it), metrics.json (with its provenance), timeseries.csv and timeseries.sto (the prescribed
joint angles as r_shoulder_elev, r_elbow_flex in degrees, joint torque, stiffness, viscosity,
STI, and per muscle the raw sEMG, envelope, activation and force), semg.png, muscles.png,
joint_impedance.png and diagram.svg.
"""

from __future__ import annotations

import numpy as np

from exo_drake.cli.common import (
    claim_out,
    command_parser,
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
)
from exo_drake.timeseries import per_joint, write_timeseries

JOINTS = ("shoulder", "elbow")


def _window_mean(x, rows, name, warnings):
    """Column means of ``x[rows]``, or None (with a warning naming the window) when it is empty."""
    if not np.any(rows):
        warnings.append(f"{name}: no samples in the window; not computed")
        return None
    return x[rows].mean(axis=0)


def build_parser(prog=None):
    """The options of ``exo-drake muscle-chain`` (and ``diagrams/muscle_chain.py``)."""
    parser = command_parser(__doc__, prog, config=HumanArmParams)
    parser.add_argument("--duration", type=float, default=18.0,
                        help="seconds; the tight phase (tight_s) must end inside it")
    return parser


def columns(data) -> list:
    """The logged signals (name -> (n_samples, n) array) as ``timeseries`` columns."""
    def joints(quantity, unit, key, sto, degrees=False):
        return per_joint(JOINTS, quantity, unit, data[key].T, sto, degrees)

    def muscles(quantity, unit, key):
        return per_joint(MUSCLES, quantity, unit, data[key].T, "{}_" + quantity)
    return (joints("angle", "rad", "joint_angle", "{}", degrees=True)
            + joints("joint_torque", "Nm", "joint_torque", "{}_moment")
            + joints("stiffness", "Nm_per_rad", "stiffness", "{}_stiffness")
            + joints("viscosity", "Nms_per_rad", "viscosity", "{}_viscosity")
            + joints("sti", "Nm", "sti", "{}_sti")
            + muscles("raw_semg", "mV", "raw_semg") + muscles("envelope", "", "envelope")
            + muscles("activation", "", "activation") + muscles("force", "N", "muscle_force"))


def main(argv=None, prog=None):
    """Runs the chain; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    if not args.duration > 0 or not np.isfinite(args.duration):
        raise ValueError(f"--duration={args.duration} must be a positive number of seconds")
    max_wall_s = wall_budget(args, DEFAULT_MAX_WALL_S)
    params = load_config(HumanArmParams, args.config)
    if args.duration <= params.tight_s[1]:
        raise ValueError(f"--duration={args.duration} must exceed the end of the tight phase, "
                         f"tight_s={tuple(params.tight_s)}: the relaxed/tight comparison needs "
                         f"both phases")
    claim_out(args.out, args.overwrite)
    built = build_muscle_chain(params, args.duration)
    write_scenario(args.out, params, record, rerun=f"--duration {args.duration!r}")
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
    write_results(out / "metrics.json", metrics, record)
    write_timeseries(out, "timeseries", t, columns(data), "muscle_chain")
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
