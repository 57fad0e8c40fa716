"""The ``exo-drake`` command: one subcommand per experiment, analysis and study (the top layer).

``exo-drake <command> [options]`` (or ``python -m exo_drake``) runs
``exo_drake.cli.<module>.main(options)`` under ``cli_support.run_main``: its one-line errors,
exit codes and signal handling. Only the chosen subcommand's module is imported, so
``exo-drake --help`` answers at once. The scripts in the repository's diagrams/ and analysis/
folders call the same ``main`` functions.

A new subcommand is a module here with ``main(argv=None, prog=None)`` (its parser from
``exo_drake.cli.common.command_parser``) and one line in ``COMMANDS``: an ``import-osim``
command over ``exo_drake.human.osim_import`` goes there; an option that feeds a recording into a
run (``--emg`` through ``exo_drake.human.emg_files.read_emg``) goes into that run's
``build_parser`` (``upper_limb``, ``muscle_chain``).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import textwrap

COMMANDS = {
    "upper-limb": ("upper_limb", "Li et al. 2017 Section V: sEMG-driven adaptive impedance "
                                 "control of the arm exoskeleton"),
    "lower-limb": ("lower_limb", "Zhang et al. 2022 Sections 4-5: four leg controllers on an "
                                 "active human, the safety stops"),
    "muscle-chain": ("muscle_chain", "paper 1's Fig. 1 chain: sEMG -> activation -> Hill "
                                     "muscles -> joint impedance"),
    "stiffness-calibration": ("stiffness_calibration", "eqs (13)-(15): the stiffness "
                                                       "calibration protocol on the simulated "
                                                       "human"),
    "stability": ("stability", "linearised stability of the loops, stability maps, Theorem 1"),
    "run": ("run", "one run of any registered loop or of a user's own (--loop REF): its "
                   "scenario, metrics and logged signals"),
    "monte-carlo": ("monte_carlo", "Monte Carlo robustness with fault injection, on local "
                                   "processes or a Dask cluster"),
    "tune-lower-limb": ("tune_lower_limb", "the even-handed gain search of the leg "
                                           "controllers"),
    "bench": ("bench", "speed benchmarks (needs a clone of the repository: benchmarks/)"),
    "import-osim": ("import_osim", "a muscle set fitted to an OpenSim model's muscle paths "
                                   "(needs the opensim extra)"),
    "results": ("results", "the measured results as one Markdown page, from make demo's runs"),
}
"""Subcommand -> (module of ``exo_drake.cli``, one-line help)."""


def _top_parser() -> argparse.ArgumentParser:
    from exo_drake import __version__
    from exo_drake.models import packaged_configs

    width = max(map(len, COMMANDS)) + 4
    commands = "\n".join(textwrap.fill(f"  {name:<{width - 2}}{text}", 92,
                                        subsequent_indent=" " * width)
                          for name, (_, text) in COMMANDS.items())
    configs = textwrap.fill(
        "Shipped scenarios and variants, for --config NAME (the part after the last underscore "
        "is enough where unique: --config eq19): " + ", ".join(packaged_configs()) + ".", 92)
    parser = argparse.ArgumentParser(
        prog="exo-drake", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Human-exoskeleton interaction control on Drake: the papers' closed loops, "
                    "their analyses and studies.",
        epilog=f"commands:\n{commands}\n\n'exo-drake <command> --help' gives a command's "
               f"options.\n{configs}")
    parser.add_argument("--version", action="version", version=f"exo-drake {__version__}")
    parser.add_argument("command", nargs="?", help="one of the commands below")
    return parser


def main(argv=None) -> int:
    """Runs the subcommand named first in ``argv`` (default: the process's arguments)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in COMMANDS:
        module = importlib.import_module(f"exo_drake.cli.{COMMANDS[argv[0]][0]}")
        return module.main(argv[1:], prog=f"exo-drake {argv[0]}")
    parser = _top_parser()
    args, _ = parser.parse_known_args(argv)          # --help and --version exit here
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    raise ValueError(f"command={args.command!r} is not one of {', '.join(COMMANDS)}")


def console() -> int:
    """The ``exo-drake`` console script: ``main`` with the scripts' endings and exit codes."""
    from exo_drake.cli_support import run_main

    return run_main(lambda _: main())
