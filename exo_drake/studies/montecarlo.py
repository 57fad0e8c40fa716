"""Monte Carlo robustness studies on either experiment, on local processes or a Dask cluster.

A study is a ``MonteCarloSpec`` (YAML, Drake's schema distributions ``!Uniform``, ``!Gaussian``,
``!Deterministic``, ``!UniformDiscrete``), a number of runs and a study seed. Run i draws its
parameters (and, with probability ``fault_probability``, one fault) from a generator seeded by
``numpy.random.SeedSequence(study_seed).spawn(n)[i]``, so a run's draw depends on neither the worker
nor the order. Draws happen in the parent; a worker gets plain numbers, builds the diagram itself
(Drake objects do not pickle), simulates and returns plain numbers. Runs use the fused fast paths
(``build_upper_limb(..., fast=True)``, ``build_lower_limb(..., fast=True)``), whose trajectories
equal the modular diagrams'.

Results go to SQLite (``results.sqlite``), one row per run committed as it finishes; a run that
raises or diverges is a row with status ``failed`` and its reason. ``resume=True`` runs only the
missing rows, so a study killed at any point (even SIGKILL) ends with exactly N rows. SIGINT and
SIGTERM are handled in order: the workers ignore SIGINT, the parent commits every run that has
finished, cancels the queued ones, stops the running workers and raises ``StudyInterrupted``; an
interrupted run is never recorded as failed (``--resume`` runs it again).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sqlite3
import time
import traceback
import typing
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.schema import Deterministic, Gaussian, Uniform, UniformDiscrete

from exo_drake.faults import FAULT_KINDS, SEMG_FAULTS, Fault
from exo_drake.cli_support import RunStopped, prepare_out, interrupt_signals
from exo_drake.params import check_choice, check_positive, check_range, load_yaml
from exo_drake.simulation import strict_json_value
from exo_drake.studies.warm_up import warm_kernels

Distribution = typing.Union[Deterministic, Gaussian, Uniform, UniformDiscrete]
SCENARIOS = ("upper_limb", "lower_limb")


def _set(obj, path: str, value):
    """dataclasses.replace along a dotted path; ``name[i]`` sets one list entry."""
    head, _, rest = path.partition(".")
    index = None
    if head.endswith("]"):
        head, index = head[:-1].split("[")
        index = int(index)
    current = getattr(obj, head)
    if rest:
        new = _set(current, rest, value)
    elif index is not None:
        new = list(current)
        new[index] = value
        new = type(current)(new) if isinstance(current, tuple) else new
    else:
        new = type(current)(value) if isinstance(current, (int, float)) and not isinstance(
            current, bool) else value
    return dataclasses.replace(obj, **{head: new})


# Parameter name -> dotted field of the scenario it sets (the drawn value replaces the default).
UPPER_LIMB_PARAMETERS = {
    "duration_s": "duration_s",
    "mass_scale_shoulder": "mass_scale[0]",
    "mass_scale_elbow": "mass_scale[1]",
    "inertia_scale_shoulder": "inertia_scale[0]",
    "inertia_scale_elbow": "inertia_scale[1]",
    "rotor_inertia_scale": "rotor_inertia_scale",
    "disturbance_amplitude_Nm": "disturbance_amplitude_Nm",
    "deadzone_left_shoulder_Nm": "deadzone.b_left[0]",
    "deadzone_left_elbow_Nm": "deadzone.b_left[1]",
    "deadzone_right_shoulder_Nm": "deadzone.b_right[0]",
    "deadzone_right_elbow_Nm": "deadzone.b_right[1]",
    "semg_electrode_noise_mv": "human.synthetic.electrode_noise_mv",
    "semg_hum_mv": "human.synthetic.hum_mv",
    "mvc_error_BILH": "human.mvc_error[0]",
    "mvc_error_TRIM": "human.mvc_error[1]",
    "mvc_error_PMJC": "human.mvc_error[2]",
    "mvc_error_DELS": "human.mvc_error[3]",
    "observer_epsilon": "observer.epsilon",
    "K2_shoulder": "controller.K2[0]",
    "K2_elbow": "controller.K2[1]",
}
LOWER_LIMB_PARAMETERS = {
    "cycles": "cycles",
    "plant_mass_scale_hip": "plant_mass_scale[0]",
    "plant_mass_scale_knee": "plant_mass_scale[1]",
    "model_mass_scale_hip": "model_mass_scale[0]",
    "model_mass_scale_knee": "model_mass_scale[1]",
    "model_inertia_scale_hip": "model_inertia_scale[0]",
    "model_inertia_scale_knee": "model_inertia_scale[1]",
    "friction_hip_Nms": "friction_Nms[0]",
    "friction_knee_Nms": "friction_Nms[1]",
    "disturbance_amplitude_Nm": "disturbance_amplitude_Nm",
    "k_imp": "straps.stiffness_Nm_per_rad",
    "strength": "human.strength",
}
PARAMETERS = {"upper_limb": UPPER_LIMB_PARAMETERS, "lower_limb": LOWER_LIMB_PARAMETERS}
FAULT_CHANNELS = {"upper_limb": {"semg": 4, "joint": 2}, "lower_limb": {"semg": 0, "joint": 2}}


@dataclasses.dataclass
class MonteCarloSpec:
    """What a study varies. Loaded from YAML (see ``analysis/monte_carlo_*.yaml``)."""

    parameters: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    controller: str = "rbf_fvi"
    """Lower limb: which of the four controllers."""
    fault_probability: float = 0.0
    fault_kinds: list[str] = dataclasses.field(default_factory=list)
    fault_onset_s: Distribution = dataclasses.field(default_factory=lambda: Deterministic(1.0))
    fault_magnitude: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    fault_bias: Distribution = dataclasses.field(default_factory=lambda: Deterministic(0.0))

    def __post_init__(self):
        """What can be checked without the scenario (``validate_spec`` checks the rest)."""
        check_range("fault_probability", self.fault_probability, 0.0, 1.0)
        for name, d in self.parameters.items():
            _check_distribution(name, d)
        for kind, d in self.fault_magnitude.items():
            _check_distribution(f"fault_magnitude.{kind}", d)
        _check_distribution("fault_onset_s", self.fault_onset_s)
        _check_distribution("fault_bias", self.fault_bias)


def _check_distribution(name: str, d):
    if isinstance(d, Gaussian):
        check_range(f"{name}.stddev", d.stddev, 0.0)
        check_range(f"{name}.mean", d.mean)
    elif isinstance(d, Uniform):
        check_range(f"{name}.min", d.min)
        check_range(f"{name}.max", d.max)
        if d.min > d.max:
            raise ValueError(f"{name}: Uniform min={d.min} is above max={d.max}")
    elif isinstance(d, UniformDiscrete):
        if not list(d.values):
            raise ValueError(f"{name}: UniformDiscrete needs at least one value")
    elif isinstance(d, Deterministic):
        check_range(f"{name}.value", d.value)


def validate_spec(spec: MonteCarloSpec, scenario: str):
    """Raises ValueError (naming the key) for anything a run would trip over later."""
    check_choice("scenario", scenario, set(SCENARIOS))
    allowed = PARAMETERS[scenario]
    for name, d in spec.parameters.items():
        if name not in allowed:
            raise ValueError(f"unknown parameter {name!r} for the {scenario} scenario; allowed: "
                             f"{sorted(allowed)}")
        _check_distribution(name, d)
    check_range("fault_probability", spec.fault_probability, 0.0, 1.0)
    for kind in spec.fault_kinds:
        check_choice("fault_kinds", kind, set(FAULT_KINDS) - {"none"})
        if kind in SEMG_FAULTS and not FAULT_CHANNELS[scenario]["semg"]:
            raise ValueError(f"fault kind {kind!r} needs sEMG, which the {scenario} scenario "
                             f"does not have")
    if spec.fault_probability > 0 and not spec.fault_kinds:
        raise ValueError("fault_probability > 0 needs at least one entry in fault_kinds")
    for kind, d in spec.fault_magnitude.items():
        check_choice("fault_magnitude key", kind, set(FAULT_KINDS) - {"none"})
        _check_distribution(f"fault_magnitude.{kind}", d)
    _check_distribution("fault_onset_s", spec.fault_onset_s)
    _check_distribution("fault_bias", spec.fault_bias)
    if scenario == "lower_limb":
        from exo_drake.control.variable_impedance import CONTROLLERS
        check_choice("controller", spec.controller, set(CONTROLLERS))


def load_spec(path: str | Path, scenario: str) -> MonteCarloSpec:
    spec = load_yaml(MonteCarloSpec, filename=path) if path else MonteCarloSpec()
    validate_spec(spec, scenario)
    return spec


def run_seeds(study_seed: int, n: int) -> list[int]:
    """Per-run seeds, stable in n's prefix: run i's seed does not depend on n."""
    seq = np.random.SeedSequence(study_seed)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in seq.spawn(n)]


def draw(spec: MonteCarloSpec, scenario: str, seed: int) -> tuple[dict, dict]:
    """(parameter values, fault as a dict) of one run, from its seed alone."""
    g = RandomGenerator(seed)
    values = {name: float(d.Sample(g)) for name, d in sorted(spec.parameters.items())}
    fault = {"kind": "none"}
    u = np.random.default_rng(seed)
    if spec.fault_kinds and u.uniform() < spec.fault_probability:
        kind = spec.fault_kinds[int(u.integers(len(spec.fault_kinds)))]
        n_ch = FAULT_CHANNELS[scenario]["semg" if kind in SEMG_FAULTS else "joint"]
        magnitude = spec.fault_magnitude.get(kind, Deterministic(0.0))
        fault = {"kind": kind, "channel": int(u.integers(n_ch)),
                 "onset_s": max(0.0, float(spec.fault_onset_s.Sample(g))),
                 "magnitude": max(0.0, float(magnitude.Sample(g))),
                 "bias": float(spec.fault_bias.Sample(g)), "seed": int(seed)}
    return values, fault


def _scenario(scenario: str, values: dict, seed: int, config_yaml: str | None):
    if scenario == "upper_limb":
        from exo_drake.experiments.upper_limb import UpperLimbScenario as cls
    else:
        from exo_drake.experiments.lower_limb import LowerLimbScenario as cls
    s = load_yaml(cls, data=config_yaml) if config_yaml else cls()
    if scenario == "upper_limb":
        s = _set(s, "human.seed", seed % (2 ** 31))
    for name, value in values.items():
        field = PARAMETERS[scenario][name]
        s = _set(s, field, int(round(value)) if isinstance(_get(s, field), int) else value)
    return s


def _get(obj, path: str):
    """The value at a dotted path (``name[i]`` for a list entry)."""
    head, _, rest = path.partition(".")
    index = None
    if head.endswith("]"):
        head, index = head[:-1].split("[")
    value = getattr(obj, head)
    if rest:
        return _get(value, rest)
    return value[int(index)] if index is not None else value


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _wall_budget(s) -> float:
    """Wall time after which a run counts as stalled: 20x the simulated time, at least a minute,
    at most the scenario's own ``max_wall_s``."""
    return min(s.max_wall_s, max(60.0, 20.0 * s.duration_s))


