import numpy as np
import pytest

from exo_drake.stats import high_frequency_rms

RATE = 200.0                    # the lower-limb logs' 5 ms
T = np.arange(0.0, 7.0, 1 / RATE)


def test_high_frequency_rms_keeps_a_15_hz_tone_and_removes_the_gait():
    """0.8 N m at 15 Hz over a 3 N m swing at 0.29 Hz and 1 N m at 2 Hz: the RMS above 5 Hz is
    0.8 / sqrt(2) = 0.566 (a 4th-order Butterworth run both ways: |H(15 Hz)|^2 = 1 / (1 +
    (5/15)^16) = 1 - 2e-8), the knee channel without the tone ~0 (|H(2 Hz)|^2 = 6.6e-7)."""
    hip = 3.0 * np.sin(2 * np.pi * T / 3.5) + np.sin(2 * np.pi * 2.0 * T) + 0.8 * np.sin(
        2 * np.pi * 15.0 * T + 0.3)
    knee = 3.0 * np.sin(2 * np.pi * T / 3.5) + np.sin(2 * np.pi * 2.0 * T)
    rms = high_frequency_rms(np.vstack([hip, knee]), RATE, 5.0)
    assert rms[0] == pytest.approx(0.8 / np.sqrt(2), rel=2e-3)
    assert rms[1] < 5e-3


def test_high_frequency_rms_leaves_out_the_edges():
    """A 10 N m step at the start (a controller's first command) rings through the high-pass
    for a few 1/(2 pi 5 Hz) = 32 ms; 0.25 s left out at each end removes it, the tone stays."""
    tone = 0.8 * np.sin(2 * np.pi * 15.0 * T)
    stepped = np.where(T > 0.0, 10.0, 0.0) + tone
    assert high_frequency_rms(stepped, RATE, 5.0)[0] > 0.6
    assert high_frequency_rms(stepped, RATE, 5.0, 0.25)[0] == pytest.approx(0.8 / np.sqrt(2),
                                                                           rel=2e-3)
    assert high_frequency_rms(np.ones(100), RATE, 5.0, 0.2) is None     # 20 samples kept


def test_high_frequency_rms_says_not_computed():
    assert high_frequency_rms(np.ones((2, 27)), RATE, 5.0) is None          # too short
    assert high_frequency_rms(np.r_[np.ones(99), np.nan], RATE, 5.0) is None
    assert high_frequency_rms(np.ones(100), RATE, 100.0) is None            # at Nyquist
