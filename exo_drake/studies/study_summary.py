"""What a Monte Carlo study's rows say: the success rate with its 95 % Wilson interval and the
percentiles of every metric, overall and by fault type."""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def _flatten(metrics: dict) -> dict:
    flat = {}
    for k, v in (metrics or {}).items():
        if isinstance(v, bool) or k in ("status", "safety_events"):
            continue
        if isinstance(v, (int, float)):
            flat[k] = float(v)
        elif isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
            for i, x in enumerate(v):
                flat[f"{k}[{i}]"] = float(x)
    return flat


def summarise(rows: list[dict]) -> dict:
    """Success rate with its 95 % CI, percentiles of each metric, overall and by fault type."""
    def block(subset):
        ok = [r for r in subset if r["status"] == "ok"]
        lo, hi = wilson_interval(len(ok), len(subset))
        values = {}
        for r in ok:
            for k, v in _flatten(r["metrics"]).items():
                values.setdefault(k, []).append(v)
        return {"runs": len(subset), "succeeded": len(ok),
                "success_rate": len(ok) / len(subset) if subset else 0.0,
                "success_rate_ci95": [lo, hi],
                "percentiles": {k: dict(zip(("p5", "p25", "p50", "p75", "p95"),
                                            np.percentile(v, [5, 25, 50, 75, 95]).tolist()))
                                for k, v in sorted(values.items())},
                "failures": [{"run_index": r["run_index"], "error": r["error"]}
                             for r in subset if r["status"] != "ok"][:20]}
    kinds = sorted({r["fault_kind"] for r in rows})
    return {"overall": block(rows),
            "by_fault": {k: block([r for r in rows if r["fault_kind"] == k]) for k in kinds}}
