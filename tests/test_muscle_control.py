import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
    Sine,
    VectorLogSink,
)

from exo_drake.compiler import compile_diagram
from exo_drake.human.muscle import MuscleSetParams
from exo_drake.human.muscle_control import (
    ActivationDynamics,
    ActivationDynamicsParams,
    MuscleExcitation,
    TrueJointStiffness,
    activation_rates,
    excitations,
    inverse_activation,
    joint_torque_matrix,
    muscle_joint_torque,
    true_joint_stiffness,
)
from exo_drake.human.semg import activation
from exo_drake.simulation import simulate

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


@pytest.mark.parametrize("form", ["paper", "continuous"])
def test_true_stiffness_is_the_autodiff_derivative(form):
    """The block's analytic K_j against Drake's AutoDiff of tau_h = G F (eqs 2-8) at random
    activations and angles over the joint range, to 1e-10 relative; tau_h,j does not depend on
    the other joint's angle (each muscle spans one joint)."""
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    muscles = MuscleSetParams(force_length=form)
    system = TrueJointStiffness(muscles)
    context = system.CreateDefaultContext()
    rng = np.random.default_rng(11)
    for _ in range(20):
        a, q = rng.uniform(0.0, 1.0, 4), rng.uniform(*muscles.joint_range_rad, 2)
        system.GetInputPort("activation").FixValue(context, a)
        system.GetInputPort("joint_angle").FixValue(context, q)
        jacobian = ExtractGradient(np.asarray(muscle_joint_torque(
            a, InitializeAutoDiff(q).reshape(-1), muscles)))
        np.testing.assert_allclose(system.get_output_port().Eval(context), -np.diag(jacobian),
                                   rtol=1e-10, atol=0)
        assert jacobian[0, 1] == 0.0 and jacobian[1, 0] == 0.0


