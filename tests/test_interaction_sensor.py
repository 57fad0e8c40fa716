"""The interaction-torque estimate of Zhang et al. 2022 Section 3.3 (``InteractionTorqueEstimator``
on the block contract): its equation, noise table, scalar conversion and compiled form."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from exo_drake.compiler import compile_diagram
from exo_drake.robot.interaction_sensor import (
    InteractionSensorParams,
    InteractionTorqueEstimator,
    interaction_estimate,
    noise_row_kernel,
    sensor_noise,
)
from exo_drake.robot.plants import inverse_dynamics, lower_limb_exo_params
from exo_drake.simulation import simulate

MODEL = lower_limb_exo_params().scaled((0.8, 0.8), (0.8, 0.8))
NOISY = InteractionSensorParams(noise_Nm=0.7, seed=3)
Q, V, V_PREV, TAU = [0.3, -0.5], [1.0, -2.0], [0.9, -1.8], [5.0, 2.0]


def _evaluate(est, t=0.0):
    ctx = est.CreateDefaultContext()
    ctx.SetTime(t)
    est.set_previous_velocity(ctx, V_PREV)
    est.GetInputPort("joint_state").FixValue(ctx, Q + V)
    est.GetInputPort("motor_torque").FixValue(ctx, TAU)
    return ctx, est.GetOutputPort("interaction_torque").Eval(ctx)


def test_estimate_is_the_models_inverse_dynamics_minus_the_sensed_torque():
    """tau_int_hat = M_hat v'_hat + C_hat v + G_hat - tau_sensor, v'_hat the backward difference
    (module docstring); an update stores the sample's velocity; ports, period and the
    constructor's arguments as before."""
    est = InteractionTorqueEstimator(MODEL, InteractionSensorParams(period_s=2e-3), 1.0)
    assert [est.get_input_port(i).get_name() for i in range(2)] == ["joint_state",
                                                                     "motor_torque"]
    assert est.model == MODEL and est.sensor.period_s == 2e-3
    ctx, out = _evaluate(est)
    vdot = (np.array(V) - V_PREV) / 2e-3
    np.testing.assert_allclose(out, inverse_dynamics(MODEL, Q, V, vdot) - TAU, rtol=1e-13)
    assert est.HasDirectFeedthrough(0, 0) and est.HasDirectFeedthrough(1, 0)
    timing = est.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (timing.period_sec(), timing.offset_sec()) == (2e-3, 0.0)
    update = est.EvalUniquePeriodicDiscreteUpdate(ctx)
    np.testing.assert_array_equal(update.get_vector(0).CopyToVector(), V)


@pytest.mark.parametrize("t", [0.0, 0.0004, 0.0015, 0.0025, 0.0035, 0.00351, 0.137, 0.999, 5.0])
def test_noise_is_the_row_of_the_nearest_sample(t):
    """The noise added at time t is row round(t / T) of the pre-drawn table (half to even, as
    the fused path's ``round``), its last row past the end; ``interaction_estimate`` (the fused
    path's) equals the block."""
    est = InteractionTorqueEstimator(MODEL, NOISY, 1.0)
    noise = sensor_noise(NOISY, 1.0)
    row = noise[min(int(round(t / NOISY.period_s)), noise.shape[0] - 1)]
    np.testing.assert_array_equal(noise_row_kernel(np.array([t]), noise, NOISY.period_s), row)
    _, out = _evaluate(est, t)
    clean = InteractionTorqueEstimator(MODEL, InteractionSensorParams(), 1.0)
    np.testing.assert_allclose(out, _evaluate(clean, t)[1] - row, rtol=1e-13, atol=1e-12)
    np.testing.assert_array_equal(out, interaction_estimate(
        MODEL, NOISY.period_s, noise, t, np.array(Q + V), np.array(V_PREV), np.array(TAU)))


def test_noise_rows_match_round_at_every_sample_and_between():
    noise = sensor_noise(NOISY, 0.2)
    for t in np.concatenate([np.arange(0, 0.25, 1e-3), np.arange(0, 0.25, 1e-3) + 5e-4,
                             np.linspace(0, 0.25, 997)]):
        k = min(int(round(t / 1e-3)), noise.shape[0] - 1)
        np.testing.assert_array_equal(noise_row_kernel(np.array([t]), noise, 1e-3), noise[k])


