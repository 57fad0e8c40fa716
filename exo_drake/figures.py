"""Figures: stacked time-series panels with shared time axis, written as PNG (headless Agg)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.3 * len(panels) + 0.6), sharex=True,
                             squeeze=False)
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
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
