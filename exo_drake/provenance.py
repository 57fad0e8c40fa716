"""Where a result came from: versions, the git commit, the command line, seeds and timings.

``Provenance.start(command, seeds)`` at the start of a run; ``as_dict()`` when its results are
written (the wall time is measured up to that call). Every field is plain JSON.
"""

from __future__ import annotations

import dataclasses
import datetime
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

PACKAGE_DIR = Path(__file__).resolve().parent


def git_commit(folder: Path = PACKAGE_DIR) -> str | None:
    """The commit checked out where the package's source lives (``git rev-parse HEAD`` in its
    folder), with ``+dirty`` appended when tracked files differ from it; None outside a git
    checkout of this project (an installed wheel, no ``git`` program), never an error."""
    def git(*args):
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
    try:
        top = Path(git("rev-parse", "--show-toplevel")).resolve()
        if top != folder.parent.resolve():      # a site-packages inside some other repository
            return None
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "")


def versions() -> dict:
    """Versions of exo-drake, Drake, Python and NumPy."""
    from importlib.metadata import PackageNotFoundError, version

    import exo_drake

    try:
        drake = version("drake")
    except PackageNotFoundError:        # a Drake built from source, not the wheel
        drake = None
    return {"exo_drake": exo_drake.__version__, "drake": drake,
            "python": platform.python_version(), "numpy": np.__version__}


def seeds_of(params, where: str = "") -> dict:
    """Every field named ``seed`` (or ending in ``_seed``) of a parameter dataclass and the ones
    nested in it, by dotted path: ``{"human.seed": 0, "calibration.seed": 0}``."""
    found = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if dataclasses.is_dataclass(value):
            found |= seeds_of(value, f"{where}{f.name}.")
        elif f.name == "seed" or f.name.endswith("_seed"):
            found[f"{where}{f.name}"] = value
    return found


@dataclasses.dataclass
class Provenance:
    """The record of one command's run."""

    command: list[str]
    seeds: dict
    started_utc: str
    _start: float

    @classmethod
    def start(cls, command: list[str], seeds: dict | None = None) -> Provenance:
        """Starts the clock of a run of ``command`` (argv, program name first)."""
        now = datetime.datetime.now(datetime.timezone.utc)
        return cls(list(command), dict(seeds or {}), now.isoformat(timespec="seconds"),
                   time.perf_counter())

    def as_dict(self) -> dict:
        """Versions, commit, command, seeds, start (UTC, ISO 8601) and wall time so far."""
        return {"versions": versions(), "git_commit": git_commit(), "command": self.command,
                "seeds": self.seeds, "started_utc": self.started_utc,
                "wall_time_s": round(time.perf_counter() - self._start, 3)}
