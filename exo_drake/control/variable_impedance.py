"""Lower-limb controllers of Zhang et al. 2022: torque feedback, position-based impedance, fuzzy
variable impedance (FVI) and RBF-tuned FVI (RBF-FVI), all discrete at 1 kHz.

Every controller reads the measured joint state [theta, theta'], the desired gait
[theta_d, theta_d', theta_d''] and the measured interaction torque tau_int (eqs (6)-(8), as the
robot estimates it: ``exo_drake.robot.interaction_sensor``), and computes the motor torque with
its own model of the exoskeleton plus the estimated leg (M_hat, C_hat, G_hat of eq (3):
``model``, deliberately not the plant's).

1. Torque feedback (Table II: Kp = 1.5, Ki = 0, Kd = 3), reading: PID on the measured interaction
   torque with desired value 0 (the exoskeleton follows the human), on top of the model's inverse
   dynamics along the desired gait:
      tau = ID_hat(theta_d, theta_d', theta_d'') + g (Kp tau_int + Ki int(tau_int) + D_k)
   so Kp is dimensionless (N m per N m), Ki in 1/s, Kd in s. ``tf_gain_scale`` g (1: Table II) is
   this controller's free gain for the even-handed tuning. The derivative D_k, reading: the paper
   built its controllers in Simulink, whose PID Controller block filters the derivative action,
   Kd N s / (s + N) (filter coefficient N, the block's documented default 100 rad/s:
   ``tf_filter_N``); its discrete form here is the block's "Backward Euler" filter method
   (1/s -> T z/(z - 1)), Kd N (z - 1) / ((1 + N T) z - 1), i.e.
      D_k = a D_(k-1) + b Kd (tau_int_k - tau_int_(k-1)),  a = 1/(1 + N T),  b = N/(1 + N T),
   one filter state D per joint in the law's state. Why Backward Euler: its pole a lies in (0, 1)
   for every N T (Forward Euler's 1 - N T is unstable past N T = 2, Trapezoidal's rings towards
   -1 as N T grows), it passes the current sample with no extra delay, and as N -> inf it becomes
   the raw difference (a = 0, b = 1/T). That raw backward difference Kd (tau_int_k -
   tau_int_(k-1)) / T stays as a variant, ``tf_derivative="raw"``. Measured: on the
   sensor-minus-model estimate both forms diverge within 2 ms at Table II's gains (the loop
   through the model error, ``exo_drake.robot.interaction_sensor``); on a strap load cell the
   filtered form finishes the run (max error 10.2 / 2.9 deg) where the raw one stops at 4 ms.
   The first sample differences against itself (no derivative kick: the filter starts as if
   tau_int had been constant).
2. Position-based impedance (eqs (9)-(12), M = 2, B = 0.5, K = 100): the interaction torque drives
   the impedance M theta_ref'' + B theta_ref' + K theta_ref = -tau_int, which corrects the desired
   position theta~_d = theta_d - theta_ref (10); the inner position loop (11)-(12) is
      tau = ID_hat(theta~_d, theta~_d', theta~_d'') + Kp e + Ki int(e) + Kd e',
      e = theta~_d - theta.
   Table II gives no inner-loop gains for the impedance family: one rule from the controller's own
   model sets them for all three (impedance, FVI, RBF-FVI): Kp0 = M_hat_jj w^2,
   Kd0 = 2 M_hat_jj w (critically damped), w = 2 pi ``inner_bandwidth_hz``, M_hat at the standing
   posture; Ki0 = 0. The bandwidth is the family's free gain for the even-handed tuning.
3. FVI: the impedance controller with M, B, K = M0 + Delta M, B0 + Delta B, K0 + Delta K (Table II:
   B0 = 0.2, M0 = 2, K0 = 100, |Delta B| < 0.5, |Delta M| < 5, |Delta K| < 150) and a fuzzy PID
   inner loop: Kp = Kp0 (1 + 0.5 u_p), Kd = Kd0 (1 + 0.5 u_d), Ki = 0.5 Kp0 u_i (1/s), with u the
   fuzzy outputs (``exo_drake.control.fuzzy``) per joint. Scaling into the universes (Table II:
   e in (-1.5, 1.5), ec in (-0.5, 0.5)), one rule for both inputs: the error e_ref
   (``fuzzy_error_ref_deg``, default 2 deg) maps to the universe's edge, and its rate to
   e_ref x w (the same w as the inner loop): k_e = 1.5 / e_ref, k_ec = 0.5 / (e_ref w).
   Positivity floors (documented saturation): M >= 0.2 kg m^2, B >= 0.02, K >= 5 N m/rad.
4. RBF-FVI: FVI plus, per joint, the RBF networks of Section 3.3.2. Units are shared with the
   fuzzy layer: inputs are normalised by e_ref, e_ref w and tau_ref = K_imp e_ref, outputs are in
   the units of Table II's ranges (Delta K = dK_max y_K, Delta B = dB_max y_B, f = tau_ref y_f).
   - stiffness network, eq (13): inputs (position error, force error) -> [y_K, y_f];
   - damping network, eq (14): inputs (velocity error, force error) -> [y_B].
   Each has 5 nodes with centres [-2 -1 0 1 2] and width 0.5 (Section 4.1); node j's scalar input
   is x_j = w_1j Delta tau + w_2j Delta theta (eqs (13)-(14); read without the garbled double sum),
   with input weights w_ij = 0.5 (fixed: eqs (20)-(22) train centres, widths and output weights
   only). y_f, the model-uncertainty compensation of eqs (17) and (26), is added to the torque;
   y_K and y_B are added to the fuzzy adjustments (then clipped to Table II's ranges).
   Training, eqs (20)-(22), with Section 4.1's simulation constants by default (adaptive rate
   eta = 30, momentum alpha = 0.8; Section 3.3.2 prints eta = 0.8, alpha = 0.5, available as
   ``learning_rate`` / ``momentum``). The cost (19) as printed, 1/2 (y - y_m)^2 = 1/2 f^2, does
   not depend on the network; the cost trained on is the filtered tracking error
   s = (theta_d' - theta') + lam (theta_d - theta), lam = Kp0/Kd0, predicted to first order from
   the networks' outputs: E = 1/2 (s + g . (y - y_now))^2, with the static sensitivities
   g = -lam Kp / (Kp + K_imp) [dK_max theta_ref/K, dB_max theta_ref'/K, tau_ref/Kp] of s to y_K,
   y_B and y_f (from the impedance's statics and the inner loop's stiffness against the straps).
   Its gradient at y = y_now is s g dy/dparams (the networks: ``exo_drake.control.rbf``).
   Documented saturation: the parameters stay in a box (centres within twice the outermost
   initial centre, widths in [0.05, 5], output weights within +-1, i.e. one range unit per
   node), so the descent stays bounded when the loop it learns from is open: without it, a
   stopped exoskeleton's networks kept learning at eta = 30 and diverged (measured: a limp leg,
   a range stop at 2.8 s, state > 1e6 at 3.3 s). Output weights start at 0 (RBF-FVI starts as
   FVI). Measured consequence of Section 4.1's eta = 30, alpha = 0.8: the parameters'
   heavy-ball (momentum) dynamics oscillate at ~25 Hz, chattering the knee torque (0.81 N m RMS
   above 5 Hz against FVI's 0.07; momentum 0: 0.09, Section 3.3.2's constants: 0.08); kept, as
   the paper's constants.

Every controller records its impedance and PID gains and compensation torque at each sample
(output ``gains``: K, B, M, Kp, Ki, Kd, f per joint), so a run reports how far they moved.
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
from exo_drake.control.fuzzy import KD_RULES, KI_RULES, KP_RULES, FuzzyInference, fuzzy_kernel
from exo_drake.control.rbf import RbfNetwork, rbf_layer_kernel
from exo_drake.kernels import double_only, kernel
from exo_drake.params import check_choice, check_positive, check_range, check_size
from exo_drake.robot.plants import (
    TwoLinkParams,
    lower_limb_params,
    mass_matrix,
    two_link_coefficients,
    two_link_inverse_dynamics_kernel,
)
from exo_drake.scalar import clip

CONTROLLERS = ("torque_feedback", "impedance", "fvi", "rbf_fvi")
TF_DERIVATIVES = ("filtered", "raw")
K_IMP = 17.0
GAIN_NAMES = ("K", "B", "M", "Kp", "Ki", "Kd", "f")
GAINS_AT = 11
"""Where ``LegControlLaw``'s state records the gains."""
N_FIXED = GAINS_AT + 2 * len(GAIN_NAMES)
"""``LegControlLaw``'s state entries before the RBF parameters."""