def run_one(task: dict) -> dict:
    """One run: build inside the worker, simulate, return plain numbers. Never raises."""
    start = time.perf_counter()
    out = {"run_index": task["run_index"], "seed": task["seed"], "params": task["params"],
           "fault": task["fault"], "metrics": None, "status": "failed", "error": ""}
    try:
        import warnings
        warnings.filterwarnings("ignore", message=".*Assumption 3")
        from exo_drake.simulation import simulate
        s = _scenario(task["scenario"], task["params"], task["seed"], task.get("config_yaml"))
        fault = Fault(**task["fault"])
        from exo_drake.experiments.fused_loop import TOO_STIFF
        if task["scenario"] == "upper_limb":
            from exo_drake.experiments.upper_limb import build_upper_limb, initial_context, metrics

            def build(fast):
                return build_upper_limb(s, fault=fault, fast=fast)

            def measure(built, result):
                return metrics(built, result, s)
        else:
            from exo_drake.experiments.lower_limb import build_lower_limb, initial_context, metrics

            def build(fast):
                return build_lower_limb(s, task["controller"], fault=fault, fast=fast)
            measure = metrics
        built = build(True)                   # the same runs, faster
        result = simulate(built.diagram, s.duration_s, context=initial_context(built, s),
                          max_wall_s=_wall_budget(s))
        stiff = result.status == "error" and TOO_STIFF in result.message
        if stiff:   # the modular diagram's error control takes the steps this draw needs
            built = build(False)
            result = simulate(built.diagram, s.duration_s, context=initial_context(built, s),
                              max_wall_s=_wall_budget(s))
        m = measure(built, result)
        if stiff:
            m["warnings"] = [*m.get("warnings", []), "simulated with the modular diagram: "
                             + TOO_STIFF]
        if result.status == "interrupted":    # not a result: --resume runs it again
            raise KeyboardInterrupt(result.message)
        out["metrics"] = _plain({k: v for k, v in m.items() if k not in ("message",)})
        if result.ok:
            out["status"] = "ok"
        else:
            out["error"] = f"{result.status}: {result.message}"
    except Exception as err:  # recorded, never dropped
        out["error"] = f"{type(err).__name__}: {err}".splitlines()[0]
        out["traceback"] = traceback.format_exc(limit=4)
    out["wall_time_s"] = time.perf_counter() - start
    return out


