"""Figures of Monte Carlo studies: metric distributions by fault type."""

from __future__ import annotations

from pathlib import Path

from exo_drake.figures import new_figure, save_figure

KEY_METRICS = {
    "upper_limb": [("rms_error_last5s_rad", "RMS error, last 5 s (rad)"),
                   ("max_abs_torque_Nm", "max |torque| (N m)")],
    "lower_limb": [("max_error_deg", "max tracking error (deg)"),
                   ("mean_abs_interaction_torque_Nm", "mean |interaction torque| (N m)")],
}
JOINTS = {"upper_limb": ("shoulder", "elbow"), "lower_limb": ("hip", "knee")}


def plot_metrics_by_fault(rows: list[dict], path: str | Path, scenario: str) -> Path:
    """Box plots of the key metrics per joint, one box per fault type, failures counted."""
    path = Path(path)
    kinds = sorted({r["fault_kind"] for r in rows})
    metrics = KEY_METRICS[scenario]
    fig = new_figure((11, 3.4 * len(metrics)))
    axes = fig.subplots(len(metrics), 2, squeeze=False)
    for m, (key, label) in enumerate(metrics):
        for j, joint in enumerate(JOINTS[scenario]):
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
    fig.suptitle(f"{scenario} Monte Carlo: {len(rows)} runs by injected fault", fontsize=11)
    return save_figure(fig, path, dpi=120)
