"""Figures: stacked time-series panels with shared time axis, written as PNG.

Every figure is a ``matplotlib.figure.Figure`` drawn by its own ``FigureCanvasAgg``: nothing here
calls ``matplotlib.use`` or imports pyplot, so importing the package leaves matplotlib's global
backend (and a user's interactive session) as it was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


@dataclass
class Panel:
    """One axes: ``series`` are (label, y) pairs sharing the figure's time axis."""

    title: str
    ylabel: str
    series: list = field(default_factory=list)
    shade: tuple[float, float] | None = None
    """A time interval to shade (e.g. the co-contraction phase)."""
    styles: list = field(default_factory=list)
    hlines: list = field(default_factory=list)
    """(y, label) reference levels drawn dashed (e.g. a paper's reported mean)."""
    marks: list = field(default_factory=list)
    """(t, y, label) points marked and annotated (e.g. where a safety rule stopped a joint)."""


def plot_panels(path: str | Path, t, panels: list[Panel], suptitle: str = "",
                xlabel: str = "time (s)") -> Path:
    """Writes the panels stacked vertically to ``path`` (PNG, 130 dpi) and returns the path."""
    fig = new_figure((9, 2.3 * len(panels) + 0.6))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)
    for ax, panel in zip(axes[:, 0], panels):
        for k, (label, y) in enumerate(panel.series):
            style = panel.styles[k] if k < len(panel.styles) else {}
            ax.plot(t, np.asarray(y), label=label, **{"linewidth": 1.2, **style})
        for y, label in panel.hlines:
            ax.axhline(y, color="0.3", linestyle=":", linewidth=1.0, label=label)
        for tm, ym, label in panel.marks:
            ax.plot([tm], [ym], "ro", markersize=6)
            ax.annotate(label, (tm, ym), textcoords="offset points", xytext=(6, 6), color="r")
        if panel.shade is not None and len(t):
            lo, hi = max(panel.shade[0], t[0]), min(panel.shade[1], t[-1])   # within the run
            if lo < hi:
                ax.axvspan(lo, hi, color="0.9", zorder=0, label="co-contraction")
        ax.set_title(panel.title, fontsize=10, loc="left")
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, alpha=0.3)
        if len(panel.series) + len(panel.hlines) > 1 or panel.shade is not None:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    axes[-1, 0].set_xlabel(xlabel)
    if suptitle:
        fig.suptitle(suptitle, fontsize=11)
    return save_figure(fig, path, dpi=130)


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure of ``figsize`` inches with its own Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 130) -> Path:
    """Lays ``fig`` out tightly and writes it to ``path`` (PNG), whole or not at all
    (``simulation.write_whole``: a kill or a full disk never leaves a truncated figure over an
    earlier one); returns the path."""
    import io

    from exo_drake.simulation import write_whole

    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format=Path(path).suffix.lstrip(".") or "png")
    return write_whole(path, buffer.getvalue())
