"""The even-handed tuning of the lower-limb controllers (exo_drake.experiments.lower_limb_tuning).

    python analysis/tune_lower_limb.py --out DIR [--config FILE] [--max-wall-s S]

Grid-searches each controller's one free gain on the nominal case (healthy subject, Slow gait, no
model error, friction or disturbance, one cycle) and writes tuning.json with every score; the
chosen values are the defaults of LegControllerParams (inner_bandwidth_hz) and, where no value
finishes, Table II's.
"""

from __future__ import annotations

import dataclasses
import sys

from exo_drake.cli_support import (
    experiment_parser,
    load_scenario,
    prepare_out,
    run_main,
    wall_budget,
)
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.experiments.lower_limb_tuning import tune
from exo_drake.simulation import write_json


def main(argv=None):
    parser = experiment_parser(__doc__, "diagrams/lower_limb.yaml", html=False)
    args = parser.parse_args(argv)
    prepare_out(args.out)
    s = load_scenario(LowerLimbScenario, args.config)
    s = dataclasses.replace(s, max_wall_s=wall_budget(args, s.max_wall_s))
    result = tune(s)
    write_json(args.out / "tuning.json", {k: {"field": v["field"], "value": v["value"],
                                              "scores": {str(g): c for g, c in v["scores"].items()}}
                                          for k, v in result.items()})
    for kind, v in result.items():
        print(f"{kind}: {v['field']} = {v['value']}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
