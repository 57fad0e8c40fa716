"""Monte Carlo robustness studies of any registered loop, on local processes or a Dask cluster.

A study is a loop (``exo_drake.studies.loops``: a shipped one by name, or a user's
``"package.module:NAME"``), a ``MonteCarloSpec`` (YAML, Drake's schema distributions ``!Uniform``,
``!Gaussian``, ``!Deterministic``, ``!UniformDiscrete``, each on a dotted field of the loop's
scenario: ``exo_drake.studies.study_spec``), a number of runs and a study seed. Run i draws its
parameters, in the order the spec lists them (and, with probability ``fault_probability``, one
fault), from a generator seeded by ``numpy.random.SeedSequence(study_seed).spawn(n)[i]``, so a
run's draw depends on neither the worker nor the order of the runs. Draws happen in the parent; a
worker gets plain numbers and the loop's reference, builds the diagram itself (Drake objects do
not pickle), simulates and returns plain numbers. The shipped loops run their fused fast paths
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
from exo_drake.params import check_choice, check_duplicate_keys, check_positive, check_range
from exo_drake.params import load_yaml
from exo_drake.simulation import strict_json_value
from exo_drake.studies.loops import Loop, get_loop, reference, simulate_run, warm
from exo_drake.studies.study_spec import (
    check_distribution,
    check_distribution_fields,
    check_spec,
    describe,
    sample,
    set_field,
    tagged_yaml,
)

Distribution = typing.Union[Deterministic, Gaussian, Uniform, UniformDiscrete]


@dataclasses.dataclass
class MonteCarloSpec:
    """What a study varies. Loaded from YAML (see ``analysis/monte_carlo_*.yaml``)."""

    parameters: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    """Dotted scenario field -> its distribution (``study_spec``), drawn in this order."""
    fault_probability: float = 0.0
    fault_kinds: list[str] = dataclasses.field(default_factory=list)
    fault_onset_s: Distribution = dataclasses.field(default_factory=lambda: Deterministic(1.0))
    fault_magnitude: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    fault_bias: Distribution = dataclasses.field(default_factory=lambda: Deterministic(0.0))

    def __post_init__(self):
        """What can be checked without the scenario (``validate_spec`` checks the rest)."""
        check_range("fault_probability", self.fault_probability, 0.0, 1.0)
        for name, d in self.parameters.items():
            check_distribution(f"parameters.{name}", d)
        for kind, d in self.fault_magnitude.items():
            check_distribution(f"fault_magnitude.{kind}", d)
        check_distribution("fault_onset_s", self.fault_onset_s)
        check_distribution("fault_bias", self.fault_bias)


def validate_spec(spec: MonteCarloSpec, loop: str | Loop, base=None):
    """Raises ValueError (one line, naming the key) for anything a run would trip over later:
    the fault settings against ``loop``'s fault channels, and every parameter against its
    scenario ``base`` (default: the scenario's defaults; ``study_spec.check_spec``)."""
    loop = get_loop(loop)
    check_range("fault_probability", spec.fault_probability, 0.0, 1.0)
    for kind in spec.fault_kinds:
        check_choice("fault_kinds", kind, set(FAULT_KINDS) - {"none"})
        if not loop.channels(kind):
            family = "sEMG" if kind in SEMG_FAULTS else "joint"
            raise ValueError(f"fault_kinds: {kind!r} cannot be injected in the {loop.name} "
                             f"loop: it has no {family} channels")
    if spec.fault_probability > 0 and not spec.fault_kinds:
        raise ValueError("fault_probability > 0 needs at least one entry in fault_kinds")
    for kind, d in spec.fault_magnitude.items():
        check_choice("fault_magnitude key", kind, set(FAULT_KINDS) - {"none"})
        check_distribution(f"fault_magnitude.{kind}", d)
    check_distribution("fault_onset_s", spec.fault_onset_s)
    check_distribution("fault_bias", spec.fault_bias)
    check_spec(spec, loop, loop.scenario() if base is None else base)


def load_spec(path: str | Path | None, loop: str | Loop,
              config_yaml: str | None = None) -> MonteCarloSpec:
    """The study spec in the YAML file ``path`` (None: an empty spec), checked against
    ``loop``'s scenario (``config_yaml``, or its defaults: ``validate_spec``); a distribution
    missing a field is refused (``study_spec.check_distribution_fields``)."""
    if not path:
        spec = MonteCarloSpec()
    else:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            raise OSError(f"{path}: cannot read the study spec ({err.strerror})") from None
        tree = check_duplicate_keys(text, str(path))
        if isinstance(tree, dict) and "controller" in tree:
            raise ValueError(f"{path}: controller: {tree['controller']!r} is not a study key: "
                             f"the lower limb's controller is its loop's, --scenario lower_limb "
                             f"(rbf_fvi) or lower_limb_<kind>")
        check_distribution_fields(tagged_yaml(text), str(path))
        spec = load_yaml(MonteCarloSpec, filename=path)
    loop = get_loop(loop)
    validate_spec(spec, loop, base_scenario(loop, config_yaml))
    return spec


def run_seeds(study_seed: int, n: int) -> list[int]:
    """Per-run seeds, stable in n's prefix: run i's seed does not depend on n."""
    seq = np.random.SeedSequence(study_seed)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in seq.spawn(n)]


