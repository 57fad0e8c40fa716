"""RBF neural-network adaptive controller with output feedback, Li et al. 2017 eqs (45)-(47).

  (45) tau = -z1 - K2 z2_hat + W_tau^T S_tau(Z_tau_hat) + W^T S(Z_hat) + robust term
  (46) W'     = -Gamma     (S(Z_hat) z2_hat^T + theta W)
  (47) W_tau' = -Gamma_tau (S_tau(Z_tau_hat) z2_hat^T + theta_tau W_tau)

with Z_hat = [x1, x2_hat, q_r', q_r''] (2^8 = 256 nodes on the corners of [-0.5, 0.5]^8) and
Z_tau_hat = [tau, x1, x2_hat] (2^6 = 64 nodes), Gaussian nodes of width ``rbf_width``.
Section V: Gamma = Gamma_tau = 0.001, theta = 0.2, theta_tau = 0.1, K2 = diag(2.514, 2.54),
f_bar = 2.0, W(0) = W_tau(0) = 0. Only the observer's velocity estimate x2_hat is used.

Discrete at the control rate (1 kHz, Section III-A): at each sample the block reads its inputs,
computes tau (held until the next sample, output ``torque_command``) and takes one explicit Euler
step of (46)-(47). Z_tau contains tau itself; the sample uses the previous sample's tau (the only
causal reading).

Robust term (``robust_form``): printed as "+ f_bar", a constant push of 2 N m in one direction on
every joint, which the proof bounds by z2^T(f_bar - f_dis) <= ... but which does not oppose the
disturbance. Default ``"signed"``: -f_bar tanh(z2_hat / delta), the boundary-layer version of the
-f_bar sgn(z2) that makes z2^T(robust - f_dis) <= 0 outside the layer. ``"printed"`` keeps +f_bar.
The boundary layer delta is not in the paper: with delta = 0.05 the robust term's slope
f_bar/delta = 40 N m s/rad makes Section V's rest point locally unstable (spectral radius 1.0093 of
the 1 kHz loop, a 14 Hz oscillation that the tanh bounds; ``exo_drake.studies.stability``),
delta = 0.1 gives 1.0014, delta = 0.2 gives 0.9984: the default is 0.2, the smallest of these
that is locally stable. The paper does not give the RBF width either; the default 1.0 puts the
nodes' overlap at the origin at exp(-1) for Z_hat.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from exo_drake.block import (
    STATE,
    Block,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.params import check_choice, check_positive, check_range
from exo_drake.control.rbf import GaussianBasis, basis_kernel, corner_centres
from exo_drake.kernels import as_array, kernel
from exo_drake.scalar import result_array, vecmat


@dataclasses.dataclass(frozen=True)
class AdaptiveControllerParams:
    """Section V's controller parameters (n = 2 joints)."""

    K2: list[float] = dataclasses.field(default_factory=lambda: [2.514, 2.54])
    gamma: list[float] = dataclasses.field(default_factory=lambda: [0.001, 0.001])
    gamma_tau: list[float] = dataclasses.field(default_factory=lambda: [0.001, 0.001])
    theta: list[float] = dataclasses.field(default_factory=lambda: [0.2, 0.2])
    theta_tau: list[float] = dataclasses.field(default_factory=lambda: [0.1, 0.1])
    f_bar: list[float] = dataclasses.field(default_factory=lambda: [2.0, 2.0])
    robust_form: str = "signed"
    boundary_layer: float = 0.2
    rbf_width: float = 1.0
    centre_value: float = 0.5
    period_s: float = 1e-3
    use_nn: bool = True
    use_deadzone_compensation: bool = True
    learning: bool = True
    """False freezes the weights at their current values (linearisation with frozen weights)."""

    def __post_init__(self):
        per_joint = ("K2", "gamma", "gamma_tau", "theta", "theta_tau", "f_bar")
        sizes = {name: int(np.size(getattr(self, name))) for name in per_joint}
        if len(set(sizes.values())) != 1:
            raise ValueError(f"{', '.join(per_joint)} must have one entry per joint each; "
                             f"their lengths differ: {sizes}")
        check_range("K2", self.K2, 0.0, low_open=True)
        check_positive("gamma", self.gamma)
        check_positive("gamma_tau", self.gamma_tau)
        check_range("theta", self.theta, 0.0)
        check_range("theta_tau", self.theta_tau, 0.0)
        check_range("f_bar", self.f_bar, 0.0)
        check_choice("robust_form", self.robust_form, {"printed", "signed", "none"})
        check_positive("boundary_layer", self.boundary_layer)
        check_positive("rbf_width", self.rbf_width)
        check_positive("centre_value", self.centre_value)
        check_positive("period_s", self.period_s)

    @property
    def n(self) -> int:
        return len(self.K2)


