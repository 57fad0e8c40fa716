"""Loops a study can vary: a registered ``Loop`` names a scenario dataclass and how to build,
start, simulate and measure one run of it.

The shipped loops are registered here: ``upper_limb`` (Li et al. 2017's Section V loop) and
``lower_limb`` (Zhang et al. 2022's leg with the RBF-FVI controller), plus one lower-limb loop per
other controller kind, ``lower_limb_<kind>`` (``lower_limb_impedance``, ``lower_limb_fvi``,
``lower_limb_torque_feedback``): the controller kind is the loop's, not a scenario field or a spec
key. A user's loop lives in the user's own module as a module-level ``Loop`` and is named by
``"package.module:NAME"`` (importable) or ``"path/to/file.py:NAME"`` (``load_loop``); see
``examples/user_loop.py`` and ``docs/studies.md``. Monte Carlo, the warm-up, the stability
analysis (``stability.loop_stability``, ``exo-drake stability --loop``) and the bench
(``exo-drake bench --loop``) take any of them.

Workers receive the loop's reference (a registered name or that string), never the ``Loop``
itself, and resolve it with ``get_loop``: a loop defined in a file a worker can import by path
runs on local processes and, where the workers see the same file, on Dask.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import sys
import time
import typing
from pathlib import Path

from exo_drake.faults import Fault
from exo_drake.models import STUDIES_DIR
from exo_drake.simulation import DEFAULT_MAX_WALL_S

PROBE_S = 2e-3
"""Simulated time of a loop's warm-up (its kernels compiled or loaded from numba's cache)."""


def _duration_field(s) -> float:
    return s.duration_s


@dataclasses.dataclass(frozen=True)
class Loop:
    """A closed loop a Monte Carlo study can vary.

    ``build(scenario, fault)`` returns the ``exo_drake.simulation.Built`` diagram of one run with
    ``fault`` (an ``exo_drake.faults.Fault``, ``kind="none"`` for a nominal run) injected;
    ``initial_context(built, scenario)`` its starting context; ``metrics(built, result,
    scenario)`` a dict of plain numbers and lists from the finished ``RunResult``.
    ``key_metrics``: (metric, label) pairs the study's figure plots, each metric a list with one
    entry per name in ``joints``. ``fault_channels``: how many channels each fault family has,
    ``{"semg": n, "joint": m}`` (sensor and actuator faults are ``joint``); a family absent or 0
    cannot be injected. ``duration_s(scenario)``: the run's simulated time. ``seed_field``: a
    dotted field set to each run's seed (mod 2**31), or None. ``compiled``: whether a run
    compiles the built diagram (``exo_drake.compiler.built.simulate_compiled``) and simulates
    that; it is simulated modular again when the compiled run stops with an error the compiled
    group names as its own (``compiler.system.FIX``: a step below the minimum, an output read
    between its updates). ``block_s(scenario)``:
    how far the compiled group advances per update (the loggers' period), or None: one period.
    ``default_spec``: the study spec used without ``--config``. ``warm_up()``: compiles the
    loop's kernels before local workers start (None: ``PROBE_S`` of the default scenario is
    simulated).
    """

    name: str
    scenario: type
    build: typing.Callable
    initial_context: typing.Callable
    metrics: typing.Callable
    key_metrics: tuple = ()
    joints: tuple = ()
    fault_channels: typing.Mapping[str, int] = dataclasses.field(default_factory=dict)
    duration_s: typing.Callable = _duration_field
    seed_field: str | None = None
    compiled: bool = True
    block_s: typing.Callable | None = None
    default_spec: Path | None = None
    warm_up: typing.Callable | None = None

    def __post_init__(self):
        if not dataclasses.is_dataclass(self.scenario):
            raise ValueError(f"Loop {self.name!r}: scenario={self.scenario!r} must be a "
                             f"dataclass")
        for family in self.fault_channels:
            if family not in ("semg", "joint"):
                raise ValueError(f"Loop {self.name!r}: fault_channels key {family!r} is not "
                                 f"'semg' or 'joint'")
        for metric, _ in self.key_metrics:
            if not isinstance(metric, str):
                raise ValueError(f"Loop {self.name!r}: key_metrics must be (metric, label) "
                                 f"pairs")

    def channels(self, kind: str) -> int:
        """How many channels fault ``kind`` can hit in this loop (0: it cannot be injected)."""
        from exo_drake.faults import SEMG_FAULTS
        return int(self.fault_channels.get("semg" if kind in SEMG_FAULTS else "joint", 0))


LOOPS: dict[str, Loop] = {}
"""The registered loops by name (``register``)."""


def register(loop: Loop) -> Loop:
    """Adds ``loop`` to ``LOOPS`` under its name (a name already taken is refused)."""
    if loop.name in LOOPS and LOOPS[loop.name] is not loop:
        raise ValueError(f"a loop named {loop.name!r} is already registered")
    LOOPS[loop.name] = loop
    return loop


def get_loop(ref: str | Loop) -> Loop:
    """A ``Loop`` from a registered name, ``"package.module:NAME"`` or ``"file.py:NAME"``."""
    if isinstance(ref, Loop):
        return ref
    if ref in LOOPS:
        return LOOPS[ref]
    if ":" not in ref:
        raise ValueError(f"loop {ref!r} is not registered ({', '.join(sorted(LOOPS))}) nor a "
                         f"'package.module:NAME' or 'file.py:NAME' reference")
    return load_loop(ref)


def reference(loop: str | Loop) -> str:
    """The string workers resolve ``loop`` from: a reference as given, a registered ``Loop``'s
    name; an unregistered ``Loop`` object is refused (workers cannot import it)."""
    if isinstance(loop, str):
        return loop
    if LOOPS.get(loop.name) is not loop:
        raise ValueError(f"the {loop.name} loop is not registered: pass its 'package.module:NAME'"
                         f" or 'file.py:NAME' reference, which the workers import")
    return loop.name


def load_loop(ref: str) -> Loop:
    """The ``Loop`` named by ``"package.module:NAME"`` (imported as usual) or
    ``"path/to/file.py:NAME"`` (imported from that file). Raises ValueError, one line naming the
    module or attribute, when the import fails or the attribute is missing or not a ``Loop``."""
    module_name, sep, attr = ref.rpartition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"--loop={ref!r} must be 'package.module:NAME' or 'file.py:NAME'")
    try:
        module = (_import_file(Path(module_name)) if module_name.endswith(".py")
                  else importlib.import_module(module_name))
    except Exception as err:  # noqa: BLE001 - any import failure is the one line
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise ValueError(f"--loop={ref!r}: cannot import {module_name!r} "
                         f"({type(err).__name__}{': ' + first if first else ''})") from None
    if not hasattr(module, attr):
        raise ValueError(f"--loop={ref!r}: module {module_name!r} has no attribute {attr!r}")
    loop = getattr(module, attr)
    if not isinstance(loop, Loop):
        raise ValueError(f"--loop={ref!r}: {module_name}:{attr} is a {type(loop).__name__}, "
                         f"not an exo_drake.studies.loops.Loop")
    return loop


def _import_file(path: Path):
    """The module at ``path``, imported once per process under a name derived from the path."""
    path = path.resolve()
    if not path.is_file():
        raise FileNotFoundError(f"no such file {str(path)!r}")
    name = "exo_drake_user_loop_" + "".join(c if c.isalnum() else "_" for c in str(path))
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    return sys.modules[name]


def wall_budget(loop: Loop, s) -> float:
    """Wall time after which a run counts as stalled: 20x the simulated time, at least a minute,
    at most the scenario's own ``max_wall_s`` where it has one."""
    return min(getattr(s, "max_wall_s", DEFAULT_MAX_WALL_S), max(60.0, 20.0 * loop.duration_s(s)))