@dataclasses.dataclass(frozen=True)
class LegControllerParams:
    """Table II's parameters and the documented readings (module docstring)."""

    kind: str = "rbf_fvi"
    period_s: float = 1e-3
    k_imp: float = K_IMP
    # 1. torque feedback
    tf_kp: float = 1.5
    tf_ki: float = 0.0
    tf_kd: float = 3.0
    tf_gain_scale: float = 1.0
    tf_derivative: str = "filtered"
    """``filtered``: Simulink's PID block's filtered derivative (module docstring, item 1);
    ``raw``: the backward difference at the sample rate."""
    tf_filter_N: float = 100.0
    """The derivative filter coefficient N (rad/s): Simulink's PID Controller block default."""
    # 2. impedance
    imp_M: float = 2.0
    imp_B: float = 0.5
    imp_K: float = 100.0
    inner_bandwidth_hz: float = 3.0
    """From the even-handed tuning (``exo_drake.experiments.lower_limb_tuning``: best of 0.75, 1.5,
    3 Hz on the nominal case for all three impedance-family controllers)."""
    # 3. FVI
    fvi_M0: float = 2.0
    fvi_B0: float = 0.2
    fvi_K0: float = 100.0
    dM_max: float = 5.0
    dB_max: float = 0.5
    dK_max: float = 150.0
    e_range: list[float] = dataclasses.field(default_factory=lambda: [-1.5, 1.5])
    ec_range: list[float] = dataclasses.field(default_factory=lambda: [-0.5, 0.5])
    fuzzy_error_ref_deg: float = 2.0
    # 4. RBF
    rbf_centres: list[float] = dataclasses.field(default_factory=lambda: [-2.0, -1.0, 0.0, 1.0,
                                                                          2.0])
    rbf_width: float = 0.5
    rbf_input_weight: float = 0.5
    learning_rate: float = 30.0
    momentum: float = 0.8

    def __post_init__(self):
        check_choice("kind", self.kind, set(CONTROLLERS))
        check_choice("tf_derivative", self.tf_derivative, set(TF_DERIVATIVES))
        check_positive("period_s", self.period_s)
        check_positive("k_imp", self.k_imp)
        for f in ("tf_kp", "tf_ki", "tf_kd"):
            check_range(f, getattr(self, f), 0.0)
        for f in ("tf_gain_scale", "tf_filter_N", "imp_M", "imp_B", "imp_K",
                  "inner_bandwidth_hz", "fvi_M0", "fvi_B0", "fvi_K0", "dM_max", "dB_max",
                  "dK_max", "fuzzy_error_ref_deg", "rbf_width", "rbf_input_weight",
                  "learning_rate"):
            check_positive(f, getattr(self, f))
        check_range("momentum", self.momentum, 0.0, 1.0, high_open=True)
        for f in ("e_range", "ec_range"):
            value = getattr(self, f)
            check_size(f, value, 2)
            if not value[0] < value[1]:
                raise ValueError(f"{f}={value!r} must be [low, high] with low < high")
        check_size("rbf_centres", self.rbf_centres, RbfNetwork.n_nodes)


