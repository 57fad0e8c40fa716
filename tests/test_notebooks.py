"""The notebooks in ``notebooks/`` run from top to bottom (in a temporary folder: what they write
stays there), and the API reference builds from the docstrings without a warning."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


# Run in the notebook's kernel after its last cell: every matplotlib figure it left in its
# namespace has data on every axes (a plot whose column filter matched nothing once ran
# without an error and showed empty axes).
FIGURES_HAVE_DATA = """
import numpy as _np
from matplotlib.figure import Figure as _Figure


def _has_data(_ax):
    _lines = [_l for _l in _ax.get_lines()
              if _np.isfinite(_np.asarray(_l.get_ydata(), dtype=float)).any()]
    return bool(_lines or _ax.collections or _ax.images or _ax.patches)


_figures = {_n: _v for _n, _v in dict(globals()).items()
            if isinstance(_v, _Figure) and not _n.startswith("_")}   # not IPython's _, _5
_empty = [f"{_n}.axes[{_i}]" for _n, _f in _figures.items()
          for _i, _ax in enumerate(_f.axes) if not _has_data(_ax)]
assert not _empty, f"figures with empty axes: {_empty}"
print(f"figures checked: {sorted(_figures)}")
"""

# Warnings in a cell's output that mean a plot or table shows less than the code meant.
BAD_WARNINGS = ("No artists with labels", "No data for colormapping", "Attempting to set identical",
                "All-NaN", "Mean of empty slice")


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    notebook = nbformat.read(path, as_version=4)
    notebook.cells.append(nbformat.v4.new_code_cell(FIGURES_HAVE_DATA))
    client = nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code"
               for o in cell.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors, errors
    streams = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert not [w for w in BAD_WARNINGS if w in streams], streams[-3000:]
    assert "figures checked: ['" in streams                   # every notebook plots one


def test_there_are_the_three_notebooks():
    assert [p.name[:2] for p in NOTEBOOKS] == ["01", "02", "03"]


@pytest.mark.slow
def test_api_reference_builds_without_warnings(tmp_path):
    pytest.importorskip("pdoc")
    run = subprocess.run([sys.executable, "-m", "pdoc", "-o", str(tmp_path), "exo_drake"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "warn" not in run.stderr.lower(), run.stderr[-2000:]
    pages = {p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*.html")}
    for module in ("exo_drake/compiler.html", "exo_drake/cli.html", "exo_drake/block.html",
                   "exo_drake/human/semg.html"):
        assert module in pages
