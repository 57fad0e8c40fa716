"""Where a study's runs execute: in the parent, on local worker processes or on a Dask cluster.

Each executor calls ``record(row)`` for every run that ran (ok or failed: ``run_one`` never
raises) and returns an ``Ending`` for the runs it could not get a row for. Such a run is *lost*,
never *failed*: it is not stored, and ``--resume`` runs it again.

Local processes (``spawn``): a worker that dies (SIGKILL, out of memory) breaks CPython's pool,
which fails every unfinished future with ``BrokenProcessPool``; a new pool takes the unfinished
runs, at most ``POOL_REBUILDS`` times, after which the study stops and says why. When the workers
die as they start because the starting script has no main guard (detected in the worker, which
leaves a mark for the parent), the study stops at once with that hint. The workers ignore SIGINT
and SIGHUP (the parent handles both) and die with the parent whatever kills it
(``PR_SET_PDEATHSIG`` on Linux), so no worker outlives a study.

Dask: every ``POLL_S`` the parent checks its scheduler connection and the scheduler's worker
count. A scheduler that goes away cancels every future (lost); no worker for
``worker_timeout_s`` stops the study, its unfinished runs lost. Dask itself retries a run whose
worker died while others remain.

On KeyboardInterrupt (SIGINT, SIGTERM, SIGHUP under ``interrupt_signals``) every finished run is
recorded, the rest cancelled and the workers stopped; on a store error the workers are stopped.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from exo_drake.params import check_positive

POOL_REBUILDS = 3
"""How many times a broken local pool is replaced before the study stops."""
POLL_S = 1.0
"""How often a Dask study checks its scheduler and workers."""
MAIN_GUARD = ('put the code that starts the study under `if __name__ == "__main__":` (local '
              'workers start with the spawn method, which runs the starting script again in '
              'each worker)')
_GUARD_MARK = "EXO_DRAKE_STUDY_GUARD_MARK"
"""Environment variable naming the file a starting worker creates when it is about to start the
study again (``check_not_a_worker_start``)."""


@dataclasses.dataclass
class Ending:
    """The runs an executor could not get a row for, and why."""

    lost: int = 0
    reason: str = ""
    warnings: list = dataclasses.field(default_factory=list)
    """Lines about trouble the study recovered from (a rebuilt pool)."""


def run_in_parent(run, tasks: list, record) -> Ending:
    """One run after another in this process."""
    for task in tasks:
        record(run(task))
    return Ending()


def check_not_a_worker_start() -> None:
    """Raises RuntimeError when a local worker, importing the script that started the study
    (a script with no main guard), is about to start the study again; it first leaves the mark
    the parent looks for when its pool breaks."""
    import multiprocessing
    # _inheriting is set while a spawned process imports the parent's main script: what
    # multiprocessing's own "bootstrapping phase" check reads
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        mark = os.environ.get(_GUARD_MARK)
        if mark:
            Path(mark).touch()
        raise RuntimeError(f"run_study was called while a worker process was starting: "
                           f"{MAIN_GUARD}")


def _worker_init(parent_pid: int) -> None:
    """In each local worker: SIGINT and SIGHUP are the parent's to handle, and the worker dies
    with its parent (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; a parent already gone by
    then is caught by the ``getppid`` check)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes
        pr_set_pdeathsig = 1
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def run_on_processes(run, workers: int, tasks: list, record) -> Ending:
    """The runs on ``workers`` local processes; a pool broken by a dead worker is replaced
    (``POOL_REBUILDS``) and the unfinished runs go on in the new one."""
    pending = {task["run_index"]: task for task in tasks}
    ending = Ending()
    with tempfile.TemporaryDirectory(prefix="exo-drake-study-") as tmp:
        mark = Path(tmp) / "main-guard"
        for attempt in range(POOL_REBUILDS + 1):
            broken = _one_pool(run, workers, pending, record, mark)
            if broken is None or not pending:
                return ending
            if mark.exists():
                ending.reason = f"the local workers died as they started: {MAIN_GUARD}"
                break
            if attempt == POOL_REBUILDS:
                ending.reason = (f"the local worker pool broke {attempt + 1} times (last: "
                                 f"{broken})")
                break
            ending.warnings.append(f"a local worker died ({broken}); a new pool runs the "
                                   f"{len(pending)} unfinished runs")
    ending.lost = len(pending)
    return ending


