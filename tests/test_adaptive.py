import numpy as np
import pytest

from exo_drake.control.adaptive import (
    AdaptiveControllerParams,
    AdaptiveNeuralController,
    check_theorem1,
    control_law,
    robust_term,
)

INPUTS = [np.array([0.1, -0.2]), np.array([0.3, 0.1]), np.array([0.25, 0.05]),
          np.array([-0.1, 0.2]), np.array([0.05, -0.02])]


def test_construct_without_arguments_has_section_v_sizes():
    ctrl = AdaptiveNeuralController()
    assert ctrl.basis.size == 256 and ctrl.basis.dim == 8
    assert ctrl.basis_tau.size == 64 and ctrl.basis_tau.dim == 6
    ctx = ctrl.CreateDefaultContext()
    assert ctx.get_discrete_state_vector().size() == 2 + 512 + 128


def test_one_step_matches_eqs_45_to_47():
    p = AdaptiveControllerParams()
    ctrl = AdaptiveNeuralController(p)
    ctx = ctrl.CreateDefaultContext()
    for port, u in zip(["joint_angle", "velocity_estimate", "qr_dot", "qr_ddot", "z1"], INPUTS):
        ctrl.GetInputPort(port).FixValue(ctx, u)
    rng = np.random.default_rng(0)
    W0, Wt0, tau_prev = rng.normal(size=(256, 2)), rng.normal(size=(64, 2)), np.array([0.4, -0.7])
    ctx.SetDiscreteState(np.concatenate([tau_prev, W0.reshape(-1, order="F"),
                                         Wt0.reshape(-1, order="F")]))
    x = ctrl.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    tau, W1, Wt1 = ctrl.unpack(x)
    x1, x2, qr_dot, qr_ddot, z1 = INPUTS
    z2 = x2 - qr_dot
    S = np.array([np.exp(-np.sum((np.concatenate([x1, x2, qr_dot, qr_ddot]) - c) ** 2) / 2)
                  for c in ctrl.basis.centres])
    St = np.array([np.exp(-np.sum((np.concatenate([tau_prev, x1, x2]) - c) ** 2) / 2)
                   for c in ctrl.basis_tau.centres])
    expected_tau = (-z1 - np.array([2.514, 2.54]) * z2 + Wt0.T @ St + W0.T @ S
                    - 2.0 * np.tanh(z2 / 0.2))
    np.testing.assert_allclose(tau, expected_tau, rtol=1e-12)
    np.testing.assert_allclose(W1, W0 - 1e-3 * 0.001 * (np.outer(S, z2) + 0.2 * W0), rtol=1e-12)
    np.testing.assert_allclose(Wt1, Wt0 - 1e-3 * 0.001 * (np.outer(St, z2) + 0.1 * Wt0),
                               rtol=1e-12)


def test_robust_forms():
    z2 = np.array([0.3, -0.3])
    np.testing.assert_allclose(robust_term(z2, AdaptiveControllerParams(robust_form="printed")),
                               [2.0, 2.0])
    signed = robust_term(z2, AdaptiveControllerParams())
    assert signed[0] < 0 < signed[1]   # opposes the error


def test_switches_remove_terms():
    p = AdaptiveControllerParams(use_nn=False, use_deadzone_compensation=False,
                                 robust_form="none")
    W, Wt = np.ones((256, 2)), np.ones((64, 2))
    from exo_drake.control.rbf import GaussianBasis, corner_centres
    tau, W1, _ = control_law(*INPUTS, np.zeros(2), W, Wt, GaussianBasis(corner_centres(8), 1.0),
                             GaussianBasis(corner_centres(6), 1.0), p)
    np.testing.assert_allclose(tau, -INPUTS[4] - np.array([2.514, 2.54]) * (INPUTS[1] - INPUTS[2]))
    assert W1 is W


def test_theorem1_for_paper_gains():
    report = check_theorem1(Lambda=[11.6, 12.0], K2=[2.514, 2.54], theta=[0.2, 0.2],
                            theta_tau=[0.1, 0.1], gamma=[1e-3, 1e-3], gamma_tau=[1e-3, 1e-3],
                            max_inertia=0.8)
    assert report.conditions["Lambda - I/2 > 0"]["holds"]
    # The paper's K2 = diag(2.514, 2.54) violates K2 - 7/2 I > 0 by 0.986.
    assert not report.conditions["K2 - 7/2 I > 0"]["holds"]
    assert report.conditions["K2 - 7/2 I > 0"]["margin"] == pytest.approx(2.514 - 3.5)
    assert not report.satisfied and report.kappa < 0
    ok = check_theorem1([11.6, 12.0], [5.0, 5.0], [0.2, 0.2], [0.1, 0.1], [1e-3] * 2, [1e-3] * 2,
                        0.8)
    assert ok.satisfied and ok.kappa == pytest.approx(min(2 * 11.1, 2 * 1.5 / 0.8, 1e-4, 5e-5))


@pytest.mark.parametrize("kw, name", [({"K2": [0.0, 2.5]}, "K2"), ({"gamma": [0.0, 1.0]}, "gamma"),
                                      ({"theta": [0.2]}, "theta"),
                                      ({"robust_form": "x"}, "robust_form"),
                                      ({"rbf_width": -1.0}, "rbf_width")])
def test_bad_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        AdaptiveControllerParams(**kw)


def test_scalar_conversion():
    ctrl = AdaptiveNeuralController()
    ad = ctrl.ToAutoDiffXd()
    sym = ctrl.ToSymbolic()
    assert ad.num_input_ports() == 5 and sym.num_output_ports() == 2
    from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
    ctx = ad.CreateDefaultContext()
    flat = InitializeAutoDiff(np.concatenate(INPUTS)).reshape(-1)
    for i in range(5):
        ad.get_input_port(i).FixValue(ctx, flat[2 * i:2 * i + 2])
    x = ad.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    grad = ExtractGradient(x[:2])
    # With zero weights tau = -z1 - K2 (x2 - qr_dot) - f tanh(...): d tau / d z1 = -I.
    np.testing.assert_allclose(grad[:, 8:10], -np.eye(2))
