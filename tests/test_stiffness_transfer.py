import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    LogVectorOutput,
    Sine,
)

from exo_drake.compiler import compile_diagram
from exo_drake.human.stiffness_transfer import (
    EndpointStiffnessEstimator,
    EndpointTruth,
    JointStiffnessFromEndpoint,
    StiffnessModel,
    calibrate,
    fit_stiffness_trend,
    isometric_protocol,
    joint_stiffness_from_endpoint,
    planar_two_link_jacobian,
    synthetic_trials,
)

TRUE = StiffnessModel(alpha=np.array([[30.0, 5.0, 12.0], [8.0, 25.0, -6.0]]),
                      beta=np.array([[20.0, -4.0, 10.0], [6.0, 18.0, 9.0]]),
                      residual=np.array([0.5, -0.3, 0.2]))


def test_protocol_has_72_trials():
    targets = isometric_protocol()
    assert targets.shape == (72, 3)
    assert set(np.abs(targets).max(axis=1)) == {4.0, 8.0, 12.0, 16.0}


def test_calibrate_recovers_known_coefficients():
    a_ago, a_anta, forces = synthetic_trials(TRUE, isometric_protocol(), seed=2)
    report = calibrate(a_ago, a_anta, forces)
    assert report.good, report.problems
    assert report.n_trials == 72
    np.testing.assert_allclose(report.model.alpha, TRUE.alpha, atol=1.5)
    np.testing.assert_allclose(report.model.beta, TRUE.beta, atol=1.5)
    assert np.all(report.r_squared > 0.99)


def test_calibrate_reports_a_bad_fit_as_bad():
    rng = np.random.default_rng(0)
    a_ago, a_anta, _ = synthetic_trials(TRUE, isometric_protocol(), seed=2)
    report = calibrate(a_ago, a_anta, rng.normal(0, 10, size=(72, 3)))
    assert not report.good
    assert any("R^2" in p for p in report.problems)
    # Identical agonist and antagonist drive: the design matrix cannot separate them.
    same = calibrate(a_ago, a_ago, TRUE.forces(a_ago, a_ago))
    assert not same.good and any("condition" in p for p in same.problems)


def test_calibrate_rejects_bad_shapes():
    with pytest.raises(ValueError, match="forces"):
        calibrate(np.ones((10, 2)), np.ones((10, 2)), np.ones((9, 3)))
    with pytest.raises(ValueError, match="trials"):
        calibrate(np.ones((3, 2)), np.ones((3, 2)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="a_ago"):
        calibrate(np.full((10, 2), np.nan), np.ones((10, 2)), np.ones((10, 3)))


def test_fit_stiffness_trend_eq11():
    sti = np.linspace(1, 20, 30)
    alpha, beta, r2 = fit_stiffness_trend(sti, 1.7 * sti + 3.2)
    assert (alpha, beta, r2) == pytest.approx((1.7, 3.2, 1.0))


def run_estimator(u_values, initial=(100.0, 100.0, 100.0)):
    builder = DiagramBuilder()
    src = builder.AddSystem(ConstantVectorSource(np.zeros(4)))
    est = builder.AddSystem(EndpointStiffnessEstimator(TRUE, initial_stiffness=initial,
                                                       period=0.01))
    builder.Connect(src.get_output_port(), est.get_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_context()
    src_ctx = src.GetMyContextFromRoot(ctx)
    out = []
    for k, u in enumerate(u_values):
        src.get_mutable_source_value(src_ctx).SetFromVector(u)
        sim.AdvanceTo(0.01 * k + 0.005)
        out.append(est.get_output_port().Eval(est.GetMyContextFromRoot(ctx)).copy())
    return np.array(out)


def test_estimator_accumulates_increments_eq16_and_is_floored():
    u0 = np.array([0.1, 0.1, 0.1, 0.1])
    u1 = np.array([0.3, 0.2, 0.1, 0.4])   # channels: ago0, anta0, ago1, anta1
    k = run_estimator([u0, u1, u1, u0, np.zeros(4)])
    expected_first = 100.0 + u0[[0, 2]] @ np.abs(TRUE.alpha) + u0[[1, 3]] @ np.abs(TRUE.beta)
    np.testing.assert_allclose(k[0], expected_first)
    d = (u1 - u0)
    np.testing.assert_allclose(k[1] - k[0], d[[0, 2]] @ np.abs(TRUE.alpha)
                               + d[[1, 3]] @ np.abs(TRUE.beta))
    np.testing.assert_allclose(k[2], k[1])          # no change, no increment
    np.testing.assert_allclose(k[3], k[0])          # back to the first amplitudes
    np.testing.assert_allclose(k[4], [100.0] * 3)   # never below the robot's initial stiffness


def test_estimator_scalar_conversion(scalar_conversion):
    """The converted estimator's output (its state) and its update: AutoDiff and symbolic give
    the float numbers, and the update's gradient in u is eq (16)'s gain |alpha|, |beta|."""
    est = EndpointStiffnessEstimator(TRUE, initial_stiffness=(100.0, 100.0, 100.0))
    values, _ = scalar_conversion(est, [np.zeros(4)])
    np.testing.assert_array_equal(values[0], [100.0] * 3)
    u, x = np.array([0.3, 0.2, 0.1, 0.4]), np.array([150.0, 120.0, 110.0, 0.1, 0.1, 0.1, 0.1])
    updates = []
    for system, value in ((est, u), (est.ToAutoDiffXd(), InitializeAutoDiff(u).reshape(-1)),
                          (est.ToSymbolic(), u)):
        ctx = system.CreateDefaultContext()
        system.get_input_port().FixValue(ctx, value)
        ctx.SetDiscreteState(x)
        updates.append(system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector())
    gain = np.vstack([np.abs(TRUE.alpha[0]), np.abs(TRUE.beta[0]), np.abs(TRUE.alpha[1]),
                      np.abs(TRUE.beta[1])])
    np.testing.assert_allclose(updates[0], np.concatenate([x[:3] + (u - x[3:]) @ gain, u]))
    np.testing.assert_allclose([v.value() for v in updates[1]], updates[0], rtol=1e-15)
    np.testing.assert_allclose(ExtractGradient(updates[1][:3]), gain.T, rtol=1e-15)
    np.testing.assert_allclose([v.Evaluate() for v in updates[2]], updates[0], rtol=1e-15)
    with pytest.raises(ValueError, match="model"):
        EndpointStiffnessEstimator()


def test_joint_stiffness_eq18_against_numerical_jacobian():
    q = np.array([0.4, 0.7])
    l1, l2 = 0.3, 0.25

    def p(q):
        return np.array([l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1]), 0.0,
                         -l1 * np.cos(q[0]) - l2 * np.cos(q[0] + q[1])])
    h = 1e-6
    J_num = np.column_stack([(p(q + h * e) - p(q - h * e)) / (2 * h) for e in np.eye(2)])
    J = planar_two_link_jacobian(q, l1, l2)
    np.testing.assert_allclose(J, J_num, atol=1e-8)
    kp = np.array([300.0, 150.0, 200.0])
    kj = joint_stiffness_from_endpoint(kp, J)
    np.testing.assert_allclose(kj, J.T @ np.diag(kp) @ J)
    np.testing.assert_allclose(kj, kj.T)
    assert np.all(np.linalg.eigvalsh(kj) > 0)


