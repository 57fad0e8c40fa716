"""Li et al. 2017 Section V, as a script: the same run as ``exo-drake upper-limb``.

    python diagrams/upper_limb.py --out DIR [--duration S] [--config FILE|NAME] [--no-html]
        [--modular] [--max-wall-s S]

Its logic is ``exo_drake.cli.upper_limb`` (``--help`` lists what it writes); to build the loop
yourself, start from ``exo_drake.experiments.upper_limb.build_upper_limb``.
"""

import sys

from exo_drake.cli.upper_limb import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
