import warnings

import numpy as np
import pytest

from exo_drake.robot.actuators import (
    Deadzone,
    DeadzoneParams,
    check_assumption3,
    deadzone,
    deadzone_slope,
    deadzone_slope_range,
)


def test_eq20_section_v_values():
    p = DeadzoneParams()
    tau = np.array([1.2, -0.9])
    out = deadzone(tau, p)
    assert out[0] == pytest.approx((1 - 0.3 * np.sin(1.2)) * (1.2 - 0.5))
    assert out[1] == pytest.approx((0.8 - 0.2 * np.cos(-0.9)) * (-0.9 + 0.3))


def test_zero_inside_band_and_continuous_at_edges():
    p = DeadzoneParams()
    for tau in ([0.49, 0.29], [-0.49, -0.29], [0.0, 0.0]):
        np.testing.assert_array_equal(deadzone(np.array(tau), p), [0.0, 0.0])
    for edge in (np.array([0.5, 0.3]), np.array([-0.5, -0.3])):
        np.testing.assert_allclose(deadzone(edge + 1e-9, p), 0.0, atol=1e-8)
        np.testing.assert_allclose(deadzone(edge - 1e-9, p), 0.0, atol=1e-8)


def test_slope_matches_finite_difference():
    p = DeadzoneParams()
    tau = np.array([1.7, -1.4])
    h = 1e-6
    fd = (deadzone(tau + h, p) - deadzone(tau - h, p)) / (2 * h)
    np.testing.assert_allclose(deadzone_slope(tau, p), fd, rtol=1e-6)


def test_assumption3_range_and_warning():
    p = DeadzoneParams()
    lo, hi = deadzone_slope_range(p, 0)
    assert lo < -0.5 and hi > 0.5
    assert np.all(deadzone_slope(np.linspace(0.5, hi, 200)[:, None] * [1, 0], p)[:, 0] > 0.05)
    assert deadzone_slope(np.array([[hi + 0.3, 0.0]]), p)[0, 0] < 0.06
    assert check_assumption3(DeadzoneParams(operating_range_Nm=(-1.0, 1.0))) == []
    wide = DeadzoneParams(operating_range_Nm=(-10.0, 10.0))
    assert len(check_assumption3(wide)) == 2
    with pytest.warns(UserWarning, match="Assumption 3"):
        Deadzone(wide)
    with pytest.raises(ValueError, match="Assumption 3"):
        Deadzone(DeadzoneParams(operating_range_Nm=(-10.0, 10.0), strict=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Deadzone(DeadzoneParams(operating_range_Nm=(-1.0, 1.0)))


def test_smooth_variant_is_close_and_smooth():
    p = DeadzoneParams(smooth=True, smoothness=200.0)
    tau = np.array([1.5, -1.5])
    np.testing.assert_allclose(deadzone(tau, p), deadzone(tau, DeadzoneParams()), atol=0.01)


@pytest.mark.parametrize("kw, name", [({"b_left": [0.1, -0.3]}, "b_left"),
                                      ({"b_right": [0.5, 0.0]}, "b_right"),
                                      ({"b_right": [0.5]}, "b_right"),
                                      ({"b_left": [float("nan"), -0.3]}, "b_left")])
def test_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        DeadzoneParams(**kw)


@pytest.mark.parametrize("smooth", [False, True])
def test_scalar_conversion(scalar_conversion, smooth):
    p = DeadzoneParams(operating_range_Nm=(-1.0, 1.0), smooth=smooth)
    values, grads = scalar_conversion(Deadzone(p), [np.array([1.1, -0.8])])
    np.testing.assert_allclose(np.diag(grads[0]), deadzone_slope(np.array([1.1, -0.8]), p),
                               rtol=1e-2 if smooth else 1e-12)
