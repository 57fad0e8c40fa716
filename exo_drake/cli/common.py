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
from exo_drake.simulation import write_json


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
                   simulates: bool = True) -> argparse.ArgumentParser:
    """A subcommand's parser: its description (the module docstring ``doc``), ``--out``,
    ``--config`` of the dataclass ``config`` (None: no such option), ``--max-wall-s`` where it
    simulates, ``--no-html`` where it records."""
    parser = argparse.ArgumentParser(prog=prog, description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, type=Path, help="output folder")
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
    path.write_text(f"# {type(scenario).__name__}, resolved from: {' '.join(record.command)}\n"
                    f"# --config {path.name}{' ' + rerun if rerun else ''} reruns it.\n"
                    + dump_yaml(scenario))
    return path


def write_results(path: Path, results: dict, record: Provenance) -> Path:
    """``results`` as strict JSON with ``provenance`` (versions, commit, command line, seeds,
    start and wall time so far) added."""
    return write_json(path, {**results, "provenance": record.as_dict()})
