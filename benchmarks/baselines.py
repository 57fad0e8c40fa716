"""The papers' closed loops written as plain NumPy loops: the baseline a researcher writes by hand.

Same equations and parameters as the diagrams (the same numeric functions: ``activation``,
``hill_muscle``, ``joint_impedance``, ``factorise``, ``control_law``, ``deadzone``,
``LegControlLaw.step``, the closed-form two-link dynamics), a fixed 1 kHz control step, the
continuous parts (limb, high-gain observer, coupling, disturbance) integrated by classical RK4 with
the torque held over each step. Each function returns (sample times, joint angles) at the 1 kHz
samples, for the agreement check against the diagram.
"""

from __future__ import annotations

import numpy as np

from exo_drake.robot.actuators import deadzone
from exo_drake.control.adaptive import control_law
from exo_drake.human.gait import gait_trajectory
from exo_drake.human.arm_chain import synthetic_recording
from exo_drake.human.impedance import joint_impedance, pair_matrices
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.human.muscle import hill_muscle
from exo_drake.robot.plants import coriolis_vector, gravity_torque, lower_limb_params, mass_matrix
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
