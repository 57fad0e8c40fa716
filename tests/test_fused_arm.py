import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from exo_drake.experiments.fused_arm import STATE_ORDER, FusedCoupledArm
from exo_drake.human.muscle import MuscleSetParams, hill_muscle
from exo_drake.human.muscle_control import joint_torque_matrix
from exo_drake.human.semg import SyntheticSemgParams
from exo_drake.human.semg_source import ExcitationSemg, ExcitationSemgSamples
from exo_drake.human.stiffness_transfer import (
    joint_stiffness_from_endpoint,
    planar_two_link_jacobian,
    transferred_impedance_kernel,
)
from exo_drake.robot.plants import add_coupled_plant, human_arm_params, upper_limb_exo_params
from exo_drake.robot.straps import StrapParams, strap_gain


def coupled_plant():
    builder = DiagramBuilder()
    plant, _, exo_i, human_i = add_coupled_plant(builder, upper_limb_exo_params(),
                                                 human_arm_params())
    return plant, exo_i, human_i


@pytest.mark.parametrize("scale", [1.0, 40.0], ids=["inside_effort_limits", "clamped"])
def test_derivatives_equal_the_multibody_plant_with_cuffs_and_muscles(scale):
    """The closed form against Drake's plant fed the modular loop's torques (the cuffs and the
    human's Hill muscles); scaled up, the exoskeleton's command passes its 40 N m effort limit,
    which both clamp."""
    plant, exo_i, human_i = coupled_plant()
    ctx = plant.CreateDefaultContext()
    arm = FusedCoupledArm()
    arm_ctx = arm.CreateDefaultContext()
    for port in (1, 2):
        arm.get_input_port(port).FixValue(arm_ctx, np.zeros(arm.get_input_port(port).size()))
    muscles, cuffs = MuscleSetParams(), StrapParams()
    rng = np.random.default_rng(7)
    for _ in range(8):
        x = np.concatenate([rng.uniform(0.2, 1.4, 4), rng.uniform(-2, 2, 4)])
        tau_exo, a = scale * rng.uniform(2, 5, 2), rng.uniform(0.0, 1.0, 4)
        cuff = strap_gain(cuffs) @ x[STATE_ORDER]
        muscle = joint_torque_matrix(muscles) @ hill_muscle(a, x[2:4], muscles)["force"]
        plant.SetPositionsAndVelocities(ctx, x)
        plant.get_actuation_input_port(exo_i).FixValue(ctx, tau_exo + cuff)
        plant.get_actuation_input_port(human_i).FixValue(ctx, muscle - cuff)
        arm_ctx.SetContinuousState(x)
        arm_ctx.SetDiscreteState(0, np.concatenate([np.zeros(4), a]))
        arm.get_input_port(0).FixValue(arm_ctx, tau_exo)
        assert (np.min(np.abs(tau_exo + cuff)) > 40.0) == (scale > 1.0)
        np.testing.assert_allclose(arm.EvalTimeDerivatives(arm_ctx).CopyToVector(),
                                   plant.EvalTimeDerivatives(ctx).CopyToVector(),
                                   rtol=1e-9, atol=1e-9)


def test_muscle_torque_output_is_the_virtual_work_of_the_hill_forces():
    arm = FusedCoupledArm()
    ctx = arm.CreateDefaultContext()
    x = np.array([0.3, 1.0, 0.35, 0.9, 0.0, 0.0, 0.0, 0.0])
    a = np.array([0.2, 0.4, 0.1, 0.6])
    ctx.SetContinuousState(x)
    ctx.SetDiscreteState(0, np.concatenate([np.zeros(4), a]))
    muscles = MuscleSetParams()
    expected = -np.array([sum(f * b for f, b, j in zip(
        hill_muscle(a, x[2:4], muscles)["force"], muscles.moment_arm_m, muscles.joint)
        if j == joint) for joint in (0, 1)])
    np.testing.assert_allclose(arm.GetOutputPort("muscle_joint_torque").Eval(ctx), expected,
                               rtol=1e-12)
    np.testing.assert_allclose(arm.GetOutputPort("human_activation").Eval(ctx), a)


def test_transferred_impedance_is_eq18s_diagonal():
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, k = rng.uniform(-0.5, 2.0, 2), rng.uniform(50, 800, 2)
        J = planar_two_link_jacobian(q, 0.3, 0.25)[[0, 2]]
        k_j = np.diag(joint_stiffness_from_endpoint(k, J))
        got = transferred_impedance_kernel(k, q, 0.3, 0.25, np.array([2.0, 1.5]))
        np.testing.assert_allclose(got, np.concatenate([k_j, [2.0, 1.5] * np.sqrt(k_j)]),
                                   rtol=1e-12)


def test_raw_samples_equal_the_sEMG_source_block_with_a_saturating_electrode():
    from exo_drake.faults import Fault
    fault = Fault("electrode_saturation", channel=2, onset_s=0.01, magnitude=0.05)
    samples = ExcitationSemgSamples(4, 1024.0, 0.05, 3, SyntheticSemgParams(), fault)
    block = ExcitationSemg(4, 1024.0, 0.05, 3, SyntheticSemgParams(), fault)
    ctx = block.CreateDefaultContext()
    u = np.array([0.3, 1.4, 0.8, -0.2])                 # saturated to [0, 1] by both
    block.get_input_port().FixValue(ctx, u)
    for k in (0, 5, 20, 40):
        ctx.SetTime(k / 1024.0)
        update = block.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
        np.testing.assert_array_equal(samples(u, k / 1024.0), update)
    assert np.max(np.abs(samples(u, 40 / 1024.0)[2])) <= 0.05


def test_refuses_an_eq16_rate_other_than_the_sEMG_rate():
    from exo_drake.experiments.upper_limb import UpperLimbScenario, robot_estimation
    s = UpperLimbScenario(duration_s=0.1)
    model, ago, anta, floor, _, n = robot_estimation(s)["endpoint_estimator"]
    with pytest.raises(ValueError, match="period=0.002"):
        FusedCoupledArm(endpoint=((model, ago, anta, floor, 0.002, n), (0.3, 0.25, np.ones(2))))
