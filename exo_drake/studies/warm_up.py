"""Compiles the experiments' kernels once, into numba's disk cache (``exo_drake.kernels``).

A fresh clone has no compiled code, and an edit recompiles the kernels of every module that
imports the edited one, so a run compiles the kernels it meets: tens of seconds, once (about 35 s
for the modular upper-limb loop and as much again for the fused one on a slow 2-core machine).
Warming the cache before a study starts its worker processes lets them load the compiled code
instead of each compiling it at the same time; a test that runs a loop under a wall-time bound
warms that loop's kernels first (the ``warm_loops`` fixture of ``tests/conftest.py``).
"""

from __future__ import annotations

import time
import warnings

SCENARIOS = ("upper_limb", "lower_limb")


def warm_kernels(scenarios=SCENARIOS, duration_s: float = 2e-3, fast=(True, False)) -> float:
    """Simulates ``duration_s`` of each loop of ``scenarios`` (upper limb: the active human and
    eq (19); lower limb: every controller) on each diagram of ``fast`` (True: the fast path,
    False: the modular diagram), which compiles each kernel or loads it from the cache. Returns
    the wall time (s)."""
    start = time.perf_counter()
    unknown = set(scenarios) - set(SCENARIOS)
    if unknown:
        raise ValueError(f"scenarios={tuple(scenarios)!r}: unknown {sorted(unknown)}; allowed: "
                         f"{SCENARIOS}")
    if not set(fast) <= {True, False}:
        raise ValueError(f"fast={tuple(fast)!r}: allowed are True (the fast path) and False "
                         "(the modular diagram)")
    from exo_drake.simulation import simulate as run

    def simulate(*args, **kwargs):
        result = run(*args, **kwargs)
        if result.status == "interrupted":     # the signal belongs to the caller
            raise KeyboardInterrupt(result.message)
        return result
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if "upper_limb" in scenarios:
            from exo_drake.experiments.upper_limb import (
                UpperLimbScenario,
                build_upper_limb,
                eq19_scenario,
                initial_context,
            )
            for s in (UpperLimbScenario(duration_s=1.0), eq19_scenario(duration_s=1.0)):
                for f in fast:
                    built = build_upper_limb(s, fast=f)
                    simulate(built.diagram, duration_s, context=initial_context(built, s))
        if "lower_limb" in scenarios:
            from exo_drake.control.variable_impedance import CONTROLLERS
            from exo_drake.experiments.lower_limb import (
                LowerLimbScenario,
                build_lower_limb,
                initial_context,
            )
            s = LowerLimbScenario(cycles=1)
            for kind in CONTROLLERS:
                for f in fast:     # one compiled whole loop serves every kind
                    built = build_lower_limb(s, kind, fast=f)
                    simulate(built.diagram, duration_s, context=initial_context(built, s))
    return time.perf_counter() - start