def derivative_filter(p: LegControllerParams) -> tuple[float, float]:
    """(a, b) of the torque feedback's derivative D_k = a D_(k-1) + b Kd (tau_int_k -
    tau_int_(k-1)) (module docstring, item 1): Backward Euler's (1/(1 + N T), N/(1 + N T)), or the
    raw difference's (0, 1/T)."""
    if p.tf_derivative == "raw":
        return 0.0, 1.0 / p.period_s
    return 1.0 / (1.0 + p.tf_filter_N * p.period_s), p.tf_filter_N / (1.0 + p.tf_filter_N
                                                                         * p.period_s)


def inner_gains(model: TwoLinkParams, bandwidth_hz: float):
    """(Kp0, Kd0) per joint: critically damped at ``bandwidth_hz`` on the model's inertia."""
    w = 2.0 * np.pi * bandwidth_hz
    m = np.diag(mass_matrix(model, np.zeros(2)))
    return m * w * w, 2.0 * m * w


class LegControlLaw:
    """The four controllers' laws: ``step(x, q, v, desired, tau_int) -> (tau, x_next)``.

    State x: [int (2), tau_int_prev (2), theta_ref (2), theta_ref' (2), started (1: 0 before the
    first sample, whose previous interaction torque is then taken equal to the current one), the
    torque feedback's derivative filter state D (2), gains (7 x 2, last sample's K, B, M, Kp, Ki,
    Kd, f per joint), RBF parameters now, RBF parameters before].
    """

    gains_at = GAINS_AT
    n_fixed = N_FIXED

    def __init__(self, p: LegControllerParams, model: TwoLinkParams):
        self.p, self.model = p, model
        self.kp0, self.kd0 = inner_gains(model, p.inner_bandwidth_hz)
        self.lam = self.kp0 / self.kd0
        w = 2.0 * np.pi * p.inner_bandwidth_hz
        self.e_ref = np.deg2rad(p.fuzzy_error_ref_deg)
        self.ec_ref = self.e_ref * w
        self.tau_ref = p.k_imp * self.e_ref
        self.k_e, self.k_ec = p.e_range[1] / self.e_ref, p.ec_range[1] / self.ec_ref
        self.fuzzy = FuzzyInference([KP_RULES, KI_RULES, KD_RULES, KP_RULES, KD_RULES, KI_RULES],
                                    tuple(p.e_range), tuple(p.ec_range))
        self.net_k, self.net_b = RbfNetwork(p, 2), RbfNetwork(p, 1)
        self.n_net = self.net_k.size + self.net_b.size       # per joint
        self.rbf_low, self.rbf_high = (np.concatenate(v) for v in zip(
            self.net_k.bounds(), self.net_b.bounds()))
        self.n_rbf = 2 * self.n_net if p.kind == "rbf_fvi" else 0
        self.size = self.n_fixed + 2 * self.n_rbf
        self._arguments = self.kernel_arguments

    def initial_state(self) -> np.ndarray:
        x = np.zeros(self.size)
        self._record_gains(x, *self._fixed_gains())
        if self.n_rbf:
            one = np.tile(np.concatenate([self.net_k.initial(), self.net_b.initial()]), 2)
            x[self.n_fixed:self.n_fixed + self.n_rbf] = one
            x[self.n_fixed + self.n_rbf:] = one
        return x

    def _fixed_gains(self):
        p, z = self.p, np.zeros(2)
        if p.kind == "torque_feedback":
            g = p.tf_gain_scale
            return (z, z, z, np.full(2, g * p.tf_kp), np.full(2, g * p.tf_ki),
                    np.full(2, g * p.tf_kd), z)
        if p.kind == "impedance":
            return (np.full(2, p.imp_K), np.full(2, p.imp_B), np.full(2, p.imp_M), self.kp0, z,
                    self.kd0, z)
        return (np.full(2, p.fvi_K0), np.full(2, p.fvi_B0), np.full(2, p.fvi_M0), self.kp0, z,
                self.kd0, z)

    def _record_gains(self, x, *rows):
        """Writes the rows K, B, M, Kp, Ki, Kd, f (each per joint, or one value for both) into
        state ``x``'s gain record, in place."""
        record = x[self.gains_at:self.n_fixed].reshape(len(GAIN_NAMES), 2)    # a view
        for i, row in enumerate(rows):
            record[i] = row

    def gains(self, x) -> np.ndarray:
        """The gains recorded in state ``x``: (7, 2), rows ``GAIN_NAMES``."""
        return np.asarray(x[self.gains_at:self.n_fixed]).reshape(len(GAIN_NAMES), 2)

    @property
    def kernel_arguments(self) -> tuple:
        """``leg_law_kernel``'s arguments after (x, q, v, desired, tau_int): (kind, c, inner,
        model, fuzzy, rbf)."""
        p = self.p
        c = np.array([p.period_s, p.tf_kp, p.tf_ki, p.tf_kd, p.tf_gain_scale, p.imp_M, p.imp_B,
                      p.imp_K, p.fvi_M0, p.fvi_B0, p.fvi_K0, p.dM_max, p.dB_max, p.dK_max,
                      self.k_e, self.k_ec, self.e_ref, self.ec_ref, self.tau_ref, p.k_imp,
                      p.learning_rate, p.momentum, *derivative_filter(p)], float)
        inner = (np.asarray(self.kp0, float), np.asarray(self.kd0, float),
                 np.asarray(self.lam, float))
        rbf = (self.net_k.input_weights, self.rbf_low, self.rbf_high)
        return (CONTROLLERS.index(p.kind), c, inner, np.array(two_link_coefficients(self.model)),
                self.fuzzy.kernel_arguments, rbf)

    def step(self, x, q, v, desired, tau_int):
        """(tau, x_next): one sample of the controller (``leg_law_kernel``)."""
        return leg_law_kernel(x, q, v, desired, tau_int, *self._arguments)


