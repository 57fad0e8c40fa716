"""The papers' closed loops written as plain NumPy loops: the baseline a researcher writes by hand.

Same equations and parameters as the diagrams (the same numeric functions: ``activation``,
``hill_muscle``, ``joint_impedance``, ``factorise``, ``control_law``, ``deadzone``,
``LegControlLaw.step``, the closed-form two-link dynamics), a fixed 1 kHz control step, the
continuous parts (limb, high-gain observer, coupling, disturbance) integrated with the torque held
over each step: by classical RK4 in the naive loops, by the diagrams' own scheme (Kutta's
third-order method, Drake's ``RungeKutta3Integrator``, one step per event interval) in the
competent ones, which is cheaper and agrees more tightly. Each function returns (sample times,
joint angles) at the 1 kHz samples, for the agreement check against the diagram.

Two kinds: the *naive* loops (``upper_limb_numpy``, ``lower_limb_numpy``) call the library's
equations step by step, as a first script would (those equations are numba kernels now, so these
loops got faster with the library); the *competent* ones (``*_competent``) are written for speed
in plain NumPy and Python scalars, as a performance-minded engineer would (``upper_limb_numpy_
competent`` entirely by hand; ``lower_limb_numpy_competent`` keeps the library's controller step;
``upper_limb_active_numpy_competent``, the default active-human loop, writes the two arms, the
straps, the observer, the sEMG filters and the event schedule by hand and calls the library's
compiled kernels for the muscles, the excitations and the robot's fused 1 kHz chain, stepping
between the merged 1 kHz and 1024 Hz events; ``lower_limb_active_numpy_competent``, the default
active-human leg, likewise around the library's controller step, supervisor and estimator).
"""

from __future__ import annotations

import math

import numpy as np

from exo_drake.robot.actuators import deadzone, deadzone_constants, deadzone_kernel
from exo_drake.control.adaptive import (
    control_law,
    control_law_kernel,
    controller_bases,
    law_constants,
)
from exo_drake.human.motor_control import feedback_gains, feedforward_trajectory
from exo_drake.human.muscle_control import (
    activation_rates,
    activation_step_kernel,
    excitation_constants,
    excitations_kernel,
    joint_torque_matrix,
)
from exo_drake.human.gait import gait_trajectory
from exo_drake.human.arm_chain import synthetic_mvc, synthetic_recording
from exo_drake.human.impedance import (
    impedance_constants,
    joint_impedance,
    joint_impedance_kernel,
    pair_matrices,
)
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.human.muscle import (
    FIBER_RANGE,
    FORCE_LENGTH_Q,
    hill_constants,
    hill_kernel,
    hill_muscle,
)
from exo_drake.robot.plants import (
    coriolis_vector,
    gravity_torque,
    human_arm_params,
    human_leg_params,
    lower_limb_exo_params,
    lower_limb_params,
    mass_matrix,
    two_link_coefficients,
)
from exo_drake.control.rbf import GaussianBasis, corner_centres
from exo_drake.control.reference_model import (
    eta_step_kernel,
    factorise,
    matching_constants,
    matching_kernel,
)
from exo_drake.human.semg import (
    activation,
    activation_kernel,
    design_semg_filters,
    latched_realisation,
    semg_components,
    semg_envelope,
    sos_to_state_space,
)
from exo_drake.experiments.upper_limb import (
    UpperLimbScenario,
    cocontraction_command,
    desired_trajectory,
    eq19_scenario,
    robot_estimation,
)
from exo_drake.control.variable_impedance import LegControlLaw
from exo_drake.human.stiffness_transfer import endpoint_stiffness_gain
from exo_drake.robot.interaction_sensor import interaction_estimate, sensor_noise
from exo_drake.robot.safety import (
    brake_gain,
    supervise_kernel,
    supervise_limits,
    torque_parts_kernel,
)


