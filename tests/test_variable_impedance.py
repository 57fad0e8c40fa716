
import numpy as np
import pytest

from exo_drake.robot.plants import inverse_dynamics, lower_limb_params
from exo_drake.control.rbf import RbfNetwork, rbf_gradients, rbf_layer_kernel
from exo_drake.control.variable_impedance import (
    LegControlLaw,
    LegController,
    LegControllerParams,
    inner_gains,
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


def test_torque_feedback_step_equation_with_the_raw_derivative():
    p = LegControllerParams(kind="torque_feedback", tf_derivative="raw")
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


@pytest.mark.parametrize("n_filter", [100.0, 40.0])
def test_torque_feedback_filtered_derivative_step_response(n_filter):
    """A unit step of tau_int at sample 0 after rest: the Backward Euler filter's closed form
    D_k = Kd N / (1 + N T)^(k + 1) (Kd = 3 s, T = 1 ms; N = 100: 272.727..., 247.934...)."""
    p = LegControllerParams(kind="torque_feedback", tf_filter_N=n_filter)
    law = LegControlLaw(p, MODEL)
    x = law.initial_state()
    x[8] = 1.0                      # past the first sample, at rest: tau_int_prev = 0
    step = np.array([1.0, -2.0])
    ff = inverse_dynamics(MODEL, DESIRED[:2], DESIRED[2:4], DESIRED[4:])
    for k in range(6):
        tau, x = law.step(x, Q, V, DESIRED, step)
        derivative = tau - ff - 1.5 * step           # Ki = 0
        np.testing.assert_allclose(derivative, 3.0 * n_filter / (1 + n_filter * 1e-3) ** (k + 1)
                                   * step, rtol=1e-12)
    if n_filter == 100.0:
        np.testing.assert_allclose(3.0 * 100 / 1.1 ** np.arange(1, 3), [272.7272727, 247.9338843])


def test_the_first_sample_has_no_derivative_kick():
    """Both derivative forms start as if tau_int had been constant: tau = ID + Kp tau_int."""
    for form in ("filtered", "raw"):
        law = LegControlLaw(LegControllerParams(kind="torque_feedback", tf_derivative=form),
                            MODEL)
        tau, _ = law.step(law.initial_state(), Q, V, DESIRED, TAU_INT)
        np.testing.assert_allclose(tau, inverse_dynamics(MODEL, DESIRED[:2], DESIRED[2:4],
                                                         DESIRED[4:]) + 1.5 * TAU_INT)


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


@pytest.mark.parametrize("form, slope", [("filtered", 1.5 + 3.0 * 100 / 1.1),
                                         ("raw", 1.5 + 3.0 / 1e-3)])
def test_torque_feedback_derivative_converts(form, slope):
    """Past the first sample, d tau / d tau_int = Kp + b Kd in AutoDiff (b = N / (1 + N T) or
    1 / T) and the symbolic update is the same expression."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    from pydrake.symbolic import Evaluate, Variable

    ctrl = LegController(LegControllerParams(kind="torque_feedback", tf_derivative=form), MODEL)
    state = ctrl.CreateDefaultContext().get_discrete_state_vector().CopyToVector()
    state[2 + 8] = 1.0              # started
    ad = ctrl.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ctx.SetDiscreteState(state)
    ad.get_input_port(0).FixValue(ctx, np.concatenate([Q, V]))
    ad.get_input_port(1).FixValue(ctx, DESIRED)
    ad.get_input_port(2).FixValue(ctx, InitializeAutoDiff(TAU_INT).reshape(-1))
    x = ad.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    np.testing.assert_allclose(ExtractGradient(x[:2]), slope * np.eye(2), rtol=1e-12)
    sym = ctrl.ToSymbolic()
    ctx = sym.CreateDefaultContext()
    ctx.SetDiscreteState(state)
    f = [Variable("f0"), Variable("f1")]
    sym.get_input_port(0).FixValue(ctx, np.concatenate([Q, V]))
    sym.get_input_port(1).FixValue(ctx, DESIRED)
    sym.get_input_port(2).FixValue(ctx, np.array(f))
    tau = sym.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()[:2]
    env = dict(zip(f, TAU_INT))
    np.testing.assert_allclose([t.Differentiate(f[i]).Evaluate(env) for i, t in enumerate(tau)],
                               [slope, slope], rtol=1e-12)
    np.testing.assert_allclose(Evaluate(tau, env).ravel().astype(float),
                               ctrl.law.step(state[2:], Q, V, DESIRED, TAU_INT)[0], rtol=1e-12)


@pytest.mark.parametrize("kw, name", [({"kind": "pid"}, "kind"), ({"imp_K": 0.0}, "imp_K"),
                                      ({"momentum": 1.0}, "momentum"),
                                      ({"e_range": (1.0, -1.0)}, "e_range"),
                                      ({"tf_kp": -1.0}, "tf_kp"),
                                      ({"tf_derivative": "euler"}, "tf_derivative"),
                                      ({"tf_filter_N": 0.0}, "tf_filter_N")])
def test_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        LegControllerParams(**kw)


def test_rbf_layer_packs_both_joints_networks_and_steps_eqs_20_22():
    """The layer kernel against the networks taken one by one: outputs [y_K, y_B, y_f] per joint
    and new = clip(now - eta grad + alpha (now - before), low, high)."""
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


def _update(system, state, inputs):
    """The next state of ``system`` (a ``LegController`` of any scalar type) from ``state``
    with the inputs fixed to ``inputs`` (joint_state, desired_state, interaction_torque)."""
    context = system.CreateDefaultContext()
    context.SetDiscreteState(state)
    for k, value in enumerate(inputs):
        system.get_input_port(k).FixValue(context, value)
    return system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()


def test_the_block_holds_the_impedance_law_and_serves_its_outputs_from_state():
    """The update at a hand-set state, against eqs (9)-(12) computed here: the next state is
    [tau, the law's state], and the outputs are its slices (the held torque, the gains)."""
    from exo_drake.control.variable_impedance import GAINS_AT, N_FIXED

    p = LegControllerParams(kind="impedance")
    ctrl = LegController(p, MODEL)
    state = ctrl.CreateDefaultContext().get_discrete_state_vector().CopyToVector()
    state[:2] = [3.0, -4.0]                         # the torque held from the last sample
    state[2 + 4:2 + 8] = [0.01, -0.02, 0.1, 0.05]   # theta_ref, theta_ref'
    x1 = _update(ctrl, state, [np.concatenate([Q, V]), DESIRED, TAU_INT])
    ref, ref_dot = state[6:8], state[8:10]
    ref_ddot = (-TAU_INT - 0.5 * ref_dot - 100.0 * ref) / 2.0                        # (9)
    qt, qt_dot, qt_ddot = DESIRED[:2] - ref, DESIRED[2:4] - ref_dot, DESIRED[4:] - ref_ddot
    kp, kd = inner_gains(MODEL, p.inner_bandwidth_hz)
    tau = inverse_dynamics(MODEL, qt, qt_dot, qt_ddot) + kp * (qt - Q) + kd * (qt_dot - V)
    np.testing.assert_allclose(x1[:2], tau, rtol=1e-12)
    np.testing.assert_allclose(x1[2:], ctrl.law.step(state[2:], Q, V, DESIRED, TAU_INT)[1],
                               rtol=1e-14)
    np.testing.assert_allclose(x1[2 + 6:2 + 8], ref_dot + 1e-3 * ref_ddot, rtol=1e-12)
    context = ctrl.CreateDefaultContext()
    context.SetDiscreteState(x1)
    np.testing.assert_array_equal(ctrl.GetOutputPort("torque_command").Eval(context), x1[:2])
    gains = ctrl.GetOutputPort("gains").Eval(context).reshape(7, 2)
    np.testing.assert_array_equal(gains, x1[2 + GAINS_AT:2 + N_FIXED].reshape(7, 2))
    np.testing.assert_allclose(gains[:, 0], [100.0, 0.5, 2.0, kp[0], 0.0, kd[0], 0.0])


@pytest.mark.parametrize("kind", ["torque_feedback", "impedance"])
def test_smooth_controllers_convert_with_their_equations(kind, scalar_conversion):
    """The outputs in AutoDiff and symbolic form (``scalar_conversion``), and the AutoDiff
    update from a state past the first sample equal to the double one."""
    ctrl = LegController(LegControllerParams(kind=kind), MODEL)
    inputs = [np.concatenate([Q, V]), DESIRED, TAU_INT]
    scalar_conversion(ctrl, inputs)
    state = ctrl.CreateDefaultContext().get_discrete_state_vector().CopyToVector()
    state[2:2 + 11] = [0.1, -0.2, 0.2, 0.1, 0.01, -0.02, 0.1, 0.05, 1.0, 0.3, -0.1]
    ad = _update(ctrl.ToAutoDiffXd(), state, inputs)
    np.testing.assert_allclose([v.value() for v in ad], _update(ctrl, state, inputs),
                               rtol=1e-14)


@pytest.mark.parametrize("kind", ["fvi", "rbf_fvi"])
def test_fuzzy_controllers_refuse_both_conversions_by_name(kind):
    ctrl = LegController(LegControllerParams(kind=kind), MODEL)
    for convert in (ctrl.ToAutoDiffXd, ctrl.ToSymbolic):
        with pytest.raises(ValueError, match="fuzzy_leg_controller_kernel: .*double only"):
            convert()


@pytest.mark.parametrize("kind", ["torque_feedback", "impedance", "fvi", "rbf_fvi"])
def test_the_controller_compiles_and_equals_the_modular_diagram(kind):
    """Sine sources into the controller, loggers on both outputs: the compiler fuses the
    controller and the logs equal the modular diagram's."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, Sine

    from exo_drake.compiler import compile_diagram
    from exo_drake.simulation import simulate

    builder = DiagramBuilder()
    ctrl = builder.AddNamedSystem("controller", LegController(LegControllerParams(kind=kind),
                                                              MODEL))
    for name, n, amplitude in (("joint_state", 4, 0.3), ("desired_state", 6, 0.4),
                               ("interaction_torque", 2, 5.0)):
        source = builder.AddNamedSystem(name, Sine(np.full(n, amplitude), np.linspace(1, 3, n),
                                                   np.linspace(0, 1, n), n))
        builder.Connect(source.get_output_port(0), ctrl.GetInputPort(name))
    logs = [LogVectorOutput(ctrl.GetOutputPort(p), builder, 1e-3)
            for p in ("torque_command", "gains")]
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    entry, = [e for e in compiled.report.entries if e.system.endswith("controller")]
    assert entry.disposition == "fused"
    modular, fast = simulate(diagram, 0.2), simulate(compiled.diagram, 0.2)
    for log in logs:
        expected = log.FindLog(modular.context).data()
        assert expected.shape[1] == 201 and np.ptp(expected) > 0
        np.testing.assert_allclose(compiled.system(log.get_name()).FindLog(fast.context).data(),
                                   expected, rtol=0, atol=1e-12)
