"""Compiles the loops' kernels and generated steps once, into numba's disk cache.

A fresh clone has no compiled code, and an edit recompiles the kernels of every module that
imports the edited one (``exo_drake.kernels``) and the generated steps that call them
(``exo_drake.compiler.codegen``), so a run compiles what it meets: tens of seconds, once.
Warming the cache before a study starts its worker processes lets them load the compiled code
instead of each compiling it at the same time; a test that runs a loop under a wall-time bound
warms that loop first (the ``warm_loops`` fixture of ``tests/conftest.py``).
"""

from __future__ import annotations

import time
import warnings

SCENARIOS = ("upper_limb", "lower_limb")
FORMS = ("compiled", "modular")


def warm_kernels(scenarios=SCENARIOS, duration_s: float = 2e-3, forms=FORMS) -> float:
    """Simulates ``duration_s`` of each loop of ``scenarios`` (upper limb: the active human and
    eq (19); lower limb: every controller; any other registered loop or ``"module:NAME"`` /
    ``"file.py:NAME"`` reference: its default scenario) in each of ``forms``
    (``"compiled"``: the diagram through ``exo_drake.compiler``, as scripts and studies run it;
    ``"modular"``: one system per block), which compiles each kernel and generated step or
    loads it from the cache. Returns the wall time (s)."""
    from exo_drake.studies.loops import get_loop
    start = time.perf_counter()
    others = []
    for name in scenarios:
        if name not in SCENARIOS:
            try:
                others.append(get_loop(name))
            except ValueError:
                raise ValueError(f"scenarios={tuple(scenarios)!r}: unknown [{name!r}]; "
                                 f"allowed: {SCENARIOS} or a loop reference") from None
    if isinstance(forms, str) or not set(forms) <= set(FORMS):
        raise ValueError(f"forms={forms!r}: allowed are {FORMS}")
    from exo_drake.compiler.built import simulate_compiled
    from exo_drake.faults import Fault
    from exo_drake.simulation import simulate

    def run(loop, s):
        built = loop.build(s, Fault())
        context = loop.initial_context(built, s)
        for form in forms:
            if form == "compiled":
                _, result, _ = simulate_compiled(built, duration_s, context=context,
                                                 block_s=loop.block_s(s))
            else:
                result = simulate(built.diagram, duration_s, context=context)
            if result.status == "interrupted":     # the signal belongs to the caller
                raise KeyboardInterrupt(result.message)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if "upper_limb" in scenarios:
            from exo_drake.experiments.upper_limb import UpperLimbScenario, eq19_scenario
            loop = get_loop("upper_limb")
            for s in (UpperLimbScenario(duration_s=1.0), eq19_scenario(duration_s=1.0)):
                run(loop, s)
        if "lower_limb" in scenarios:
            from exo_drake.control.variable_impedance import CONTROLLERS
            from exo_drake.experiments.lower_limb import LowerLimbScenario
            for kind in CONTROLLERS:
                name = "lower_limb" if kind == "rbf_fvi" else f"lower_limb_{kind}"
                run(get_loop(name), LowerLimbScenario(cycles=1))
        for loop in others:
            run(loop, loop.scenario())
    return time.perf_counter() - start

