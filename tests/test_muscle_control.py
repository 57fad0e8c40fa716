import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from exo_drake.human.muscle import MuscleSetParams
from exo_drake.human.muscle_control import (
    ActivationDynamics,
    ActivationDynamicsParams,
    MuscleExcitation,
    TrueJointStiffness,
    excitations,
    inverse_activation,
    joint_torque_matrix,
    muscle_joint_torque,
    true_joint_stiffness,
)
from exo_drake.human.semg import activation

MUSCLES = MuscleSetParams()
Q = np.array([0.3, 1.0])


def test_inverse_activation_inverts_eq_1():
    a = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(activation(inverse_activation(a, -1.5), -1.5), a, atol=1e-12)


def test_joint_torque_matrix_is_virtual_work():
    g = joint_torque_matrix(MUSCLES)
    # BILH (flexor, b1 < 0) on the elbow pulls toward +q; DELS (extensor) on the shoulder, -q
    assert g[1, 0] > 0 and g[0, 3] < 0 and g[0, 0] == 0.0


@pytest.mark.parametrize("demand", [[2.0, 1.0], [-1.5, 0.5], [0.0, -1.0]])
def test_excitations_deliver_the_demand_and_cocontraction_keeps_net_torque(demand):
    torques, stiffness = [], []
    for c in (0.0, 0.1, 0.3, 0.5):
        a = activation(excitations(np.asarray(demand), c, Q, MUSCLES, -1.5), -1.5)
        torques.append(muscle_joint_torque(a, Q, MUSCLES))
        stiffness.append(true_joint_stiffness(a, Q, MUSCLES))
    torques, stiffness = np.array(torques), np.array(stiffness)
    # the net torque stays within 5 % of the demand (or 0.1 N m) at every co-contraction level
    np.testing.assert_allclose(torques, np.tile(demand, (4, 1)),
                               atol=0.1 + 0.05 * np.max(np.abs(demand)))
    assert np.all(np.diff(stiffness, axis=0) > 0)   # co-contraction raises the true stiffness


def test_true_stiffness_agrees_with_finite_differences():
    a = np.array([0.3, 0.2, 0.4, 0.25])
    h = 1e-6
    fd = []
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = h
        fd.append(-(muscle_joint_torque(a, Q + dq, MUSCLES)[j]
                    - muscle_joint_torque(a, Q - dq, MUSCLES)[j]) / (2 * h))
    np.testing.assert_allclose(true_joint_stiffness(a, Q, MUSCLES), fd, rtol=1e-6)
    sys = TrueJointStiffness(MUSCLES)
    ctx = sys.CreateDefaultContext()
    sys.GetInputPort("activation").FixValue(ctx, a)
    sys.GetInputPort("joint_angle").FixValue(ctx, Q)
    np.testing.assert_allclose(sys.get_output_port().Eval(ctx), fd, rtol=1e-6)


def test_activation_dynamics_match_their_time_constants_on_a_step():
    p = ActivationDynamicsParams()
    for level, tau in ((1.0, p.activation_time_s), (0.0, p.deactivation_time_s)):
        builder = DiagramBuilder()
        dyn = builder.AddSystem(ActivationDynamics(1, p))
        src = builder.AddSystem(ConstantVectorSource([level]))
        builder.Connect(src.get_output_port(), dyn.get_input_port())
        log = LogVectorOutput(dyn.get_output_port(), builder, p.period_s)
        diagram = builder.Build()
        sim = Simulator(diagram)
        ctx = dyn.GetMyMutableContextFromRoot(sim.get_mutable_context())
        ctx.SetDiscreteState([1.0 - level])
        sim.AdvanceTo(0.2)
        data = log.FindLog(sim.get_context())
        t, a = data.sample_times(), data.data()[0]
        k = np.argmin(np.abs(t - tau))
        # one time constant after the step: 1 - 1/e of the way (to the sampling resolution)
        assert abs(abs(a[k] - (1.0 - level)) - (1 - np.exp(-1))) < 0.03


def test_smooth_blocks_convert():
    for sys in (MuscleExcitation(MUSCLES), ActivationDynamics(4)):
        assert sys.ToAutoDiffXd() is not None and sys.ToSymbolic() is not None


@pytest.mark.parametrize("kw, name", [({"activation_time_s": 0.0}, "activation_time_s"),
                                      ({"deactivation_time_s": -1.0}, "deactivation_time_s"),
                                      ({"period_s": float("nan")}, "period_s")])
def test_bad_values(kw, name):
    with pytest.raises(ValueError, match=name):
        ActivationDynamicsParams(**kw)
