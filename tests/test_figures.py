"""Figures: PNGs from panels, and no global matplotlib state on import."""

import os
import subprocess
import sys

import numpy as np

from exo_drake.figures import Panel, plot_panels

IMPORT_ALL = """
import importlib, pkgutil, sys
import matplotlib
import exo_drake
for m in pkgutil.walk_packages(exo_drake.__path__, "exo_drake."):
    if not m.name.endswith("__main__"):
        importlib.import_module(m.name)
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_importing_every_module_leaves_the_backend_alone():
    """A user's backend (here svg, chosen through MPLBACKEND) survives importing the whole
    package, and pyplot is never imported."""
    env = {**os.environ, "MPLBACKEND": "svg"}
    out = subprocess.run([sys.executable, "-c", IMPORT_ALL], env=env, capture_output=True,
                         text=True, timeout=300, check=True).stdout.split()
    assert out == ["svg", "False"]


def test_panels_are_written_as_png(tmp_path):
    t = np.linspace(0.0, 1.0, 50)
    path = plot_panels(tmp_path / "sub" / "f.png", t, [
        Panel("a", "rad", [("sin", np.sin(t)), ("cos", np.cos(t))], shade=(0.2, 0.4),
              hlines=[(0.5, "level")], marks=[(0.5, 0.5, "S")]),
        Panel("b", "N m", [("t", t)])], "title")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
