import numpy as np
import pytest

from exo_drake.human.impedance import (
    JointImpedance,
    JointImpedanceParams,
    joint_impedance_checked,
    pair_matrices,
)
from exo_drake.human.muscle import MuscleSetParams


def test_eqs_9_to_12_hand_computed():
    muscles = MuscleSetParams()
    params = JointImpedanceParams(alpha_per_rad=[2.0, 0.5], beta_Nm_per_rad=[4.0, 6.0],
                                  nu=[1.5, 2.0])
    # BILH (elbow ago), TRIM (elbow anta), PMJC (shoulder ago), DELS (shoulder anta)
    tau = np.array([-6.0, 2.0, -3.0, 1.0])
    tau_joint, sti, k, c = joint_impedance_checked(tau, muscles, params)
    np.testing.assert_allclose(tau_joint, [3.0 - 1.0, 6.0 - 2.0])
    np.testing.assert_allclose(sti, [4.0, 8.0])
    np.testing.assert_allclose(k, [2.0 * 4 + 4.0, 0.5 * 8 + 6.0])
    np.testing.assert_allclose(c, [1.5 * np.sqrt(12.0), 2.0 * np.sqrt(10.0)])


def test_cocontraction_raises_sti_not_torque():
    muscles = MuscleSetParams()
    low = joint_impedance_checked(np.array([-2.0, 2.0, -1.0, 1.0]), muscles)
    high = joint_impedance_checked(np.array([-8.0, 8.0, -4.0, 4.0]), muscles)
    np.testing.assert_allclose(low[0], high[0])   # same net torque (0)
    assert np.all(high[1] > low[1]) and np.all(high[2] > low[2])


def test_rows_of_samples():
    muscles = MuscleSetParams()
    tau = np.array([[-6.0, 2.0, -3.0, 1.0], [-1.0, 1.0, -1.0, 1.0]])
    out = joint_impedance_checked(tau, muscles)
    assert out[1].shape == (2, 2)


def test_pair_matrices():
    ago, anta = pair_matrices(MuscleSetParams())
    np.testing.assert_array_equal(ago, [[0, 0, 1, 0], [1, 0, 0, 0]])
    np.testing.assert_array_equal(anta, [[0, 0, 0, 1], [0, 1, 0, 0]])


def test_bad_input():
    with pytest.raises(ValueError, match="beta_Nm_per_rad"):
        JointImpedanceParams(beta_Nm_per_rad=[0.0, 1.0])
    with pytest.raises(ValueError, match="nu"):
        JointImpedanceParams(nu=[1.0])
    with pytest.raises(ValueError, match="muscle_torque"):
        joint_impedance_checked(np.array([1.0, np.inf, 0, 0]), MuscleSetParams())


def test_scalar_conversion(scalar_conversion):
    tau = np.array([-6.0, 2.0, -3.0, 1.0])
    system = JointImpedance()
    values, grads = scalar_conversion(system, [tau])
    sti = int(system.GetOutputPort("sti").get_index())
    k = int(system.GetOutputPort("stiffness").get_index())
    # d STI / d tau_BILH = sign(sum of elbow agonists) = -1 (joint 1)
    assert grads[sti][1, 0] == pytest.approx(-1.0)
    # d K / d tau = alpha * d STI / d tau
    np.testing.assert_allclose(grads[k], grads[sti] * 1.0)
