"""The papers' closed loops written as plain NumPy loops: the baseline a researcher writes by hand.

Same equations and parameters as the diagrams (the same numeric functions: ``activation``,
``hill_muscle``, ``joint_impedance``, ``factorise``, ``control_law``, ``deadzone``,
``LegControlLaw.step``, the closed-form two-link dynamics), a fixed 1 kHz control step, the
continuous parts (limb, high-gain observer, coupling, disturbance) integrated by classical RK4 with
the torque held over each step. Each function returns (sample times, joint angles) at the 1 kHz
samples, for the agreement check against the diagram.

Two kinds: the *naive* loops (``upper_limb_numpy``, ``lower_limb_numpy``) call the library's
equations step by step, as a first script would (those equations are numba kernels now, so these
loops got faster with the library); the *competent* ones (``*_competent``) are written for speed
in plain NumPy and Python scalars, as a performance-minded engineer would (``upper_limb_numpy_
competent`` entirely by hand; ``lower_limb_numpy_competent`` keeps the library's controller step).
"""

from __future__ import annotations

import math

import numpy as np

from exo_drake.robot.actuators import deadzone
from exo_drake.control.adaptive import control_law
from exo_drake.human.gait import gait_trajectory
from exo_drake.human.arm_chain import synthetic_recording
from exo_drake.human.impedance import joint_impedance, pair_matrices
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.human.muscle import FIBER_RANGE, FORCE_LENGTH_Q, hill_muscle
from exo_drake.robot.plants import (
    GRAVITY,
    coriolis_vector,
    gravity_torque,
    lower_limb_params,
    mass_matrix,
)
from exo_drake.control.rbf import GaussianBasis, corner_centres
from exo_drake.control.reference_model import factorise
from exo_drake.human.semg import activation, semg_envelope
from exo_drake.experiments.upper_limb import UpperLimbScenario, eq19_scenario
from exo_drake.control.variable_impedance import LegControlLaw


def _rk4(f, t, x, h):
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def upper_limb_numpy(s: UpperLimbScenario | None = None, substeps: int = 1):
    """Section V's printed loop (eq 19, ``eq19_scenario``) by hand. Returns (t (N,), q (N, 2))."""
    s = s if s is not None else eq19_scenario()
    p = s.plant_params()
    c = s.controller
    T = c.period_s
    n_steps = int(round(s.duration_s / T))
    raw, _, mvc = synthetic_recording(s.human, s.duration_s)
    env = semg_envelope(raw, s.human.fs, mvc, s.human.filters)
    fs = s.human.fs
    ago, anta = pair_matrices(s.human.muscles)
    m_r = s.reference.mass_diagonal
    eps, lam_bar = s.observer.epsilon, np.asarray(s.observer.lambda_bar)
    basis = GaussianBasis(corner_centres(4 * c.n, c.centre_value), c.rbf_width)
    basis_tau = GaussianBasis(corner_centres(3 * c.n, c.centre_value), c.rbf_width)
    W = np.zeros((basis.size, 2))
    W_tau = np.zeros((basis_tau.size, 2))
    tau = np.zeros(2)
    eta_l = np.zeros(2)
    x = np.zeros(8)                       # [q, v, pi1, pi2]
    a_d, w_d = s.desired_amplitude_rad, s.desired_frequency_rad_s
    d_amp, d_w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    times, qs = np.empty(n_steps), np.empty((n_steps, 2))

    def dynamics(t, x, applied):
        q, v, pi1, pi2 = x[:2], x[2:4], x[4:6], x[6:]
        f_dis = d_amp * np.array([np.sin(d_w * t), np.cos(d_w * t)])
        vdot = np.linalg.solve(mass_matrix(p, q), applied - f_dis - coriolis_vector(p, q, v)
                               - gravity_torque(p, q))
        return np.concatenate([v, vdot, pi2 / eps, (-lam_bar * pi2 - pi1 + q) / eps])

    for k in range(n_steps):
        t = k * T
        q, pi2 = x[:2], x[6:]
        times[k], qs[k] = t, q
        x2_hat = pi2 / eps
        u = env[min(int(t * fs + 1e-9), len(env) - 1)]
        mus = hill_muscle(activation(u, s.human.activation.shape_factor), q, s.human.muscles)
        tau_joint, _, K, C = joint_impedance(mus["torque"], ago, anta, s.human.impedance)
        qd = a_d * np.sin(w_d * t) * np.ones(2)
        qd_dot = a_d * w_d * np.cos(w_d * t) * np.ones(2)
        qd_ddot = -a_d * w_d * w_d * np.sin(w_d * t) * np.ones(2)
        lam, gam = factorise(C, K, m_r, s.reference.lambda_root)
        f_r = s.reference.virtual_torque_sign * tau_joint
        eta = {"printed": f_r + m_r * qd_ddot + C * qd_dot + K * qd, "interaction": f_r,
               "tracking": 0.0 * f_r}[s.reference.eta_form]
        eta_l_dot = eta / m_r - gam * eta_l
        e, e_dot = q - qd, x2_hat - qd_dot
        qr_dot = qd_dot - lam * e - eta_l
        qr_ddot = qd_ddot - lam * e_dot - eta_l_dot
        tau, W, W_tau = control_law(q, x2_hat, qr_dot, qr_ddot, e, tau, W, W_tau, basis,
                                    basis_tau, c)
        decay = np.exp(-gam * T)
        eta_l = decay * eta_l + (1.0 - decay) / gam * (eta / m_r)
        applied = deadzone(tau, s.deadzone) if s.use_deadzone else tau
        h = T / substeps
        for j in range(substeps):
            x = _rk4(lambda tt, xx, u=applied: dynamics(tt, xx, u), t + j * h, x, h)
    return times, qs