def test_converts_to_autodiff_and_symbolic(scalar_conversion):
    """Without noise: both, with the true gradient -1 with respect to the sensed torque; with
    noise: AutoDiff (the table picked by the time's value), not symbolic (a symbolic time
    cannot pick a row)."""
    est = InteractionTorqueEstimator(MODEL, InteractionSensorParams(), 1.0)
    _, grads = scalar_conversion(est, [np.array(Q + V), np.array(TAU)])
    np.testing.assert_allclose(grads[0][:, 4:], -np.eye(2), atol=1e-12)
    noisy = InteractionTorqueEstimator(MODEL, NOISY, 1.0)
    ad = noisy.ToAutoDiffXd()
    assert ad.model == MODEL and ad.sensor == NOISY
    ctx = ad.CreateDefaultContext()
    ctx.SetTime(0.0123)
    ad.GetInputPort("joint_state").FixValue(ctx, np.array(Q + V))
    ad.GetInputPort("motor_torque").FixValue(ctx, np.array(TAU))
    ad.set_previous_velocity(ctx, V_PREV)
    got = [y.value() for y in ad.GetOutputPort("interaction_torque").Eval(ctx)]
    np.testing.assert_allclose(got, _evaluate(noisy, 0.0123)[1], rtol=1e-13)
    sym = noisy.ToSymbolic()
    ctx = sym.CreateDefaultContext()
    sym.GetInputPort("joint_state").FixValue(ctx, np.array(Q + V))
    sym.GetInputPort("motor_torque").FixValue(ctx, np.array(TAU))
    with pytest.raises(RuntimeError, match="Formula"):
        sym.GetOutputPort("interaction_torque").Eval(ctx)


def _sensor_diagram(params):
    """The estimator reading a moving joint state and a torque from sines, logged at 1 kHz."""
    builder = DiagramBuilder()
    est = builder.AddNamedSystem("interaction_sensor", InteractionTorqueEstimator(
        MODEL, params, 1.0))
    state = builder.AddNamedSystem("joint_state", Sine([0.4, 0.3, 1.2, 1.5], [3.0, 5.0, 3.0, 5.0],
                                                       [0.0, 0.5, 1.57, 2.07], 4))
    torque = builder.AddNamedSystem("motor_torque", Sine([5.0, 2.0], [7.0, 2.0], [0.0, 1.0], 2))
    builder.Connect(state.get_output_port(0), est.GetInputPort("joint_state"))
    builder.Connect(torque.get_output_port(0), est.GetInputPort("motor_torque"))
    LogVectorOutput(est.GetOutputPort("interaction_torque"), builder, 1e-3).set_name("log")
    return builder.Build()


def _log(diagram, duration_s=0.5):
    result = simulate(diagram, duration_s)
    assert result.ok, result.status
    log = next(s for s in diagram.GetSystems() if s.get_name() == "log")
    return log.FindLog(result.context).data()


def test_compiles_and_equals_the_modular_block():
    """Without noise the compiled group holds the estimator (fused) and its logged estimate
    equals the modular one within 1e-12 N m."""
    diagram = _sensor_diagram(InteractionSensorParams())
    compiled = compile_diagram(diagram, strict=True)
    entry = next(e for e in compiled.report.entries if e.system.endswith("interaction_sensor"))
    assert entry.disposition == "fused"
    modular, fused = _log(diagram), _log(compiled.diagram)
    assert np.abs(modular).max() > 10.0
    np.testing.assert_allclose(fused, modular, rtol=0, atol=1e-12)


def test_noisy_estimate_in_a_diagram_is_the_equation_at_every_sample():
    """With noise, simulated (modular): each logged sample k is eq's estimate of the sines at
    t_k with the previous sample's velocity (0 before the first) minus noise row k. (The
    compiler cannot yet compile a block that reads the time: this one stays modular.)"""
    diagram = _sensor_diagram(NOISY)
    log = _log(diagram, 0.3)
    t = np.arange(log.shape[1]) * 1e-3
    state = np.array([a * np.sin(w * t + p) for a, w, p in zip(
        [0.4, 0.3, 1.2, 1.5], [3.0, 5.0, 3.0, 5.0], [0.0, 0.5, 1.57, 2.07])])
    tau = np.array([5.0 * np.sin(7.0 * t), 2.0 * np.sin(2.0 * t + 1.0)])
    v_prev = np.hstack([np.zeros((2, 1)), state[2:, :-1]])
    noise = sensor_noise(NOISY, 1.0)[:t.size].T
    expected = inverse_dynamics(MODEL, state[:2], state[2:], (state[2:] - v_prev) / 1e-3) - (
        tau + noise)
    np.testing.assert_allclose(log, expected, rtol=1e-9, atol=1e-9)