SCHEMA = """
CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_index INTEGER PRIMARY KEY, seed INTEGER NOT NULL, fault_kind TEXT NOT NULL,
    params TEXT NOT NULL, fault TEXT NOT NULL, metrics TEXT, status TEXT NOT NULL,
    error TEXT NOT NULL, wall_time_s REAL NOT NULL);
"""


def check_store(db_path: Path) -> None:
    """Raises ValueError (one line, naming the file) unless ``db_path`` is absent or a readable
    results store; the file is opened read-only and left untouched."""
    if not db_path.exists():
        return
    problem = None
    if db_path.stat().st_size == 0:
        problem = "the file is empty"
    else:
        try:
            con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
            try:
                check = con.execute("PRAGMA quick_check").fetchone()[0]
                if check != "ok":
                    problem = f"integrity check: {check}"
                else:
                    tables = {n for (n,) in con.execute(
                        "SELECT name FROM sqlite_master WHERE type = 'table'")}
                    if tables and not {"study", "runs"} <= tables:
                        problem = f"it holds tables {sorted(tables)}, not a study"
            finally:
                con.close()
        except sqlite3.DatabaseError as err:
            problem = str(err)
    if problem:
        raise ValueError(f"{db_path} is not a readable results store ({problem}); it was left "
                         f"untouched: move it away or choose another --out")


