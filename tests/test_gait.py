import numpy as np
import pytest

from exo_drake.human.gait import gait_source, gait_trajectory, load_normative_gait


def test_data_is_the_free_speed_table():
    pct, hip, knee = load_normative_gait("Free")
    assert pct[0] == 0 and pct[-1] == 100 and len(pct) == 51
    assert hip[0] == pytest.approx(35.8264) and knee[0] == pytest.approx(5.5537)
    with pytest.raises(ValueError, match="speed"):
        load_normative_gait("Sprint")


def test_time_scaling_and_coordinates():
    tr = gait_trajectory(cycle_s=3.5)
    pct, hip, knee = load_normative_gait()
    for k in (0, 10, 25, 40):
        t = pct[k] / 100 * 3.5
        np.testing.assert_allclose(np.rad2deg(tr.value(t).ravel()), [hip[k], -knee[k]],
                                   atol=1e-9)


def test_periodic_and_smooth_across_cycle_boundaries():
    tr = gait_trajectory(cycles=3)
    for order in (0, 1, 2):
        d = tr.derivative(order) if order else tr
        for boundary in (3.5, 7.0):
            np.testing.assert_allclose(d.value(boundary - 1e-7), d.value(boundary + 1e-7),
                                       atol=1e-4)
        np.testing.assert_allclose(d.value(0.0), d.value(10.5), atol=1e-9)


def test_source_outputs_state_and_derivatives():
    src = gait_source(cycles=1)
    ctx = src.CreateDefaultContext()
    ctx.SetTime(1.0)
    y = src.get_output_port().Eval(ctx)
    tr = gait_trajectory()
    np.testing.assert_allclose(y[:2], tr.value(1.0).ravel())
    np.testing.assert_allclose(y[2:4], tr.derivative(1).value(1.0).ravel())
    with pytest.raises(ValueError, match="cycle_s"):
        gait_trajectory(cycle_s=0.0)