def test_true_stiffness_converts(scalar_conversion):
    a = np.array([0.3, 0.2, 0.4, 0.25])
    values, grads = scalar_conversion(TrueJointStiffness(MUSCLES), [a, Q])
    np.testing.assert_allclose(values[0], true_joint_stiffness(a, Q, MUSCLES), rtol=1e-15)
    h = 1e-6
    fd = np.array([(true_joint_stiffness(a + h * e, Q, MUSCLES)
                    - true_joint_stiffness(a - h * e, Q, MUSCLES)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(grads[0][:, :4], fd.T, rtol=1e-6, atol=1e-6)
    assert np.min(np.abs(fd[[0, 1, 2, 3], [1, 1, 0, 0]])) > 0.1   # each muscle on its joint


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


def test_activation_dynamics_step_hand_computed():
    """One update: u_n + (1 - exp(-T / tau)) (u - u_n), with tau = 15 ms rising, 50 ms
    falling; on the block's AutoDiff and symbolic forms too."""
    u, u_n = np.array([0.8, 0.1]), np.array([0.2, 0.5])
    want = u_n + (1.0 - np.exp(-1e-3 / np.array([0.015, 0.050]))) * (u - u_n)
    assert activation_rates(ActivationDynamicsParams()) == pytest.approx(
        (1.0 - np.exp(-1 / 15), 1.0 - np.exp(-1 / 50)), rel=1e-15)
    dyn = ActivationDynamics(2)
    for system in (dyn, dyn.ToAutoDiffXd(), dyn.ToSymbolic()):
        context = system.CreateDefaultContext()
        context.SetDiscreteState(u_n)
        system.get_input_port().FixValue(context, u)
        got = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
        value = [x.value() if hasattr(x, "value") else x.Evaluate() if hasattr(
            x, "Evaluate") else x for x in got]
        np.testing.assert_allclose(value, want, rtol=1e-15, atol=0)


def test_muscle_excitation_converts(scalar_conversion):
    """AutoDiff and symbolic equal double; d u / d tau* against central differences."""
    demand, c = np.array([2.0, 1.0]), 0.3
    values, grads = scalar_conversion(MuscleExcitation(MUSCLES), [demand, [c], Q])
    np.testing.assert_allclose(values[0], excitations(demand, c, Q, MUSCLES, -1.5), rtol=1e-15)
    h = 1e-6
    for j in range(2):
        step = np.eye(2)[j] * h
        fd = (excitations(demand + step, c, Q, MUSCLES, -1.5)
              - excitations(demand - step, c, Q, MUSCLES, -1.5)) / (2 * h)
        np.testing.assert_allclose(grads[0][:, j], fd, rtol=1e-5, atol=1e-8)
    assert np.max(np.abs(grads[0][:, :2])) > 0.01


def assert_compiles_to_the_same_logs(builder, fused, duration_s=0.05):
    """Builds ``builder``'s diagram and compiles it: the systems named ``fused`` are fused, and
    every logger's data equals the modular diagram's to 1e-12. Returns the report."""
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    disposition = {e.system.rsplit("::", 1)[-1]: e.disposition for e in compiled.report.entries}
    assert {name: disposition[name] for name in fused} == dict.fromkeys(fused, "fused"), str(
        compiled.report)
    modular, fast = simulate(diagram, duration_s), simulate(compiled.diagram, duration_s)
    loggers = [s for s in diagram.GetSystems() if isinstance(s, VectorLogSink)]
    assert loggers
    for logger in loggers:
        want = logger.FindLog(modular.context).data()
        got = compiled.system(logger.GetSystemPathname()).FindLog(fast.context).data()
        assert got.shape == want.shape and np.max(np.abs(want)) > 0
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=logger.get_name())
    return compiled.report


def add_sine(builder, name, amplitude, frequency, phase):
    """A ``Sine`` source named ``name`` (vectors of equal size); returns its value port."""
    sine = builder.AddNamedSystem(name, Sine(amplitude, frequency, phase, len(amplitude)))
    return sine.get_output_port(0)


def add_activation(builder, *angle_inputs):
    """The human's chain from sources: a sine torque demand and a constant co-contraction ->
    ``excitation`` -> ``dynamics``, whose neural activation it returns, on joint angles: a sine
    low-passed by ``angle_lag`` (an ActivationDynamics), also connected to ``angle_inputs``."""
    excite = builder.AddNamedSystem("excitation", MuscleExcitation(MUSCLES))
    dyn = builder.AddNamedSystem("dynamics", ActivationDynamics(4))
    builder.Connect(add_sine(builder, "demand", [3.0, 2.0], [20.0, 30.0], [0.3, 2.0]),
                    excite.GetInputPort("torque_demand"))
    cocontraction = builder.AddNamedSystem("cocontraction", ConstantVectorSource([0.2]))
    builder.Connect(cocontraction.get_output_port(), excite.GetInputPort("cocontraction"))
    lag = builder.AddNamedSystem("angle_lag", ActivationDynamics(2))
    builder.Connect(add_sine(builder, "angle", [0.6, 0.6], [10.0, 15.0], [0.1, 0.8]),
                    lag.get_input_port())
    for port in (excite.GetInputPort("joint_angle"), *angle_inputs):
        builder.Connect(lag.get_output_port(), port)
    builder.Connect(excite.get_output_port(), dyn.get_input_port())
    LogVectorOutput(excite.get_output_port(), builder, 1e-3)
    LogVectorOutput(dyn.get_output_port(), builder, 1e-3)
    return dyn.get_output_port()


def test_true_stiffness_compiles():
    """The truth observer fuses downstream of the activation and angle dynamics."""
    builder = DiagramBuilder()
    truth = builder.AddNamedSystem("truth", TrueJointStiffness(MUSCLES))
    builder.Connect(add_activation(builder, truth.GetInputPort("joint_angle")),
                    truth.GetInputPort("activation"))
    LogVectorOutput(truth.get_output_port(), builder, 1e-3)
    assert_compiles_to_the_same_logs(builder, ("truth", "dynamics", "angle_lag"))


def test_excitation_and_activation_dynamics_compile():
    """Sources -> MuscleExcitation -> ActivationDynamics: both fused (the excitation between
    the dynamics of the angles and of the activations), logs equal to the modular diagram's."""
    builder = DiagramBuilder()
    add_activation(builder)
    assert_compiles_to_the_same_logs(builder, ("excitation", "dynamics", "angle_lag"))


def test_a_muscle_without_an_active_range_is_finite_and_takes_only_the_cocontraction():
    """At 4 rad of elbow flexion (past the joint's range: a run whose arm has run away, as a
    frozen elbow sensor made one in a study) the biceps' fibres are so far off eq (4)'s curve
    that no activation changes its force: its excitation is the co-contraction drive alone,
    finite, where it was a division by zero."""
    from exo_drake.human.muscle import MuscleSetParams, hill_constants, hill_kernel
    from exo_drake.human.muscle_control import excitations
    muscles = MuscleSetParams()
    q = np.array([0.0, 4.0])
    c = hill_constants(muscles)
    active = hill_kernel(np.ones(4), q, *c)[0] - hill_kernel(np.zeros(4), q, *c)[0]
    biceps = list(muscles.names).index("BILH")
    assert active[biceps] == 0.0 and np.all(np.delete(active, biceps) > 100.0)
    for demand in ([0.0, 0.0], [2.0, 3.0], [-2.0, -3.0]):
        u = excitations(np.array(demand), 0.3, q, muscles, -1.5)
        assert np.all(np.isfinite(u)) and np.all((u >= 0.0) & (u <= 1.0))
        a_biceps = (np.exp(-1.5 * u[biceps]) - 1.0) / (np.exp(-1.5) - 1.0)   # eq (1)
        assert a_biceps == pytest.approx(0.3, rel=1e-12)
