"""Lower-limb controllers of Zhang et al. 2022: torque feedback, position-based impedance, fuzzy
variable impedance (FVI) and RBF-tuned FVI (RBF-FVI), all discrete at 1 kHz.

Every controller reads the measured joint state [theta, theta'], the desired (human) gait
[theta_d, theta_d', theta_d''] and the interaction torque tau_int = K_imp (theta_h - theta) from
the joint torque sensors (eqs (6)-(8)), and computes the motor torque with its own model of the
leg (M_hat, C_hat, G_hat: ``model``, deliberately not the plant's).

1. Torque feedback (Table II: Kp = 1.5, Ki = 0, Kd = 3), reading: PID on the measured interaction
   torque with desired value 0 (the exoskeleton follows the human), on top of the model's inverse
   dynamics along the desired gait:
      tau = ID_hat(theta_d, theta_d', theta_d'') + Kp tau_int + Ki int(tau_int) + Kd d(tau_int)/dt
   so Kp is dimensionless (N m per N m), Ki in 1/s, Kd in s; d/dt is a backward difference.
2. Position-based impedance (eqs (9)-(12), M = 2, B = 0.5, K = 100): the interaction torque drives
   the impedance M theta_ref'' + B theta_ref' + K theta_ref = -tau_int, which corrects the desired
   position theta~_d = theta_d - theta_ref (10); the inner position loop (11)-(12) is
      tau = ID_hat(theta~_d, theta~_d', theta~_d'') + Kp e + Ki int(e) + Kd e',
      e = theta~_d - theta.
   Table II gives no inner-loop gains for the impedance family: they are set from the controller's
   own model by one rule for all three (impedance, FVI, RBF-FVI): Kp0 = M_hat_jj w^2,
   Kd0 = 2 M_hat_jj w (critically damped), w = 2 pi x 1.5 Hz (the gait's fifth harmonic at a 3.5 s
   cycle), M_hat at the standing posture; Ki0 = 0.
3. FVI: the impedance controller with M, B, K = M0 + Delta M, B0 + Delta B, K0 + Delta K (Table II:
   B0 = 0.2, M0 = 2, K0 = 100, |Delta B| < 0.5, |Delta M| < 5, |Delta K| < 150) and a fuzzy PID
   inner loop: Kp = Kp0 (1 + 0.5 u_p), Kd = Kd0 (1 + 0.5 u_d), Ki = 0.5 Kp0 u_i (1/s), with u the
   fuzzy outputs (``exo_drake.control.fuzzy``) on (e, e') per joint. Positivity floors (documented
   saturation): M >= 0.2 kg m^2, B >= 0.02, K >= 5 N m/rad.
4. RBF-FVI: FVI plus, per joint, the RBF network of Section 3.3.2 (2 inputs, 5 nodes with centres
   [-2 -1 0 1 2] on both inputs, width 0.5) with three outputs [Delta K_rbf, Delta B_rbf, f_hat]:
   f_hat is added to the torque (the model-uncertainty compensation), Delta K_rbf and Delta B_rbf to
   the fuzzy adjustments (then clipped to Table II's ranges). Inputs: [e_j in degrees, tau_int,j
   in N m] (the units in which the paper reports them; typical values fall within the centres).
   Training, eqs (20)-(22) with eta = 0.8, alpha = 0.5 on centres, widths and weights. The cost
   (19) as printed, 1/2 (y - y_m)^2 = 1/2 f^2, does not depend on the network; the cost trained on
   is the filtered tracking error to the human's gait,
   s = (theta_d' - theta') + lam (theta_d - theta), lam = Kp0/Kd0, predicted to first order from
   the network's outputs:
      E = 1/2 (s + g . (y - y_now))^2
   with the static sensitivities g = -lam Kp / (Kp + K_imp) [theta_ref/K, theta_ref'/K, 1/Kp] of
   s to Delta K, Delta B and f_hat (derived from the impedance's statics and the inner loop's
   stiffness). Its gradient at y = y_now is s g dy/dparams (``rbf_gradients``); widths are floored
   at 0.05. Weights start at 0 (RBF-FVI starts as FVI).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from exo_drake.control.fuzzy import KD_RULES, KI_RULES, KP_RULES, FuzzyInference
from exo_drake.params import check_choice, check_positive, check_range
from exo_drake.control.rbf import gaussian
from exo_drake.robot.plants import TwoLinkParams, inverse_dynamics, lower_limb_params, mass_matrix

CONTROLLERS = ("torque_feedback", "impedance", "fvi", "rbf_fvi")
K_IMP = 17.0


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
    # 2. impedance
    imp_M: float = 2.0
    imp_B: float = 0.5
    imp_K: float = 100.0
    inner_bandwidth_hz: float = 1.5
    # 3. FVI
    fvi_M0: float = 2.0
    fvi_B0: float = 0.2
    fvi_K0: float = 100.0
    dM_max: float = 5.0
    dB_max: float = 0.5
    dK_max: float = 150.0
    e_range: tuple[float, float] = (-1.5, 1.5)
    ec_range: tuple[float, float] = (-0.5, 0.5)
    # 4. RBF
    rbf_centres: list[float] = dataclasses.field(default_factory=lambda: [-2.0, -1.0, 0.0, 1.0,
                                                                          2.0])
    rbf_width: float = 0.5
    learning_rate: float = 0.8
    momentum: float = 0.5

    def __post_init__(self):
        check_choice("kind", self.kind, set(CONTROLLERS))
        check_positive("period_s", self.period_s)
        check_positive("k_imp", self.k_imp)
        for f in ("tf_kp", "tf_ki", "tf_kd"):
            check_range(f, getattr(self, f), 0.0)
        for f in ("imp_M", "imp_B", "imp_K", "inner_bandwidth_hz", "fvi_M0", "fvi_B0", "fvi_K0",
                  "dM_max", "dB_max", "dK_max", "rbf_width", "learning_rate"):
            check_positive(f, getattr(self, f))
        check_range("momentum", self.momentum, 0.0, 1.0, high_open=True)
        for f in ("e_range", "ec_range"):
            lo, hi = getattr(self, f)
            if not lo < hi:
                raise ValueError(f"{f}={getattr(self, f)!r} must be (low, high)")


def inner_gains(model: TwoLinkParams, bandwidth_hz: float):
    """(Kp0, Kd0) per joint: critically damped at ``bandwidth_hz`` on the model's inertia."""
    w = 2.0 * np.pi * bandwidth_hz
    m = np.diag(mass_matrix(model, np.zeros(2)))
    return m * w * w, 2.0 * m * w


