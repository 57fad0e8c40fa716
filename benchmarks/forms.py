"""Real-time factor of each shipped loop as a study's run pays it (build + compile + simulate),
nominal and faulted, in this tree's fast form: compiled, or hand-fused in an older checkout whose
builders take ``fast=`` (run this file from both checkouts, alternately, to compare them).

    PYTHONPATH=<checkout> python benchmarks/forms.py [rounds]
"""

from __future__ import annotations

import inspect
import statistics
import sys
import time
import warnings

from exo_drake.experiments.lower_limb import LowerLimbScenario, build_lower_limb, initial_context
from exo_drake.experiments.upper_limb import UpperLimbScenario, build_upper_limb, eq19_scenario
from exo_drake.experiments.upper_limb import initial_context as upper_initial_context
from exo_drake.faults import Fault
from exo_drake.simulation import simulate

HAND_FUSED = "fast" in inspect.signature(build_upper_limb).parameters
FAST = {"fast": True} if HAND_FUSED else {}
ACTIVE, EQ19, LEG = UpperLimbScenario(duration_s=4.0), eq19_scenario(duration_s=4.0), \
    LowerLimbScenario(cycles=1)
CASES = {   # name: (build(fault), initial context, simulated s, logging period)
    "Section V, active human": (lambda f: build_upper_limb(ACTIVE, fault=f, **FAST),
                                lambda b: upper_initial_context(b, ACTIVE), 4.0, 0.01),
    "Section V, eq (19)": (lambda f: build_upper_limb(EQ19, fault=f, **FAST),
                           lambda b: upper_initial_context(b, EQ19), 4.0, 0.01),
    "RBF-FVI leg, active human": (lambda f: build_lower_limb(LEG, "rbf_fvi", fault=f, **FAST),
                                  lambda b: initial_context(b, LEG), 3.5, 0.005),
}
FAULTS = {"none": Fault(), "actuator_loss": Fault("actuator_loss", 1, 1.0, 0.3),
          "sensor_noise": Fault("sensor_noise", 0, 1.0, 0.005, 0.01, 2)}


def realtime_factor(name: str, fault: str) -> float:
    build, context, duration, block = CASES[name]
    start = time.perf_counter()
    built = build(FAULTS[fault])
    if HAND_FUSED:
        result = simulate(built.diagram, duration, context=context(built))
    else:
        from exo_drake.compiler.built import simulate_compiled
        _, result, why = simulate_compiled(built, duration, context=context(built),
                                           block_s=block)
        if why:
            raise RuntimeError(f"{name}: the compiled run stopped: {why}")
    if not result.ok:
        raise RuntimeError(f"{name}, {fault}: {result.status}: {result.message}")
    return duration / (time.perf_counter() - start)


def main(rounds: int = 3) -> None:
    warnings.simplefilter("ignore")
    form = "hand-fused" if HAND_FUSED else "compiled"
    for name in CASES:
        for fault in (FAULTS if "eq (19)" not in name else ["none"]):
            realtime_factor(name, fault)                      # compiles or loads the kernels
            runs = [realtime_factor(name, fault) for _ in range(rounds)]
            print(f"{form}, {name}, fault {fault}: {statistics.median(runs):.2f}x real time "
                  f"(runs {', '.join(f'{r:.1f}' for r in runs)})", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
