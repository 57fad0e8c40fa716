"""Li et al. 2017 Section II-E, as a script: the same run as ``exo-drake stiffness-calibration``.

    python diagrams/stiffness_calibration.py --out DIR [--config FILE|NAME]

Its logic is ``exo_drake.cli.stiffness_calibration`` (``--help`` lists what it writes); the
protocol itself is ``exo_drake.experiments.stiffness_calibration.run_calibration``.
"""

import sys

from exo_drake.cli.stiffness_calibration import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