class RbfNetwork:
    """Per-joint RBF networks of Section 3.3.2: parameters packed as [c (5x2), b (5), w (5x3)]."""

    n_nodes = 5
    n_out = 3

    def __init__(self, p: LegControllerParams):
        self.p = p
        if len(p.rbf_centres) != self.n_nodes:
            raise ValueError(f"rbf_centres={p.rbf_centres!r} must list {self.n_nodes} centres")

    @property
    def size(self) -> int:
        return self.n_nodes * (2 + 1 + self.n_out)

    def initial(self) -> np.ndarray:
        c = np.repeat(np.asarray(self.p.rbf_centres, float)[:, None], 2, axis=1)
        b = np.full(self.n_nodes, self.p.rbf_width)
        return np.concatenate([c.ravel(), b, np.zeros(self.n_nodes * self.n_out)])

    def unpack(self, theta):
        n = self.n_nodes
        return (theta[:2 * n].reshape(n, 2), theta[2 * n:3 * n],
                theta[3 * n:].reshape(n, self.n_out))

    def hidden(self, theta, x):
        """Eq (16) with this network's own (trained) centres and widths."""
        c, b, _ = self.unpack(theta)
        return gaussian(x, c, b)

    def output(self, theta, x):
        """Eqs (13)-(18): y_m = w^T d(x) (3 outputs)."""
        d, _ = self.hidden(theta, x)
        return self.unpack(theta)[2].T @ d


def rbf_gradients(net: RbfNetwork, theta, x, s: float, g) -> np.ndarray:
    """Gradient of E = 1/2 (s + g.(y(theta) - y(theta_now)))^2 at theta_now (packed like theta)."""
    c, b, w = net.unpack(theta)
    d, diff = net.hidden(theta, x)
    dE_dy = s * np.asarray(g)                                   # (3,)
    dE_dd = w @ dE_dy                                           # (5,)
    grad_w = np.outer(d, dE_dy)
    grad_c = (dE_dd * d / (b * b))[:, None] * diff
    grad_b = dE_dd * d * np.sum(diff * diff, axis=1) / (b ** 3)
    return np.concatenate([grad_c.ravel(), grad_b, grad_w.ravel()])


