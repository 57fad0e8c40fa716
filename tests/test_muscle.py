import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from test_muscle_control import add_activation, assert_compiles_to_the_same_logs

from exo_drake.human.muscle import (
    HillMuscles,
    MuscleSetParams,
    force_length,
    hill_muscle,
    hill_muscle_checked,
    load_muscle_set,
)


def test_yaml_muscle_set_matches_defaults():
    assert load_muscle_set() == MuscleSetParams()


def test_force_length_eq4():
    assert force_length(1.0) == pytest.approx(-2.06 + 6.16 - 3.13)
    assert force_length(0.5) == pytest.approx(-2.06 + 3.08 - 0.7825)
    assert force_length(1.5) == pytest.approx(-2.06 + 9.24 - 7.0425)
    assert force_length(0.49) == 0.0 and force_length(1.51) == 0.0
    # The continuous variant is zero at the quadratic's roots, positive in between.
    roots = np.roots([-3.13, 6.16, -2.06])
    for r in roots:
        assert force_length(r, "continuous") == pytest.approx(0.0, abs=1e-12)
    assert force_length(1.0, "continuous") == force_length(1.0)


def test_unpennated_muscle_at_optimal_length_hand_computed():
    p = MuscleSetParams()
    out = hill_muscle_checked([1.0, 0.0, 0.0, 0.0], [0.0, 0.0], p)
    # BILH: psi_o = 0, theta = 0: fibre at l_opt' (0.1157 m); a = 1 so l = 1.
    assert out["fiber_length"][0] == pytest.approx(0.1157)
    assert out["normalized_length"][0] == pytest.approx(1.0)
    expected = 624.3 * (0.97 * 1.0 + math.exp(-5.0))
    assert out["force"][0] == pytest.approx(expected)
    assert out["torque"][0] == pytest.approx(expected * -0.036)