def simulate_run(loop: Loop, s, fault: Fault, duration_s: float | None = None):
    """Builds one run of ``loop`` on scenario ``s``, compiles it (``Loop.compiled``) and
    simulates ``duration_s`` (default: the loop's duration of ``s``); where the compiled run
    stops with the compiled group's own error, the modular diagram is simulated instead.

    The wall-time budget (``wall_budget``) covers the whole run: building, the initial context,
    compiling and every simulation each take their share, and a simulation is given only what
    is left. When nothing is left before a simulation starts, the run ends ``stalled`` with a
    message saying which stage used the budget up (nothing more is simulated; the loggers hold
    what ran). Returns (built, result, why): ``built`` the form that ran, ``why`` the compiled
    run's error when the modular diagram ran instead of it (else ""); an interrupted simulation
    raises KeyboardInterrupt (not a result)."""
    from exo_drake.compiler.built import compile_built
    from exo_drake.compiler.system import FIX
    from exo_drake.simulation import simulate
    start = time.perf_counter()
    duration_s = loop.duration_s(s) if duration_s is None else duration_s
    budget = wall_budget(loop, s)

    def left() -> float:
        return budget - (time.perf_counter() - start)

    built = loop.build(s, fault)
    context = loop.initial_context(built, s)
    if left() <= 0:
        return built, _over_budget(budget, start, "building", context), ""
    why = ""
    if loop.compiled:
        fast = compile_built(built, block_s=loop.block_s(s) if loop.block_s else None)
        if left() <= 0:
            return built, _over_budget(budget, start, "building and compiling", context), ""
        result = simulate(fast.diagram, duration_s, context=fast.context_from(context),
                          max_wall_s=left())
        if not (result.status == "error" and FIX in result.message):
            return _finished(fast, result, "", budget)
        why = result.message
        if left() <= 0:
            return built, _over_budget(budget, start, "the compiled run", context), why
    result = simulate(built.diagram, duration_s, context=context, max_wall_s=left())
    return _finished(built, result, why, budget)


