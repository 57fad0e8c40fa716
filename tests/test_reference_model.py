import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from exo_drake.control.reference_model import (
    ReferenceImpedanceModel,
    ReferenceModelParams,
    factorise,
)


def test_factorisation_satisfies_lambda_plus_gamma_and_product():
    c, k, m = np.array([6.0, 9.0]), np.array([8.0, 12.0]), np.array([0.47, 0.5])
    lam, gam = factorise(c, k, m)
    np.testing.assert_allclose(lam + gam, c / m)
    np.testing.assert_allclose(lam * gam, k / m)
    assert np.all(lam >= gam)
    small, big = factorise(c, k, m, "smaller")
    np.testing.assert_allclose(small, gam)
    # Underdamped: the discriminant is floored, Lambda = Gamma = C_m / 2.
    lam_u, gam_u = factorise(np.array([1.0]), np.array([10.0]), np.array([0.5]))
    np.testing.assert_allclose([lam_u[0], gam_u[0]], [1.0, 1.0])


def eval_model(params, q, v, desired, k, c, tau, eta_l):
    params = dataclasses.replace(params, period_s=0.0)   # continuous form: derivatives
    sys = ReferenceImpedanceModel(params)
    ctx = sys.CreateDefaultContext()
    for name, val in [("joint_angle", q), ("velocity_estimate", v), ("desired_state", desired),
                      ("stiffness", k), ("viscosity", c), ("joint_torque", tau)]:
        sys.GetInputPort(name).FixValue(ctx, val)
    ctx.SetContinuousState(eta_l)
    out = {name: sys.GetOutputPort(name).Eval(ctx) for name in
           ("qr_dot", "qr_ddot", "z1", "z2_estimate", "lambda")}
    out["eta_l_dot"] = sys.EvalTimeDerivatives(ctx).CopyToVector()
    return out


ARGS = dict(q=np.array([0.2, -0.1]), v=np.array([0.3, 0.5]),
            desired=np.array([0.1, 0.0, 0.4, 0.2, -0.1, 0.05]), k=np.array([8.0, 12.0]),
            c=np.array([6.0, 9.0]), tau=np.array([1.5, -0.5]), eta_l=np.array([0.02, -0.01]))


@pytest.mark.parametrize("form", ["printed", "interaction", "tracking"])
def test_eqs_27_28_hand_computed(form):
    p = ReferenceModelParams(eta_form=form, virtual_torque_sign=1.0)
    out = eval_model(p, **ARGS)
    m = np.array([0.47, 0.5])
    lam, gam = factorise(ARGS["c"], ARGS["k"], m)
    qd, qd_dot, qd_ddot = ARGS["desired"][:2], ARGS["desired"][2:4], ARGS["desired"][4:]
    f_r = ARGS["tau"]
    eta = {"printed": f_r + m * qd_ddot + ARGS["c"] * qd_dot + ARGS["k"] * qd,
           "interaction": f_r, "tracking": 0 * f_r}[form]
    eta_l_dot = eta / m - gam * ARGS["eta_l"]
    e, e_dot = ARGS["q"] - qd, ARGS["v"] - qd_dot
    np.testing.assert_allclose(out["eta_l_dot"], eta_l_dot)
    np.testing.assert_allclose(out["qr_dot"], qd_dot - lam * e - ARGS["eta_l"])
    np.testing.assert_allclose(out["qr_ddot"], qd_ddot - lam * e_dot - eta_l_dot)
    np.testing.assert_allclose(out["z1"], e)
    np.testing.assert_allclose(out["z2_estimate"], ARGS["v"] - out["qr_dot"])
    # r = e' + Lambda e + eta_l (28) equals z2 (33).
    np.testing.assert_allclose(out["z2_estimate"], e_dot + lam * e + ARGS["eta_l"])


def test_bad_parameters():
    with pytest.raises(ValueError, match="M_r"):
        ReferenceModelParams(M_r=[[0.47, 0.0], [0.0, -0.5]])
    with pytest.raises(ValueError, match="M_r"):
        ReferenceModelParams(M_r=[[0.47, 0.1], [0.1, 0.5]])
    with pytest.raises(ValueError, match="M_r"):
        ReferenceModelParams(M_r=[[float("nan"), 0.0], [0.0, 0.5]])
    with pytest.raises(ValueError, match="eta_form"):
        ReferenceModelParams(eta_form="other")


def test_scalar_conversion(scalar_conversion):
    inputs = [ARGS["q"], ARGS["v"], ARGS["desired"], ARGS["k"], ARGS["c"], ARGS["tau"]]
    sys = ReferenceImpedanceModel(ReferenceModelParams(eta_form="interaction"))
    values, grads = scalar_conversion(sys, inputs)
    # d z1 / d q = I
    np.testing.assert_allclose(grads[int(sys.GetOutputPort("z1").get_index())][:, :2], np.eye(2))


def test_sampled_eta_l_is_the_exact_zoh_step_of_eq27():
    p = ReferenceModelParams(eta_form="interaction", virtual_torque_sign=1.0, period_s=0.01)
    sys = ReferenceImpedanceModel(p)
    ctx = sys.CreateDefaultContext()
    for name, val in [("joint_angle", ARGS["q"]), ("velocity_estimate", ARGS["v"]),
                      ("desired_state", ARGS["desired"]), ("stiffness", ARGS["k"]),
                      ("viscosity", ARGS["c"]), ("joint_torque", ARGS["tau"])]:
        sys.GetInputPort(name).FixValue(ctx, val)
    ctx.SetDiscreteState(ARGS["eta_l"])
    nxt = sys.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    m = np.array([0.47, 0.5])
    _, gam = factorise(ARGS["c"], ARGS["k"], m)
    for j in range(2):   # augmented [eta_l; u] with u held: exact via the matrix exponential
        A = np.array([[-gam[j], 1.0], [0.0, 0.0]])
        x = expm(A * 0.01) @ [ARGS["eta_l"][j], ARGS["tau"][j] / m[j]]
        assert nxt[j] == pytest.approx(x[0], rel=1e-12)