def lower_limb_numpy(s: LowerLimbScenario, kind: str):
    """Section 4's loop with controller ``kind`` by hand. Returns (t (N,), q (N, 2))."""
    import dataclasses

    plant = lower_limb_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
    model = lower_limb_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    law = LegControlLaw(dataclasses.replace(s.controller, kind=kind, k_imp=s.k_imp), model)
    T = s.controller.period_s
    traj = gait_trajectory(s.speed, s.cycle_s, s.cycles)
    dtraj, ddtraj = traj.derivative(1), traj.derivative(2)
    n_steps = int(round(s.duration_s / T))
    friction = np.asarray(s.friction_Nms)
    amp, w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    lower = np.asarray(s.safety.lower_rad) - s.safety.margin_rad
    upper = np.asarray(s.safety.upper_rad) + s.safety.margin_rad
    x = np.concatenate([traj.value(0.0).ravel(), dtraj.value(0.0).ravel()])
    state = law.initial_state()
    tau = np.zeros(2)
    latched = np.zeros(2, dtype=bool)
    times, qs = np.empty(n_steps), np.empty((n_steps, 2))

    def dynamics(t, x, applied):
        q, v = x[:2], x[2:]
        tau_int = s.k_imp * (traj.value(t).ravel() - q)
        u = applied + tau_int - friction * v + amp * np.sin(w * t + np.array([0.0, 1.0]))
        return np.concatenate([v, np.linalg.solve(mass_matrix(plant, q), u - coriolis_vector(
            plant, q, v) - gravity_torque(plant, q))])

    for k in range(n_steps):
        t = k * T
        q, v = x[:2], x[2:]
        times[k], qs[k] = t, q
        desired = np.concatenate([traj.value(t).ravel(), dtraj.value(t).ravel(),
                                  ddtraj.value(t).ravel()])
        tau_int = s.k_imp * (desired[:2] - q)
        latched |= (q < lower) | (q > upper) | (np.abs(tau) > s.safety.torque_limit_Nm)
        tau, state = law.step(state, q, v, desired, tau_int)
        x_start = x

        def applied_at(xx, latched=latched.copy(), tau=tau):
            return np.where(latched, -s.safety.brake_damping_Nms * xx[2:], tau)
        x = _rk4(lambda tt, xx, f=applied_at: dynamics(tt, xx, f(xx)), t, x_start, T)
    return times, qs


def _two_link_coefficients(p):
    """The constants of the closed-form two-link dynamics: M = [[a11 + 2 bb cos q2,
    a12 + bb cos q2], [a12 + bb cos q2, a22]], C v = bb sin q2 [-(2 v1 v2 + v2^2), v1^2],
    G = [g1 sin q1 + g2 sin(q1 + q2), g2 sin(q1 + q2)] (``exo_drake.robot.plants``)."""
    m1, m2 = p.mass
    c1, c2 = p.com
    i1, i2 = p.inertia
    l1 = p.length[0]
    j1, j2 = p.reflected_inertia
    a11 = i1 + m1 * c1 * c1 + i2 + m2 * (l1 * l1 + c2 * c2) + j1
    a12, a22, bb = i2 + m2 * c2 * c2, i2 + m2 * c2 * c2 + j2, m2 * l1 * c2
    return a11, a12, a22, bb, GRAVITY * (m1 * c1 + m2 * l1), GRAVITY * m2 * c2


