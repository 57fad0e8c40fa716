"""Shared command-line behaviour of the commands (``exo_drake.cli``) and scripts: one-line
errors, exit codes, interruption and a wall-time budget.

Exit codes: 0 done; 2 bad input, or a simulation that did not finish (``diverged``, ``stalled``,
``error``); 130 interrupted (SIGINT, SIGTERM or SIGHUP), after the partial results are written.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

EXIT_INTERRUPTED = 130
INTERRUPT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_RECEIVED: list = []
"""The names of the signals ``interrupt_signals`` has handled in this process, in order: an
interrupt that a library turned into another exception, or swallowed, is still known."""


def signals_received() -> int:
    """How many interrupting signals this process has handled so far (``interrupt_signals``);
    compare two counts to learn whether one arrived in between."""
    return len(_RECEIVED)


class RunStopped(Exception):
    """A run or study that did not finish; ``run_main`` prints the message and exits 130 when
    ``status`` is ``"interrupted"``, else 2."""

    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status = status


@contextlib.contextmanager
def interrupt_signals():
    """Inside the block SIGINT, SIGTERM and SIGHUP (the terminal went away) stop a running
    simulation at its next step (status ``interrupted``, ``simulation.defer_interrupt``) and
    otherwise raise KeyboardInterrupt, so that the three signals stop a run the same orderly
    way, even when the process was started with SIGINT ignored (a background job of a
    non-interactive shell). Main thread only; elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    from exo_drake.simulation import defer_interrupt

    def handler(signum, frame):
        _RECEIVED.append(signal.Signals(signum).name)
        if not defer_interrupt():          # a running simulation stops at its next step
            raise KeyboardInterrupt(f"{signal.Signals(signum).name} outside a simulation step")

    previous = {sig: signal.signal(sig, handler) for sig in INTERRUPT_SIGNALS}
    try:
        yield
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def run_main(main, argv=None) -> int:
    """Calls ``main(argv)`` and turns every way it can end into one line and an exit code. An
    interrupt is never exit 0 nor another error: where a signal arrived while ``main`` ran and
    it then raised something else (a library that turned the KeyboardInterrupt into its own
    error) or returned normally (one that swallowed it), the run ends ``interrupted``, 130."""
    before = signals_received()
    try:
        with interrupt_signals():
            code = main(argv) or 0
    except RunStopped as err:
        print(f"{err.status}: {err}", file=sys.stderr)
        return EXIT_INTERRUPTED if err.status == "interrupted" else 2
    except KeyboardInterrupt as err:
        print(f"interrupted: {err}" if str(err) else "interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:  # noqa: BLE001 - sorted below: an interrupt, an error, a bug
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        if signals_received() > before:
            print(f"interrupted: {_RECEIVED[-1]} (it surfaced as {type(err).__name__}: "
                  f"{first})", file=sys.stderr)
            return EXIT_INTERRUPTED
        if not isinstance(err, (ValueError, OSError, RuntimeError)):
            raise
        print(f"error: {first}", file=sys.stderr)
        return 2
    if signals_received() > before:
        print(f"interrupted: {_RECEIVED[-1]} arrived and was swallowed on the way; the run's "
              f"files may be incomplete", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


def stop_unless_finished(runs: dict, written) -> None:
    """Raises ``RunStopped`` for the first run (name -> metrics with ``status`` and ``message``)
    that did not finish, interrupted runs first; ``written`` names where the partial results
    are."""
    stopped = {k: m for k, m in runs.items() if m["status"] != "ok"}
    if not stopped:
        return
    first = next((k for k, m in stopped.items() if m["status"] == "interrupted"),
                 next(iter(stopped)))
    others = f" ({len(stopped) - 1} more did not finish)" if len(stopped) > 1 else ""
    raise RunStopped(stopped[first]["status"], f"{first}: {stopped[first]['message']}{others}; "
                                               f"partial results in {written}")


@contextlib.contextmanager
def partial_results_on_interrupt(write, written):
    """For a script that runs several simulations: a signal that arrives between them (while a
    diagram is built or metrics are computed; inside a simulation the run itself stops as
    ``interrupted``) still calls ``write()`` to keep the finished runs, and ends as
    ``RunStopped("interrupted", ...)`` naming ``written``."""
    try:
        yield
    except KeyboardInterrupt:
        write()
        raise RunStopped("interrupted", f"between runs; partial results in {written}") from None


def figures_or_warning(draw, *args) -> bool:
    """Calls ``draw(*args)``; a failure prints one warning line instead of hiding the run's own
    status behind a plotting traceback. Returns whether the figures were written. A signal
    while they are drawn (the callers write their metrics first) ends as
    ``RunStopped("interrupted", ...)`` saying so, also where the plotting library turned the
    KeyboardInterrupt into an error of its own or swallowed it: a signal is never a warning."""
    before = signals_received()
    stopped = RunStopped("interrupted", "while the figures were drawn: the run finished and its "
                         "metrics are written; the figures may be incomplete")
    try:
        draw(*args)
    except KeyboardInterrupt:
        raise stopped from None
    except Exception as err:  # noqa: BLE001 - figures are never worth losing the result for
        if signals_received() > before:
            raise stopped from None
        first = (str(err).strip().splitlines() or [""])[0]
        print(f"warning: figures not written ({type(err).__name__}: {first})", file=sys.stderr)
        return False
    if signals_received() > before:
        raise stopped
    return True


def add_wall_budget_option(parser) -> None:
    """Adds ``--max-wall-s`` (read back by ``wall_budget``) to an argument parser."""
    parser.add_argument("--max-wall-s", type=float, metavar="S",
                        help="wall-time budget of each simulation; past it the run stops with "
                             "status 'stalled' (default: the scenario's max_wall_s)")


def wall_budget(args, default: float) -> float:
    """``--max-wall-s`` when given (checked), else ``default``."""
    value = getattr(args, "max_wall_s", None)
    if value is None:
        return default
    if not 0.0 < value < float("inf"):
        raise ValueError(f"--max-wall-s={value} must be a positive, finite number of seconds")
    return value


RUN_MARGIN_BYTES = 8 * 2**20
"""Disk space a run needs besides its time series or rows: metrics, figures, the diagram
(bytes; a generous margin, ``check_free_space``)."""


def check_free_space(path, need_bytes: float, what: str, reclaimed_bytes: float = 0.0) -> None:
    """Raises OSError, one line naming the folder, its free bytes and ``need_bytes`` (a
    conservative estimate of what ``what`` writes), when the filesystem holding ``path`` (or
    its nearest existing parent, for a folder not created yet) has less free space, counting
    ``reclaimed_bytes`` (files about to be replaced) as free. Checked before a long run starts,
    so a full disk is found before the simulation, not after it; where the free space cannot
    be read nothing is checked."""
    import shutil
    from pathlib import Path

    probe = Path(path).absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    try:
        free = shutil.disk_usage(probe).free
    except OSError:
        return
    if free + reclaimed_bytes < need_bytes:
        raise OSError(f"--out={str(path)!r} has {free} bytes free, less than the about "
                      f"{need_bytes:.0f} bytes {what} will write (an estimate); free some "
                      f"space or choose another folder")


def prepare_out(path):
    """Creates the output folder and checks it is writable, before any simulation runs."""
    from pathlib import Path

    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise OSError(f"--out={str(path)!r} is not a writable folder ({err.strerror})") from None
    return path
