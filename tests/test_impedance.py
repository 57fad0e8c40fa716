import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from test_muscle import add_muscles
from test_muscle_control import assert_compiles_to_the_same_logs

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
    with pytest.raises(ValueError, match="alpha_per_rad.*one entry per joint .2."):
        JointImpedance(MuscleSetParams(), JointImpedanceParams([1.0], [5.0], [2.0]))


def test_scalar_conversion(scalar_conversion):
    """The block's outputs at the hand-computed point of eqs (9)-(12) (default coefficients
    alpha = 1, beta = 5, nu = 2), on AutoDiff and symbolic too; its gradients."""
    tau = np.array([-6.0, 2.0, -3.0, 1.0])
    system = JointImpedance()
    values, grads = scalar_conversion(system, [tau])
    want = {"joint_torque": [2.0, 4.0], "sti": [4.0, 8.0], "stiffness": [9.0, 13.0],
             "viscosity": [2.0 * np.sqrt(9.0), 2.0 * np.sqrt(13.0)]}
    for name, value in want.items():
        np.testing.assert_allclose(values[int(system.GetOutputPort(name).get_index())], value,
                                   rtol=1e-15)
    np.testing.assert_array_equal(values[0], np.concatenate(list(want.values())))
    sti = int(system.GetOutputPort("sti").get_index())
    k = int(system.GetOutputPort("stiffness").get_index())
    # d STI / d tau_BILH = sign(sum of elbow agonists) = -1 (joint 1)
    assert grads[sti][1, 0] == pytest.approx(-1.0)
    # d K / d tau = alpha * d STI / d tau
    np.testing.assert_allclose(grads[k], grads[sti] * 1.0)


def test_joint_impedance_compiles():
    """Eqs (9)-(12) fuse after the human's muscles (``add_muscles``), logs equal."""
    builder = DiagramBuilder()
    hill = add_muscles(builder)
    impedance = builder.AddNamedSystem("impedance", JointImpedance())
    builder.Connect(hill.GetOutputPort("muscle_torque"), impedance.get_input_port())
    for name in ("joint_torque", "sti", "stiffness", "viscosity"):
        LogVectorOutput(impedance.GetOutputPort(name), builder, 1e-3)
    assert_compiles_to_the_same_logs(builder, ("impedance", "muscles"))