def _one_pool(run, workers: int, pending: dict, record, mark: Path) -> str | None:
    """Runs ``pending`` (run index -> task) on a new pool, removing each run it records;
    returns why the pool broke, or None."""
    ex = ProcessPoolExecutor(max_workers=min(workers, len(pending)),
                             mp_context=get_context("spawn"), initializer=_worker_init,
                             initargs=(os.getpid(),))
    futures = {}
    broken = None
    try:
        with _worker_environment(mark):    # the workers start during the submissions
            futures = {ex.submit(run, task): i for i, task in pending.items()}
        for fut in as_completed(futures):
            err = fut.exception()
            if err is None:
                record(fut.result())
                del pending[futures[fut]]
            else:
                broken = broken or f"{type(err).__name__}: {err}".splitlines()[0]
        ex.shutdown(wait=True)
        return broken
    except BaseException as stop:
        if isinstance(stop, KeyboardInterrupt):
            for fut in futures:      # finished meanwhile: kept, not thrown away
                if fut.done() and not fut.cancelled() and fut.exception() is None:
                    record(fut.result())
        _stop_pool(ex)
        raise


def _stop_pool(ex: ProcessPoolExecutor) -> None:
    """Stops the workers, then joins the pool's manager thread, which marks every queued run
    broken (those runs are simply not recorded). Cancelling futures first, or leaving the join
    to the interpreter's exit hook, trips races in CPython 3.11's pool (InvalidStateError on a
    cancelled future; "Bad file descriptor" at exit)."""
    import multiprocessing
    for child in multiprocessing.active_children():
        child.terminate()
    for child in multiprocessing.active_children():
        child.join(timeout=5)
    ex.shutdown(wait=True)


@contextlib.contextmanager
def _worker_environment(mark: Path):
    """The environment of the worker processes started meanwhile: one BLAS/OpenMP thread each
    (K workers on K cores must not oversubscribe them) and the main-guard mark's path. The
    parent's environment is restored afterwards."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", _GUARD_MARK)
    saved = {n: os.environ.get(n) for n in names}
    for n in names[:-1]:
        os.environ.setdefault(n, "1")
    os.environ[_GUARD_MARK] = str(mark)
    try:
        yield
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


def run_on_dask(run, scheduler: str, tasks: list, record, connect_timeout_s: float,
                worker_timeout_s: float) -> Ending:
    """The runs on the Dask cluster at ``scheduler``; stops when the scheduler goes away or no
    worker has been there for ``worker_timeout_s``."""
    from dask.distributed import Client, wait
    from distributed.client import FuturesCancelledError
    health = _DaskHealth(scheduler, worker_timeout_s)
    with Client(scheduler, timeout=connect_timeout_s) as client:
        futures = client.map(run, tasks, pure=False)
        pending, lost = set(futures), []
        try:
            while pending and not health.problem:
                with contextlib.suppress(TimeoutError, FuturesCancelledError):
                    wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
                # "lost" (its worker died holding the result) goes back to pending in Dask
                done = {fut for fut in pending if fut.status in ("finished", "error",
                                                                  "cancelled")}
                pending -= done
                for fut in done:
                    row, why = _result_of(fut)
                    if row is None:
                        lost.append(why)
                    else:
                        record(row)
                health.check(client)
        except KeyboardInterrupt:
            for fut in futures:
                row = _result_of(fut)[0] if fut.status == "finished" else None
                if row is not None:
                    record(row)
            with contextlib.suppress(OSError, TimeoutError):
                client.cancel(futures)
            raise
        if pending and client.status == "running":
            with contextlib.suppress(OSError, TimeoutError):   # the scheduler may go meanwhile
                client.cancel(list(pending))
    reason = health.problem or (f"{len(lost)} runs lost on the Dask cluster ({lost[0]})"
                                if lost else "")
    return Ending(lost=len(lost) + len(pending), reason=reason)


def _result_of(fut) -> tuple[dict | None, str]:
    """(row, "") of a done Dask future, or (None, why there is none): cancelled, failed outside
    ``run_one`` (``KilledWorker``), or its result not fetched (the scheduler went away)."""
    if fut.status == "cancelled":
        return None, "cancelled"
    try:
        return fut.result(), ""
    except Exception as err:  # noqa: BLE001 - any of them: the run is lost, never failed
        return None, f"{type(err).__name__}: {err}".splitlines()[0]


class _DaskHealth:
    """The state of a study's Dask connection: ``problem`` is empty while it can go on."""

    def __init__(self, address: str, worker_timeout_s: float):
        self.address, self.timeout_s = address, worker_timeout_s
        self.problem = ""
        self.no_worker_since = None

    def check(self, client) -> None:
        """Asks the scheduler how many workers it has; sets ``problem`` when the connection is
        gone or there has been no worker for ``timeout_s``."""
        lost = f"lost the connection to the Dask scheduler at {self.address}"
        if client.status != "running":
            self.problem = lost
            return
        try:
            workers = len(client.nthreads(callback_timeout=5.0))
        except (OSError, TimeoutError) as err:
            self.problem = f"{lost} ({type(err).__name__}: {err})".splitlines()[0]
            return
        now = time.monotonic()
        if workers:
            self.no_worker_since = None
        elif self.no_worker_since is None:
            self.no_worker_since = now
        elif now - self.no_worker_since >= self.timeout_s:
            self.problem = (f"the Dask scheduler at {self.address} has had no worker for "
                            f"{self.timeout_s:g} s")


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