def test_calibrate_flags_an_axis_without_variation_and_trend_on_constant_data():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (20, 2))
    forces = np.column_stack([a @ [3.0, 1.0], np.zeros(20)])
    report = calibrate(a, a[:, ::-1], forces, axes=("x", "z"))
    assert not report.good and np.isnan(report.r_squared[1])
    assert "does not vary" in report.problems[0]
    _, _, r2 = fit_stiffness_trend(np.arange(5.0), np.full(5, 3.0))
    assert np.isnan(r2)


def test_joint_stiffness_from_endpoint_eq18_at_a_hand_computed_point():
    sys = JointStiffnessFromEndpoint((0.3, 0.25))
    assert sys.ToAutoDiffXd() is not None and sys.ToSymbolic() is not None
    ctx = sys.CreateDefaultContext()
    q, kp = np.array([0.0, np.pi / 2]), np.array([200.0, 100.0])
    sys.GetInputPort("endpoint_stiffness").FixValue(ctx, kp)
    sys.GetInputPort("joint_angle").FixValue(ctx, q)
    # q = (0, 90 deg): hand at x = 0.25, z = -0.3; J rows x: [0.3, 0], z: [0.25, 0.25]
    J = np.array([[0.3, 0.0], [0.25, 0.25]])
    expected = np.diag(J.T @ np.diag(kp) @ J)
    np.testing.assert_allclose(sys.GetOutputPort("stiffness").Eval(ctx), expected, atol=1e-12)
    np.testing.assert_allclose(sys.GetOutputPort("viscosity").Eval(ctx), 2.0 * np.sqrt(expected))


def test_joint_stiffness_and_endpoint_truth_scalar_conversion(scalar_conversion):
    """Eq (18) and its truth observer under AutoDiff and symbolic; d(K_J)/d(K_P) = J_aj^2."""
    q, kp = np.array([0.4, 1.1]), np.array([300.0, 150.0])
    values, grads = scalar_conversion(JointStiffnessFromEndpoint((0.3, 0.25), (2.0, 1.5)),
                                      [kp, q])
    J = planar_two_link_jacobian(q, 0.3, 0.25)[[0, 2]]
    np.testing.assert_allclose(values[0], np.diag(J.T @ np.diag(kp) @ J), rtol=1e-12)
    np.testing.assert_allclose(values[1], [2.0, 1.5] * np.sqrt(values[0]), rtol=1e-12)
    np.testing.assert_allclose(grads[0][:, :2], (J ** 2).T, rtol=1e-12)
    truth, _ = scalar_conversion(EndpointTruth((0.3, 0.25)), [[1.0, -0.5], [3.0, 7.0], q])
    np.testing.assert_allclose(truth[0], np.concatenate([truth[1], truth[2]]))


