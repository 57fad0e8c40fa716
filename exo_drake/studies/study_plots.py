"""Figures of Monte Carlo studies: metric distributions by fault type."""

from __future__ import annotations

from pathlib import Path

from exo_drake.figures import new_figure, save_figure
from exo_drake.studies.loops import Loop


def plot_metrics_by_fault(rows: list[dict], path: str | Path, loop: Loop) -> Path:
    """Box plots of ``loop``'s key metrics (``Loop.key_metrics``) per joint (``Loop.joints``),
    one box per fault type, failures counted."""
    path = Path(path)
    kinds = sorted({r["fault_kind"] for r in rows})
    metrics = loop.key_metrics
    if not metrics or not loop.joints:
        raise ValueError(f"the {loop.name} loop names no key_metrics and joints to plot")
    fig = new_figure((5.5 * len(loop.joints), 3.4 * len(metrics)))
    axes = fig.subplots(len(metrics), len(loop.joints), squeeze=False)
    for m, (key, label) in enumerate(metrics):
        for j, joint in enumerate(loop.joints):
            ax = axes[m, j]
            data, names = [], []
            for kind in kinds:
                ok = [r["metrics"][key][j] for r in rows if r["fault_kind"] == kind
                      and r["status"] == "ok" and r["metrics"] and r["metrics"].get(key)]
                n_fail = sum(r["status"] != "ok" for r in rows if r["fault_kind"] == kind)
                data.append(ok if ok else [float("nan")])
                names.append(f"{kind}\n({len(ok)} ok, {n_fail} failed)")
            ax.boxplot(data, showfliers=True)
            ax.set_xticks(range(1, len(names) + 1), names, fontsize=7, rotation=20)
            ax.set_title(f"{joint}: {label}", fontsize=10, loc="left")
            ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(f"{loop.name} Monte Carlo: {len(rows)} runs by injected fault", fontsize=11)
    return save_figure(fig, path, dpi=120)
