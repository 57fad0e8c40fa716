"""Monte Carlo robustness of any loop, on local processes or a Dask cluster.

The loop: --scenario NAME, a registered one (upper_limb; lower_limb, the RBF-FVI controller, or
lower_limb_impedance, lower_limb_fvi, lower_limb_torque_feedback), or --loop MODULE:NAME, a user's
exo_drake.studies.loops.Loop (package.module:NAME importable from PYTHONPATH, or
path/to/file.py:NAME). --config: the study's distributions (on dotted fields of the loop's
scenario: controller.gamma, deadzone.b_left[0]) and faults (default: the loop's own spec, for
the shipped loops monte_carlo_<scenario>.yaml in exo_drake.models.STUDIES_DIR); --scenario-config:
a scenario YAML, or a shipped one by name, the draws are applied on top of. Writes into --out:
results.sqlite (one
row per run, committed as it finishes), runs.csv (one row per run: every drawn parameter, the
fault, every metric; also runs.parquet where pyarrow is installed), summary.json (with its
provenance) and box plots metrics_by_fault.png.

Exit 0 when every run has a row and at least one is ok (the last line counts them: N runs: a ok,
b failed, 0 lost); 2 when every run failed (rows and summary written), when runs were lost to
dead workers or a dead scheduler (not stored: --resume runs them), or on bad input, a setup
error or a store that cannot be read or written; 130 when interrupted (SIGINT, SIGTERM, SIGHUP).
"""

from __future__ import annotations

from pathlib import Path

from exo_drake.cli.common import command_parser, parse, shipped, write_results
from exo_drake.cli_support import RunStopped, figures_or_warning
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.experiments.upper_limb import UpperLimbScenario
from exo_drake.models import resolve_config
from exo_drake.studies.loops import LOOPS, get_loop
from exo_drake.studies.montecarlo import load_spec, read_rows, run_study, summarise
from exo_drake.studies.study_export import export_runs
from exo_drake.studies.study_plots import plot_metrics_by_fault
from exo_drake.studies.study_store import store_errors


def build_parser(prog=None):
    """The options of ``exo-drake monte-carlo`` (and ``analysis/monte_carlo.py``)."""
    parser = command_parser(__doc__, prog, simulates=False, run_folder=False)
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--scenario", choices=sorted(LOOPS), help="a registered loop")
    which.add_argument("--loop", metavar="MODULE:NAME",
                       help="a user's Loop: package.module:NAME or path/to/file.py:NAME")
    parser.add_argument("--runs", required=True, type=int)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=1, help="local worker processes")
    where.add_argument("--scheduler", help="address of a running Dask scheduler")
    parser.add_argument("--resume", action="store_true", help="finish a killed study")
    parser.add_argument("--config", type=Path, help="YAML study spec (distributions, faults)")
    names = ", ".join(shipped(UpperLimbScenario) + shipped(LowerLimbScenario))
    parser.add_argument("--scenario-config", help=f"scenario YAML file, or a shipped one by "
                                                  f"name: {names}")
    parser.add_argument("--seed", type=int, default=0, help="study seed (>= 0)")
    parser.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                        help="seconds to reach the scheduler, handshake included")
    parser.add_argument("--worker-timeout", type=float, default=60.0, metavar="S",
                        help="seconds a Dask study waits while the scheduler has no worker")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def main(argv=None, prog=None):
    """Runs (or resumes) the study; returns 0 (or raises what ``cli_support.run_main``
    reports)."""
    args, record = parse(build_parser(prog), argv)
    if args.runs < 1:
        raise ValueError(f"--runs={args.runs} must be at least 1")
    if args.workers < 1:
        raise ValueError(f"--workers={args.workers} must be at least 1")
    if args.seed < 0:
        raise ValueError(f"--seed={args.seed} must be 0 or more")
    ref = args.scenario or args.loop
    loop = get_loop(ref)
    scenario_yaml = None
    if args.scenario_config:
        try:
            scenario_yaml = resolve_config(args.scenario_config).read_text()
        except ValueError as err:       # neither a file nor a shipped name
            raise ValueError(str(err).replace("--config=", "--scenario-config=", 1)) from None
        except OSError as err:
            raise OSError(f"--scenario-config={args.scenario_config!r}: "
                          f"{err.strerror}") from None
    config = args.config or loop.default_spec
    if config is None:
        raise ValueError(f"the {loop.name} loop ships no study spec: give --config FILE")
    spec = load_spec(config, loop, scenario_yaml)
    db = run_study(spec, ref, args.runs, args.out, workers=args.workers,
                   scheduler=args.scheduler, resume=args.resume, seed=args.seed,
                   config_yaml=scenario_yaml, progress=not args.no_progress,
                   connect_timeout_s=args.connect_timeout, worker_timeout_s=args.worker_timeout)
    record.seeds = {"study": args.seed}
    with store_errors(db, "read the results store"):
        rows = read_rows(db)
    summary = summarise(rows)
    export_runs(db, args.out)
    write_results(args.out / "summary.json", summary, record)
    figures_or_warning(plot_metrics_by_fault, rows, args.out / "metrics_by_fault.png",
                       loop)
    o = summary["overall"]
    failed = o["runs"] - o["succeeded"]
    print(f"{o['runs']} runs: {o['succeeded']} ok, {failed} failed, 0 lost (success rate 95 % CI "
          f"{o['success_rate_ci95'][0]:.2f}-{o['success_rate_ci95'][1]:.2f}); wrote {args.out}")
    if not o["succeeded"]:
        first = o["failures"][0]
        raise RunStopped("failed", f"all {o['runs']} runs failed (run {first['run_index']}: "
                                   f"{first['error']}); rows in {db}")
    return 0
