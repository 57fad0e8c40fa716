"""Speed of the experiment diagrams against hand-written NumPy loops, and Monte Carlo throughput.

    python benchmarks/run.py --out DIR [--repeats 3] [--mc-runs 20] [--quick]

Every figure is the median of ``--repeats`` runs in this process, on this machine; speeds are
real-time factors (simulated s per wall s) and the ratios diagram / NumPy are taken in the same run.
Each loop runs as its modular diagram and compiled (``exo_drake.compiler``, as the scripts and
studies run it). Before timing, each diagram's joint trajectory is checked against its NumPy loop
(same equations, same parameters; the maximum difference must stay below 1e-6 rad) and the
compiled one against the modular one (below 1e-9 rad). The user-style loop
(``examples/user_loop.py``) is timed the same way. The Monte Carlo throughput runs the shipped
upper-limb spec, faults included. Writes DIR/benchmarks.json and DIR/benchmarks.md.

    python benchmarks/run.py --out DIR --loop REF [--loop REF2] [--duration S] [--rounds 3]
        [--mc-runs 0]

benches only the loops named (``benchmarks/loops.py``): any registered loop or a user's own
(``package.module:NAME``, ``path/to/file.py:NAME``), its default scenario run modular and
compiled alternately, their real-time factors and ratio, the largest difference of its first
logger between the two forms, and with ``--mc-runs N`` > 0 a 1-worker study's marginal cost
per run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from pydrake.common.schema import Deterministic

sys.path.insert(0, str(Path(__file__).resolve().parent))
import loops as bench_loops
from baselines import (
    lower_limb_active_numpy_competent,
    lower_limb_numpy,
    lower_limb_numpy_competent,
    upper_limb_active_numpy_competent,
    upper_limb_numpy,
    upper_limb_numpy_competent,
)

from exo_drake.cli_support import run_main
from exo_drake.compiler.built import compile_built
from exo_drake.experiments.lower_limb import LOG_PERIOD_S as LOWER_LOG_S
from exo_drake.experiments.lower_limb import LowerLimbScenario, build_lower_limb, initial_context
from exo_drake.studies.loops import get_loop, load_loop
from exo_drake.studies.montecarlo import MonteCarloSpec, load_spec, read_rows, run_study
from exo_drake.simulation import simulate, write_json
from exo_drake.provenance import versions
from exo_drake.experiments.upper_limb import LOG_PERIOD_S as UPPER_LOG_S
from exo_drake.experiments.upper_limb import UpperLimbScenario, build_upper_limb, eq19_scenario
from exo_drake.experiments.upper_limb import initial_context as upper_initial_context
from exo_drake.control.variable_impedance import CONTROLLERS

AGREEMENT_RAD = 1e-6
DASK_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,             # a stack sample every 10 ms
    "distributed.admin.tick.interval": "1s",                 # the event loops' 20 ms tick
    "distributed.admin.system-monitor.interval": "5s",       # the dashboard's 0.5 s samples
    "distributed.worker.memory.monitor-interval": "1s",      # the memory limits' 0.1 s check
}
"""The Dask cluster's settings for CPU-bound runs: an idle 2-worker ``LocalCluster`` used 12 %
of a core with Dask's defaults and 2 % with these, on a machine whose 2 cores the 2 workers
fill (README, Monte Carlo, for the same on a real cluster)."""
COMPILED_AGREEMENT_RAD = 1e-9
USER_LOOP = Path(__file__).resolve().parent.parent / "examples" / "user_loop.py"


def compiled(build, block_s: float):
    """``build`` (period -> the modular ``Built``) compiled, each update advancing ``block_s``
    or the logging period it is given."""
    return lambda period: compile_built(build(period), block_s=period or block_s)


def _diagram_run(build, duration, context_fn=None):
    built = build()
    ctx = context_fn(getattr(built, "original", built)) if context_fn else None
    if ctx is not None and hasattr(built, "context_from"):
        ctx = built.context_from(ctx)
    result = simulate(built.diagram, duration, context=ctx)
    if not result.ok:
        raise RuntimeError(f"benchmark run {result.status}: {result.message}")
    log = built.loggers["state"].FindLog(result.context)
    return result.wall_time_s, log.sample_times(), log.data()[:2].T


def _timed(build, duration, context_fn, repeats) -> float:
    """Real-time factor: simulated s over the median wall time of ``repeats`` runs."""
    walls = [_diagram_run(lambda: build(None), duration, context_fn)[0] for _ in range(repeats)]
    return duration / statistics.median(walls)


def _compiled_path(row, name, duration, build, block_s, context_fn, repeats):
    """Times the compiled diagram beside the modular one and records the largest difference of
    their joint trajectories over the whole run (1 ms samples; the bound is 1e-9 rad)."""
    fast = compiled(build, block_s)
    _, t_mod, q_mod = _diagram_run(lambda: build(1e-3), duration, context_fn)
    _, t_fast, q_fast = _diagram_run(lambda: fast(1e-3), duration, context_fn)
    if t_mod.shape != t_fast.shape:
        raise RuntimeError(f"{name}: compiled and modular runs logged different sample times")
    diff = float(np.max(np.abs(q_mod - q_fast)))
    if diff > COMPILED_AGREEMENT_RAD:
        raise RuntimeError(f"{name}: compiled and modular diagrams differ by {diff:.3g} rad")
    rtf = _timed(fast, duration, context_fn, repeats)
    row["compiled_realtime_factor"] = rtf
    row["compiled_over_modular"] = rtf / row["diagram_realtime_factor"]
    row["max_compiled_modular_difference_rad"] = diff
    for label in ("naive", "competent"):
        if f"{label}_numpy_realtime_factor" in row:
            row[f"ratio_compiled_over_{label}_numpy"] = (
                rtf / row[f"{label}_numpy_realtime_factor"])
    print(f"  {name}: compiled {rtf:.2f}x real time ({rtf / row['diagram_realtime_factor']:.2f}x"
          f" the modular diagram), equal to it within {diff:.1e} rad over {duration:g} s")
    return row


def _compare(name, duration, build, baselines: dict, context_fn, repeats):
    """Timed runs use the experiment's own logging (every 10 ms / 5 ms); a separate run logs the
    joint angles at every 1 ms sample for the agreement check against every NumPy loop in
    ``baselines`` (label -> function returning (t, q))."""
    _, t_diagram, q_diagram = _diagram_run(lambda: build(1e-3), duration, context_fn)
    rtf_d = _timed(build, duration, context_fn, repeats)
    row = {"simulated_s": duration, "diagram_realtime_factor": rtf_d, "repeats": repeats}
    for label, numpy_fn in baselines.items():
        numpy_walls = []
        for _ in range(repeats):
            start = time.perf_counter()
            t_np, q_np = numpy_fn()
            numpy_walls.append(time.perf_counter() - start)
        k = np.searchsorted(t_np, t_diagram[:-1] - 1e-9)
        diff = float(np.max(np.abs(q_diagram[:-1] - q_np[k])))
        if diff > AGREEMENT_RAD:
            raise RuntimeError(f"{name}: diagram and {label} NumPy loop differ by {diff:.3g} rad")
        rtf_n = duration / statistics.median(numpy_walls)
        row[f"{label}_numpy_realtime_factor"] = rtf_n
        row[f"ratio_diagram_over_{label}_numpy"] = rtf_d / rtf_n
        row[f"max_trajectory_difference_{label}_rad"] = diff
        print(f"  {name}: diagram {rtf_d:.2f}x real time, {label} NumPy {rtf_n:.2f}x, ratio "
              f"{rtf_d / rtf_n:.2f}, trajectories within {diff:.1e} rad")
    return row


def _user_loop(duration: float, repeats: int, plant: str = "closed_form") -> dict:
    """The user-style loop of ``examples/user_loop.py`` (library observer, adaptive controller,
    deadzone and arm, a sine reference, the user's own PD block): modular and compiled; with
    ``plant="urdf"`` the arm is its URDF through Drake's ``Parser``, which the compiler keeps
    as a Drake system (only the discrete chain is compiled)."""
    loop = load_loop(f"{USER_LOOP}:LOOP")
    s = loop.scenario(duration_s=duration, plant=plant)

    def build(period):
        built = loop.build(dataclasses.replace(s, log_period_s=period) if period else s)
        built.loggers["state"] = built.loggers["q"]      # the joint angles, as the loops name them
        return built
    row = {"simulated_s": duration, "repeats": repeats,
           "diagram_realtime_factor": _timed(build, duration, None, repeats)}
    name = "user loop" + ("" if plant == "closed_form" else f", {plant} plant")
    print(f"  {name}: diagram {row['diagram_realtime_factor']:.2f}x real time")
    return _compiled_path(row, name, duration, build, s.log_period_s, None, repeats)


def _throughput(runs, spec, workers, scheduler=None, loop="upper_limb") -> dict:
    """One study of ``runs`` runs of ``loop`` (a registered name or a reference) on
    ``workers`` processes (or the Dask
    cluster at ``scheduler`` with ``workers`` workers): its throughput, the runs' mean and
    median wall time inside their workers and the study's fixed cost, so that a longer study
    can be projected as fixed cost + runs x median run time / workers. The median is the steady
    state: each worker's first run also loads the compiled kernels and runs the calibration
    session (about 6.5 s against 1.2-1.9 s here), a cost a study pays once per worker, which
    the fixed cost (the wall time the steady-state runs do not account for: the parent's
    warm-up, the workers' start, their first runs' extra) therefore holds."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        db = run_study(spec, loop, runs, tmp, workers=1 if scheduler else workers,
                       scheduler=scheduler, progress=False)
        wall = time.perf_counter() - start
        rows = read_rows(db)
    if len(rows) != runs:
        raise RuntimeError(f"throughput study: {runs - len(rows)} of {runs} runs have no row")
    walls = [r["wall_time_s"] for r in rows]
    steady = float(np.median(walls))
    # a run that diverges is a result of the study (the shipped spec's faults make some)
    return {"runs_per_min": runs / wall * 60.0, "wall_s": wall,
            "failed": sum(r["status"] != "ok" for r in rows),
            "mean_run_wall_s": float(np.mean(walls)), "median_run_wall_s": steady,
            "fixed_s": max(0.0, wall - runs * steady / workers)}