class LegControlLaw:
    """The four controllers' laws: ``step(x, q, v, desired, tau_int) -> (tau, x_next)``."""

    def __init__(self, p: LegControllerParams, model: TwoLinkParams):
        self.p, self.model = p, model
        self.kp0, self.kd0 = inner_gains(model, p.inner_bandwidth_hz)
        self.lam = self.kp0 / self.kd0
        self.fuzzy = FuzzyInference([KP_RULES, KI_RULES, KD_RULES, KP_RULES, KD_RULES, KI_RULES],
                                    p.e_range, p.ec_range)
        self.net = RbfNetwork(p)
        # state: [int (2), tau_int_prev (2), theta_ref (2), theta_ref' (2),
        #         rbf params now (2 x size), rbf params before (2 x size)]
        self.n_rbf = 2 * self.net.size if p.kind == "rbf_fvi" else 0
        self.size = 8 + 2 * self.n_rbf

    def initial_state(self) -> np.ndarray:
        x = np.zeros(self.size)
        if self.n_rbf:
            one = np.concatenate([self.net.initial()] * 2)
            x[8:8 + self.n_rbf] = one
            x[8 + self.n_rbf:] = one
        return x

    def step(self, x, q, v, desired, tau_int):
        p, T = self.p, self.p.period_s
        qd, qd_dot, qd_ddot = desired[:2], desired[2:4], desired[4:6]
        integral, tau_prev = x[:2], x[2:4]
        x_next = np.array(x, copy=True)
        if p.kind == "torque_feedback":
            tau = (inverse_dynamics(self.model, qd, qd_dot, qd_ddot) + p.tf_kp * tau_int
                   + p.tf_ki * integral + p.tf_kd * (tau_int - tau_prev) / T)
            x_next[:2] = integral + T * tau_int
            x_next[2:4] = tau_int
            return tau, x_next
        return self._impedance_step(x, x_next, q, v, qd, qd_dot, qd_ddot, tau_int)

    def _impedance_step(self, x, x_next, q, v, qd, qd_dot, qd_ddot, tau_int):
        p, T = self.p, self.p.period_s
        theta_ref, theta_ref_dot = x[4:6], x[6:8]
        kp, ki, kd = self.kp0, 0.0 * self.kp0, self.kd0
        if p.kind == "impedance":
            M, B, K = p.imp_M, p.imp_B, p.imp_K
            f_hat = 0.0
        else:
            e_prev = qd - theta_ref - q
            ec_prev = qd_dot - theta_ref_dot - v
            u = self.fuzzy(e_prev, ec_prev)                     # (2 joints, 6 tables)
            kp = self.kp0 * (1.0 + 0.5 * u[:, 0])
            ki = 0.5 * self.kp0 * np.clip(u[:, 1], 0.0, 1.0)
            kd = self.kd0 * (1.0 + 0.5 * u[:, 2])
            dK, dB, dM = p.dK_max * u[:, 3], p.dB_max * u[:, 4], p.dM_max * u[:, 5]
            f_hat = np.zeros(2)
            if p.kind == "rbf_fvi":
                dK, dB, f_hat = self._rbf(x, x_next, q, v, qd, qd_dot, tau_int, theta_ref,
                                          theta_ref_dot, kp, dK, dB)
            M = np.maximum(p.fvi_M0 + dM, 0.2)
            B = np.maximum(p.fvi_B0 + dB, 0.02)
            K = np.maximum(p.fvi_K0 + dK, 5.0)
        theta_ref_ddot = (-tau_int - B * theta_ref_dot - K * theta_ref) / M      # (9)
        qt, qt_dot = qd - theta_ref, qd_dot - theta_ref_dot                     # (10)
        qt_ddot = qd_ddot - theta_ref_ddot
        e, e_dot = qt - q, qt_dot - v
        integral = x[:2]
        tau = (inverse_dynamics(self.model, qt, qt_dot, qt_ddot)               # (11)
               + kp * e + ki * integral + kd * e_dot + f_hat)                  # (12)
        x_next[:2] = integral + T * e
        x_next[6:8] = theta_ref_dot + T * theta_ref_ddot
        x_next[4:6] = theta_ref + T * x_next[6:8]
        return tau, x_next

    def _rbf(self, x, x_next, q, v, qd, qd_dot, tau_int, theta_ref, theta_ref_dot, kp, dK, dB):
        p, net, n = self.p, self.net, self.net.size
        now = x[8:8 + self.n_rbf].reshape(2, n)
        before = x[8 + self.n_rbf:].reshape(2, n)
        K_now = np.maximum(p.fvi_K0 + dK, 5.0)
        outputs = np.zeros((2, 3))
        new = np.empty_like(now)
        for j in range(2):  # two joints: two small independent networks
            xin = np.array([np.rad2deg(qd[j] - q[j]), tau_int[j]])
            outputs[j] = net.output(now[j], xin)
            s = (qd_dot[j] - v[j]) + self.lam[j] * (qd[j] - q[j])
            g = -self.lam[j] * kp[j] / (kp[j] + p.k_imp) * np.array(
                [theta_ref[j] / K_now[j], theta_ref_dot[j] / K_now[j], 1.0 / kp[j]])
            grad = rbf_gradients(net, now[j], xin, s, g)
            new[j] = now[j] - p.learning_rate * grad + p.momentum * (now[j] - before[j])  # (20-22)
            new[j][2 * net.n_nodes:3 * net.n_nodes] = np.maximum(
                new[j][2 * net.n_nodes:3 * net.n_nodes], 0.05)
        x_next[8:8 + self.n_rbf] = new.ravel()
        x_next[8 + self.n_rbf:] = now.ravel()
        dK = np.clip(dK + outputs[:, 0], -p.dK_max, p.dK_max)
        dB = np.clip(dB + outputs[:, 1], -p.dB_max, p.dB_max)
        return dK, dB, outputs[:, 2]


