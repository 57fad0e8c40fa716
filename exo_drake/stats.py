"""Summary statistics that say "not computed" (None) instead of returning NaN."""

from __future__ import annotations

import numpy as np
from scipy import signal

HIGH_PASS_ORDER = 4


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


def high_frequency_rms(x, sample_rate_hz: float, cutoff_hz: float,
                       edge_s: float = 0.0) -> list[float] | None:
    """RMS per row of ``x`` (channels x samples, uniformly sampled) above ``cutoff_hz``: a
    zero-phase Butterworth high-pass (``HIGH_PASS_ORDER`` 4, run forward and backward by
    ``scipy.signal.sosfiltfilt``, so a tone well above the cutoff keeps its amplitude and one well
    below is removed), then the RMS over the record without its first and last ``edge_s``
    seconds (where the filter's transients of the record's ends, or a step at its start, sit).
    None when fewer than 3 (2 ``HIGH_PASS_ORDER`` + 1) + 1 = 28 samples are filtered or kept
    (the filter's edge padding), any sample is non-finite, or the cutoff is not below the
    Nyquist frequency."""
    x = np.atleast_2d(np.asarray(x, float))
    pad, edge = 3 * (2 * HIGH_PASS_ORDER + 1), int(round(edge_s * sample_rate_hz))
    if (x.shape[1] - 2 * edge <= pad or not np.all(np.isfinite(x))
            or cutoff_hz >= sample_rate_hz / 2):
        return None
    sos = signal.butter(HIGH_PASS_ORDER, cutoff_hz, "highpass", fs=sample_rate_hz, output="sos")
    high = signal.sosfiltfilt(sos, x, axis=1, padlen=pad)[:, edge:x.shape[1] - edge]
    return [float(v) for v in np.sqrt(np.mean(high ** 2, axis=1))]