ROBUST_FORMS = ("printed", "signed", "none")


def robust_term(z2_hat, p: AdaptiveControllerParams):
    """The robust term of eq (45) in the reading ``p.robust_form`` (module docstring)."""
    return robust_kernel(as_array(z2_hat), np.asarray(p.f_bar, dtype=float),
                         ROBUST_FORMS.index(p.robust_form), float(p.boundary_layer))


@kernel
def robust_kernel(z2_hat, f_bar, form, boundary):
    """``form``: 0 printed (+f_bar), 1 signed (-f_bar tanh(z2 / boundary)), 2 none."""
    if form == 0:
        return f_bar + 0.0 * z2_hat
    if form == 1:
        return -f_bar * np.tanh(z2_hat / boundary)
    return 0.0 * z2_hat


def law_constants(p: AdaptiveControllerParams, basis: GaussianBasis,
                  basis_tau: GaussianBasis) -> tuple:
    """``control_law_kernel``'s ``law``: (feedback, layer, layer_tau, period, learning) with
    feedback = (K2, f_bar, robust, boundary): eq (45)'s gain and robust term
    (``robust_kernel``'s f_bar, form index in ``ROBUST_FORMS`` and boundary layer, rad/s);
    layer = (basis, gamma, theta, use_nn) for W (eq (46)) and layer_tau = (basis_tau,
    gamma_tau, theta_tau, use_dz) for W_tau (eq (47)), each basis ``basis_kernel``'s
    (centres, c_sq, scale, corner) (``GaussianBasis.kernel_arguments``) and the bool whether
    the layer is used; period T (s) of the Euler step; learning: False freezes the weights."""
    f = lambda v: np.asarray(v, dtype=float)  # noqa: E731
    feedback = (f(p.K2), f(p.f_bar), ROBUST_FORMS.index(p.robust_form),
                float(p.boundary_layer))
    layer = (basis.kernel_arguments, f(p.gamma), f(p.theta), bool(p.use_nn))
    layer_tau = (basis_tau.kernel_arguments, f(p.gamma_tau), f(p.theta_tau),
                 bool(p.use_deadzone_compensation))
    return feedback, layer, layer_tau, float(p.period_s), bool(p.learning)


@kernel
def weight_step_kernel(W, s, z2_hat, period, gamma, theta):
    """The Euler step of eq (46) or (47), W - T Gamma (S z2_hat^T + theta W) (nodes x n), as a
    loop: compiled, the broadcast whole-array form cost about 4 us for the two layers."""
    out = result_array(W.shape, W, s)
    for j in range(W.shape[0]):
        for i in range(W.shape[1]):
            out[j, i] = W[j, i] - period * gamma[i] * (s[j] * z2_hat[i] + theta[i] * W[j, i])
    return out


