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
