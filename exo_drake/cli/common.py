"""What the subcommands share: their parser, the ``--config`` reading, and what every run writes
besides its own figures: ``scenario.yaml`` and its results with their provenance (the time series
through ``exo_drake.timeseries``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from exo_drake.cli_support import add_wall_budget_option
from exo_drake.models import packaged_configs, resolve_config
from exo_drake.params import dump_yaml, load_yaml
from exo_drake.provenance import Provenance, seeds_of
from exo_drake.simulation import write_json, write_whole


def shipped(cls) -> list[str]:
    """The shipped scenarios and variants (short names) that are ``cls`` files."""
    names = []
    for name, path in packaged_configs().items():
        try:
            load_yaml(cls, filename=path)
        except (ValueError, OSError):
            continue
        names.append(name)
    return names


def config_help(cls) -> str:
    """``--config``'s help: a YAML file of ``cls`` fields, or a shipped one by name."""
    names = shipped(cls)
    if not names:
        return f"YAML file of {cls.__name__} fields"
    return (f"YAML file of {cls.__name__} fields, or a shipped one by name: {', '.join(names)} "
            f"(the part after the last underscore is enough where unique: --config eq19)")


def command_parser(doc: str, prog: str | None = None, *, config=None, html: bool = False,
                   simulates: bool = True, run_folder: bool = True) -> argparse.ArgumentParser:
    """A subcommand's parser: its description (the module docstring ``doc``), ``--out``
    (with ``--overwrite`` where the command writes a run folder, ``claim_out``), ``--config``
    of the dataclass ``config`` (None: no such option), ``--max-wall-s`` where it simulates,
    ``--no-html`` where it records."""
    parser = argparse.ArgumentParser(prog=prog, description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    if run_folder:
        parser.add_argument("--overwrite", action="store_true",
                            help="replace the run already in --out (its files are removed "
                                 "first); without it a used --out is refused")
    if config is not None:
        parser.add_argument("--config", help=config_help(config))
    if simulates:
        add_wall_budget_option(parser)
    if html:
        parser.add_argument("--no-html", action="store_true", help="skip the meshcat recording")
    return parser


def parse(parser: argparse.ArgumentParser, argv=None) -> tuple[argparse.Namespace, Provenance]:
    """The parsed ``argv`` (default: the process's arguments) and the run's provenance, its
    clock started now, its command line the parser's program name and ``argv``."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    args = parser.parse_args(argv)
    return args, Provenance.start(parser.prog.split() + argv)


def load_config(cls, value):
    """The parameter dataclass ``cls`` from ``--config`` (a file, or a shipped config's short
    name: ``exo_drake.models.resolve_config``), or its defaults when ``value`` is None."""
    return load_yaml(cls, filename=resolve_config(value)) if value is not None else cls()


def write_scenario(out: Path, scenario, record: Provenance, rerun: str = "") -> Path:
    """Writes ``scenario.yaml``, every field of the resolved ``scenario`` (``--config`` reads the
    file back and, with the options in ``rerun``, reruns the same simulation), and records its
    seeds in ``record``."""
    record.seeds = seeds_of(scenario)
    path = Path(out) / "scenario.yaml"
    write_whole(path, f"# {type(scenario).__name__}, resolved from: {' '.join(record.command)}\n"
                      f"# --config {path.name}{' ' + rerun if rerun else ''} reruns it.\n"
                      + dump_yaml(scenario))
    return path


def write_results(path: Path, results: dict, record: Provenance) -> Path:
    """``results`` as strict JSON with ``provenance`` (versions, commit, command line, seeds,
    start and wall time so far) added."""
    return write_json(path, {**results, "provenance": record.as_dict()})


RUN_OUTPUTS = ("metrics.json", "scenario.yaml", "diagram.svg", "diagram.dot", "*.png",
               "recording*.html", "timeseries*.csv", "timeseries*.sto", "comparison.md",
               "calibration.json", "trials.csv", "stability.json", "tuning.json", ".*.part")
"""The files a run command writes into its ``--out`` (``claim_out`` removes these, and only
these, on ``--overwrite``)."""
LOCK_NAME = ".exo-drake.lock"


def run_bytes(duration_s: float, log_period_s: float, columns: int, runs: int = 1) -> float:
    """A conservative estimate of the disk space a run command writes (bytes): the time series
    of ``runs`` simulations of ``duration_s`` logged every ``log_period_s`` with ``columns``
    columns each (``timeseries.timeseries_bytes``), plus ``cli_support.RUN_MARGIN_BYTES`` for
    the metrics, figures and diagram."""
    from exo_drake.cli_support import RUN_MARGIN_BYTES
    from exo_drake.timeseries import timeseries_bytes

    samples = duration_s / log_period_s + 1
    return runs * timeseries_bytes(samples, columns) + RUN_MARGIN_BYTES
_HELD_LOCKS: dict = {}
"""Folder -> its open lock file, for the folders this process has claimed."""


def claim_out(path: Path, overwrite: bool = False, need_bytes: float = 0.0) -> Path:
    """The run folder ``path``, created, writable, and this process's alone, before anything is
    simulated or written: a lock file (``.exo-drake.lock``, held until the process ends) makes
    a second run into the same folder at the same time an error; a folder that already holds a
    run's files is refused unless ``overwrite``, which removes them first (and refuses a folder
    that holds files no run writes), so a folder never mixes two runs. ``need_bytes``: what the
    run will write (an estimate, ``run_bytes``), refused up front when the disk has less free
    (``cli_support.check_free_space``; the files an overwrite removes count as free)."""
    import fcntl

    from exo_drake.cli_support import check_free_space, prepare_out

    path = prepare_out(path)
    key = path.resolve()
    if key not in _HELD_LOCKS:
        lock = open(path / LOCK_NAME, "a")  # noqa: SIM115 (held for the process's life)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            raise ValueError(f"--out={str(path)!r} is in use by another exo-drake run; wait "
                             f"for it to finish or choose another folder") from None
        _HELD_LOCKS[key] = lock
    present = [p for p in path.iterdir() if p.name != LOCK_NAME]
    ours = {p for pattern in RUN_OUTPUTS for p in path.glob(pattern)}
    check_free_space(path, need_bytes, "the run",
                     sum(p.stat().st_size for p in ours if p.is_file()) if overwrite else 0.0)
    if not present:
        return path
    if not overwrite:
        names = ", ".join(sorted(p.name for p in present)[:4])
        raise ValueError(f"--out={str(path)!r} already holds {len(present)} files ({names}"
                         f"{', ...' if len(present) > 4 else ''}); pass --overwrite to replace "
                         f"that run, or choose an empty folder")
    foreign = sorted(p.name for p in present if p not in ours)
    if foreign:
        raise ValueError(f"--out={str(path)!r} holds files no exo-drake run writes "
                         f"({', '.join(foreign[:4])}); --overwrite removes only a run's own "
                         f"files: move them, or choose another folder")
    for p in ours:
        p.unlink()
    return path