def _open(db_path: Path, identity: dict, resume: bool) -> sqlite3.Connection:
    """The study's store (already ``check_store``d by ``run_study``), its identity checked."""
    con = sqlite3.connect(db_path)
    con.executescript(SCHEMA)
    stored = dict(con.execute("SELECT key, value FROM study").fetchall())
    if stored:
        if not resume:
            con.close()
            raise ValueError(f"{db_path} already holds a study; pass --resume to finish it or "
                             f"choose another --out")
        mismatch = [k for k, v in identity.items() if stored.get(k) != v]
        if mismatch:
            con.close()
            raise ValueError(f"--resume: {db_path} was started with different {mismatch}")
    con.executemany("INSERT OR IGNORE INTO study VALUES (?, ?)", identity.items())
    con.commit()
    return con


def _insert(con: sqlite3.Connection, row: dict):
    con.execute("INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", (
        row["run_index"], row["seed"], row["fault"].get("kind", "none"),
        json.dumps(row["params"], sort_keys=True), json.dumps(row["fault"], sort_keys=True),
        json.dumps(strict_json_value(row["metrics"]), allow_nan=False)
        if row["metrics"] is not None else None, row["status"],
        row["error"], row["wall_time_s"]))
    con.commit()


def run_study(spec: MonteCarloSpec, scenario: str, runs: int, out: str | Path, *,
              workers: int = 1, scheduler: str | None = None, resume: bool = False,
              seed: int = 0, config_yaml: str | None = None, progress: bool = True,
              connect_timeout_s: float = 10.0) -> Path:
    """Runs (or finishes) a study; returns the path of ``results.sqlite``.

    Everything is checked before anything is written to ``out``: the spec, the scenario YAML
    (``config_yaml``), the results store, and the scheduler (``check_scheduler``). SIGINT or
    SIGTERM cancels the pending runs, keeps every finished one and raises
    ``StudyInterrupted`` ("interrupted: k of N runs kept; --resume finishes the study").
    """
    check_not_a_worker_start()
    validate_spec(spec, scenario)
    check_range("runs", runs, 1)
    check_range("workers", workers, 1)
    check_range("seed", seed, 0)
    if seed != int(seed):
        raise ValueError(f"seed={seed!r} must be a whole number")
    seeds = run_seeds(int(seed), runs)
    try:
        _scenario(scenario, {}, seeds[0], config_yaml)
    except ValueError as err:
        raise ValueError(f"scenario config: {err}") from None
    out = Path(out)
    db_path = out / "results.sqlite"
    check_store(db_path)
    if scheduler:
        check_scheduler(scheduler, connect_timeout_s)
    prepare_out(out)
    identity = {"scenario": scenario, "runs": str(runs), "seed": str(seed),
                "spec": _spec_text(spec),
                "config": config_yaml or ""}
    con = _open(db_path, identity, resume)
    done = {r for (r,) in con.execute("SELECT run_index FROM runs")}
    tasks = []
    for i in range(runs):
        if i in done:
            continue
        params, fault = draw(spec, scenario, seeds[i])
        tasks.append({"run_index": i, "seed": seeds[i], "scenario": scenario, "params": params,
                      "fault": fault, "controller": spec.controller, "config_yaml": config_yaml})
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=runs, initial=len(done), unit="run", desc=f"{scenario} study")
    failed = con.execute("SELECT COUNT(*) FROM runs WHERE status = 'failed'").fetchone()[0]
    recorded = set()

    def record(row):
        nonlocal failed
        if row["run_index"] in recorded:
            return
        recorded.add(row["run_index"])
        _insert(con, row)
        failed += row["status"] != "ok"
        if bar is not None:
            bar.set_postfix(failed=failed)
            bar.update(1)

    interrupted = False
    try:
        with interrupt_signals():
            if not tasks:
                pass  # nothing left: a resumed study that had finished
            elif scheduler:
                _run_on_dask(scheduler, tasks, record, connect_timeout_s)
            elif workers == 1:
                for task in tasks:
                    record(run_one(task))
            else:
                warm_kernels((scenario,))   # compiled once here, loaded by every worker
                _run_on_processes(workers, tasks, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        kept = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        con.close()
    if interrupted:
        raise StudyInterrupted(f"{kept} of {runs} runs kept; --resume finishes the study")
    return db_path


class StudyInterrupted(RunStopped):
    """A study stopped by SIGINT or SIGTERM after committing every finished run."""

    def __init__(self, message: str):
        super().__init__("interrupted", message)


MAIN_GUARD = ('put the code that starts the study under `if __name__ == "__main__":` (local '
              'workers start with the spawn method, which runs the starting script again in '
              'each worker)')


def check_not_a_worker_start() -> None:
    """Raises RuntimeError when a local worker, importing the script that started the study
    (a script with no main guard), is about to start the study again."""
    import multiprocessing
    # _inheriting is set while a spawned process imports the parent's main script: what
    # multiprocessing's own "bootstrapping phase" check reads
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        raise RuntimeError(f"run_study was called while a worker process was starting: "
                           f"{MAIN_GUARD}")


def _ignore_sigint():
    """Worker processes leave SIGINT to the parent, which cancels and commits in order."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_on_processes(workers: int, tasks: list, record) -> None:
    import multiprocessing
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                             initializer=_ignore_sigint)
    futures = {}
    try:
        with _single_threaded_children():    # the workers start during the submissions
            futures = {ex.submit(run_one, task): task for task in tasks}
        for fut in as_completed(futures):
            record(_result_or_failure(fut, futures[fut]))
        ex.shutdown()
    except KeyboardInterrupt:
        for fut in futures:      # finished meanwhile: kept, not thrown away
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                record(fut.result())
        # Stop the workers, then join the pool's manager thread, which marks every queued run
        # broken (those runs are simply not recorded). Cancelling futures first, or leaving the
        # join to the interpreter's exit hook, trips races in CPython 3.11's pool
        # (InvalidStateError on a cancelled future; "Bad file descriptor" at exit).
        for child in multiprocessing.active_children():
            child.terminate()
        for child in multiprocessing.active_children():
            child.join(timeout=5)
        ex.shutdown(wait=True)
        raise


def _run_on_dask(scheduler: str, tasks: list, record, timeout_s: float) -> None:
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_completed
    with Client(scheduler, timeout=timeout_s) as client:
        futures = client.map(run_one, tasks, pure=False)
        by_key = {f.key: task for f, task in zip(futures, tasks)}
        try:
            for fut in dask_completed(futures):
                record(_result_or_failure(fut, by_key[fut.key]))
        except KeyboardInterrupt:
            for fut in futures:
                if fut.status == "finished":
                    record(fut.result())
            client.cancel(futures)
            raise


def check_scheduler(address: str, timeout_s: float = 10.0) -> None:
    """Raises ValueError (one line) unless a Dask scheduler answers at ``address`` within
    ``timeout_s``, handshake included: something else on the port (a web server, a silent
    socket) or nothing at all is refused before the study writes anything.

    Over TCP the probe reads the handshake a Dask listener sends first: an 8-byte frame length
    and a small msgpack map naming ``pickle-protocol``; other protocols go to Dask's own
    connect, bounded by the same timeout.
    """
    import socket
    import struct
    from urllib.parse import urlsplit

    check_positive("connect_timeout_s", timeout_s)
    url = urlsplit(address if "://" in address else f"tcp://{address}")
    if url.scheme != "tcp":
        return
    try:
        host, port = url.hostname, url.port
    except ValueError as err:
        raise ValueError(f"--scheduler={address!r}: {err}") from None
    if not host or port is None:
        raise ValueError(f"--scheduler={address!r} must be tcp://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            header = _recv_exactly(sock, 8)
            (length,) = struct.unpack("Q", header)
            if length > 1 << 20:
                raise ValueError("the first frame is not a Dask handshake")
            payload = _recv_exactly(sock, length)
            if b"pickle-protocol" not in payload:
                raise ValueError("the first frame is not a Dask handshake")
    except socket.timeout:
        raise ValueError(f"--scheduler={address!r}: no Dask handshake within {timeout_s:g} s "
                         f"(is a Dask scheduler listening there?)") from None
    except ValueError as err:
        raise ValueError(f"--scheduler={address!r} is not a Dask scheduler ({err})") from None
    except OSError as err:
        raise ValueError(f"--scheduler={address!r} cannot be reached "
                         f"({err.strerror or err})") from None


def _recv_exactly(sock, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ValueError("the connection closed during the handshake")
        data += chunk
    return data


@contextlib.contextmanager
def _single_threaded_children():
    """One BLAS/OpenMP thread in the worker processes started meanwhile: K workers on K cores
    must not oversubscribe them. The parent's environment is restored afterwards."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {n: os.environ.get(n) for n in names}
    for n in names:
        os.environ.setdefault(n, "1")
    try:
        yield
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def _result_or_failure(fut, task):
    try:
        return fut.result()
    except Exception as err:  # the worker process itself died
        hint = (f" (if workers die as they start, {MAIN_GUARD})"
                if isinstance(err, BrokenProcessPool) else "")
        return {"run_index": task["run_index"], "seed": task["seed"], "params": task["params"],
                "fault": task["fault"],
                "metrics": None, "status": "failed", "wall_time_s": 0.0,
                "error": f"worker died: {type(err).__name__}: {err}".splitlines()[0] + hint}


def _spec_text(spec: MonteCarloSpec) -> str:
    def describe(d):
        if isinstance(d, Gaussian):
            return f"Gaussian({d.mean}, {d.stddev})"
        if isinstance(d, Uniform):
            return f"Uniform({d.min}, {d.max})"
        if isinstance(d, UniformDiscrete):
            return f"UniformDiscrete({list(d.values)})"
        return f"Deterministic({d.value})"
    return json.dumps({
        "parameters": {k: describe(v) for k, v in sorted(spec.parameters.items())},
        "controller": spec.controller, "fault_probability": spec.fault_probability,
        "fault_kinds": list(spec.fault_kinds), "fault_onset_s": describe(spec.fault_onset_s),
        "fault_magnitude": {k: describe(v) for k, v in sorted(spec.fault_magnitude.items())},
        "fault_bias": describe(spec.fault_bias)}, sort_keys=True)


def read_rows(db_path: str | Path) -> list[dict]:
    """All rows of a study, ordered by run index, with JSON columns decoded."""
    con = sqlite3.connect(db_path)
    con.row_factory = sqlite3.Row
    rows = []
    for r in con.execute("SELECT * FROM runs ORDER BY run_index"):
        d = dict(r)
        for k in ("params", "fault", "metrics"):
            d[k] = json.loads(d[k]) if d[k] is not None else None
        rows.append(d)
    con.close()
    return rows


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _flatten(metrics: dict) -> dict:
    flat = {}
    for k, v in (metrics or {}).items():
        if isinstance(v, bool) or k in ("status", "safety_events"):
            continue
        if isinstance(v, (int, float)):
            flat[k] = float(v)
        elif isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
            for i, x in enumerate(v):
                flat[f"{k}[{i}]"] = float(x)
    return flat


def summarise(rows: list[dict]) -> dict:
    """Success rate with its 95 % CI, percentiles of each metric, overall and by fault type."""
    def block(subset):
        ok = [r for r in subset if r["status"] == "ok"]
        lo, hi = wilson_interval(len(ok), len(subset))
        values = {}
        for r in ok:
            for k, v in _flatten(r["metrics"]).items():
                values.setdefault(k, []).append(v)
        return {"runs": len(subset), "succeeded": len(ok),
                "success_rate": len(ok) / len(subset) if subset else 0.0,
                "success_rate_ci95": [lo, hi],
                "percentiles": {k: dict(zip(("p5", "p25", "p50", "p75", "p95"),
                                            np.percentile(v, [5, 25, 50, 75, 95]).tolist()))
                                for k, v in sorted(values.items())},
                "failures": [{"run_index": r["run_index"], "error": r["error"]}
                             for r in subset if r["status"] != "ok"][:20]}
    kinds = sorted({r["fault_kind"] for r in rows})
    return {"overall": block(rows),
            "by_fault": {k: block([r for r in rows if r["fault_kind"] == k]) for k in kinds}}
