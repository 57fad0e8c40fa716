"""Any registered loop on the bench (``benchmarks/run.py --loop REF``): its modular diagram and
its compiled form timed alternately, their agreement, and a study's marginal cost per run.

A loop is named as a study names it: a registered name (``upper_limb``, ``lower_limb_impedance``)
or a user's ``Loop``, ``package.module:NAME`` or ``path/to/file.py:NAME``
(``exo_drake.studies.loops.get_loop``). Each run is nominal (no fault) on the loop's default
scenario. The speeds are real-time factors (simulated s over the wall time of the simulation
alone, building and compiling apart); the ratio compiled / modular is the median of the rounds'
pairs, each pair run back to back, so that this machine's drift between minutes cancels.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np
from pydrake.common.schema import Deterministic

from exo_drake.compiler.built import simulate_compiled
from exo_drake.faults import Fault
from exo_drake.simulation import find_logs, simulate
from exo_drake.studies.loops import get_loop
from exo_drake.studies.montecarlo import MonteCarloSpec

COMPILED_AGREEMENT = 1e-9
"""Largest |compiled - modular| of the compared log (its own units) the bench accepts."""


def _scenario(loop, duration_s: float | None):
    """The loop's default scenario, with ``duration_s`` (s) where it is given and the scenario
    has that field."""
    s = loop.scenario()
    if duration_s is None:
        return s
    if "duration_s" not in {f.name for f in dataclasses.fields(s)}:
        raise ValueError(f"--duration: the {loop.name} loop's scenario "
                         f"{type(s).__name__} has no duration_s field")
    return dataclasses.replace(s, duration_s=duration_s)


def _run(loop, s, compiled: bool):
    """One nominal run of ``loop`` on ``s``: (the Built that ran, its RunResult, the wall time
    of building, compiling and setting up the context (s), why the modular diagram ran instead
    of the compiled one or "")."""
    start = time.perf_counter()
    built = loop.build(s, Fault())
    context = loop.initial_context(built, s)
    duration = loop.duration_s(s)
    if compiled:
        ran, result, why = simulate_compiled(
            built, duration, context=context, block_s=loop.block_s(s) if loop.block_s else None)
    else:
        ran, result, why = built, simulate(built.diagram, duration, context=context), ""
    if not result.ok:
        raise RuntimeError(f"the {loop.name} loop's {'compiled' if compiled else 'modular'} "
                           f"run {result.status}: {result.message}")
    setup = time.perf_counter() - start - result.wall_time_s
    return ran, result, setup, why


def log_difference(modular, modular_result, compiled, compiled_result) -> dict:
    """The largest |difference| of the first logger of ``modular`` between the two runs, at the
    sample times both logged (matched to 1e-9 s): the logger's name, how many samples were
    compared and the difference (in that signal's units)."""
    if not modular.loggers:
        raise RuntimeError("the loop's Built has no logger to compare the two forms by")
    name = next(iter(modular.loggers))
    a = find_logs(modular, modular_result.context)[name]
    b = find_logs(compiled, compiled_result.context)[name]
    ta, tb = np.round(a.sample_times() / 1e-9), np.round(b.sample_times() / 1e-9)
    common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
    if not common.size:
        raise RuntimeError(f"logger {name!r}: the two forms logged no common sample time")
    diff = float(np.max(np.abs(a.data()[:, ia] - b.data()[:, ib]), initial=0.0))
    return {"compared_logger": name, "compared_samples": int(common.size),
            "modular_samples": int(ta.size), "max_compiled_modular_difference": diff}


def loop_row(ref: str, duration_s: float | None = None, rounds: int = 3) -> dict:
    """The bench's row of loop ``ref``: an untimed pair of runs (the kernels compiled or loaded,
    the two forms compared: ``log_difference``, refused above ``COMPILED_AGREEMENT``), then
    ``rounds`` pairs modular, compiled, back to back. Real-time factors are medians; the
    compiled form's ``setup_s`` (build, compile, context) is what a study's run pays besides
    the simulation."""
    loop = get_loop(ref)
    s = _scenario(loop, duration_s)
    duration = loop.duration_s(s)
    mod, mod_result, _, _ = _run(loop, s, compiled=False)
    fast, fast_result, _, why = _run(loop, s, compiled=True)
    row = {"loop": loop.name, "ref": ref, "simulated_s": duration, "rounds": rounds,
           "compiled_in_studies": loop.compiled, "compiled_fell_back": why}
    row |= log_difference(mod, mod_result, fast, fast_result)
    if row["max_compiled_modular_difference"] > COMPILED_AGREEMENT:
        raise RuntimeError(f"{loop.name}: compiled and modular runs differ by "
                           f"{row['max_compiled_modular_difference']:.3g} in logger "
                           f"{row['compared_logger']!r}")
    modular, compiled, setups = [], [], []
    for _ in range(rounds):
        modular.append(duration / _run(loop, s, compiled=False)[1].wall_time_s)
        _, result, setup, _ = _run(loop, s, compiled=True)
        compiled.append(duration / result.wall_time_s)
        setups.append(setup)
    row |= {"modular_realtime_factor": statistics.median(modular),
            "compiled_realtime_factor": statistics.median(compiled),
            "compiled_over_modular": statistics.median(c / m for c, m in zip(compiled, modular)),
            "modular_realtime_factors": modular, "compiled_realtime_factors": compiled,
            "compiled_setup_s": statistics.median(setups)}
    print(f"  {loop.name}: modular {row['modular_realtime_factor']:.2f}x real time, compiled "
          f"{row['compiled_realtime_factor']:.2f}x ({row['compiled_over_modular']:.2f}x the "
          f"modular, median of {rounds} pairs"
          + (f"; the compiled run fell back to modular: {why}" if why else "")
          + f"), {row['compared_logger']} equal within "
          f"{row['max_compiled_modular_difference']:.1e} over {duration:g} s")
    return row


def loop_spec(ref: str, duration_s: float | None) -> MonteCarloSpec:
    """A nominal study of loop ``ref``: every run its default scenario (at ``duration_s`` s
    where given), no fault."""
    loop = get_loop(ref)
    s = _scenario(loop, duration_s)
    return MonteCarloSpec(parameters={"duration_s": Deterministic(s.duration_s)}
                          if duration_s is not None else {})


def marginal_cost(row: dict, throughput: dict, runs: int) -> dict:
    """``row`` with the study's figures (``run._throughput`` of one worker): the marginal cost
    of a run (the steady-state median wall time in its worker, s, and per simulated s) and the
    study's fixed cost (s), over its ``runs`` runs."""
    per_run = throughput["median_run_wall_s"]
    return row | {"monte_carlo_runs": runs, "monte_carlo_failed": throughput["failed"],
                  "monte_carlo_marginal_s_per_run": per_run,
                  "monte_carlo_marginal_s_per_simulated_s": per_run / row["simulated_s"],
                  "monte_carlo_fixed_s": throughput["fixed_s"]}


def markdown(results: dict) -> str:
    """``benchmarks.md`` of a ``--loop`` bench: one table row per loop."""
    m = results["machine"]
    lines = [f"Machine: {m['platform']}, {m['cpus']} CPUs, Python {m['python']}. Medians of "
             f"alternating rounds.", "",
             "| loop | simulated | modular (x real time) | compiled (x real time) | compiled / "
             "modular | compiled = modular within | study: s per run (marginal) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for row in results["loops"].values():
        mc = row.get("monte_carlo_marginal_s_per_run")
        lines.append(f"| {row['loop']} | {row['simulated_s']:g} s | "
                     f"{row['modular_realtime_factor']:.2f} | "
                     f"{row['compiled_realtime_factor']:.2f} | "
                     f"{row['compiled_over_modular']:.2f} | "
                     f"{row['max_compiled_modular_difference']:.1e} "
                     f"({row['compared_logger']}) | {'-' if mc is None else f'{mc:.3g} s'} |")
    return "\n".join(lines) + "\n"
