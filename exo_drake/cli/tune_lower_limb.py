"""The even-handed tuning of the lower-limb controllers (exo_drake.experiments.lower_limb_tuning).

Grid-searches each controller's one free gain on the nominal case (healthy subject, Slow gait, no
model error, friction or disturbance, one cycle) and writes into --out scenario.yaml (the
resolved scenario the search starts from) and tuning.json with every score (and its
provenance); the chosen values are the defaults of LegControllerParams
(inner_bandwidth_hz) and, where no value finishes, Table II's.
"""

from __future__ import annotations

import dataclasses

from exo_drake.cli.common import (
    claim_out,
    command_parser,
    load_config,
    parse,
    write_results,
    write_scenario,
)
from exo_drake.cli_support import RunStopped, wall_budget
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.experiments.lower_limb_tuning import tune


def build_parser(prog=None):
    """The options of ``exo-drake tune-lower-limb`` (and ``analysis/tune_lower_limb.py``)."""
    return command_parser(__doc__, prog, config=LowerLimbScenario)


def main(argv=None, prog=None):
    """Runs the search; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    s = load_config(LowerLimbScenario, args.config)
    s = dataclasses.replace(s, max_wall_s=wall_budget(args, s.max_wall_s))
    claim_out(args.out, args.overwrite)
    write_scenario(args.out, s, record)
    result: dict = {}

    def write(complete: bool):
        write_results(args.out / "tuning.json", {"complete": complete} | {
            k: {"field": v["field"], "value": v["value"],
                "scores": {str(g): c for g, c in v["scores"].items()}}
            for k, v in result.items()}, record)
    try:
        tune(s, into=result)
    except KeyboardInterrupt:
        write(False)
        scored = sum(len(v["scores"]) for v in result.values())
        raise RunStopped("interrupted", f"{scored} scores kept in {args.out / 'tuning.json'}, "
                                        f"marked complete: false; no gains tuned") from None
    write(True)
    for kind, v in result.items():
        print(f"{kind}: {v['field']} = {v['value']}")
    return 0