def run_metrics(loop: Loop, built, result, s, why: str) -> dict:
    """``loop.metrics`` of a run ``simulate_run`` returned, with a warning saying so when the
    modular diagram ran because the compiled run stopped (``why``)."""
    m = loop.metrics(built, result, s)
    if why:
        m["warnings"] = [*m.get("warnings", []), "simulated with the modular diagram, the "
                                                   "compiled run stopped: " + why]
    return m


def _finished(built, result, why: str, budget: float):
    """``simulate_run``'s answer from a simulation's ``result``: an interrupt raised, a stall
    said to be the end of the run's whole ``budget``."""
    if result.status == "interrupted":
        raise KeyboardInterrupt(result.message)
    if result.status == "stalled":
        result.message += f" (what was left of the run's {budget:g} s wall-time budget)"
    return built, result, why


def _over_budget(budget: float, start: float, stage: str, context):
    """The ``stalled`` result of a run whose ``stage`` used up the wall-time ``budget``."""
    from exo_drake.simulation import RunResult
    wall = time.perf_counter() - start
    rest = ("the modular diagram was not simulated" if stage == "the compiled run"
            else "nothing was simulated")
    return RunResult(context.get_time(), "stalled",
                     f"{stage} took {wall:.3g} s, over the run's wall-time budget of "
                     f"{budget:g} s: {rest}", wall, context)


def warm(loop: Loop, s) -> None:
    """Compiles ``loop``'s kernels (or loads them from numba's cache) before workers start:
    ``loop.warm_up()``, else ``PROBE_S`` of scenario ``s`` simulated here."""
    if loop.warm_up is not None:
        loop.warm_up()
    else:
        simulate_run(loop, s, Fault(), PROBE_S)


# ---- the shipped loops ----


def _upper_build(s, fault):
    from exo_drake.experiments.upper_limb import build_upper_limb
    return build_upper_limb(s, fault=fault)


def _upper_block(s):
    from exo_drake.experiments.upper_limb import LOG_PERIOD_S
    return LOG_PERIOD_S


def _upper_initial_context(built, s):
    from exo_drake.experiments.upper_limb import initial_context
    return initial_context(built, s)


def _upper_metrics(built, result, s):
    from exo_drake.experiments.upper_limb import metrics
    return metrics(built, result, s)


def _lower_build(kind: str):
    def build(s, fault):
        from exo_drake.experiments.lower_limb import build_lower_limb
        return build_lower_limb(s, kind, fault=fault)
    return build


def _lower_block(s):
    from exo_drake.experiments.lower_limb import LOG_PERIOD_S
    return LOG_PERIOD_S


def _lower_initial_context(built, s):
    from exo_drake.experiments.lower_limb import initial_context
    return initial_context(built, s)


def _lower_metrics(built, result, s):
    from exo_drake.experiments.lower_limb import metrics
    return metrics(built, result)


def _warm_up(name: str):
    def warm_up():
        from exo_drake.studies.warm_up import warm_kernels
        warm_kernels((name,))
    return warm_up


def _register_shipped():
    from exo_drake.control.variable_impedance import CONTROLLERS
    from exo_drake.experiments.lower_limb import LowerLimbScenario
    from exo_drake.experiments.upper_limb import UpperLimbScenario
    register(Loop(
        name="upper_limb", scenario=UpperLimbScenario, build=_upper_build,
        block_s=_upper_block, initial_context=_upper_initial_context,
        metrics=_upper_metrics, joints=("shoulder", "elbow"),
        key_metrics=(("rms_error_last5s_rad", "RMS error, last 5 s (rad)"),
                     ("max_abs_torque_Nm", "max |torque| (N m)")),
        fault_channels={"semg": 4, "joint": 2}, seed_field="human.seed",
        default_spec=STUDIES_DIR / "monte_carlo_upper_limb.yaml",
        warm_up=_warm_up("upper_limb")))
    for kind in CONTROLLERS:
        register(Loop(
            name="lower_limb" if kind == "rbf_fvi" else f"lower_limb_{kind}",
            scenario=LowerLimbScenario, build=_lower_build(kind),
            block_s=_lower_block, initial_context=_lower_initial_context,
            metrics=_lower_metrics, joints=("hip", "knee"),
            key_metrics=(("max_error_deg", "max tracking error (deg)"),
                         ("mean_abs_interaction_torque_Nm", "mean |interaction torque| (N m)")),
            fault_channels={"joint": 2},
            default_spec=STUDIES_DIR / "monte_carlo_lower_limb.yaml",
            warm_up=_warm_up("lower_limb")))


_register_shipped()