def test_pennated_muscle_satisfies_eqs_3_5_6():
    p = MuscleSetParams()
    a = np.array([0.3, 0.3, 0.3, 0.3])
    theta = np.array([0.4, -0.6])
    out = hill_muscle_checked(a, theta, p)
    i = 3  # DELS on the shoulder, pennated
    l_mt = p.b0[i] + p.moment_arm_m[i] * theta[0]                      # (7)
    l_m = out["fiber_length"][i]
    psi = math.asin(p.optimal_fiber_length_m[i] * math.sin(p.pennation_at_optimal_rad[i]) / l_m)
    assert l_mt - l_m * math.cos(psi) == pytest.approx(p.tendon_slack_length_m[i])   # (6)
    l_opt = p.optimal_fiber_length_m[i] * (0.15 * (1 - 0.3) + 1)                     # (5)
    l = l_m / l_opt
    f = p.max_isometric_force_N[i] * ((-2.06 + 6.16 * l - 3.13 * l * l) * 0.3
                                      + math.exp(10 * l - 15)) * math.cos(psi)      # (2)
    assert out["force"][i] == pytest.approx(f)


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="max_isometric_force_N"):
        MuscleSetParams(max_isometric_force_N=[-1.0, 624.3, 364.4, 259.9])
    with pytest.raises(ValueError, match="optimal_fiber_length_m"):
        MuscleSetParams(optimal_fiber_length_m=[0.0, 0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="tendon_slack_length_m"):
        MuscleSetParams(tendon_slack_length_m=[0.27, -0.09, 0.003, 0.04])
    with pytest.raises(ValueError, match="one entry per muscle"):
        MuscleSetParams(moment_arm_m=[0.01])


def test_geometry_outside_fibre_range_is_rejected():
    with pytest.raises(ValueError, match="BILH.*normalised fibre length"):
        MuscleSetParams(length_at_zero_m=[0.36, 0.2032, 0.1408, 0.1685])
    with pytest.raises(ValueError, match="fibre length"):
        MuscleSetParams(joint_range_rad=(-3.0, 3.0))


def test_per_joint_ranges_check_each_muscle_on_its_own_joint():
    """Each muscle is checked over its own joint's range: BILH (elbow) fails on (-3, 1), as
    the one shared range or as the elbow's, and passes with the elbow's own (-0.5, 0.5)."""
    with pytest.raises(ValueError, match="BILH.*within joint_range_rad=.-3.0, 1.0."):
        MuscleSetParams(joint_range_rad=(-3.0, 1.0))
    p = MuscleSetParams(joint_ranges_rad=[[-1.0, 1.0], [-0.5, 0.5]])
    assert p.joint_ranges_rad == [[-1.0, 1.0], [-0.5, 0.5]]
    with pytest.raises(ValueError, match=r"BILH.*within joint_ranges_rad\[1\]=\(-3.0, 1.0\)"):
        MuscleSetParams(joint_ranges_rad=[[-1.0, 1.0], [-3.0, 1.0]])
    with pytest.raises(ValueError, match="one .low, high. per joint .2."):
        MuscleSetParams(joint_ranges_rad=[[-1.0, 1.0]])
    with pytest.raises(ValueError, match="each range must be .low, high."):
        MuscleSetParams(joint_ranges_rad=[[-1.0, 1.0], [1.0, -1.0]])


def test_offline_inputs_are_checked():
    p = MuscleSetParams()
    with pytest.raises(ValueError, match="joint_angles"):
        hill_muscle_checked([0.1] * 4, [np.nan, 0.0], p)
    with pytest.raises(ValueError, match="activation"):
        hill_muscle_checked([0.1] * 3, [0.0, 0.0], p)
    with pytest.raises(ValueError, match="activation"):
        hill_muscle_checked([1.2] * 4, [0.0, 0.0], p)


def test_slack_tendon_gives_zero_force_not_nan():
    p = dataclasses.replace(MuscleSetParams(), joint_range_rad=(-0.1, 0.1))
    out = hill_muscle(np.full(4, 0.5), np.array([0.0, 20.0]), p)   # BILH far too short
    assert np.all(np.isfinite(out["force"]))
    assert out["force"][0] == 0.0


def test_scalar_conversion_and_derivative(scalar_conversion):
    a = np.array([0.2, 0.5, 0.4, 0.6])
    q = np.array([0.3, -0.2])
    values, grads = scalar_conversion(HillMuscles(), [a, q])
    want = hill_muscle(a, q, MuscleSetParams())
    np.testing.assert_allclose(values[0], want["force"], rtol=1e-15)
    np.testing.assert_allclose(values[1], want["torque"], rtol=1e-15)
    h = 1e-6
    dq = np.array([0.0, h])
    fd = (hill_muscle(a, q + dq, MuscleSetParams())["force"]
          - hill_muscle(a, q - dq, MuscleSetParams())["force"]) / (2 * h)
    np.testing.assert_allclose(grads[0][:, 5], fd, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("form", ["paper", "continuous"])
def test_force_slope_is_the_autodiff_derivative_of_the_force(form):
    """The slope row (the joint-stiffness truth) against Drake's AutoDiff of eqs (2)-(8) along
    each muscle's joint, over the joint range, at rest and fully active, with every muscle
    taut; and zero where the tendon is slack."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    p = MuscleSetParams(force_length=form)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(*p.joint_range_rad, 2)
        a = rng.uniform(0.0, 1.0, len(p.names))
        slope = hill_muscle(a, q, p)["force_slope"]
        force = hill_muscle(a, InitializeAutoDiff(q).reshape(-1), p)["force"]
        gradient = ExtractGradient(np.asarray(force))          # (muscles x joints)
        want = gradient[np.arange(len(p.names)), p.arrays["joint"]]
        np.testing.assert_allclose(slope, want, rtol=1e-12, atol=1e-9)
        assert np.max(np.abs(want)) > 1.0                       # the comparison is not 0 = 0
    slack = dataclasses.replace(p, joint_range_rad=(-0.1, 0.1))
    out = hill_muscle(np.full(4, 0.5), np.array([0.0, 20.0]), slack)   # BILH far too short
    assert out["force"][0] == 0.0 and out["force_slope"][0] == 0.0


def add_muscles(builder):
    """The human's chain, demand -> MuscleExcitation -> ActivationDynamics -> ``muscles``
    (HillMuscles), on joint angles low-passed by a second ActivationDynamics
    (``add_activation``); logs both muscle outputs and returns the muscles."""
    hill = builder.AddNamedSystem("muscles", HillMuscles())
    activation = add_activation(builder, hill.GetInputPort("joint_angle"))
    builder.Connect(activation, hill.GetInputPort("activation"))
    for port in ("muscle_force", "muscle_torque"):
        LogVectorOutput(hill.GetOutputPort(port), builder, 1e-3)
    return hill


def test_hill_muscles_compile():
    """The muscles fuse downstream of the activation and angle dynamics (``add_muscles``),
    logs equal to the modular ones."""
    builder = DiagramBuilder()
    add_muscles(builder)
    assert_compiles_to_the_same_logs(builder, ("muscles", "dynamics", "angle_lag"))
