"""Monte Carlo robustness, as a script: the same study as ``exo-drake monte-carlo``.

    python analysis/monte_carlo.py (--scenario NAME | --loop MODULE:NAME) --runs N --out DIR
        [--workers K | --scheduler tcp://HOST:PORT] [--resume] [--config FILE] [--seed S]
        [--scenario-config FILE|NAME] [--connect-timeout S] [--worker-timeout S]
        [--no-progress]

Its logic is ``exo_drake.cli.monte_carlo`` (``--help`` lists what it writes); the study itself is
``exo_drake.studies.montecarlo.run_study``, its table ``exo_drake.studies.study_export``.
"""

import sys

from exo_drake.cli.monte_carlo import main
from exo_drake.cli_support import run_main

if __name__ == "__main__":
    sys.exit(run_main(main))
