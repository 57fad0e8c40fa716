"""Shared command-line behaviour of the scripts: one-line errors and a non-zero exit."""

from __future__ import annotations

import sys


def run_main(main, argv=None) -> int:
    """Calls ``main(argv)``; a ValueError, OSError or RuntimeError prints one line and returns 2."""
    try:
        return main(argv) or 0
    except (ValueError, OSError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        print(f"error: {first}", file=sys.stderr)
        return 2


def experiment_parser(doc: str, example_config: str, html: bool = True):
    """An argument parser with the options every experiment script shares (``--no-html`` only
    where the script records)."""
    import argparse
    from pathlib import Path

    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--config", type=Path, help=f"YAML scenario (see {example_config})")
    if html:
        parser.add_argument("--no-html", action="store_true", help="skip the meshcat recording")
    return parser


def load_scenario(cls, path):
    """The scenario dataclass from a YAML file, or its defaults when ``path`` is None."""
    from exo_drake.params import load_yaml

    return load_yaml(cls, filename=path) if path else cls()


def prepare_out(path):
    """Creates the output folder and checks it is writable, before any simulation runs."""
    from pathlib import Path

    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise OSError(f"--out={str(path)!r} is not a writable folder ({err.strerror})") from None
    return path
