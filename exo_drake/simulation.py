"""Running a diagram: a Simulator with a monitor that stops with a clear status, and outputs."""

from __future__ import annotations

import functools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

DEFAULT_MAX_WALL_S = 600.0
"""Wall-time budget of one simulation in the scenarios and scripts unless set otherwise:
generous (the slowest default run needs about 30 s on two cores)."""

DEFAULT_ACCURACY = 1e-4
"""``simulate``'s integrator accuracy: its error control rejects a step whose error estimate
(infinity norm over every continuous state, Drake's default unit weights) exceeds it."""
DEFAULT_MAX_STEP_S = 0.01
"""``simulate``'s largest integration step (s) unless told otherwise."""


_RUNNING = [0]
_INTERRUPT_PENDING: list = []


def defer_interrupt() -> bool:
    """For a signal handler: True when a simulation is running, which then stops at its next
    step with status ``"interrupted"`` (the handler must not raise: an exception raised at an
    arbitrary point inside compiled or C++ code comes back as a SystemError); False when no
    simulation runs and the handler should raise KeyboardInterrupt itself."""
    if _RUNNING[0]:
        _INTERRUPT_PENDING.append(True)
        return True
    return False


def caused_by_interrupt(err: BaseException) -> bool:
    """True when ``err`` is, or was caused by, a KeyboardInterrupt (which comes back from inside
    a system called by C++ as a RuntimeError, and from compiled code as a SystemError)."""
    while err is not None:
        if isinstance(err, KeyboardInterrupt) or "KeyboardInterrupt" in str(err):
            return True
        err = err.__cause__ or err.__context__
    return False


@dataclass
class Built:
    """A built diagram and handles to the systems and loggers a script needs."""

    diagram: object
    systems: dict
    loggers: dict

    def state_of(self, name: str, context) -> np.ndarray:
        """The state of ``systems[name]`` in the root ``context`` (``full_state`` of its own
        context: continuous, then every discrete group)."""
        return full_state(self.systems[name].GetMyContextFromRoot(context))


@dataclass
class RunResult:
    """What a simulation did: its final time, status ("ok" or why it stopped) and wall time."""

    final_time_s: float
    status: str
    message: str
    wall_time_s: float
    context: object = None
    """The root context at the end (loggers: ``logger.FindLog(result.context)``)."""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def realtime_factor(self) -> float:
        return self.final_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


class SlicedLogger:
    """Rows ``lo:hi`` of another logger's vector, read like a logger of its own (``FindLog``):
    one Drake logger of a system's whole output serves many named logs, one publish instead of
    one per name."""

    def __init__(self, logger, lo: int, hi: int):
        self.logger, self.rows = logger, slice(lo, hi)

    def FindLog(self, context):  # noqa: N802 (Drake's name)
        return _RowsLog(self.logger.FindLog(context), self.rows)


class _RowsLog:
    """``SlicedLogger``'s log: the rows of the full log (``sample_times``, ``data``,
    ``num_samples``)."""

    def __init__(self, log, rows: slice):
        self._log, self._rows = log, rows

    def sample_times(self) -> np.ndarray:
        return self._log.sample_times()

    def data(self) -> np.ndarray:
        return self._log.data()[self._rows]

    def num_samples(self) -> int:
        return self._log.num_samples()


class _CommonLog:
    """A logger's samples up to a given time (the interface of Drake's ``VectorLog`` the
    experiments read: ``sample_times``, ``data``, ``num_samples``)."""

    def __init__(self, log, t_end: float):
        t = log.sample_times()
        keep = int(np.searchsorted(t, t_end, side="right"))
        self._t, self._d = t[:keep], log.data()[:, :keep]

    def sample_times(self) -> np.ndarray:
        return self._t

    def data(self) -> np.ndarray:
        return self._d

    def num_samples(self) -> int:
        return self._t.size


def find_logs(built: Built, context) -> dict:
    """Every logger's log in ``context``, cut at the last time every logger has reached: a run
    stopped in the middle of a publish (an interrupt, a divergence) can leave one logger a sample
    ahead of the others."""
    logs = {k: v.FindLog(context) for k, v in built.loggers.items()}
    ends = [log.sample_times()[-1] if log.num_samples() else -math.inf for log in logs.values()]
    t_end = min(ends) if ends else -math.inf
    return {k: _CommonLog(log, t_end) for k, log in logs.items()}


def full_state(context) -> np.ndarray:
    """[continuous state; every discrete group] of a (root) context, any scalar type."""
    parts = [context.get_continuous_state_vector().CopyToVector()]
    discrete = context.get_discrete_state()
    parts += [discrete.get_vector(i).CopyToVector() for i in range(discrete.num_groups())]
    return np.concatenate(parts)


def set_full_state(context, x):
    """Inverse of ``full_state`` (any scalar type)."""
    nc = context.num_continuous_states()
    context.get_mutable_continuous_state_vector().SetFromVector(x[:nc])
    discrete = context.get_mutable_discrete_state()
    k = nc
    for i in range(discrete.num_groups()):
        n = discrete.get_vector(i).size()
        discrete.get_mutable_vector(i).SetFromVector(x[k:k + n])
        k += n


