"""``python -m exo_drake.cli``: the ``exo-drake`` command."""

import sys

from exo_drake.cli import console

sys.exit(console())
