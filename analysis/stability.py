"""Stability maps and Theorem 1, as a script: the same analysis as ``exo-drake stability``.

    python analysis/stability.py --out DIR [--config FILE] [--loop REF [--settle-s S]]

Its logic is ``exo_drake.cli.stability`` (``--help`` lists what it writes); the linearisation
and sweeps themselves are ``exo_drake.studies.stability``.
"""

import sys

from exo_drake.cli.stability import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