@kernel
def law_torque(x1, x2_hat, qr_dot, qr_ddot, z1, tau_prev, W, W_tau, feedback, layer, layer_tau):
    """Eq (45) on arrays: (tau, z2_hat, S (empty without the network), S_tau (empty without the
    dead-zone compensation)), the torque joint by joint (compiled, whole-array operations would
    allocate their results). ``feedback``, ``layer``, ``layer_tau``: ``law_constants``' (only
    the layers' bases and switches are read here)."""
    K2, f_bar, robust, boundary = feedback
    basis, _, _, use_nn = layer
    basis_tau, _, _, use_dz = layer_tau
    n = x1.shape[0]
    z2_hat = result_array(n, x2_hat, qr_dot)
    tau = result_array(n, x2_hat, qr_dot, z1)
    for i in range(n):
        z2_hat[i] = x2_hat[i] - qr_dot[i]
        tau[i] = -z1[i] - K2[i] * z2_hat[i] + robust_kernel(z2_hat[i], f_bar[i], robust,
                                                             boundary)
    s, s_tau = result_array(0, x1, x2_hat), result_array(0, tau_prev, x1, x2_hat)
    if use_nn:
        s = basis_kernel(np.concatenate((x1, x2_hat, qr_dot, qr_ddot)), *basis)
        tau = tau + vecmat(s, W)
    if use_dz:
        s_tau = basis_kernel(np.concatenate((tau_prev, x1, x2_hat)), *basis_tau)
        tau = tau + vecmat(s_tau, W_tau)
    return tau, z2_hat, s, s_tau


@kernel
def control_law_kernel(x1, x2_hat, qr_dot, qr_ddot, z1, tau_prev, W, W_tau, law):
    """Eq (45) (``law_torque``) and the Euler step of (46)-(47) on arrays; ``law``:
    ``law_constants``' tuple."""
    feedback, layer, layer_tau, period, learning = law
    _, gamma, theta, use_nn = layer
    _, gamma_tau, theta_tau, use_dz = layer_tau
    tau, z2_hat, s, s_tau = law_torque(x1, x2_hat, qr_dot, qr_ddot, z1, tau_prev, W, W_tau,
                                       feedback, layer, layer_tau)
    W_next, W_tau_next = W, W_tau
    if use_nn and learning:
        W_next = weight_step_kernel(W, s, z2_hat, period, gamma, theta)
    if use_dz and learning:
        W_tau_next = weight_step_kernel(W_tau, s_tau, z2_hat, period, gamma_tau, theta_tau)
    return tau, W_next, W_tau_next


def controller_bases(p: AdaptiveControllerParams) -> tuple[GaussianBasis, GaussianBasis]:
    """The Gaussian bases S (on Z_hat, 4n inputs) and S_tau (on Z_tau_hat, 3n inputs)."""
    return (GaussianBasis(corner_centres(4 * p.n, p.centre_value), p.rbf_width),
            GaussianBasis(corner_centres(3 * p.n, p.centre_value), p.rbf_width))


@kernel
def weights_of_state(x, n, nodes, nodes_tau):
    """(W (nodes x n), W_tau (nodes_tau x n)) from the controller's state [tau (n), W, W_tau]
    with W and W_tau stacked column-major (views of ``x`` for float arrays)."""
    W = np.ascontiguousarray(x[n:n + nodes * n]).reshape((n, nodes)).T
    W_tau = np.ascontiguousarray(x[n + nodes * n:n + (nodes + nodes_tau) * n]).reshape(
        (n, nodes_tau)).T
    return W, W_tau


@kernel
def controller_state_kernel(tau, W, W_tau):
    """The controller's state [tau, W, W_tau] (W, W_tau column-major): the inverse of
    ``weights_of_state``, as a loop into one result."""
    n, nodes, nodes_tau = tau.shape[0], W.shape[0], W_tau.shape[0]
    out = result_array(n + (nodes + nodes_tau) * n, tau, W, W_tau)
    for i in range(n):
        out[i] = tau[i]
        for j in range(nodes):
            out[n + i * nodes + j] = W[j, i]
        for j in range(nodes_tau):
            out[n + nodes * n + i * nodes_tau + j] = W_tau[j, i]
    return out