def upper_limb_numpy_competent(s: UpperLimbScenario | None = None):
    """Section V's printed loop as a performance-minded engineer writes it by hand.

    The same equations as ``upper_limb_numpy`` (checked against the diagram to 1e-6 rad), written
    for speed instead of through the library: constants hoisted out of the loop, eq (1) applied to
    the whole recording at once, the arm and observer in scalar closed form (2 x 2 inverse, no
    ``solve``), the Gaussian bases as one matrix product with precomputed centre norms, weights
    updated in place. Supports the scenario's defaults (signed robust term, both networks
    learning, the larger root, the hard deadzone) and every eta form; other readings raise.
    Returns (t (N,), q (N, 2)).
    """
    s = s if s is not None else eq19_scenario()
    c, r = s.controller, s.reference
    if not (c.use_nn and c.use_deadzone_compensation and c.learning
            and c.robust_form == "signed" and r.lambda_root == "larger" and s.use_deadzone
            and not s.deadzone.smooth and s.human_model == "eq19"):
        raise ValueError("the competent baseline models the eq19 scenario's default readings")
    p = s.plant_params()
    T, n_steps = c.period_s, int(round(s.duration_s / c.period_s))
    raw, _, mvc = synthetic_recording(s.human, s.duration_s)
    act = activation(semg_envelope(raw, s.human.fs, mvc, s.human.filters),
                     s.human.activation.shape_factor)              # eq (1), all samples at once
    fs, last = s.human.fs, len(act) - 1
    mus = s.human.muscles
    arr = mus.arrays
    joint, b0, b1, l_s, l_opt, h, f_max = (arr[k] for k in ("joint", "b0", "b1", "l_s", "l_opt",
                                                             "h", "f_max"))
    h2, gamma_m = h * h + 1e-12, mus.gamma
    q0f, q1f, q2f = FORCE_LENGTH_Q
    lo_f, hi_f = FIBER_RANGE
    ago, anta = pair_matrices(mus)
    alpha = np.asarray(s.human.impedance.alpha_per_rad)
    beta = np.asarray(s.human.impedance.beta_Nm_per_rad)
    nu = np.asarray(s.human.impedance.nu)
    m_r = r.mass_diagonal
    sign, eta_form, zero2 = r.virtual_torque_sign, r.eta_form, np.zeros(2)
    eps = s.observer.epsilon
    lb1, lb2 = s.observer.lambda_bar
    a11, a12, a22, bb, g1, g2 = _two_link_coefficients(p)
    d_amp, d_w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    a_d, w_d = s.desired_amplitude_rad, s.desired_frequency_rad_s
    K2, f_bar, bl = np.asarray(c.K2), np.asarray(c.f_bar), c.boundary_layer
    centres = corner_centres(4 * c.n, c.centre_value)
    centres_tau = corner_centres(3 * c.n, c.centre_value)
    c_sq, c_sq_tau = np.sum(centres ** 2, axis=1), np.sum(centres_tau ** 2, axis=1)
    scale = -0.5 / c.rbf_width ** 2
    W = np.zeros((len(centres), 2))
    W_tau = np.zeros((len(centres_tau), 2))
    keep, keep_tau = 1.0 - T * np.asarray(c.gamma) * np.asarray(c.theta), \
        1.0 - T * np.asarray(c.gamma_tau) * np.asarray(c.theta_tau)
    rate, rate_tau = T * np.asarray(c.gamma), T * np.asarray(c.gamma_tau)
    b_l, b_r = np.asarray(s.deadzone.b_left), np.asarray(s.deadzone.b_right)
    z = np.empty(8)
    z_tau = np.empty(6)
    tau = np.zeros(2)
    eta_l = np.zeros(2)
    x = [0.0] * 8                                  # q1, q2, v1, v2, pi11, pi12, pi21, pi22
    times, qs = np.empty(n_steps), np.empty((n_steps, 2))

    def f(t, x, u1, u2):
        q1, q2, v1, v2, p11, p12, p21, p22 = x
        cq, sq = math.cos(q2), math.sin(q2)
        m11, m12 = a11 + 2.0 * bb * cq, a12 + bb * cq
        hv = bb * sq
        s1, s12 = math.sin(q1), math.sin(q1 + q2)
        r1 = u1 - d_amp * math.sin(d_w * t) + hv * (2.0 * v1 * v2 + v2 * v2) - g1 * s1 - g2 * s12
        r2 = u2 - d_amp * math.cos(d_w * t) - hv * v1 * v1 - g2 * s12
        det = m11 * a22 - m12 * m12
        return (v1, v2, (a22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det,
                p21 / eps, p22 / eps, (-lb1 * p21 - p11 + q1) / eps, (-lb2 * p22 - p12 + q2) / eps)

    for k in range(n_steps):
        t = k * T
        q = np.array(x[:2])
        times[k], qs[k] = t, q
        x2_hat = np.array(x[6:]) / eps
        a = act[min(int(t * fs + 1e-9), last)]
        along = np.maximum(b0 + b1 * q[joint] - l_s, 0.0)                  # eqs (2)-(8)
        l_m = np.sqrt(along * along + h2)
        l_norm = l_m / (l_opt * (gamma_m * (1.0 - a) + 1.0))
        quad = q0f + q1f * l_norm + q2f * l_norm * l_norm
        f_l = np.where((l_norm >= lo_f) & (l_norm <= hi_f), quad, 0.0)
        torque = f_max * (f_l * a + np.exp(10.0 * l_norm - 15.0)) * (along / l_m) * b1
        s_ago, s_anta = np.abs(ago @ torque), np.abs(anta @ torque)        # eqs (9)-(12)
        K = alpha * (s_ago + s_anta) + beta
        C = nu * np.sqrt(K)
        st, ct = math.sin(w_d * t), math.cos(w_d * t)
        qd, qd_dot, qd_ddot = a_d * st, a_d * w_d * ct, -a_d * w_d * w_d * st
        c_m, k_m = C / m_r, K / m_r                                        # eq (25)
        disc = np.sqrt(np.maximum(c_m * c_m - 4.0 * k_m, 0.0))
        lam, gam = 0.5 * (c_m + disc), 0.5 * (c_m - disc)
        if eta_form == "tracking":
            eta = zero2
        else:
            eta = sign * (s_ago - s_anta) + ((m_r * qd_ddot + C * qd_dot + K * qd)
                                              if eta_form == "printed" else 0.0)
        eta_l_dot = eta / m_r - gam * eta_l                                # eq (27)
        e = q - qd
        qr_dot = qd_dot - lam * e - eta_l
        qr_ddot = qd_ddot - lam * (x2_hat - qd_dot) - eta_l_dot
        z2 = x2_hat - qr_dot                                               # eqs (45)-(47)
        z[:2], z[2:4], z[4:6], z[6:] = q, x2_hat, qr_dot, qr_ddot
        z_tau[:2], z_tau[2:4], z_tau[4:] = tau, q, x2_hat
        s_nn = np.exp(scale * np.maximum(z @ z - 2.0 * (centres @ z) + c_sq, 0.0))
        s_tau = np.exp(scale * np.maximum(z_tau @ z_tau - 2.0 * (centres_tau @ z_tau)
                                          + c_sq_tau, 0.0))
        tau = -e - K2 * z2 - f_bar * np.tanh(z2 / bl) + W.T @ s_nn + W_tau.T @ s_tau
        W *= keep
        W -= np.outer(s_nn, rate * z2)
        W_tau *= keep_tau
        W_tau -= np.outer(s_tau, rate_tau * z2)
        decay = np.exp(-gam * T)
        eta_l = decay * eta_l + (1.0 - decay) / gam * (eta / m_r)
        sr, cr = np.sin(tau), np.cos(tau)                                  # eq (20)
        applied = np.where(tau >= b_r, (1.0 - 0.3 * sr) * (tau - b_r),
                           np.where(tau <= b_l, (0.8 - 0.2 * cr) * (tau - b_l), 0.0))
        u1, u2 = float(applied[0]), float(applied[1])
        k1 = f(t, x, u1, u2)                                               # RK4, torque held
        k2 = f(t + T / 2, [xi + T / 2 * ki for xi, ki in zip(x, k1)], u1, u2)
        k3 = f(t + T / 2, [xi + T / 2 * ki for xi, ki in zip(x, k2)], u1, u2)
        k4 = f(t + T, [xi + T * ki for xi, ki in zip(x, k3)], u1, u2)
        x = [xi + T / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
             for xi, a1, a2, a3, a4 in zip(x, k1, k2, k3, k4)]
    return times, qs


def lower_limb_numpy_competent(s: LowerLimbScenario, kind: str):
    """Section 4's loop with the plant written for speed: the gait sampled once at every RK4
    stage time, the leg's dynamics in scalar closed form (2 x 2 inverse), constants hoisted. The
    controller is still the library's ``LegControlLaw.step`` (fuzzy inference, networks): this
    loop isolates the plant and integration from the controller. Returns (t (N,), q (N, 2))."""
    import dataclasses

    plant = lower_limb_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
    model = lower_limb_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    law = LegControlLaw(dataclasses.replace(s.controller, kind=kind, k_imp=s.k_imp), model)
    T = s.controller.period_s
    n_steps = int(round(s.duration_s / T))
    traj = gait_trajectory(s.speed, s.cycle_s, s.cycles)
    half = np.arange(2 * n_steps + 1) * (T / 2)              # every RK4 stage time
    gait = np.array(traj.vector_values(half)).T               # (2N + 1, 2)
    gait_dot = np.array(traj.derivative(1).vector_values(half)).T
    gait_ddot = np.array(traj.derivative(2).vector_values(half)).T
    k_imp, f1, f2 = s.k_imp, *s.friction_Nms
    amp, w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    dist1, dist2 = amp * np.sin(w * half), amp * np.sin(w * half + 1.0)
    a11, a12, a22, bb, g1, g2 = _two_link_coefficients(plant)
    lower = np.asarray(s.safety.lower_rad) - s.safety.margin_rad
    upper = np.asarray(s.safety.upper_rad) + s.safety.margin_rad
    brake, torque_limit = s.safety.brake_damping_Nms, s.safety.torque_limit_Nm
    x = [*gait[0], *gait_dot[0]]
    state = law.initial_state()
    tau = np.zeros(2)
    latched = np.zeros(2, dtype=bool)
    times, qs = np.empty(n_steps), np.empty((n_steps, 2))

    def f(i, x, u1, u2, hold1, hold2):
        q1, q2, v1, v2 = x
        if hold1:
            u1 = -brake * v1
        if hold2:
            u2 = -brake * v2
        cq, sq = math.cos(q2), math.sin(q2)
        m11, m12 = a11 + 2.0 * bb * cq, a12 + bb * cq
        hv = bb * sq
        s1, s12 = math.sin(q1), math.sin(q1 + q2)
        r1 = (u1 + k_imp * (gait[i, 0] - q1) - f1 * v1 + dist1[i]
              + hv * (2.0 * v1 * v2 + v2 * v2) - g1 * s1 - g2 * s12)
        r2 = u2 + k_imp * (gait[i, 1] - q2) - f2 * v2 + dist2[i] - hv * v1 * v1 - g2 * s12
        det = m11 * a22 - m12 * m12
        return (v1, v2, (a22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)

    for k in range(n_steps):
        q, v = np.array(x[:2]), np.array(x[2:])
        times[k], qs[k] = k * T, q
        i = 2 * k
        desired = np.concatenate([gait[i], gait_dot[i], gait_ddot[i]])
        tau_int = k_imp * (gait[i] - q)
        latched |= (q < lower) | (q > upper) | (np.abs(tau) > torque_limit)
        tau, state = law.step(state, q, v, desired, tau_int)
        u1, u2, h1, h2 = float(tau[0]), float(tau[1]), bool(latched[0]), bool(latched[1])
        k1 = f(i, x, u1, u2, h1, h2)
        k2 = f(i + 1, [xi + T / 2 * ki for xi, ki in zip(x, k1)], u1, u2, h1, h2)
        k3 = f(i + 1, [xi + T / 2 * ki for xi, ki in zip(x, k2)], u1, u2, h1, h2)
        k4 = f(i + 2, [xi + T * ki for xi, ki in zip(x, k3)], u1, u2, h1, h2)
        x = [xi + T / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
             for xi, a1, a2, a3, a4 in zip(x, k1, k2, k3, k4)]
    return times, qs
