"""Summary statistics that say "not computed" (None) instead of returning NaN."""

from __future__ import annotations

import numpy as np


def correlation(a, b) -> float | None:
    """Pearson correlation of two equal-length samples; None when there are fewer than three
    samples, any is non-finite, or either sample is constant (the coefficient is undefined)."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    if a.size != b.size:
        raise ValueError(f"correlation: samples of {a.size} and {b.size} entries")
    if a.size < 3 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return None
    da, db = a - a.mean(), b - b.mean()
    denom = np.sqrt(np.dot(da, da) * np.dot(db, db))
    if denom <= 1e-300 or np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return None
    return float(np.clip(np.dot(da, db) / denom, -1.0, 1.0))
