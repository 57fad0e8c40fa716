"""One run of any registered loop, or of a user's own: ``exo-drake run --loop REF --out DIR``.

REF is a registered loop (``upper_limb``, ``lower_limb``, ``lower_limb_<kind>``: see
``exo_drake.studies.loops``) or a user's ``Loop``, ``package.module:NAME`` or
``path/to/file.py:NAME`` (``examples/user_loop.py:LOOP``). The run is what one row of a study
of that loop is (``studies.loops.simulate_run``): the loop's scenario (its defaults, or
``--config FILE`` of its fields), no fault, compiled unless the loop says otherwise, within its
wall-time budget. Writes ``scenario.yaml`` (``--config scenario.yaml --loop REF`` reruns it),
``metrics.json`` (the loop's metrics, with provenance) and ``timeseries.csv`` (every logger's
signals on the first logger's sample times, one column per entry, ``<logger>_<k>``). The
shipped experiments' own commands (``upper-limb``, ``lower-limb``) add their figures and
recordings.
"""

from __future__ import annotations

import numpy as np

from exo_drake.cli.common import claim_out, command_parser, load_config, parse, write_results
from exo_drake.cli.common import write_scenario
from exo_drake.cli_support import stop_unless_finished
from exo_drake.faults import Fault
from exo_drake.simulation import find_logs
from exo_drake.studies.loops import LOOPS, get_loop, run_metrics, simulate_run
from exo_drake.timeseries import Column, write_csv


def build_parser(prog=None):
    """The options of ``exo-drake run``."""
    parser = command_parser(__doc__, prog, simulates=False)
    parser.add_argument("--loop", required=True, metavar="REF",
                        help=f"a registered loop ({', '.join(sorted(LOOPS))}) or a user's "
                             f"Loop, package.module:NAME or path/to/file.py:NAME")
    parser.add_argument("--config", help="a YAML file of the loop's scenario fields (default: "
                                          "its scenario's defaults)")
    return parser


def logged_columns(logs: dict) -> tuple[np.ndarray, list[Column]]:
    """(the sample times, one column per entry of every logger that logged at those times)."""
    first = next(iter(logs.values()))
    times = first.sample_times()
    columns = [Column(f"{name}_{k}", row) for name, log in logs.items()
               if np.array_equal(log.sample_times(), times) for k, row in enumerate(log.data())]
    return times, columns


def main(argv=None, prog=None):
    """Runs the loop once; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    loop = get_loop(args.loop)
    s = load_config(loop.scenario, args.config)
    out = claim_out(args.out, args.overwrite)
    write_scenario(out, s, record, rerun=f"--loop {args.loop}")
    built, result, why = simulate_run(loop, s, Fault())
    m = run_metrics(loop, built, result, s, why)
    write_results(out / "metrics.json", {"loop_ref": args.loop, **m}, record)
    logs = find_logs(built, result.context)
    if logs:
        times, columns = logged_columns(logs)
        write_csv(out / "timeseries.csv", [Column("time_s", times)] + columns)
    print(f"{loop.name}: {result.status} after {result.context.get_time():g} s simulated, "
          f"{result.realtime_factor:.2f}x real time; wrote {out}")
    stop_unless_finished({f"the {loop.name} run": {"status": result.status,
                                                   "message": result.message}},
                         out / "metrics.json")
    return 0