@kernel
def leg_law_kernel(x, q, v, desired, tau_int, kind, c, inner, model, fuzzy, rbf):
    """One sample of controller ``kind`` (the index in ``CONTROLLERS``; module docstring, items
    1-4): (tau, x_next) from ``LegControlLaw``'s state x, the measured q, v, the desired
    [theta_d, theta_d', theta_d''] and tau_int. ``c``: [T, tf_kp, tf_ki, tf_kd, tf_gain_scale,
    imp_M, imp_B, imp_K, M0, B0, K0, dM_max, dB_max, dK_max, k_e, k_ec, e_ref, ec_ref, tau_ref,
    k_imp, learning rate, momentum, a, b (``derivative_filter``)]; ``inner``: (Kp0, Kd0,
    lam = Kp0 / Kd0) per joint (``inner_gains``); ``model``: ``two_link_coefficients`` of the
    controller's model; ``fuzzy``: ``fuzzy_kernel``'s arguments after e and ec
    (``FuzzyInference.kernel_arguments``); ``rbf``: the RBF layer's (input weights, low, high
    bounds of the packed parameters) (``LegControlLaw.kernel_arguments``). Any scalar type for
    torque feedback and impedance; FVI and RBF-FVI in double only."""
    kp0, kd0, lam = inner
    input_weights, rbf_low, rbf_high = rbf
    T = c[0]
    qd, qd_dot, qd_ddot = desired[:2], desired[2:4], desired[4:6]
    started = x[8]
    integral, tau_prev = x[:2], started * x[2:4] + (1.0 - started) * tau_int
    x_next = x.copy()
    x_next[8] = 1.0
    a11, a12, a22, b, g1, g2 = model[0], model[1], model[2], model[3], model[4], model[5]
    if kind == 0:                                             # 1. torque feedback
        d_filter = c[22] * x[9:11] + c[23] * c[3] * (tau_int - tau_prev)
        tau = (two_link_inverse_dynamics_kernel(qd, qd_dot, qd_ddot, a11, a12, a22, b, g1, g2)
               + c[4] * (c[1] * tau_int + c[2] * integral + d_filter))
        x_next[:2] = integral + T * tau_int
        x_next[2:4] = tau_int
        x_next[9:11] = d_filter
        return tau, x_next
    theta_ref, theta_ref_dot = x[4:6], x[6:8]
    kp, ki, kd = kp0, 0.0 * kp0, kd0
    if kind == 1:                                             # 2. impedance
        M, B, K = c[5] + 0.0 * kp0, c[6] + 0.0 * kp0, c[7] + 0.0 * kp0
        f_hat = 0.0 * kp0
    else:                                                     # 3. FVI
        u = fuzzy_kernel(c[14] * (qd - theta_ref - q), c[15] * (qd_dot - theta_ref_dot - v),
                         *fuzzy)                                      # (2 joints, 6 tables)
        kp = kp0 * (1.0 + 0.5 * u[:, 0])
        ki = 0.5 * kp0 * clip(u[:, 1], 0.0, 1.0)
        kd = kd0 * (1.0 + 0.5 * u[:, 2])
        dK, dB, dM = c[13] * u[:, 3], c[12] * u[:, 4], c[11] * u[:, 5]
        f_hat = np.zeros(2)
        if kind == 3:                                         # 4. RBF-FVI
            lo, n = N_FIXED, rbf_low.shape[0]
            now = x[lo:lo + 2 * n].copy().reshape(2, n)
            before = x[lo + 2 * n:].copy().reshape(2, n)
            K_now = np.maximum(c[10] + dK, 5.0)
            common = -lam * kp / (kp + c[19])
            g = np.empty((2, 3))
            g[:, 0] = common * (c[13] * theta_ref / K_now)
            g[:, 1] = common * (c[12] * theta_ref_dot / K_now)
            g[:, 2] = common * (c[18] / kp)
            layer = rbf_layer_kernel(now, before, tau_int / c[18], (qd - q) / c[16],
                                     (qd_dot - v) / c[17], (qd_dot - v) + lam * (qd - q), g,
                                     input_weights, rbf_low, rbf_high, c[20], c[21])
            x_next[lo:lo + 2 * n] = layer[:2 * n]
            x_next[lo + 2 * n:] = x[lo:lo + 2 * n]
            out = layer[2 * n:].copy().reshape(2, 3)
            dK = clip(dK + c[13] * out[:, 0], -c[13], c[13])
            dB = clip(dB + c[12] * out[:, 1], -c[12], c[12])
            f_hat = c[18] * out[:, 2]
        M = np.maximum(c[8] + dM, 0.2)
        B = np.maximum(c[9] + dB, 0.02)
        K = np.maximum(c[10] + dK, 5.0)
    theta_ref_ddot = (-tau_int - B * theta_ref_dot - K * theta_ref) / M      # (9)
    qt, qt_dot = qd - theta_ref, qd_dot - theta_ref_dot                     # (10)
    qt_ddot = qd_ddot - theta_ref_ddot
    e, e_dot = qt - q, qt_dot - v
    tau = (two_link_inverse_dynamics_kernel(qt, qt_dot, qt_ddot, a11, a12, a22, b, g1, g2)
           + kp * e + ki * integral + kd * e_dot + f_hat)                   # (11)-(12)
    x_next[:2] = integral + T * e
    x_next[6:8] = theta_ref_dot + T * theta_ref_ddot
    x_next[4:6] = theta_ref + T * x_next[6:8]
    for i, row in enumerate((K, B, M, kp, ki, kd, f_hat)):    # the gain record, GAIN_NAMES
        x_next[GAINS_AT + 2 * i:GAINS_AT + 2 * i + 2] = row
    return tau, x_next