def assert_compiles_to_the_same_logs(diagram, loggers, blocks, duration_s=0.05):
    """``compile_diagram(diagram)`` fuses every system named in ``blocks``, and each of the
    ``loggers`` ({name: VectorLogSink}) logs what it logs in ``diagram`` within 1e-12 (a
    compiled logger is found by its original path name)."""
    compiled = compile_diagram(diagram)
    fused = {e.system.rsplit("::", 1)[-1] for e in compiled.report.with_disposition("fused")}
    assert set(blocks) <= fused, str(compiled.report)
    contexts = []
    for d in (diagram, compiled.diagram):
        simulator = Simulator(d)
        simulator.AdvanceTo(duration_s)
        contexts.append(simulator.get_context())
    for name, logger in loggers.items():
        want = logger.FindLog(contexts[0]).data()
        got = compiled.system(logger.GetSystemPathname()).FindLog(contexts[1]).data()
        assert want.shape[1] > 10 and np.ptp(want) > 0, name
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=name)


def test_stiffness_blocks_compile_to_the_same_logs():
    """An envelope (sines) into eq (16) with a planar model; its K_P through eq (18) at joint
    angles of the same signal (a Gain, so every block reads the group only), and the truth
    observer of the result: all fused, the logs unchanged."""
    planar = StiffnessModel(alpha=TRUE.alpha[:, [0, 2]], beta=TRUE.beta[:, [0, 2]],
                            residual=TRUE.residual[[0, 2]])
    builder = DiagramBuilder()
    envelope = builder.AddNamedSystem("envelope", Sine([0.3, 0.2, 0.25, 0.1], [5.0, 7.0, 3.0,
                                                       11.0], [0.0, 1.0, 2.0, 3.0], 4))
    shifted = builder.AddNamedSystem("envelope_offset", ConstantVectorSource(np.full(4, 0.4)))
    total = builder.AddNamedSystem("envelope_total", Adder(2, 4))
    builder.Connect(envelope.get_output_port(0), total.get_input_port(0))
    builder.Connect(shifted.get_output_port(), total.get_input_port(1))
    est = builder.AddNamedSystem("estimator", EndpointStiffnessEstimator(
        planar, initial_stiffness=(100.0, 100.0)))
    builder.Connect(total.get_output_port(), est.get_input_port())
    angle = builder.AddNamedSystem("angle", Gain(2e-3, 2))
    builder.Connect(est.get_output_port(), angle.get_input_port())
    eq18 = builder.AddNamedSystem("eq18", JointStiffnessFromEndpoint((0.3, 0.25)))
    builder.Connect(est.get_output_port(), eq18.GetInputPort("endpoint_stiffness"))
    builder.Connect(angle.get_output_port(), eq18.GetInputPort("joint_angle"))
    truth = builder.AddNamedSystem("truth", EndpointTruth((0.3, 0.25)))
    builder.Connect(eq18.GetOutputPort("viscosity"), truth.GetInputPort("joint_torque"))
    builder.Connect(eq18.GetOutputPort("stiffness"), truth.GetInputPort("joint_stiffness"))
    builder.Connect(angle.get_output_port(), truth.GetInputPort("joint_angle"))
    loggers = {name: LogVectorOutput(port, builder, 1.0 / 1024) for name, port in (
        ("k_p", est.get_output_port()), ("k_j", eq18.GetOutputPort("stiffness")),
        ("c_j", eq18.GetOutputPort("viscosity")),
        ("handle_force", truth.GetOutputPort("handle_force")),
        ("true_k_p", truth.GetOutputPort("endpoint_stiffness")))}
    assert_compiles_to_the_same_logs(builder.Build(), loggers, ("estimator", "eq18", "truth"))


def test_endpoint_truth_inverts_eq18_and_maps_torque_to_handle_force():
    from exo_drake.human.stiffness_transfer import endpoint_stiffness_from_joint
    J = planar_two_link_jacobian([0.4, 1.1], 0.3, 0.25)[[0, 2]]
    k_q = np.array([3.0, 7.0])
    k_p = endpoint_stiffness_from_joint(k_q, J)
    np.testing.assert_allclose(J.T @ k_p @ J, np.diag(k_q), atol=1e-9)   # eq (18) undoes it
    sys = EndpointTruth((0.3, 0.25))
    ctx = sys.CreateDefaultContext()
    f = np.array([2.0, -1.0])
    sys.GetInputPort("joint_torque").FixValue(ctx, J.T @ f)
    sys.GetInputPort("joint_stiffness").FixValue(ctx, k_q)
    sys.GetInputPort("joint_angle").FixValue(ctx, [0.4, 1.1])
    np.testing.assert_allclose(sys.GetOutputPort("handle_force").Eval(ctx), f, atol=1e-12)
    np.testing.assert_allclose(sys.GetOutputPort("endpoint_stiffness").Eval(ctx), np.diag(k_p))