def _projected_minutes(t: dict, workers: int, runs: int, scale: float) -> float:
    """A study of ``runs`` runs, each ``scale`` times as long as the measured ones: the fixed
    cost once plus the runs spread over the workers at their steady-state time
    (``_throughput``)."""
    return (t["fixed_s"] + runs * scale * t["median_run_wall_s"] / workers) / 60.0


def _fuzzy_speed(repeats: int = 20) -> dict:
    """Seconds per evaluation: scikit-fuzzy's compute() against the vectorised inference."""
    from exo_drake.control.fuzzy import KD_RULES, KI_RULES, KP_RULES, FuzzyInference
    result = {}
    try:
        from exo_drake.control.fuzzy import scikit_fuzzy_equivalent
        sim = scikit_fuzzy_equivalent([KP_RULES])
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for x in np.linspace(-1.0, 1.0, repeats):
                sim.input["e"], sim.input["ec"] = x, 0.3 * x
                sim.compute()
        result["scikit_fuzzy_s_per_49_rule_evaluation"] = (time.perf_counter() - start) / repeats
    except ImportError:
        result["scikit_fuzzy"] = "not installed"
    one = FuzzyInference([KP_RULES])
    six = FuzzyInference([KP_RULES, KI_RULES, KD_RULES, KP_RULES, KD_RULES, KI_RULES])
    for name, f, e, ec in (("ours_s_per_49_rule_evaluation", one, [0.2], [0.05]),
                           ("ours_s_per_fvi_step_6_tables_2_joints", six, [0.2, -0.1],
                            [0.05, 0.1])):
        start = time.perf_counter()
        for _ in range(100 * repeats):
            f(e, ec)
        result[name] = (time.perf_counter() - start) / (100 * repeats)
    if "scikit_fuzzy_s_per_49_rule_evaluation" in result:
        result["speedup_ours_over_scikit_fuzzy"] = (
            result["scikit_fuzzy_s_per_49_rule_evaluation"]
            / result["ours_s_per_49_rule_evaluation"])
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--mc-runs", type=int, default=20,
                        help="runs per Monte Carlo throughput setting (20 or more for a stable "
                             "projection); with --loop, of its 1-worker study (0: none)")
    parser.add_argument("--rounds", type=int, default=3,
                        help="rounds of the Monte Carlo studies on 1 and 2 workers (local "
                             "processes and Dask): figures and ratios are medians over them; "
                             "with --loop, pairs of modular and compiled runs")
    parser.add_argument("--quick", action="store_true",
                        help="tiny durations: checks that the benchmark runs, not speed")
    parser.add_argument("--loop", action="append", metavar="REF",
                        help="bench this loop only (repeatable): a registered name or a user's "
                             "Loop, package.module:NAME or path/to/file.py:NAME; its default "
                             "scenario, modular and compiled alternately for --rounds pairs, "
                             "their agreement, and with --mc-runs > 0 a 1-worker study's "
                             "marginal cost per run")
    parser.add_argument("--duration", type=float, metavar="S",
                        help="with --loop: simulated seconds per run (default: the loop's "
                             "scenario's own)")
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore", message=".*Assumption 3")
    if args.loop:
        return _loops_main(args)
    if args.duration is not None:
        raise ValueError("--duration applies to --loop only")
    upper_s = 0.5 if args.quick else 20.0
    cycles = 1 if args.quick else 2
    mc_duration = 0.3 if args.quick else 20.0
    repeats = 1 if args.quick else args.repeats
    results = {"machine": _machine(),
               "note": "medians of repeated runs; realtime factor = simulated s / wall s"}
    print("closed loops: diagram against hand-written NumPy loop")
    s = eq19_scenario(duration_s=upper_s)   # what the NumPy loops model

    def upper(scenario):
        return lambda period: build_upper_limb(scenario, **(
            {"log_period_s": period} if period else {}))
    name = "upper limb (Section V, eq 19 as printed)"
    results["upper_limb_section_v_eq19"] = _compiled_path(_compare(
        name, upper_s, upper(s),
        {"naive": lambda: upper_limb_numpy(s), "competent": lambda: upper_limb_numpy_competent(s)},
        None, repeats), name, upper_s, upper(s), UPPER_LOG_S, None, repeats)
    active = UpperLimbScenario(duration_s=upper_s)
    name = "upper limb (Section V, the active human: the default)"
    context = lambda built: upper_initial_context(built, active)  # noqa: E731
    results["upper_limb_section_v_active_human"] = _compiled_path(_compare(
        name, upper_s, upper(active),
        {"competent": lambda: upper_limb_active_numpy_competent(active)}, context, repeats),
        name, upper_s, upper(active), UPPER_LOG_S, context, repeats)
    L = LowerLimbScenario(cycles=cycles, human_model="kinematic")   # what the NumPy loop models

    def lower(scenario, kind):
        return lambda period: build_lower_limb(scenario, kind, **(
            {"log_period_s": period} if period else {}))
    context = lambda built: initial_context(built, L)  # noqa: E731
    for kind in CONTROLLERS:
        name = f"lower limb, {kind}"
        results[f"lower_limb_{kind}"] = _compiled_path(_compare(
            name, L.duration_s, lower(L, kind),
            {"naive": lambda kind=kind: lower_limb_numpy(L, kind),
             "competent": lambda kind=kind: lower_limb_numpy_competent(L, kind)},
            context, repeats), name, L.duration_s, lower(L, kind), LOWER_LOG_S, context,
            repeats)
    active_leg = LowerLimbScenario(cycles=cycles)
    name = "lower limb, rbf_fvi (the active human: the default)"
    context = lambda built: initial_context(built, active_leg)  # noqa: E731
    results["lower_limb_rbf_fvi_active_human"] = _compiled_path(_compare(
        name, active_leg.duration_s, lower(active_leg, "rbf_fvi"),
        {"competent": lambda: lower_limb_active_numpy_competent(active_leg, "rbf_fvi")},
        context, repeats),
        name, active_leg.duration_s, lower(active_leg, "rbf_fvi"), LOWER_LOG_S, context,
        repeats)
    results["user_loop"] = _user_loop(upper_s, repeats)
    results["user_loop_urdf_plant"] = _user_loop(upper_s, repeats, plant="urdf")
    results["fuzzy_inference"] = fz = _fuzzy_speed(2 if args.quick else 20)
    print("fuzzy inference: " + ", ".join(f"{k} {v:.3g}" for k, v in fz.items()
                                         if isinstance(v, float)))
    loop = get_loop("upper_limb")
    spec = (MonteCarloSpec(parameters={"duration_s": Deterministic(mc_duration)}) if args.quick
            else load_spec(loop.default_spec, loop))     # the shipped spec, faults included
    print(f"Monte Carlo throughput: {args.mc_runs} runs of the {mc_duration:g} s upper-limb loop"
          + ("" if args.quick else f", the shipped spec ({loop.default_spec.name})"))
    mc = {"runs": args.mc_runs, "simulated_s_per_run": mc_duration,
          "spec": "duration only" if args.quick else loop.default_spec.name}
    scale = 20.0 / mc_duration
    settings = {}
    try:
        import dask
        from dask.distributed import LocalCluster
        kinds = ("processes", "dask")
    except ImportError:
        mc["dask"] = "dask.distributed not installed"
        kinds = ("processes",)
    # 1 and 2 workers alternately, round after round: this VM's speed drifts by tens of percent
    # from one minute to the next, so each figure is the median over the rounds and each ratio
    # the median of the rounds' pairs
    for r in range(1 if args.quick else args.rounds):
        for kind in kinds:
            for workers in (1, 2):
                name = f"{kind}_{workers}_round_{r + 1}"
                if kind == "processes":
                    settings[name] = (_throughput(args.mc_runs, spec, workers), workers)
                    continue
                with dask.config.set(DASK_WORKER_CONFIG), LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=None) as cluster:
                    settings[name] = (_throughput(args.mc_runs, spec, workers,
                                                  cluster.scheduler_address), workers)
    for name, (t, workers) in settings.items():
        mc[f"{name}_runs_per_min"] = t["runs_per_min"]
        mc[f"{name}_mean_run_wall_s"] = t["mean_run_wall_s"]
        mc[f"{name}_median_run_wall_s"] = t["median_run_wall_s"]
        mc[f"{name}_fixed_s"] = t["fixed_s"]
        mc[f"{name}_failed_runs"] = t["failed"]
        mc[f"{name}_projected_minutes_for_1000_runs_of_20s"] = _projected_minutes(
            t, workers, 1000, scale)
        print(f"  {name.replace('_', ' ')}: {t['runs_per_min']:.1f} runs/min, "
              f"{t['median_run_wall_s']:.2f} s per run in its worker (median; mean "
              f"{t['mean_run_wall_s']:.2f}), fixed cost "
              f"{t['fixed_s']:.1f} s; 1000 runs of 20 s: "
              f"{mc[f'{name}_projected_minutes_for_1000_runs_of_20s']:.1f} min")
    # what the second worker gains, over the 20-run study and projected to 1000 runs: each
    # round's pair, then the median over the rounds
    rounds = sorted({name.split("_round_")[1] for name in settings}, key=int)
    projected = "projected_minutes_for_1000_runs_of_20s"
    for kind in kinds:
        for r in rounds:
            one, two = f"{kind}_1_round_{r}", f"{kind}_2_round_{r}"
            mc[f"speedup_2_over_1_{kind}_round_{r}"] = (mc[f"{two}_runs_per_min"]
                                                        / mc[f"{one}_runs_per_min"])
            mc[f"speedup_2_over_1_{kind}_round_{r}_projected_1000_runs"] = (
                mc[f"{one}_{projected}"] / mc[f"{two}_{projected}"])
        for suffix in ("", "_projected_1000_runs"):
            mc[f"speedup_2_over_1_{kind}{suffix}"] = float(np.median(
                [mc[f"speedup_2_over_1_{kind}_round_{r}{suffix}"] for r in rounds]))
        for workers in (1, 2):
            mc[f"{kind}_{workers}_{projected}"] = float(np.median(
                [mc[f"{kind}_{workers}_round_{r}_{projected}"] for r in rounds]))
        print(f"  {kind}, 2 workers over 1, projected to 1000 runs: " + ", ".join(
            f"{mc[f'speedup_2_over_1_{kind}_round_{r}_projected_1000_runs']:.2f}"
            for r in rounds) + f" (median {mc[f'speedup_2_over_1_{kind}_projected_1000_runs']:.2f})"
            f"; 1000 runs on 2: {mc[f'{kind}_2_{projected}']:.1f} min (median)")
    best = max(v for k, v in mc.items() if k.endswith("_runs_per_min"))
    mc["naive_projected_minutes_for_1000_runs_of_20s"] = 1000 / best * scale
    mc["projected_minutes_for_1000_runs_of_20s_on_2_local_processes"] = mc[
        f"processes_2_{projected}"]
    results["monte_carlo_upper_limb"] = mc
    out = args.out
    write_json(out / "benchmarks.json", results)
    (out / "benchmarks.md").write_text(markdown(results))
    print(f"wrote {out / 'benchmarks.json'}")
    return 0


