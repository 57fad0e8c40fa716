"""Speed of the diagrams against hand-written NumPy loops and Monte Carlo throughput.

The benchmarks live in the repository's benchmarks/ folder, not in the package: this subcommand
runs benchmarks/run.py of the checkout the package is imported from, with the options given
(``exo-drake bench --help`` shows them), and needs a clone of the repository otherwise.
``--loop REF`` (repeatable) benches only that loop, registered or a user's own
(``package.module:NAME``, ``path/to/file.py:NAME``): modular against compiled, their agreement,
and a study's marginal cost per run (docs/studies.md).
"""

from __future__ import annotations

import subprocess
import sys

from exo_drake.provenance import PACKAGE_DIR

RUN_PY = PACKAGE_DIR.parent / "benchmarks" / "run.py"


def main(argv=None, prog=None):
    """Runs benchmarks/run.py with ``argv``; returns its exit code. ``prog`` is unused: the
    benchmark's own parser names itself."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not RUN_PY.is_file():
        raise ValueError(f"bench needs a clone of the exo-drake repository: {RUN_PY} does not "
                         f"exist next to this installed package (clone it, then make bench)")
    return subprocess.call([sys.executable, str(RUN_PY), *argv])
