"""Monte Carlo robustness of either experiment, on local processes or a Dask cluster.

    python analysis/monte_carlo.py --scenario {upper_limb,lower_limb} --runs N --out DIR
        [--workers K | --scheduler tcp://HOST:PORT] [--resume] [--config FILE] [--seed S]
        [--scenario-config FILE] [--connect-timeout S] [--worker-timeout S]

--config: the study's distributions and faults (default analysis/monte_carlo_<scenario>.yaml);
--scenario-config: a scenario YAML (diagrams/<scenario>.yaml) the draws are applied on top of.
Writes DIR/results.sqlite (one row per run, committed as it finishes), DIR/summary.json and
box plots DIR/metrics_by_fault.png. Exit 0 when every run has a row and at least one run is ok;
2 when every run failed, when runs were lost (dead workers or scheduler: ``--resume`` runs them),
or on bad input or a store that cannot be written; 130 when interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exo_drake.cli_support import RunStopped, figures_or_warning, run_main
from exo_drake.studies.montecarlo import SCENARIOS, load_spec, read_rows, run_study, summarise
from exo_drake.simulation import write_json
from exo_drake.studies.study_plots import plot_metrics_by_fault
from exo_drake.studies.study_store import store_errors

HERE = Path(__file__).resolve().parent


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", required=True, choices=SCENARIOS)
    parser.add_argument("--runs", required=True, type=int)
    parser.add_argument("--out", required=True, type=Path)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, help="local worker processes")
    where.add_argument("--scheduler", help="address of a running Dask scheduler")
    parser.add_argument("--resume", action="store_true", help="finish a killed study")
    parser.add_argument("--config", type=Path)
    parser.add_argument("--scenario-config", type=Path)
    parser.add_argument("--seed", type=int, default=0, help="study seed (>= 0)")
    parser.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                        help="seconds to reach the scheduler, handshake included")
    parser.add_argument("--worker-timeout", type=float, default=60.0, metavar="S",
                        help="seconds a Dask study waits while the scheduler has no worker")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.runs < 1:
        raise ValueError(f"--runs={args.runs} must be at least 1")
    if args.workers < 1:
        raise ValueError(f"--workers={args.workers} must be at least 1")
    if args.seed < 0:
        raise ValueError(f"--seed={args.seed} must be 0 or more")
    config = args.config or HERE / f"monte_carlo_{args.scenario}.yaml"
    spec = load_spec(config, args.scenario)
    scenario_yaml = None
    if args.scenario_config:
        try:
            scenario_yaml = args.scenario_config.read_text()
        except OSError as err:
            raise OSError(f"--scenario-config={str(args.scenario_config)!r}: "
                          f"{err.strerror}") from None
    db = run_study(spec, args.scenario, args.runs, args.out, workers=args.workers,
                   scheduler=args.scheduler, resume=args.resume, seed=args.seed,
                   config_yaml=scenario_yaml, progress=not args.no_progress,
                   connect_timeout_s=args.connect_timeout, worker_timeout_s=args.worker_timeout)
    with store_errors(db, "read the results store"):
        rows = read_rows(db)
    summary = summarise(rows)
    write_json(args.out / "summary.json", summary)
    figures_or_warning(plot_metrics_by_fault, rows, args.out / "metrics_by_fault.png",
                       args.scenario)
    o = summary["overall"]
    failed = o["runs"] - o["succeeded"]
    print(f"{o['runs']} runs: {o['succeeded']} ok, {failed} failed, 0 lost (success rate 95 % CI "
          f"{o['success_rate_ci95'][0]:.2f}-{o['success_rate_ci95'][1]:.2f}); wrote {args.out}")
    if not o["succeeded"]:
        first = o["failures"][0]
        raise RunStopped("failed", f"all {o['runs']} runs failed (run {first['run_index']}: "
                                   f"{first['error']}); rows in {db}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
