"""``python -m exo_drake``: the ``exo-drake`` command (``exo_drake.cli``).

The command is the package's top layer and the core imports nothing above itself
(``tests/test_layers.py``), so this module does not import ``exo_drake.cli``: it runs the
layer's own entry point, ``exo_drake/cli/__main__.py``, by name with ``runpy``, as
``python -m exo_drake.cli`` would.
"""

import runpy

runpy.run_module("exo_drake.cli", run_name="__main__", alter_sys=True)