@kernel
def leg_controller_kernel(joint_state, desired_state, interaction_torque, x, law):
    """``LegController``'s next state [tau (2, N m), ``LegControlLaw``'s state] from its state x
    (the same layout) and the inputs: ``leg_law_kernel`` on the measured joint_state [theta,
    theta'] (rad, rad/s), the desired [theta_d, theta_d', theta_d''] and tau_int (N m), with
    ``law`` = ``LegControlLaw.kernel_arguments``. Any scalar type (the torque feedback and
    impedance controllers)."""
    tau, law_next = leg_law_kernel(x[2:], joint_state[:2], joint_state[2:], desired_state,
                                   interaction_torque, *law)
    return np.concatenate((tau, law_next))


@double_only("the fvi and rbf_fvi controllers' fuzzy inference runs in double only; "
             "linearise the torque_feedback or impedance loops")
@kernel
def fuzzy_leg_controller_kernel(joint_state, desired_state, interaction_torque, x, law):
    """``leg_controller_kernel`` for FVI and RBF-FVI, whose fuzzy min/max and network bounds
    run in double only."""
    return leg_controller_kernel(joint_state, desired_state, interaction_torque, x, law)


class LegControllerViews:
    """What ``LegController`` shows besides its ports: its model and its law."""

    @property
    def model(self) -> TwoLinkParams:
        return _model(self.arguments["model"])

    @functools.cached_property
    def law(self) -> LegControlLaw:
        return LegControlLaw(self.params, self.model)