@functools.lru_cache(maxsize=8)
def initial_step_target(max_step_s: float = DEFAULT_MAX_STEP_S,
                        accuracy: float = DEFAULT_ACCURACY) -> float:
    """The first step ``simulate``'s error-controlled RK3 attempts (s), as Drake sets it: read
    from a Drake integrator configured as ``simulate`` configures its own."""
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig
    from pydrake.systems.primitives import Integrator

    simulator = Simulator(Integrator(1))
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                         max_step_size=max_step_s, accuracy=accuracy,
                                         use_error_control=True), simulator)
    simulator.Initialize()
    return float(simulator.get_integrator().get_initial_step_size_target())


def _finite_number(name: str, value, *, zero: bool = False, allow_none: bool = False) -> None:
    """A ``ValueError`` unless ``value`` is a finite number > 0 (>= 0 with ``zero``)."""
    if value is None and allow_none:
        return
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool)
    if not (number and math.isfinite(value) and (value >= 0 if zero else value > 0)):
        kind = "a finite number >= 0" if zero else "a positive, finite number"
        raise ValueError(f"{name}={value!r} must be {kind}" + (" or None" if allow_none else ""))


def check_simulate_arguments(*, duration_s, state_bound, max_step_s, accuracy, check_every,
                             max_wall_s) -> None:
    """``simulate``'s arguments, each a ``ValueError`` naming it when it is out of range (a NaN
    duration or bound would otherwise reach a Drake assertion, which exits the process, or
    silently switch the divergence check off)."""
    _finite_number("duration_s", duration_s, zero=True)
    _finite_number("state_bound", state_bound)
    _finite_number("max_step_s", max_step_s, allow_none=True)
    _finite_number("accuracy", accuracy, allow_none=True)
    _finite_number("max_wall_s", max_wall_s, zero=True, allow_none=True)
    if isinstance(check_every, bool) or not isinstance(check_every, (int, np.integer)) \
            or check_every < 1:
        raise ValueError(f"check_every={check_every!r} must be a whole number of steps, >= 1")


def simulate(diagram, duration_s: float, *, context=None, state_bound: float = 1e6,
             max_step_s: float | None = None, accuracy: float | None = None,
             integrator: str = "runge_kutta3", progress: bool = False,
             check_every: int = 10, max_wall_s: float | None = None) -> RunResult:
    """Simulates ``diagram`` for ``duration_s`` seconds with a monitor.

    Every ``check_every`` steps the monitor stops the run (status ``"diverged"``) when any state is
    NaN, inf or larger than ``state_bound`` in magnitude, and (status ``"stalled"``) when the run
    has taken more than ``max_wall_s`` seconds of wall time, e.g. an integrator creeping on tiny
    steps; an exception from a system ends it with status ``"error"``, and SIGINT (or SIGTERM
    under ``cli_support.interrupt_signals``) with status ``"interrupted"``. In every case the
    loggers keep what was simulated until then.

    Bad arguments raise ``ValueError`` naming the argument, its value and what is allowed.
    """
    from pydrake.systems.analysis import ApplySimulatorConfig, SimulatorConfig

    check_simulate_arguments(duration_s=duration_s, state_bound=state_bound,
                             max_step_s=max_step_s, accuracy=accuracy, check_every=check_every,
                             max_wall_s=max_wall_s)

    simulator = Simulator(diagram, context) if context is not None else Simulator(diagram)
    config = SimulatorConfig(integration_scheme=integrator,
                             max_step_size=max_step_s or DEFAULT_MAX_STEP_S,
                             accuracy=accuracy or DEFAULT_ACCURACY, use_error_control=True)
    ApplySimulatorConfig(config, simulator)
    reason = {}
    next_report = [0.0]

    calls = [0]

    def monitor(root_context):
        if _INTERRUPT_PENDING:
            reason["interrupted"] = f"interrupted at simulated t={root_context.get_time():.4f} s"
            return EventStatus.ReachedTermination(diagram, reason["interrupted"])
        calls[0] += 1
        if calls[0] % check_every:
            return EventStatus.Succeeded()
        if max_wall_s is not None and time.perf_counter() - start > max_wall_s:
            reason["stalled"] = (f"wall time exceeded {max_wall_s:g} s at simulated "
                                 f"t={root_context.get_time():.4f} s")
            return EventStatus.ReachedTermination(diagram, reason["stalled"])
        x = full_state(root_context)
        if not np.all(np.isfinite(x)):
            reason["diverged"] = f"non-finite state at t={root_context.get_time():.4f} s"
            return EventStatus.ReachedTermination(diagram, reason["diverged"])
        if x.size and np.max(np.abs(x)) > state_bound:
            reason["diverged"] = (f"state magnitude {np.max(np.abs(x)):.3g} exceeds "
                                  f"{state_bound:.3g} at t={root_context.get_time():.4f} s")
            return EventStatus.ReachedTermination(diagram, reason["diverged"])
        if progress and root_context.get_time() >= next_report[0]:
            print(f"  t = {root_context.get_time():6.2f} / {duration_s:.2f} s", flush=True)
            next_report[0] += max(duration_s / 10.0, 1e-9)
        return EventStatus.Succeeded()

    start = time.perf_counter()
    simulator.set_monitor(monitor)
    simulator.Initialize()
    status, message = "ok", ""
    _INTERRUPT_PENDING.clear()
    _RUNNING[0] += 1
    try:
        simulator.AdvanceTo(duration_s)
    except (RuntimeError, SystemError, KeyboardInterrupt) as err:
        # Python's own SIGINT handler raises wherever it lands: inside a system the interrupt
        # comes back wrapped by C++ (RuntimeError) or by compiled code (SystemError)
        if caused_by_interrupt(err):
            status = "interrupted"
            message = f"interrupted at simulated t={simulator.get_context().get_time():.4f} s"
        elif isinstance(err, RuntimeError):
            status, message = "error", str(err).splitlines()[0]
        else:
            raise
    finally:
        _RUNNING[0] -= 1
    wall = time.perf_counter() - start
    _INTERRUPT_PENDING.clear()
    for key in ("diverged", "stalled", "interrupted"):
        if key in reason:
            status, message = key, reason[key]
    ctx = simulator.get_context()
    return RunResult(ctx.get_time(), status, message, wall, ctx)


