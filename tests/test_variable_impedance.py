
import numpy as np
import pytest

from exo_drake.robot.plants import inverse_dynamics, lower_limb_params
from exo_drake.control.variable_impedance import (
    LegControlLaw,
    LegController,
    LegControllerParams,
    RbfNetwork,
    inner_gains,
    rbf_gradients,
)

MODEL = lower_limb_params().scaled((0.8, 0.8), (0.8, 0.8))
Q, V = np.array([0.3, -0.6]), np.array([0.5, -1.0])
DESIRED = np.array([0.32, -0.58, 0.45, -1.1, 0.2, 0.4])
TAU_INT = 17.0 * (DESIRED[:2] - Q)


def test_rbf_update_is_the_gradient_of_the_stated_cost():
    net = RbfNetwork(LegControllerParams(), 2)
    rng = np.random.default_rng(3)
    theta0 = net.initial() + 0.1 * rng.standard_normal(net.size)
    x = np.array([0.7, -1.3])
    s, g = 0.8, np.array([-0.02, 0.05])
    y0 = net.output(theta0, x)

    def cost(theta):
        return 0.5 * (s + g @ (net.output(theta, x) - y0)) ** 2
    h = 1e-6
    fd = np.array([(cost(theta0 + h * e) - cost(theta0 - h * e)) / (2 * h)
                   for e in np.eye(net.size)])
    np.testing.assert_allclose(rbf_gradients(net, theta0, x, s, g), fd, rtol=1e-5, atol=1e-9)


def test_torque_feedback_step_equation():
    p = LegControllerParams(kind="torque_feedback")
    law = LegControlLaw(p, MODEL)
    x = law.initial_state()
    x[:2] = [0.1, -0.2]
    x[2:4] = [0.2, 0.1]
    x[8] = 1.0                      # past the first sample
    tau, x1 = law.step(x, Q, V, DESIRED, TAU_INT)
    expected = (inverse_dynamics(MODEL, DESIRED[:2], DESIRED[2:4], DESIRED[4:])
                + 1.5 * TAU_INT + 0.0 * x[:2] + 3.0 * (TAU_INT - x[2:4]) / 1e-3)
    np.testing.assert_allclose(tau, expected)
    np.testing.assert_allclose(x1[:2], x[:2] + 1e-3 * TAU_INT)


def test_impedance_step_equations_9_to_12():
    p = LegControllerParams(kind="impedance")
    law = LegControlLaw(p, MODEL)
    x = law.initial_state()
    x[4:6] = [0.01, -0.02]
    x[6:8] = [0.1, 0.05]
    tau, x1 = law.step(x, Q, V, DESIRED, TAU_INT)
    ref, ref_dot = x[4:6], x[6:8]
    ref_ddot = (-TAU_INT - 0.5 * ref_dot - 100.0 * ref) / 2.0
    qt, qt_dot, qt_ddot = DESIRED[:2] - ref, DESIRED[2:4] - ref_dot, DESIRED[4:] - ref_ddot
    kp, kd = inner_gains(MODEL, p.inner_bandwidth_hz)
    expected = inverse_dynamics(MODEL, qt, qt_dot, qt_ddot) + kp * (qt - Q) + kd * (qt_dot - V)
    np.testing.assert_allclose(tau, expected)
    np.testing.assert_allclose(x1[6:8], ref_dot + 1e-3 * ref_ddot)


def test_inner_gains_rule():
    kp, kd = inner_gains(MODEL, 1.5)
    w = 2 * np.pi * 1.5
    np.testing.assert_allclose(kd ** 2, 4 * kp * (kp / w ** 2))   # critically damped
    assert np.all(kp > 0)


@pytest.mark.parametrize("kind", ["torque_feedback", "impedance"])
def test_smooth_controllers_convert(kind):
    ctrl = LegController(LegControllerParams(kind=kind), MODEL)
    ad = ctrl.ToAutoDiffXd()
    ctrl.ToSymbolic()
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    ctx = ad.CreateDefaultContext()
    u = InitializeAutoDiff(np.concatenate([Q, V, DESIRED, TAU_INT])).reshape(-1)
    ad.get_input_port(0).FixValue(ctx, u[:4])
    ad.get_input_port(1).FixValue(ctx, u[4:10])
    ad.get_input_port(2).FixValue(ctx, u[10:])
    x = ad.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    grad = ExtractGradient(x[:2])
    if kind == "torque_feedback":   # first sample: no derivative yet, d tau / d tau_int = Kp
        np.testing.assert_allclose(grad[:, 10:], 1.5 * np.eye(2))
    else:                           # d tau / d theta = -Kp (inner loop) at theta_ref = 0
        kp, _ = inner_gains(MODEL, LegControllerParams().inner_bandwidth_hz)
        np.testing.assert_allclose(np.diag(grad[:, :2]), -kp)


def test_fuzzy_controllers_refuse_conversion_clearly():
    with pytest.raises(ValueError, match="double only"):
        LegController(LegControllerParams(kind="fvi"), MODEL).ToAutoDiffXd()


@pytest.mark.parametrize("kw, name", [({"kind": "pid"}, "kind"), ({"imp_K": 0.0}, "imp_K"),
                                      ({"momentum": 1.0}, "momentum"),
                                      ({"e_range": (1.0, -1.0)}, "e_range"),
                                      ({"tf_kp": -1.0}, "tf_kp")])
def test_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        LegControllerParams(**kw)


def test_rbf_layer_packs_both_joints_networks_and_steps_eqs_20_22():
    """The layer kernel against the networks taken one by one: outputs [y_K, y_B, y_f] per joint
    and new = clip(now - eta grad + alpha (now - before), low, high)."""
    from exo_drake.control.variable_impedance import rbf_layer_kernel

    p = LegControllerParams()
    law = LegControlLaw(p, MODEL)
    nk, nb = law.net_k, law.net_b
    rng = np.random.default_rng(5)
    one = np.concatenate([nk.initial(), nb.initial()])
    now = np.stack([one + 0.1 * rng.standard_normal(one.size) for _ in range(2)])
    before = now + 0.01 * rng.standard_normal(now.shape)
    f_n, e_n, ec_n, s = (rng.standard_normal(2) for _ in range(4))
    g = rng.standard_normal((2, 3))
    layer = rbf_layer_kernel(now, before, f_n, e_n, ec_n, s, g, nk.input_weights, law.rbf_low,
                             law.rbf_high, p.learning_rate, p.momentum)
    for j in range(2):
        th_k, th_b = now[j, :nk.size], now[j, nk.size:]
        in_k, in_b = [f_n[j], e_n[j]], [f_n[j], ec_n[j]]
        y_k, y_b = nk.output(th_k, in_k), nb.output(th_b, in_b)
        np.testing.assert_allclose(layer[2 * law.n_net + 3 * j:][:3], [y_k[0], y_b[0], y_k[1]],
                                   rtol=1e-14, atol=1e-15)
        grad = np.concatenate([rbf_gradients(nk, th_k, in_k, s[j], g[j, [0, 2]]),
                               rbf_gradients(nb, th_b, in_b, s[j], g[j, [1]])])
        step = now[j] - p.learning_rate * grad + p.momentum * (now[j] - before[j])
        np.testing.assert_allclose(layer[j * law.n_net:(j + 1) * law.n_net],
                                   np.clip(step, law.rbf_low, law.rbf_high), rtol=1e-14,
                                   atol=1e-15)