@kernel
def weight_norms(W, W_tau):
    """[||W||_F, ||W_tau||_F] (any scalar type)."""
    # + tiny: the derivative of sqrt at 0 is infinite; the norm is a diagnostic only
    return np.array([np.sqrt(np.sum(W * W) + 1e-300), np.sqrt(np.sum(W_tau * W_tau) + 1e-300)])


def control_law(x1, x2_hat, qr_dot, qr_ddot, z1, tau_prev, W, W_tau, basis, basis_tau,
                p: AdaptiveControllerParams):
    """Eq (45) and the Euler step of (46)-(47); returns (tau, W_next, W_tau_next)."""
    signals = [as_array(v) for v in (x1, x2_hat, qr_dot, qr_ddot, z1, tau_prev)]
    return control_law_kernel(*signals, as_array(W), as_array(W_tau),
                              law_constants(p, basis, basis_tau))


@kernel
def weight_step_into(out, x, offset, nodes, s, z2_hat, period, gamma, theta, learning):
    """``weight_step_kernel`` on weights stacked column-major in ``x`` from ``offset`` (nodes x
    n, n = len(z2_hat)), written into ``out`` at the same place (copied when not ``learning``):
    the controller's next state without the intermediate matrices."""
    n = z2_hat.shape[0]
    if learning:
        for i in range(n):
            for j in range(nodes):
                k = offset + i * nodes + j
                out[k] = x[k] - period * gamma[i] * (s[j] * z2_hat[i] + theta[i] * x[k])
    else:
        for k in range(offset, offset + nodes * n):
            out[k] = x[k]


@kernel
def controller_update_kernel(x1, x2_hat, qr_dot, qr_ddot, z1, x, law):
    """The controller block's discrete update: eq (45) and the Euler step of (46)-(47) on its
    state x = [tau, W, W_tau] (``weights_of_state``); ``law``: ``law_constants``' tuple. The
    torque by ``law_torque``, the weights stepped straight into the next state (a loop: the
    intermediate matrices and their copy into the state cost about as much as the step)."""
    feedback, layer, layer_tau, period, learning = law
    basis, gamma, theta, use_nn = layer
    basis_tau, gamma_tau, theta_tau, use_dz = layer_tau
    n, nodes, nodes_tau = x1.shape[0], basis[0].shape[0], basis_tau[0].shape[0]
    W, W_tau = weights_of_state(x, n, nodes, nodes_tau)
    tau, z2_hat, s, s_tau = law_torque(x1, x2_hat, qr_dot, qr_ddot, z1, x[:n], W, W_tau,
                                       feedback, layer, layer_tau)
    out = result_array(x.shape[0], tau, x)
    for i in range(n):
        out[i] = tau[i]
    weight_step_into(out, x, n, nodes, s, z2_hat, period, gamma, theta, use_nn and learning)
    weight_step_into(out, x, n + nodes * n, nodes_tau, s_tau, z2_hat, period, gamma_tau,
                     theta_tau, use_dz and learning)
    return out


@kernel
def controller_norms_kernel(x, n, nodes, nodes_tau):
    """``weight_norms`` of the controller's state x = [tau, W, W_tau]."""
    W, W_tau = weights_of_state(x, n, nodes, nodes_tau)
    return weight_norms(W, W_tau)


class ControllerViews:
    """What ``AdaptiveNeuralController`` shows besides its ports: its bases and its state."""

    @functools.cached_property
    def basis(self) -> GaussianBasis:
        return controller_bases(self.params)[0]

    @functools.cached_property
    def basis_tau(self) -> GaussianBasis:
        return controller_bases(self.params)[1]

    def unpack(self, x):
        """(tau, W, W_tau) from the discrete state vector."""
        n = self.params.n
        return (x[:n], *weights_of_state(as_array(x), n, self.basis.size, self.basis_tau.size))


