"""The lower-limb gain search, as a script: the same run as ``exo-drake tune-lower-limb``.

    python analysis/tune_lower_limb.py --out DIR [--config FILE|NAME] [--max-wall-s S]

Its logic is ``exo_drake.cli.tune_lower_limb``; the search itself is
``exo_drake.experiments.lower_limb_tuning.tune``.
"""

import sys

from exo_drake.cli.tune_lower_limb import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
