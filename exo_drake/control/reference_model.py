"""Reference impedance model and matching error, Li et al. 2017 eqs (23)-(29), Section IV-A.

  (23) M_r q'' + C_r q' + K_r q = -F_r             impedance with a virtual torque F_r
  (24) M_r e'' + C_r e' + K_r e = -eta,  e = q - q_d
  (26) C_m = M_r^-1 C_r, K_m = M_r^-1 K_r, K_eta = M_r^-1
       Lambda + Gamma = C_m,  Gamma Lambda + Lambda' = K_m
  (27) eta_l' + Gamma eta_l = K_eta eta
  (28) r = e' + Lambda e + eta_l
       q_r' = q_d' - Lambda e - eta_l,  q_r'' = q_d'' - Lambda e' - eta_l',  z1 = e

C_r, K_r are the human's C_l, K_l (inputs ``viscosity``, ``stiffness``) and F_r is derived from the
human's net joint torque (input ``joint_torque``), as Section II-C and V prescribe. The controller
never measures velocity, so e' = x2_hat - q_d' uses the observer's estimate.

Readings (each one option of ``ReferenceModelParams``):

- ``lambda_root``: Lambda and Gamma are the two roots of s^2 - C_m s + K_m = 0 per joint; the
  paper does not say which is Lambda. Default ``"larger"``: z1' = -Lambda z1 + ... then converges
  fastest and Theorem 1's Lambda > I/2 holds with the widest margin. ``"smaller"`` is the other
  assignment. Roots are real when C_m^2 >= 4 K_m (nu >= 2 sqrt(M_r) in eq (12)); otherwise the
  discriminant is floored at 0 (Lambda = Gamma = C_m / 2, a documented saturation). Lambda' is
  neglected (quasi-static factorisation) although K_l varies with co-contraction.
- ``eta_form``: as printed, eta = F_r + M_r q_d'' + C_r q_d' + K_r q_d (``"printed"``), which makes
  the reference (24) equivalent to (23): the robot then settles on the impedance's own
  equilibrium -K_r^-1 F_r, not on q_d. ``"interaction"`` uses eta = F_r: the robot tracks q_d and
  yields to the human's torque through the impedance (e -> -K_r^-1 F_r). ``"tracking"`` (default)
  uses eta = 0: the robot tracks q_d and the human's transferred stiffness and viscosity shape the
  error dynamics (24). Measured on Section V's loop (10 s, last 5 s RMS error shoulder/elbow):
  tracking 0.081/0.008 rad; interaction 0.114/0.186 rad, because the muscles' net torque (the
  biceps' larger moment arm) keeps pushing the reference away from q_d by design.
- ``virtual_torque_sign``: F_r = sign * tau_joint. Printed: +1 (F_r = tau_joint with eq (23)'s
  minus sign, which moves the robot *against* the human's torque). Default -1: the human's net
  torque drives the reference in its own direction.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.block import (
    STATE,
    Block,
    ContinuousState,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.params import check_choice, check_positive_definite, check_range, check_shape
from exo_drake.kernels import as_array, kernel
from exo_drake.scalar import positive_part, result_array


@dataclasses.dataclass(frozen=True)
class ReferenceModelParams:
    """Section V: M_r = diag(0.47, 0.50); C_r, K_r, F_r from the human (inputs)."""

    M_r: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[0.47, 0.0], [0.0, 0.50]])
    period_s: float = 1e-3
    """Sample period of eta_l (the controller's rate); 0 integrates (27) in continuous time."""
    lambda_root: str = "larger"
    eta_form: str = "tracking"
    virtual_torque_sign: float = -1.0

    def __post_init__(self):
        check_shape("M_r", self.M_r, (2, 2))
        m = check_positive_definite("M_r", self.M_r)
        if not np.allclose(m, np.diag(np.diag(m))):
            raise ValueError(f"M_r={self.M_r!r} must be diagonal: Lambda and Gamma are "
                             f"factorised joint by joint")
        check_choice("lambda_root", self.lambda_root, {"larger", "smaller"})
        check_choice("eta_form", self.eta_form, {"printed", "interaction", "tracking"})
        check_choice("virtual_torque_sign", self.virtual_torque_sign, {-1.0, 1.0})
        check_range("period_s", self.period_s, 0.0)

    @property
    def mass_diagonal(self) -> np.ndarray:
        return np.diag(np.asarray(self.M_r, dtype=float))


ETA_FORMS = ("printed", "interaction", "tracking")


def factorise(damping, stiffness, mass, root: str = "larger"):
    """(Lambda, Gamma) per joint with Lambda + Gamma = C/M and Gamma Lambda = K/M (any scalar)."""
    return factorise_kernel(as_array(damping), as_array(stiffness), as_array(mass),
                            root == "larger")


@kernel
def factorise_kernel(damping, stiffness, mass, larger):
    """``factorise`` on arrays or single scalars; ``larger``: Lambda takes the larger root."""
    c_m = damping / mass
    k_m = stiffness / mass
    disc = np.sqrt(positive_part(c_m * c_m - 4.0 * k_m))
    big, small = 0.5 * (c_m + disc), 0.5 * (c_m - disc)
    if larger:
        return big, small
    return small, big


def matching_constants(p: ReferenceModelParams) -> tuple:
    """``matching_kernel``'s arguments after the signals and eta_l."""
    return (p.mass_diagonal, float(p.virtual_torque_sign), ETA_FORMS.index(p.eta_form),
            p.lambda_root == "larger")


@kernel
def matching_kernel(q, v, d, k, c, f, eta_l, m, sign, eta_form, larger):
    """Eqs (23)-(29) in one pass: [q_r', q_r'', z1, z2_hat, Lambda, eta_l', Gamma]
    (``eta_form`` indexes ``ETA_FORMS``). A loop over the joints: compiled, each whole-array
    operation would allocate its result, at every controller sample."""
    n = q.shape[0]
    out = result_array(7 * n, q, v, d, k, c, f, eta_l)
    for i in range(n):
        qd, qd_dot, qd_ddot = d[i], d[n + i], d[2 * n + i]
        f_r = sign * f[i]
        lam, gam = factorise_kernel(c[i], k[i], m[i], larger)
        if eta_form == 0:
            eta = f_r + m[i] * qd_ddot + c[i] * qd_dot + k[i] * qd
        elif eta_form == 1:
            eta = f_r
        else:
            eta = 0.0 * f_r
        eta_l_dot = eta / m[i] - gam * eta_l[i]                             # (27)
        e, e_dot = q[i] - qd, v[i] - qd_dot
        qr_dot = qd_dot - lam * e - eta_l[i]
        out[i], out[n + i], out[2 * n + i] = qr_dot, qd_ddot - lam * e_dot - eta_l_dot, e
        out[3 * n + i], out[4 * n + i], out[5 * n + i] = v[i] - qr_dot, lam, eta_l_dot
        out[6 * n + i] = gam
    return out


@kernel
def eta_step_kernel(eta_l, eta_l_dot, gam, period):
    """Exact zero-order-hold step of (27) over ``period``: eta_l' = -Gamma eta_l + u with
    u = eta / M_r = eta_l' + Gamma eta_l held over the step."""
    u = eta_l_dot + gam * eta_l
    decay = np.exp(-gam * period)
    return decay * eta_l + (1.0 - decay) / gam * u


@kernel
def reference_update_kernel(q, v, d, k, c, f, eta_l, matching, period):
    """eta_l one ``period`` later (``eta_step_kernel``) from this sample's matching quantities
    (``matching_kernel`` with the constants ``matching``)."""
    n = q.shape[0]
    quantities = matching_kernel(q, v, d, k, c, f, eta_l, *matching)
    return eta_step_kernel(eta_l, quantities[5 * n:6 * n], quantities[6 * n:7 * n], period)


@kernel
def eta_derivative_kernel(q, v, d, k, c, f, eta_l, matching):
    """eta_l' of eq (27) (``matching_kernel`` with the constants ``matching``)."""
    n = q.shape[0]
    return matching_kernel(q, v, d, k, c, f, eta_l, *matching)[5 * n:6 * n]


OUTPUTS = ("qr_dot", "qr_ddot", "z1", "z2_estimate", "lambda")
"""The named outputs, slices of ``matching_quantities`` in its order."""


@block_system("ReferenceImpedanceModel_", continuous=True)
def ReferenceImpedanceModel_(params: ReferenceModelParams = ReferenceModelParams()) -> Block:
    """Reference impedance model and filtered matching error, Li et al. 2017 eqs (23)-(29).

    Inputs (n each): ``joint_angle`` x1 (rad), ``velocity_estimate`` x2_hat (rad/s),
    ``desired_state`` [q_d, q_d', q_d''] (3n), ``stiffness`` K_l (N m/rad), ``viscosity`` C_l
    (N m s/rad), ``joint_torque`` tau_joint (N m).
    State: eta_l (n), eta_l(0) = 0; sampled at ``period_s`` (default 1 kHz, the controller's
    rate: the model is part of the 1 kHz controller and only the controller reads it) with the
    exact zero-order-hold solution of (27) over a period, or continuous when period_s = 0.
    Outputs: ``matching_quantities`` [q_r', q_r'', z1, z2_hat, Lambda, eta_l', Gamma] (7n), and
    its slices (n each) ``qr_dot`` q_r', ``qr_ddot`` q_r'', ``z1`` = e, ``z2_estimate``
    x2_hat - q_r', ``lambda`` Lambda. Readings: module docstring.
    """
    n = len(params.mass_diagonal)
    names = ("joint_angle", "velocity_estimate", "desired_state", "stiffness", "viscosity",
             "joint_torque")
    reads, matching = (*names, STATE), matching_constants(params)
    if params.period_s > 0:
        state = DiscreteState(np.zeros(n), params.period_s, KernelCall(
            reference_update_kernel, reads, (matching, float(params.period_s))))
    else:
        state = ContinuousState(np.zeros(n), KernelCall(eta_derivative_kernel, reads,
                                                        (matching,)))
    quantities = OutputPort("matching_quantities", 7 * n,
                            call=KernelCall(matching_kernel, reads, matching))
    return Block(inputs=tuple(InputPort(name, 3 * n if name == "desired_state" else n)
                              for name in names),
                 state=state,
                 outputs=(quantities, *(OutputPort(name, n, slice_of=(
                     quantities.name, k * n, (k + 1) * n)) for k, name in enumerate(OUTPUTS))))


ReferenceImpedanceModel = ReferenceImpedanceModel_[None]