def _machine() -> dict:
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(),
            "drake": versions()["drake"]}


def _loops_main(args) -> int:
    """``--loop REF ...``: each loop's row (``loops.loop_row``, with ``loops.marginal_cost``
    where ``--mc-runs`` > 0) into DIR/benchmarks.json and DIR/benchmarks.md."""
    if args.rounds < 1 or args.mc_runs < 0:
        raise ValueError(f"--rounds={args.rounds} must be at least 1 and --mc-runs="
                         f"{args.mc_runs} at least 0")
    results = {"machine": _machine(),
               "note": "medians of alternating rounds; realtime factor = simulated s / wall s "
                       "of the simulation (building and compiling apart)", "loops": {}}
    for ref in args.loop:               # every reference and --duration checked first
        bench_loops.loop_spec(ref, args.duration)
    for ref in args.loop:
        print(f"loop {ref}: modular against compiled, {args.rounds} rounds")
        row = bench_loops.loop_row(ref, args.duration, args.rounds)
        if args.mc_runs:
            spec = bench_loops.loop_spec(ref, args.duration)
            row = bench_loops.marginal_cost(row, _throughput(args.mc_runs, spec, 1, loop=ref),
                                            args.mc_runs)
            print(f"  {row['loop']}: a study's run costs "
                  f"{row['monte_carlo_marginal_s_per_run']:.3g} s in its worker (median of "
                  f"{args.mc_runs}), fixed cost "
                  f"{row['monte_carlo_fixed_s']:.1f} s")
        results["loops"][ref] = row
    write_json(args.out / "benchmarks.json", results)
    (args.out / "benchmarks.md").write_text(bench_loops.markdown(results))
    print(f"wrote {args.out / 'benchmarks.json'}")
    return 0