@TemplateSystem.define("LegController_")
def LegController_(T):
    class Impl(LeafSystem_[T]):
        """One of Zhang et al.'s four controllers (``params.kind``), discrete at ``period_s``.

        Inputs: ``joint_state`` (4: theta rad, theta' rad/s), ``desired_state`` (6: theta_d,
        theta_d', theta_d''), ``interaction_torque`` (2, N m). Output ``torque_command`` (2, N m),
        held between samples. Torque feedback and impedance are smooth and convert to AutoDiff
        and symbolic form; FVI and RBF-FVI contain the fuzzy min/max and run in double only.
        """

        def _construct(self, params: LegControllerParams = LegControllerParams(),
                       model: TwoLinkParams | None = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.params = params
            self.model = model if model is not None else lower_limb_params()
            self.law = LegControlLaw(params, self.model)
            self._x = self.DeclareVectorInputPort("joint_state", 4)
            self._d = self.DeclareVectorInputPort("desired_state", 6)
            self._f = self.DeclareVectorInputPort("interaction_torque", 2)
            self._state = self.DeclareDiscreteState(
                np.concatenate([np.zeros(2), self.law.initial_state()]))
            self.DeclarePeriodicDiscreteUpdateEvent(params.period_s, 0.0, self._update)
            self.DeclareVectorOutputPort(
                "torque_command", 2, lambda c, o: o.SetFromVector(
                    c.get_discrete_state(self._state).CopyToVector()[:2]),
                prerequisites_of_calc={self.discrete_state_ticket(self._state)})

        def _construct_copy(self, other, converter=None):
            if other.params.kind in ("fvi", "rbf_fvi"):
                raise ValueError(f"the {other.params.kind} controller's fuzzy inference runs in "
                                 f"double only; linearise the torque_feedback or impedance loops")
            Impl._construct(self, other.params, other.model, converter=converter)

        def _update(self, context, discrete_state):
            s = context.get_discrete_state(self._state).CopyToVector()
            xs = self._x.Eval(context)
            tau, law_next = self.law.step(s[2:], xs[:2], xs[2:], self._d.Eval(context),
                                          self._f.Eval(context))
            discrete_state.set_value(self._state, np.concatenate([tau, law_next]))

    return Impl


LegController = LegController_[None]
