"""Paper 1's human side (Fig. 1), as a script: the same run as ``exo-drake muscle-chain``.

    python diagrams/muscle_chain.py --out DIR [--duration 18] [--config FILE] [--max-wall-s S]

Its logic is ``exo_drake.cli.muscle_chain`` (``--help`` lists what it writes); to build the chain
yourself, start from ``exo_drake.human.arm_chain.add_human_arm`` (README, "The API in ten
lines").
"""

import sys

from exo_drake.cli.muscle_chain import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