def markdown(r: dict) -> str:
    lines = [f"Machine: {r['machine']['platform']}, {r['machine']['cpus']} CPUs, Python "
             f"{r['machine']['python']}. Medians of repeated runs.", "",
             "| closed loop | simulated | diagram (x real time) | compiled (x real time) | "
             "naive NumPy (x real time) | ratio | competent NumPy (x real time) | ratio | "
             "compiled / competent | trajectories agree within | compiled = modular within |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def cell(v, key, fmt="{:.2f}"):
        return fmt.format(v[key]) if key in v else "-"
    for key, value in r.items():
        if isinstance(value, dict) and "diagram_realtime_factor" in value:
            diffs = [v for k, v in value.items() if k.startswith("max_trajectory_difference")]
            lines.append(f"| {key} | {value['simulated_s']:g} s | "
                         f"{value['diagram_realtime_factor']:.2f} | "
                         f"{cell(value, 'compiled_realtime_factor')} | "
                         f"{cell(value, 'naive_numpy_realtime_factor')} | "
                         f"{cell(value, 'ratio_diagram_over_naive_numpy')} | "
                         f"{cell(value, 'competent_numpy_realtime_factor')} | "
                         f"{cell(value, 'ratio_diagram_over_competent_numpy')} | "
                         f"{cell(value, 'ratio_compiled_over_competent_numpy')} | "
                         + (f"{max(diffs):.1e} rad | " if diffs else "- | ")
                         + cell(value, "max_compiled_modular_difference_rad", "{:.1e} rad")
                         + " |")
    fz = r.get("fuzzy_inference", {})
    lines += ["", "Fuzzy inference (49 rules, 2 inputs):", ""] + [
        f"- {k.replace('_', ' ')}: {v:.3g}" for k, v in fz.items() if isinstance(v, float)]
    mc = r["monte_carlo_upper_limb"]
    lines += ["", f"Monte Carlo, upper limb, {mc['runs']} runs of {mc['simulated_s_per_run']:g} s "
              f"({mc['spec']}):",
              ""] + [f"- {k.replace('_', ' ')}: {v:.2f}" for k, v in mc.items()
                     if isinstance(v, float)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(run_main(main))
