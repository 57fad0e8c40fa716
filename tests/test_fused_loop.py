import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import LeafSystem

from exo_drake.experiments.fused_loop import loop_derivative, rk3_step
from exo_drake.experiments.upper_limb import (
    UpperLimbScenario,
    build_upper_limb,
    eq19_scenario,
    initial_context,
    section_v_loop,
    whole_loop_fusable,
)
from exo_drake.faults import Fault
from exo_drake.human.motor_control import HumanParams, motor_command_kernel
from exo_drake.simulation import simulate

pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")
S = UpperLimbScenario(duration_s=0.05, stiffness_source="eq11")


def derivative_args():
    """``loop_derivative``'s arguments after (t, y): a held torque, an activation state and the
    default loop's constants."""
    human = np.concatenate([np.full(4, 0.3), [0.2, 0.4, 0.1, 0.3]])
    return section_v_loop(S).derivative_args([1.5, -0.7], human)


class DerivativeSystem(LeafSystem):
    """[x, pi] with ``loop_derivative`` as its time derivative: Drake integrates it."""

    def __init__(self, args):
        super().__init__()
        self._args = args
        self.DeclareContinuousState(12)

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(loop_derivative(
            context.get_time(), context.get_continuous_state_vector().CopyToVector(),
            *self._args))


@pytest.mark.parametrize("h", [2 ** -10, 2.34e-5, 1e-3])
def test_rk3_step_is_drakes_runge_kutta3(h):
    """One step against Drake's own ``RungeKutta3Integrator`` in fixed-step mode."""
    args = derivative_args()
    y0 = np.array([0.1, 0.9, 0.12, 0.95, 0.3, -0.2, 0.25, -0.1, 0.1, 0.9, 0.02, -0.03])
    t0 = 0.3
    system = DerivativeSystem(args)
    context = system.CreateDefaultContext()
    context.SetTime(t0)
    context.SetContinuousState(y0)
    simulator = Simulator(system, context)
    integrator = ResetIntegratorFromFlags(simulator, "runge_kutta3", h)
    integrator.set_fixed_step_mode(True)
    simulator.AdvanceTo(t0 + h)
    assert integrator.get_num_steps_taken() == 1
    drake = context.get_continuous_state_vector().CopyToVector()
    ours, error = rk3_step(t0, h, y0, *args)
    assert np.max(np.abs(ours - drake)) < 1e-14 * max(1.0, np.max(np.abs(drake)))
    assert np.max(np.abs(ours - y0)) > 1e-6 * h      # the step moved the state


def test_motor_command_saturates_then_scales_by_strength():
    peak = np.array([50.0, 50.0])
    tau = motor_command_kernel(np.array([30.0, -10.0]), np.array([40.0, 4.0]), peak, 0.4)
    assert np.allclose(tau, [0.4 * 50.0, 0.4 * -6.0])


def test_whole_loop_form_only_where_it_equals_the_modular_diagram():
    assert whole_loop_fusable(S, Fault(), 0.01)
    assert whole_loop_fusable(S, Fault("electrode_dropout"), 1e-3)
    assert not whole_loop_fusable(S, Fault("sensor_noise", magnitude=0.01), 0.01)
    assert not whole_loop_fusable(S, Fault("actuator_loss", magnitude=0.5), 0.01)
    assert not whole_loop_fusable(S, Fault(), 2.5e-3)
    slower_motor = dataclasses.replace(S, motor=HumanParams(period_s=2e-3, neural_delay_s=0.02))
    assert not whole_loop_fusable(slower_motor, Fault(), 0.01)
    eq19 = eq19_scenario()
    assert whole_loop_fusable(eq19, Fault("electrode_saturation", magnitude=0.1), 0.01)
    online = dataclasses.replace(eq19, human=dataclasses.replace(eq19.human, semg_mode="online"))
    assert not whole_loop_fusable(online, Fault(), 0.01)
    assert not whole_loop_fusable(eq19, Fault(), 0.01, meshcat=object())
    assert whole_loop_fusable(S, Fault(), 0.01, meshcat=object())     # draws both arms


def test_block_must_be_whole_control_periods():
    with pytest.raises(ValueError, match=r"block_s=0\.0025 must be a whole number of the "
                                         r"control period 0\.001"):
        section_v_loop(S, block_s=2.5e-3)


def test_refuses_to_run_past_its_tables():
    built = build_upper_limb(S, fast=True)
    result = simulate(built.diagram, 0.2, context=initial_context(built, S))
    assert result.status == "error"
    assert "past the tables' span" in result.message and "duration_s" in result.message


def test_rk3_error_estimate_is_second_order():
    """Drake's RK3 error estimate |y_0 + h k_a - y_1| is the local error of the embedded
    second-order solution, O(h^3): halving h divides it by 8."""
    args = derivative_args()
    y0 = np.array([0.1, 0.9, 0.12, 0.95, 0.3, -0.2, 0.25, -0.1, 0.1, 0.9, 0.02, -0.03])
    errors = [rk3_step(0.3, h, y0, *args)[1] for h in (1e-4, 5e-5)]
    assert errors[0] > 0.0
    assert errors[0] / errors[1] == pytest.approx(8.0, rel=0.02)


@pytest.mark.parametrize("scenario", [S, eq19_scenario(duration_s=0.05)], ids=["active", "eq19"])
def test_a_loop_too_stiff_for_its_fixed_steps_stops_with_a_clear_error(scenario):
    """An observer this fast (epsilon 3e-4 s instead of 0.015 s) needs the smaller steps the
    modular diagram's error control takes (9 rejected steps in the active loop's first 0.1 s):
    the fast path says so instead of returning a different trajectory."""
    s = dataclasses.replace(scenario, observer=dataclasses.replace(scenario.observer,
                                                                   epsilon=3e-4))
    built = build_upper_limb(s, fast=True)
    result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
    assert result.status == "error"
    assert "above the accuracy 0.0001" in result.message and "fast=False" in result.message


def test_outputs_are_state_set_with_the_state():
    """The outputs are discrete state computed wherever the state is set: after ``set_rest``
    the positions output holds both arms' rest angles, after a run the logged final sample
    equals the outputs of the final state, and a default context evaluates without raising."""
    built = build_upper_limb(S, fast=True)
    loop = built.systems["plant"]
    ctx = initial_context(built, S)
    sub = loop.GetMyContextFromRoot(ctx)
    X = sub.get_discrete_state(0).CopyToVector()
    np.testing.assert_array_equal(loop.GetOutputPort("positions").Eval(sub), X[:4])
    np.testing.assert_array_equal(loop.GetOutputPort("exo_state").Eval(sub), X[[0, 1, 4, 5]])
    result = simulate(built.diagram, S.duration_s, context=ctx)
    assert result.ok
    final = loop.GetMyContextFromRoot(result.context)
    X = final.get_discrete_state(0).CopyToVector()
    np.testing.assert_array_equal(loop.GetOutputPort("positions").Eval(final), X[:4])
    state_log = built.loggers["state"].FindLog(result.context)
    assert state_log.sample_times()[-1] == pytest.approx(S.duration_s)
    np.testing.assert_array_equal(state_log.data()[:, -1], X[[0, 1, 4, 5]])
    default = loop.GetMyContextFromRoot(built.diagram.CreateDefaultContext())
    assert loop.GetOutputPort("outputs").Eval(default).shape[0] > 0