@block_system("AdaptiveNeuralController_", views=ControllerViews)
def AdaptiveNeuralController_(params: AdaptiveControllerParams = AdaptiveControllerParams()
                              ) -> Block:
    """Li et al. 2017 eqs (45)-(47), discrete at ``period_s``; see the module docstring.

    Inputs (n each): ``joint_angle`` x1, ``velocity_estimate`` x2_hat, ``qr_dot``,
    ``qr_ddot``, ``z1``. Output ``torque_command`` tau (n, N m), held between samples.
    Discrete state: [tau (n), W (N x n, column-major), W_tau (N_tau x n)], zero at the start.
    Output ``weight_norms``: [||W||_F, ||W_tau||_F].
    """
    n = params.n
    basis, basis_tau = controller_bases(params)
    names = ("joint_angle", "velocity_estimate", "qr_dot", "qr_ddot", "z1")
    size = n + (basis.size + basis_tau.size) * n
    update = KernelCall(controller_update_kernel, (*names, STATE),
                        (law_constants(params, basis, basis_tau),))
    norms = KernelCall(controller_norms_kernel, (STATE,), (n, basis.size, basis_tau.size))
    return Block(inputs=tuple(InputPort(name, n) for name in names),
                 state=DiscreteState(np.zeros(size), params.period_s, update),
                 outputs=(OutputPort("torque_command", n, slice_of=(STATE, 0, n)),
                          OutputPort("weight_norms", 2, call=norms)))


AdaptiveNeuralController = AdaptiveNeuralController_[None]


@dataclasses.dataclass(frozen=True)
class Theorem1Report:
    """Theorem 1's sufficient conditions: each with whether it holds and its margin."""

    conditions: dict
    satisfied: bool
    kappa: float
    """Decay rate of (56) (negative when a condition fails)."""


def check_theorem1(Lambda, K2, theta, theta_tau, gamma, gamma_tau, max_inertia) -> Theorem1Report:
    """Evaluates Theorem 1's conditions (after eq (56)) and kappa.

    Conditions: Lambda - I/2 > 0, K2 - (7/2) I > 0, theta_i > 0, theta_tau,j > 0, Gamma > 0,
    Gamma_tau > 0. ``Lambda`` and ``K2`` are diagonals or matrices; ``max_inertia`` is
    lambda_max(M) over the workspace. kappa = min(2 l_min(Lambda - I/2),
    2 l_min(K2 - 7/2 I) / l_max(M), min theta / (2 l_max(Gamma^-1)), min theta_tau / (2 ...)).
    """
    def mat(x):
        x = np.asarray(x, dtype=float)
        return np.diag(x) if x.ndim == 1 else x

    L, K = mat(Lambda), mat(K2)
    eye = np.eye(L.shape[0])
    l_margin = float(np.min(np.linalg.eigvalsh(0.5 * (L + L.T) - 0.5 * eye)))
    k_margin = float(np.min(np.linalg.eigvalsh(0.5 * (K + K.T) - 3.5 * eye)))
    theta, theta_tau = np.asarray(theta, float), np.asarray(theta_tau, float)
    gamma, gamma_tau = np.asarray(gamma, float), np.asarray(gamma_tau, float)
    conditions = {
        "Lambda - I/2 > 0": {"holds": l_margin > 0, "margin": l_margin},
        "K2 - 7/2 I > 0": {"holds": k_margin > 0, "margin": k_margin},
        "theta > 0": {"holds": bool(np.all(theta > 0)), "margin": float(theta.min())},
        "theta_tau > 0": {"holds": bool(np.all(theta_tau > 0)), "margin": float(theta_tau.min())},
        "Gamma > 0": {"holds": bool(np.all(gamma > 0)), "margin": float(gamma.min())},
        "Gamma_tau > 0": {"holds": bool(np.all(gamma_tau > 0)), "margin": float(gamma_tau.min())},
    }
    kappa = min(2 * l_margin, 2 * k_margin / max_inertia,
                float(np.min(theta * gamma)) / 2, float(np.min(theta_tau * gamma_tau)) / 2)
    for c in conditions.values():
        c["holds"] = bool(c["holds"])
    return Theorem1Report(conditions, all(c["holds"] for c in conditions.values()), kappa)