FINISHED_RUN_KEYS = ("status", "message", "warnings", "duration_s", "simulated_s",
                     "wall_time_s", "realtime_factor", "safety_stops", "safety_events")


def only_what_was_computed(metrics: dict, result) -> dict:
    """``metrics`` of a run that did not finish, with every summary over the intended run (RMS,
    means, correlations, fits) set to None and a warning saying so; maxima up to the stop
    (keys ``max_*``) and the run's bookkeeping stay. A finished run's metrics are returned as
    they are: a run that diverged at 9 ms must not report an RMS error over 9 ms as its own."""
    if result.ok:
        return metrics
    out = {}
    for key, value in metrics.items():
        out[key] = value if key in FINISHED_RUN_KEYS or key.startswith("max_") else None
    out["simulated_s"] = float(result.final_time_s)
    out["warnings"] = list(metrics.get("warnings") or []) + [
        f"the run stopped at t={result.final_time_s:.4f} s ({result.status}): only maxima up to "
        f"the stop are reported; summaries of the run are null"]
    return out


def strict_json_value(data, where: str = "", warnings: list | None = None):
    """``data`` with NumPy converted and every NaN or infinity replaced by None (JSON null);
    each replacement is named (by its key path) in ``warnings``."""
    if isinstance(data, np.ndarray):
        data = data.tolist()
    elif isinstance(data, np.generic):
        data = data.item()
    if isinstance(data, dict):
        return {k: strict_json_value(v, f"{where}.{k}" if where else str(k), warnings)
                for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [strict_json_value(v, f"{where}[{i}]", warnings) for i, v in enumerate(data)]
    if isinstance(data, float) and not math.isfinite(data):
        if warnings is not None:
            warnings.append(f"{where} was {data} (not computed or not finite): written as null")
        return None
    return data


def _process_umask() -> int:
    import os

    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _process_umask()


def write_whole(path: str | Path, data: bytes | str) -> Path:
    """Writes ``data`` to ``path`` whole or not at all: into a temporary file beside it, flushed
    to disk, then renamed over ``path`` (atomic on POSIX). A full disk or a kill mid-write
    leaves the earlier file, if any, and never a truncated or empty one; the error is raised."""
    import os
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    tmp = None
    try:     # mkstemp inside the try: a signal as it returns still removes the temporary file
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)         # as open() would make it, not mkstemp's 0600
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, data) -> Path:
    """Writes ``data`` as indented, strict JSON (NumPy arrays and scalars become lists and
    numbers; NaN and infinities become null and are listed under ``warnings``)."""
    warnings: list = []
    clean = strict_json_value(data, warnings=warnings)
    if warnings and isinstance(clean, dict):
        clean["warnings"] = list(clean.get("warnings") or []) + warnings
    return write_whole(path, json.dumps(clean, indent=2, allow_nan=False) + "\n")


def write_diagram_svg(diagram, path: str | Path, max_depth: int = 1) -> Path:
    """Renders the block diagram with Graphviz's ``dot`` to SVG; falls back to the .dot text.

    Returns the written path (``.svg``, or ``.dot`` when the ``dot`` program is not installed).
    """
    import shutil
    import subprocess

    path = Path(path)
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    if shutil.which("dot") is None:
        return write_whole(path.with_suffix(".dot"), dot)
    svg = subprocess.run(["dot", "-Tsvg"], input=dot.encode(), capture_output=True, check=True,
                         timeout=120).stdout
    return write_whole(path, svg)