def _rk4(f, t, x, h):
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _rk3_scalars(f, t0, t_mid, t1, x, h, *inputs):
    """One step of Kutta's third-order method, the propagation of Drake's
    ``RungeKutta3Integrator`` (the diagrams' integrator), of ``f(t, x, *inputs)`` over lists of
    Python floats: the competent loops' integrator. ``t0``, ``t_mid``, ``t1`` are whatever ``f``
    takes as its time (seconds, or the index of a precomputed sample)."""
    k1 = f(t0, x, *inputs)
    k2 = f(t_mid, [xi + h / 2 * ki for xi, ki in zip(x, k1)], *inputs)
    k3 = f(t1, [xi - h * a + 2 * h * b for xi, a, b in zip(x, k1, k2)], *inputs)
    return [xi + h / 6 * (a1 + 4 * a2 + a3) for xi, a1, a2, a3 in zip(x, k1, k2, k3)]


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
    a11, a12, a22, bb, g1, g2 = two_link_coefficients(p)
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
        x = _rk3_scalars(f, t, t + T / 2, t + T, x, T, u1, u2)             # torque held
    return times, qs


def lower_limb_numpy_competent(s: LowerLimbScenario, kind: str):
    """Section 4's loop with the plant written for speed: the gait sampled once at every stage
    time, the leg's dynamics in scalar closed form (2 x 2 inverse), constants hoisted. The
    controller is still the library's ``LegControlLaw.step`` (fuzzy inference, networks): this
    loop isolates the plant and integration from the controller. Returns (t (N,), q (N, 2))."""
    import dataclasses

    plant = lower_limb_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
    model = lower_limb_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    law = LegControlLaw(dataclasses.replace(s.controller, kind=kind, k_imp=s.k_imp), model)
    T = s.controller.period_s
    n_steps = int(round(s.duration_s / T))
    traj = gait_trajectory(s.speed, s.cycle_s, s.cycles)
    half = np.arange(2 * n_steps + 1) * (T / 2)              # every stage time
    gait = np.array(traj.vector_values(half)).T               # (2N + 1, 2)
    gait_dot = np.array(traj.derivative(1).vector_values(half)).T
    gait_ddot = np.array(traj.derivative(2).vector_values(half)).T
    k_imp, f1, f2 = s.k_imp, *s.friction_Nms
    amp, w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    dist1, dist2 = amp * np.sin(w * half), amp * np.sin(w * half + 1.0)
    a11, a12, a22, bb, g1, g2 = two_link_coefficients(plant)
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
        x = _rk3_scalars(f, i, i + 1, i + 2, x, T, u1, u2, h1, h2)
    return times, qs


def _robot_constants(s: UpperLimbScenario, impedance) -> tuple:
    """``_robot_sample``'s constants: each block kernel's, for the scenario's blocks."""
    muscles, basis = s.human.muscles, controller_bases(s.controller)
    return (float(s.human.activation.shape_factor), hill_constants(muscles),
            impedance_constants(*pair_matrices(muscles), impedance),
            matching_constants(s.reference), float(s.reference.period_s),
            law_constants(s.controller, *basis), deadzone_constants(s.deadzone))


def _robot_sample(q, v, d, envelope, k_in, c_in, x, constants):
    """One controller sample of the robot's 1 kHz chain with the library's kernels, one per
    block: eq (1) and the Hill muscles at the exoskeleton's angles for tau_joint, the
    transferred K, C (eq 18) ``k_in``, ``c_in``, the reference model's matching quantities
    (23)-(29), the adaptive law (45)-(47), eta_l (27) and the deadzone (20). State
    x = [tau, D(tau), eta_l, W, W_tau] (row-major); returns x after the sample."""
    shape, hill, impedance, matching, period_ref, law, dz = constants
    n = q.shape[0]
    _, (basis, *_), (basis_tau, *_), *_ = law               # law_constants' layers
    nodes, nodes_tau = basis[0].shape[0], basis_tau[0].shape[0]
    a = activation_kernel(envelope, shape)
    force = hill_kernel(a, q, *hill)[0]
    torque = joint_impedance_kernel(hill[1] * force, *impedance)[0]
    tau, eta_l = x[:n], x[2 * n:3 * n]
    W = x[3 * n:3 * n + nodes * n].reshape((nodes, n))
    W_tau = x[3 * n + nodes * n:].reshape((nodes_tau, n))
    m = matching_kernel(q, v, d, k_in, c_in, torque, eta_l, *matching)
    tau_next, W_next, W_tau_next = control_law_kernel(q, v, m[:n], m[n:2 * n], m[2 * n:3 * n],
                                                      tau, W, W_tau, law)
    eta_next = eta_step_kernel(eta_l, m[5 * n:6 * n], m[6 * n:7 * n], period_ref)
    return np.concatenate((tau_next, deadzone_kernel(tau_next, *dz), eta_next,
                           W_next.ravel(), W_tau_next.ravel()))


