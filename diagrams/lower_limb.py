"""Zhang et al. 2022 Sections 4-5, as a script: the same run as ``exo-drake lower-limb``.

    python diagrams/lower_limb.py --out DIR [--cycles N] [--config FILE|NAME] [--no-html]
        [--modular] [--max-wall-s S]

Its logic is ``exo_drake.cli.lower_limb`` (``--help`` lists what it writes); to build a loop
yourself, start from ``exo_drake.experiments.lower_limb.build_lower_limb``.
"""

import sys

from exo_drake.cli.lower_limb import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