def _model(model: TwoLinkParams | None) -> TwoLinkParams:
    """The controller's model: the given one, else the nominal leg's."""
    return model if model is not None else lower_limb_params()


@block_system("LegController_", views=LegControllerViews)
def LegController_(params: LegControllerParams = LegControllerParams(),
                   model: TwoLinkParams | None = None) -> Block:
    """One of Zhang et al.'s four controllers (``params.kind``; module docstring), discrete at
    ``period_s``, with its ``model`` of the exoskeleton and the leg (M_hat, C_hat, G_hat of eq
    (3); default ``lower_limb_params()``).

    Inputs: ``joint_state`` (4: theta rad, theta' rad/s), ``desired_state`` (6: theta_d,
    theta_d', theta_d''), ``interaction_torque`` (2, N m). State: [tau (2, N m),
    ``LegControlLaw``'s state]. Outputs ``torque_command`` (2, N m), held between samples, and
    ``gains`` (14: the (7, 2) array of ``GAIN_NAMES`` by joint, row-major), slices of the state.
    Torque feedback and impedance are smooth and convert to AutoDiff and symbolic form; FVI and
    RBF-FVI contain the fuzzy min/max and run in double only (their conversion raises).
    """
    law = LegControlLaw(params, _model(model))
    step = leg_controller_kernel if params.kind in ("torque_feedback", "impedance") else (
        fuzzy_leg_controller_kernel)
    update = KernelCall(step, ("joint_state", "desired_state", "interaction_torque", STATE),
                        (law.kernel_arguments,))
    gains = (STATE, 2 + GAINS_AT, 2 + N_FIXED)
    return Block(inputs=(InputPort("joint_state", 4), InputPort("desired_state", 6),
                         InputPort("interaction_torque", 2)),
                 state=DiscreteState(np.concatenate([np.zeros(2), law.initial_state()]),
                                     params.period_s, update),
                 outputs=(OutputPort("torque_command", 2, slice_of=(STATE, 0, 2)),
                          OutputPort("gains", 2 * len(GAIN_NAMES), slice_of=gains)))


LegController = LegController_[None]