def upper_limb_active_numpy_competent(s: UpperLimbScenario | None = None):
    """Section V with the active human (the default scenario) as a performance-minded engineer
    writes it on top of the library's compiled kernels.

    By hand, in Python scalars: both arms' closed-form dynamics, the straps, the high-gain
    observer, the disturbance and the effort limits the plant clamps to, integrated
    (``_rk3_scalars``) between the events (the 1 kHz samples and the 1024 Hz sEMG samples,
    merged by integer arithmetic); the neural delay as a ring buffer; the sEMG filters as
    per-channel state-space matrices acting on all channels at once; eqs (16) and (18) in
    scalars. Through the library's kernels, as compiled functions: the Hill muscles at every
    stage, the excitations, the activation dynamics, eq (1) and the robot's 1 kHz chain, one
    kernel per block (``_robot_sample``). Every discrete update reads the values before the
    updates at its instant, as Drake's simultaneous updates do. Supports the default readings
    (eq (18), the identified eq (11), the hard deadzone, no fault); other scenarios raise.
    Returns (t (N,), q (N, 2)): the exoskeleton's joint angles at the 1 kHz samples.
    """
    s = s if s is not None else UpperLimbScenario()
    if not (s.human_model == "active" and s.stiffness_source == "eq18" and s.use_deadzone
            and not s.deadzone.smooth and s.reference.period_s == s.controller.period_s
            and s.motor.period_s == s.controller.period_s
            and s.activation_dynamics.period_s == s.controller.period_s):
        raise ValueError("the competent active-human loop models the default scenario's readings")
    T, fs = s.controller.period_s, s.human.fs
    n_steps = int(round(s.duration_s / T))
    est = robot_estimation(s)
    model, ago, anta, floor, _, n_ch = est["endpoint_estimator"]
    gain = endpoint_stiffness_gain(model, ago, anta, n_ch)
    floor = np.asarray(floor, float)
    constants = _robot_constants(s, est["impedance"])
    nodes = sum(b.size for b in controller_bases(s.controller))
    applied = deadzone_kernel(np.zeros(2), *deadzone_constants(s.deadzone))
    x_ctrl = np.concatenate([np.zeros(2), applied, np.zeros(2 + 2 * nodes)])
    # the human: motor control, excitations, activation dynamics, muscles
    exo, arm = s.plant_params(exo_only=True), human_arm_params()
    ea11, ea12, ea22, ebb, eg1, eg2 = two_link_coefficients(exo)
    ha11, ha12, ha22, hbb, hg1, hg2 = two_link_coefficients(arm)
    muscles, shape = s.human.muscles, s.human.activation.shape_factor
    hill = hill_constants(muscles)
    exc = excitation_constants(muscles)
    g_m = joint_torque_matrix(muscles)
    (g11, g12, g13, g14), (g21, g22, g23, g24) = g_m
    rise, fall = activation_rates(s.activation_dynamics)
    kp_h, kd_h = feedback_gains(arm, s.motor)
    peak, strength = np.asarray(s.motor.peak_torque_Nm, float), s.motor.strength
    intent = desired_trajectory(s)
    ff = feedforward_trajectory(arm, intent, s.motor.period_s)
    k_strap, d_strap = s.cuffs.stiffness_Nm_per_rad, s.cuffs.damping_Nms_per_rad
    (e_lim1, e_lim2), (h_lim1, h_lim2) = exo.effort_limit, arm.effort_limit
    co = cocontraction_command(s)
    # the robot's sEMG chain
    n_semg = int(np.ceil(s.duration_s * fs)) + 2
    carrier, additive = semg_components(n_semg, n_ch, fs, s.human.seed, s.human.synthetic)
    filters = design_semg_filters(fs, s.human.filters)
    A_p, B_p, _, _ = latched_realisation(*sos_to_state_space(filters.prefilter_sos))
    A_e, B_e, C_e, D_e = sos_to_state_space(filters.envelope_sos)
    B_p, B_e, C_e, D_e = B_p[:, 0], B_e[:, 0], C_e[0], float(D_e[0, 0])
    inv_mvc = 1.0 / synthetic_mvc(s.human)
    X_pre, X_env = np.zeros((A_p.shape[0], n_ch)), np.zeros((A_e.shape[0], n_ch))
    raw, k_ep, a_prev = np.zeros(n_ch), floor.copy(), np.zeros(n_ch)
    l1, l2 = arm.length
    nu1, nu2 = s.human.impedance.nu
    # time-driven signals at every event: j/1000 s and k/1024 s, merged exactly
    per_s, per_semg = round(1.0 / T), round(fs)
    if abs(per_s * T - 1.0) > 1e-12 or abs(per_semg - fs) > 1e-9:
        raise ValueError("the competent loop needs whole-number rates")
    events = sorted({(j * per_semg, j, -1) for j in range(n_steps + 1)}
                    | {(k * per_s, -1, k) for k in range(int(s.duration_s * fs) + 1)})
    merged = []                                  # (time, controller sample j or -1, sEMG k or -1)
    for key, j, k in events:
        if merged and merged[-1][0] == key:
            merged[-1] = (key, max(j, merged[-1][1]), max(k, merged[-1][2]))
        else:
            merged.append((key, j, k))
    t_ev = np.array([key / (per_s * per_semg) for key, _, _ in merged])
    ff_ev = np.array(ff.vector_values(np.minimum(t_ev, ff.end_time()))).T
    co_ev = np.array(co.vector_values(np.minimum(t_ev, co.end_time())))[0]
    t_ctrl = np.arange(n_steps + 1) * T
    theta = np.array(intent.vector_values(t_ctrl)).T
    theta_dot = np.array(intent.derivative(1).vector_values(t_ctrl)).T
    off1, off2 = s.desired_offset_rad
    a_d, w_d = s.desired_amplitude_rad, s.desired_frequency_rad_s
    d_amp, d_w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    eps = s.observer.epsilon
    lb1, lb2 = s.observer.lambda_bar
    delay = [np.zeros(2) for _ in range(s.motor.delay_steps + 1)]
    u_n = np.zeros(len(muscles.names))
    act = activation_kernel(u_n, shape)
    q_h = np.empty(2)
    x = [off1, off2, off1, off2, 0.0, 0.0, 0.0, 0.0, off1, off2, 0.0, 0.0]
    times, qs = np.empty(n_steps), np.empty((n_steps, 2))

    def f(t, x, u1, u2):
        qe1, qe2, qh1, qh2, ve1, ve2, vh1, vh2, p11, p12, p21, p22 = x
        ts1 = k_strap * (qh1 - qe1) + d_strap * (vh1 - ve1)
        ts2 = k_strap * (qh2 - qe2) + d_strap * (vh2 - ve2)
        q_h[0], q_h[1] = qh1, qh2
        F1, F2, F3, F4 = hill_kernel(act, q_h, *hill)[0]
        cq, sq = math.cos(qe2), math.sin(qe2)
        m11, m12, hv = ea11 + 2.0 * ebb * cq, ea12 + ebb * cq, ebb * sq
        s1, s12 = math.sin(qe1), math.sin(qe1 + qe2)
        a1 = min(max(u1 - d_amp * math.sin(d_w * t) + ts1, -e_lim1), e_lim1)  # the plant
        a2 = min(max(u2 - d_amp * math.cos(d_w * t) + ts2, -e_lim2), e_lim2)  # clamps efforts
        r1 = a1 + hv * (2.0 * ve1 * ve2 + ve2 * ve2) - eg1 * s1 - eg2 * s12
        r2 = a2 - hv * ve1 * ve1 - eg2 * s12
        det = m11 * ea22 - m12 * m12
        ae1, ae2 = (ea22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
        cq, sq = math.cos(qh2), math.sin(qh2)
        m11, m12, hv = ha11 + 2.0 * hbb * cq, ha12 + hbb * cq, hbb * sq
        s1, s12 = math.sin(qh1), math.sin(qh1 + qh2)
        a1 = min(max(g11 * F1 + g12 * F2 + g13 * F3 + g14 * F4 - ts1, -h_lim1), h_lim1)
        a2 = min(max(g21 * F1 + g22 * F2 + g23 * F3 + g24 * F4 - ts2, -h_lim2), h_lim2)
        r1 = a1 + hv * (2.0 * vh1 * vh2 + vh2 * vh2) - hg1 * s1 - hg2 * s12
        r2 = a2 - hv * vh1 * vh1 - hg2 * s12
        det = m11 * ha22 - m12 * m12
        return (ve1, ve2, vh1, vh2, ae1, ae2, (ha22 * r1 - m12 * r2) / det,
                (m11 * r2 - m12 * r1) / det, p21 / eps, p22 / eps,
                (-lb1 * p21 - p11 + qe1) / eps, (-lb2 * p22 - p12 + qe2) / eps)

    u1, u2 = float(applied[0]), float(applied[1])
    for i, (_, j, k) in enumerate(merged):
        if j >= n_steps:
            break
        t = t_ev[i]
        qe1, qe2, qh1, qh2, ve1, ve2, vh1, vh2, _, _, p21, p22 = x
        q_h[0], q_h[1] = qh1, qh2
        u = excitations_kernel(strength * np.clip(ff_ev[i] + delay[0], -peak, peak), co_ev[i],
                               q_h, *exc, shape, 2)
        rectified = np.abs(X_pre[-1])             # the latched band-pass output, |y[k-1]|
        envelope = (C_e @ X_env + D_e * rectified) * inv_mvc
        if j >= 0:                                # the 1 kHz sample: controller, human
            times[j], qs[j, 0], qs[j, 1] = t, qe1, qe2
            c1, c12 = math.cos(qe1), math.cos(qe1 + qe2)
            s1, s12 = math.sin(qe1), math.sin(qe1 + qe2)
            jx1, jx2, jz1, jz2 = l1 * c1 + l2 * c12, l2 * c12, l1 * s1 + l2 * s12, l2 * s12
            kj1 = k_ep[0] * jx1 * jx1 + k_ep[1] * jz1 * jz1            # eq (18), diagonal
            kj2 = k_ep[0] * jx2 * jx2 + k_ep[1] * jz2 * jz2
            st, ct = math.sin(w_d * t), math.cos(w_d * t)
            q_e = np.array([qe1, qe2])
            x_ctrl = _robot_sample(
                q_e, np.array([p21 / eps, p22 / eps]),
                np.array([off1 + a_d * st, off2 + a_d * st, a_d * w_d * ct, a_d * w_d * ct,
                          -a_d * w_d * w_d * st, -a_d * w_d * w_d * st]),
                envelope, np.array([kj1, kj2]),
                np.array([nu1 * math.sqrt(kj1), nu2 * math.sqrt(kj2)]), x_ctrl, constants)
            u1, u2 = float(x_ctrl[2]), float(x_ctrl[3])
            delay.append(kp_h @ (theta[j] - q_h) + kd_h @ (theta_dot[j] - (vh1, vh2)))
            del delay[0]
            u_n = activation_step_kernel(u, u_n, rise, fall)
            act = activation_kernel(u_n, shape)
        if k >= 0:                                # the 1024 Hz sEMG sample, eqs (16)-(17)
            X_pre = A_p @ X_pre + np.outer(B_p, raw)
            X_env = A_e @ X_env + np.outer(B_e, rectified)
            k_ep = np.maximum(k_ep + (envelope - a_prev) @ gain, floor)
            a_prev = envelope
            raw = np.clip(u, 0.0, 1.0) * carrier[k] + additive[k]
        h = t_ev[i + 1] - t                       # to the next event, inputs held
        x = _rk3_scalars(f, t, t + h / 2, t + h, x, h, u1, u2)
    return times, qs


def lower_limb_active_numpy_competent(s: LowerLimbScenario, kind: str):
    """Section 4's loop with the active human leg (the default) written for speed, on top of the
    library's controller step.

    By hand, in Python scalars: the exoskeleton's and the human leg's closed-form dynamics, the
    straps, friction and disturbance, the effort limits the plant clamps to, the human's motor
    control (feed-forward sampled once at every stage time, the neural delay as a ring buffer,
    saturation and strength) and the holding brake; one ``_rk3_scalars`` step per 1 ms sample.
    As the fast path calls them: the library's ``supervise_kernel``, ``interaction_estimate``,
    ``LegControlLaw.step`` and ``torque_parts_kernel``, in the fused update's order (the
    supervisor checks the command held before the sample; the estimator reads the torque the
    joints received). Supports the default readings (the estimated interaction torque, no fault,
    no e-stop); other scenarios raise.
    Returns (t (N,), q (N, 2)): the exoskeleton's joint angles at the samples.
    """
    import dataclasses

    T = s.controller.period_s
    if not (s.human_model == "active" and s.sensor.source == "estimate" and s.estop_at_s < 0
            and s.sensor.period_s == T and s.safety.period_s == T and s.human.period_s == T):
        raise ValueError("the competent active-human loop models the default scenario's readings")
    human = human_leg_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
    exo = lower_limb_exo_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
    model = lower_limb_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    sensor_model = lower_limb_exo_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    law = LegControlLaw(dataclasses.replace(s.controller, kind=kind, k_imp=s.k_imp), model)
    noise = sensor_noise(s.sensor, s.duration_s)
    limits, brake = supervise_limits(s.safety), brake_gain(s.safety)
    torque_limit = s.safety.torque_limit_Nm
    n_steps = int(round(s.duration_s / T))
    traj = gait_trajectory(s.speed, s.cycle_s, s.cycles)
    intent = gait_trajectory(s.speed, s.cycle_s, s.cycles, s.human.intent_scale)
    samples = np.arange(n_steps + 1) * T
    desired = np.column_stack([np.array(traj.derivative(k).vector_values(samples)).T
                               for k in range(3)])                 # (N + 1, 6)
    theta = np.column_stack([np.array(intent.derivative(k).vector_values(samples)).T
                             for k in range(2)])                   # (N + 1, 4)
    half = np.arange(2 * n_steps + 1) * (T / 2)                    # every stage time
    ff = feedforward_trajectory(human, intent, s.human.period_s)
    ff1, ff2 = np.array(ff.vector_values(np.minimum(half, ff.end_time())))
    amp, w = s.disturbance_amplitude_Nm, s.disturbance_frequency_rad_s
    dist1, dist2 = amp * np.sin(w * half), amp * np.sin(w * half + 1.0)
    kp_h, kd_h = feedback_gains(human, s.human)
    (pk1, pk2), strength = s.human.peak_torque_Nm, s.human.strength
    ea11, ea12, ea22, ebb, eg1, eg2 = two_link_coefficients(exo)
    ha11, ha12, ha22, hbb, hg1, hg2 = two_link_coefficients(human)
    k_s, d_s = s.straps.stiffness_Nm_per_rad, s.straps.damping_Nms_per_rad
    f1, f2 = s.friction_Nms
    (e_lim1, e_lim2), (h_lim1, h_lim2) = exo.effort_limit, human.effort_limit
    x = [*desired[0, :2], *theta[0, :2], *desired[0, 2:4], *theta[0, 2:4]]
    state = law.initial_state()
    command, latch, window = np.zeros(2), np.zeros(8), np.zeros(8)
    v_prev, received = np.array(x[4:6]), np.zeros(2)
    delay = [np.zeros(2) for _ in range(s.human.delay_steps + 1)]
    times, qs = np.empty(n_steps), np.empty((n_steps, 2))

    def f(i, x, u1, u2, c1, c2, held, ql1, ql2):
        qe1, qe2, qh1, qh2, ve1, ve2, vh1, vh2 = x
        if held:                                   # the brake, clipped to the torque limit
            u1 = min(max(brake[0, 0] * ql1 + brake[0, 2] * qe1 + brake[0, 4] * ve1,
                         -torque_limit), torque_limit)
            u2 = min(max(brake[1, 1] * ql2 + brake[1, 3] * qe2 + brake[1, 5] * ve2,
                         -torque_limit), torque_limit)
        ts1 = k_s * (qh1 - qe1) + d_s * (vh1 - ve1)
        ts2 = k_s * (qh2 - qe2) + d_s * (vh2 - ve2)
        cq, sq = math.cos(qe2), math.sin(qe2)
        m11, m12, hv = ea11 + 2.0 * ebb * cq, ea12 + ebb * cq, ebb * sq
        s1, s12 = math.sin(qe1), math.sin(qe1 + qe2)
        a1 = min(max(u1 - f1 * ve1 + dist1[i] + ts1, -e_lim1), e_lim1)   # the plant clamps
        a2 = min(max(u2 - f2 * ve2 + dist2[i] + ts2, -e_lim2), e_lim2)   # to effort limits
        r1 = a1 + hv * (2.0 * ve1 * ve2 + ve2 * ve2) - eg1 * s1 - eg2 * s12
        r2 = a2 - hv * ve1 * ve1 - eg2 * s12
        det = m11 * ea22 - m12 * m12
        ae1, ae2 = (ea22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det
        h1 = min(max(strength * min(max(ff1[i] + c1, -pk1), pk1) - ts1, -h_lim1), h_lim1)
        h2 = min(max(strength * min(max(ff2[i] + c2, -pk2), pk2) - ts2, -h_lim2), h_lim2)
        cq, sq = math.cos(qh2), math.sin(qh2)
        m11, m12, hv = ha11 + 2.0 * hbb * cq, ha12 + hbb * cq, hbb * sq
        s1, s12 = math.sin(qh1), math.sin(qh1 + qh2)
        r1 = h1 + hv * (2.0 * vh1 * vh2 + vh2 * vh2) - hg1 * s1 - hg2 * s12
        r2 = h2 - hv * vh1 * vh1 - hg2 * s12
        det = m11 * ha22 - m12 * m12
        return (ve1, ve2, vh1, vh2, ae1, ae2, (ha22 * r1 - m12 * r2) / det,
                (m11 * r2 - m12 * r1) / det)

    held = False
    for k in range(n_steps):
        t = k * T
        xe = np.array([x[0], x[1], x[4], x[5]])
        times[k], qs[k] = t, xe[:2]
        if held:                   # the joints receive the brake's torque, as the sensor reads
            received = np.clip(brake @ np.concatenate([latch[6:], xe]), -torque_limit,
                               torque_limit)
        rules = supervise_kernel(latch, window, t, command, xe, 0.0, limits)
        tau_int = interaction_estimate(sensor_model, T, noise, t, xe, v_prev, received)
        command, state = law.step(state, xe[:2], xe[2:], desired[k], tau_int)
        latch, window, v_prev = rules[:8], rules[8:], xe[2:]
        received, limit = torque_parts_kernel(latch, command, torque_limit)
        held = bool(limit[0] > 0)
        delay.append(kp_h @ (theta[k, :2] - (x[2], x[3])) + kd_h @ (theta[k, 2:] - (x[6], x[7])))
        del delay[0]               # the delay line's output after this sample's update
        x = _rk3_scalars(f, 2 * k, 2 * k + 1, 2 * k + 2, x, T, float(received[0]),
                         float(received[1]), float(delay[0][0]), float(delay[0][1]), held,
                         float(latch[6]), float(latch[7]))
    return times, qs