def draw(spec: MonteCarloSpec, loop: str | Loop, seed: int) -> tuple[dict, dict]:
    """(parameter values, fault as a dict) of one run, from its seed alone."""
    g = RandomGenerator(seed)
    values = {name: sample(d, g) for name, d in spec.parameters.items()}
    fault = {"kind": "none"}
    u = np.random.default_rng(seed)
    if spec.fault_kinds and u.uniform() < spec.fault_probability:
        kind = spec.fault_kinds[int(u.integers(len(spec.fault_kinds)))]
        magnitude = spec.fault_magnitude.get(kind, Deterministic(0.0))
        fault = {"kind": kind, "channel": int(u.integers(get_loop(loop).channels(kind))),
                 "onset_s": max(0.0, sample(spec.fault_onset_s, g)),
                 "magnitude": max(0.0, sample(magnitude, g)),
                 "bias": sample(spec.fault_bias, g), "seed": int(seed)}
    return values, fault


def base_scenario(loop: Loop, config_yaml: str | None, seed: int = 0):
    """The study's scenario before any draw; a bad ``config_yaml`` is one ValueError line."""
    try:
        return _scenario(loop, {}, seed, config_yaml)
    except ValueError as err:
        raise ValueError(f"scenario config: {err}") from None


def _scenario(loop: Loop, values: dict, seed: int, config_yaml: str | None):
    """The loop's scenario (its YAML ``config_yaml`` or defaults) with the run's seed and draw."""
    s = load_yaml(loop.scenario, data=config_yaml) if config_yaml else loop.scenario()
    if loop.seed_field:
        s = set_field(s, loop.seed_field, seed % (2 ** 31))
    for name, value in values.items():
        s = set_field(s, name, value)
    return s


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


def run_one(task: dict) -> dict:
    """One run: build inside the worker, simulate, return plain numbers. Never raises."""
    start = time.perf_counter()
    out = {"run_index": task["run_index"], "seed": task["seed"], "params": task["params"],
           "fault": task["fault"], "metrics": None, "status": "failed", "error": ""}
    try:
        import warnings
        warnings.filterwarnings("ignore", message=".*Assumption 3")
        from exo_drake.experiments.fused_loop import TOO_STIFF
        loop = get_loop(task["scenario"])
        s = _scenario(loop, task["params"], task["seed"], task.get("config_yaml"))
        built, result, stiff = simulate_run(loop, s, Fault(**task["fault"]))
        m = loop.metrics(built, result, s)
        if stiff:
            m["warnings"] = [*m.get("warnings", []), "simulated with the modular diagram: "
                             + TOO_STIFF]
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

    ``scenario`` names the loop: a registered one (``loops.LOOPS``, by name or as the ``Loop``),
    ``"package.module:NAME"`` or ``"file.py:NAME"`` (``loops.get_loop``; the workers resolve
    the same string). Everything
    is checked before anything is written to ``out``: the spec against the scenario YAML
    (``config_yaml``), the results store, and the scheduler (``check_scheduler``). SIGINT or
    SIGTERM cancels the pending runs, keeps every finished one and raises
    ``StudyInterrupted`` ("interrupted: k of N runs kept; --resume finishes the study").
    """
    check_not_a_worker_start()
    scenario = reference(scenario)
    loop = get_loop(scenario)
    check_range("runs", runs, 1)
    check_range("workers", workers, 1)
    check_range("seed", seed, 0)
    if seed != int(seed):
        raise ValueError(f"seed={seed!r} must be a whole number")
    seeds = run_seeds(int(seed), runs)
    base = base_scenario(loop, config_yaml, seeds[0])
    validate_spec(spec, loop, base)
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
        params, fault = draw(spec, loop, seeds[i])
        tasks.append({"run_index": i, "seed": seeds[i], "scenario": scenario, "params": params,
                      "fault": fault, "config_yaml": config_yaml})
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
                warm(loop, base)   # compiled once here, loaded by every worker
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
    """The spec as the store's identity: the parameters in their (drawing) order."""
    return json.dumps({
        "parameters": [[k, describe(v)] for k, v in spec.parameters.items()],
        "fault_probability": spec.fault_probability,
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
