"""The active-human Section V loop as one discrete system: the fast path's whole-loop form.

``FusedCoupledArm`` and ``FusedUpperLimbController`` (the form ``build_upper_limb(...,
fast=True)`` falls back on, see there) still leave Drake integrating the arms and the high-gain
observer, two steps per millisecond (the 1 kHz control samples and the 1024 Hz sEMG samples cut
the steps), with a Python derivative at every stage. ``FusedSectionVLoop`` holds every state of
the loop in one discrete vector,

    X = [x (8: q_e, q_h, v_e, v_h), pi (4: observer), controller (``fused_update_kernel``'s x),
         [u_n, a] (activation state), sEMG filter state, envelope, eq (16)'s K,
         motor delay line (2 (N + 1), N = neural delay in control periods)],

and advances it one block of control periods per update (a block is the logging period, so the
loggers read X at the instants it holds). Each control period t_k -> t_k+1 does what Drake does
to the modular diagram in that interval, in the same order and with the same functions:

1. the updates due at t_k, each on the values from before them: the controller sample
   (``fused_update_kernel``, on eq (18) of the held K), one step of the human's activation
   (``human_activation_kernel``), the motor control's delay line and, when an sEMG sample falls
   on t_k, that sample (``semg_sample_kernel``);
2. Drake's fixed-step RK3 (``RungeKutta3Integrator``: x_a = x_0 + h/2 k_0, x_b = x_0 - h k_0 +
   2 h k_a, x_1 = x_0 + h/6 (k_0 + 4 k_a + k_b)) of [x, pi] up to each sEMG sample inside the
   period, the sample, and on to t_k+1. The derivative is ``coupled_arm_kernel`` with the held
   torque plus the disturbance A sin(w t + phi) (Drake's ``Sine``) and the observer's
   A pi + B q_e (``observer_matrices``).

The human's command at each sample is ``motor_command_kernel`` of the feed-forward and the delayed
feedback (``feedback_matrix``), the human's intent, feed-forward and co-contraction command are
tables of the same trajectories at the control and sEMG instants. So the two diagrams agree to
round-off wherever the modular diagram's error-controlled RK3 takes exactly the event-to-event
steps (it does unless a signal jumps inside a step: the sensor and actuator faults, which switch
at their onset and, for sensor noise, at every sample; ``build_upper_limb`` keeps the system-level
fused form for those). Between updates the outputs show X of the last block start: a recording
drawn at 30 Hz lags by up to one block. Float only, like the rest of the active loop.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from exo_drake.control.adaptive import controller_bases, weight_norms
from exo_drake.control.fused import fused_constants, fused_update_kernel
from exo_drake.control.reference_model import matching_constants, matching_kernel
from exo_drake.experiments.fused_arm import (
    FusedArmConstants,
    coupled_arm_kernel,
    human_activation_kernel,
    semg_sample_kernel,
)
from exo_drake.human.arm_chain import impedance_estimate_constants, impedance_estimate_kernel
from exo_drake.human.motor_control import motor_command_kernel
from exo_drake.human.muscle import hill_kernel
from exo_drake.human.muscle_control import excitations_kernel
from exo_drake.human.stiffness_transfer import transferred_impedance_kernel
from exo_drake.kernels import kernel
from exo_drake.robot.actuators import deadzone_constants, deadzone_kernel
from exo_drake.simulation import DEFAULT_ACCURACY


TOO_STIFF = "the loop is too stiff for the fast path"
"""In the error of a run whose fixed steps are too coarse (``FusedSectionVLoop``)."""


@kernel
def loop_derivative(t, y, applied, human, amplitude, frequency, phase, obs_a, obs_b, arm):
    """d/dt [x, pi] (module docstring, step 2) with the controller's held torque ``applied``
    and the activation state ``human``; ``arm``: ``coupled_arm_kernel``'s constants."""
    tau = applied + amplitude * np.sin(frequency * t + phase)
    dx = coupled_arm_kernel(y[:8], tau, human, *arm)
    return np.concatenate((dx, obs_a @ y[8:] + obs_b @ y[:2]))


@kernel
def rk3_step(t, h, y, applied, human, amplitude, frequency, phase, obs_a, obs_b, arm):
    """One step of Drake's ``RungeKutta3Integrator`` (module docstring) of y = [x, pi]: (y_1,
    its error estimate max |y_0 + h k_a - y_1|, the norm Drake's error control compares with
    the accuracy). One call site of the derivative: each call site is compiled (and inlined)
    once more."""
    k = np.empty((3, y.shape[0]))
    for stage in range(3):
        if stage == 0:
            t_s, y_s = t, y
        elif stage == 1:
            t_s, y_s = t + h / 2, y + (h / 2) * k[0]
        else:
            t_s, y_s = t + h, y - h * k[0] + (2 * h) * k[1]
        k[stage] = loop_derivative(t_s, y_s, applied, human, amplitude, frequency, phase,
                                   obs_a, obs_b, arm)
    h6 = h / 6.0
    y1 = y + h6 * k[0] + (4 * h6) * k[1] + h6 * k[2]
    return y1, np.max(np.abs(y + h * k[1] - y1))


@kernel
def human_command(k, y, buffer, table_ff, table_intent, fb_gain, peak, strength, delayed):
    """The motor control's torque demand at row k of the tables with the limb state in y: the
    feed-forward plus the delay line's output (``delayed``) or the feedback now."""
    if delayed:
        feedback = buffer[:2]
    else:
        feedback = fb_gain @ np.concatenate((table_intent[k], y[2:4], y[6:8]))
    return motor_command_kernel(table_ff[k], feedback, peak, strength)


@kernel
def section_v_block_kernel(t, ticks, X, layout, period, sample_period, desired, tick_intent,
                           tick_ff, tick_co, sample_intent, sample_ff, sample_co, carrier,
                           additive, limit, fb_gain, peak, strength, amplitude, frequency, phase,
                           obs_a, obs_b, obs_c, arm, human_c, semg_c, eq18, transferred, ctrl_c):
    """``ticks`` control periods of X from t (module docstring); ``layout``: the start of each
    part of X (x, pi, controller, activation, sEMG, envelope, K, delay line, end). Returns X
    after them with one more entry: the largest error estimate of their RK3 steps."""
    ix, ic, ih, isg, ie, ik, ib, iend = (layout[0], layout[2], layout[3], layout[4], layout[5],
                                         layout[6], layout[7], layout[8])
    delayed = iend > ib
    X = X.copy()
    worst = 0.0
    k0 = int(round(t / period))
    last = carrier.shape[0] - 1
    for i in range(ticks):
        k = k0 + i
        tk = t if i == 0 else k * period
        end = (k + 1) * period
        y = X[ix:ic].copy()
        # 1. the updates due at t_k, all on the values from before them
        demand = human_command(k, y, X[ib:iend], tick_ff, tick_intent, fb_gain, peak, strength,
                               delayed)
        if transferred:
            impedance = transferred_impedance_kernel(X[ik:ib], y[:2], *eq18)
        else:
            impedance = np.zeros(4)
        ctrl = fused_update_kernel(y[:2], obs_c @ y[8:12], desired[k], X[ie:ik], y[:2],
                                   impedance[:2], impedance[2:], X[ic:ih], *ctrl_c)
        human = human_activation_kernel(demand, tick_co[k], y[2:4], X[ih:isg], *human_c)
        feedback = fb_gain @ np.concatenate((tick_intent[k], y[2:4], y[6:8]))
        X[ic:ih], X[ih:isg] = ctrl, human
        # 2. each sEMG sample of [t_k, t_k+1) (one at t_k reads the delay line before it moves)
        #    and RK3 between them; one call site per kernel (each is compiled once per site)
        s_args = (ctrl[2:4], human, amplitude, frequency, phase, obs_a, obs_b, arm)
        n = int(math.ceil(tk / sample_period))
        if n * sample_period < tk:
            n += 1
        tc, shifted = tk, not delayed
        while True:
            ts = n * sample_period
            target = min(ts, end)
            if not shifted and target > tk:
                X[ib:iend] = np.concatenate((X[ib + 2:iend], feedback))
                shifted = True
            if target > tc:
                y, error = rk3_step(tc, target - tc, y, *s_args)
                worst = max(worst, error)
                tc = target
            if ts >= end:
                break
            r = min(n, last)
            demand = human_command(n, y, X[ib:iend], sample_ff, sample_intent, fb_gain, peak,
                                   strength, delayed)
            X[isg:ib] = semg_sample_kernel(demand, sample_co[n], y[2:4], X[isg:ie], X[ie:ik],
                                           X[ik:ib], carrier[r], additive[r], limit[r], *semg_c)
            n += 1
        X[ix:ic] = y
    return np.append(X, worst)


OUTPUT_ORDER = ("exo_state", "human_state", "positions", "velocity_estimate", "torque_command",
                "applied_torque", "weight_norms", "z2_estimate", "lambda", "activation",
                "joint_torque", "sti", "eq11_stiffness", "eq11_viscosity", "human_activation",
                "excitation", "muscle_joint_torque", "semg_envelope", "endpoint_stiffness",
                "stiffness", "viscosity")
"""``section_v_outputs_kernel``'s entries in order (``output_size``)."""


def output_size(name: str, m: int) -> int:
    """The size of output ``name`` with m muscles."""
    if name in ("activation", "human_activation", "excitation", "semg_envelope"):
        return m
    return 4 if name in ("exo_state", "human_state", "positions") else 2


@kernel
def section_v_outputs_kernel(k, X, layout, desired, tick_intent, tick_ff, tick_co, fb_gain, peak,
                             strength, delayed, obs_c, excitation, hill, g, human_estimate,
                             match, eq18, transferred, w_size):
    """Every output of ``FusedSectionVLoop`` (``OUTPUT_ORDER``) from X at control instant k,
    as the modular blocks compute them: the arms' states, the observer's x2_hat, the
    controller's torques and weight norms, the reference model's z2_hat and Lambda
    (``matching_kernel``), eqs (1), (9)-(12) of the envelope, the human's activation,
    excitations and muscle torque, the envelope, eq (16)'s K and eq (18)."""
    ic, ih, isg, ie, ik, ib, iend = (layout[2], layout[3], layout[4], layout[5], layout[6],
                                     layout[7], layout[8])
    m = ik - ie
    y = X[:ic]
    q_e, q_h = y[0:2], y[2:4]
    v_hat = obs_c @ y[8:12]
    ctrl = X[ic:ih]
    a_h = X[ih + m:isg]
    env, K = X[ie:ik], X[ik:ib]
    a, torque, sti, k_l, c_l = impedance_estimate_kernel(env, q_e, *human_estimate)
    eq18_out = transferred_impedance_kernel(K, q_e, *eq18)
    if transferred:
        k_ref, c_ref = eq18_out[:2], eq18_out[2:]
    else:
        k_ref, c_ref = k_l, c_l
    quantities = matching_kernel(q_e, v_hat, desired[k], k_ref, c_ref, torque, ctrl[4:6], *match)
    demand = human_command(k, y, X[ib:iend], tick_ff, tick_intent, fb_gain, peak, strength,
                           delayed)
    u = excitations_kernel(demand, tick_co[k], q_h, *excitation)
    force = hill_kernel(a_h, q_h, *hill)[0]
    weights = ctrl[6:]
    return np.concatenate((
        y[np.array([0, 1, 4, 5])], y[np.array([2, 3, 6, 7])], y[:4], v_hat, ctrl[:4],
        weight_norms(weights[:w_size], weights[w_size:]), quantities[6:10], a, torque, sti, k_l,
        c_l, a_h, u, g @ force, env, K, eq18_out))


class FusedSectionVLoop(LeafSystem):
    """The whole active-human Section V loop in one discrete state (module docstring).

    ``arm``: ``FusedArmConstants`` of the arms, the human's muscles and the sEMG chain;
    ``controller``: ``FusedUpperLimbController``'s arguments (muscles, activation, impedance,
    reference, controller, deadzone, transferred); ``motor``: (feed-forward trajectory, intent
    trajectory, feedback matrix, peak torque, strength, delay steps, period); ``observer``:
    (A, B, C) of the high-gain observer; ``disturbance``: (amplitude, frequency, phase) of
    Drake's ``Sine``; ``desired``: a function t -> [q_d, q_d', q_d''] (vectorised over t, (n, 6));
    ``cocontraction``: the co-contraction command trajectory; ``block_s``: the update period
    (a whole number of control periods); ``duration_s``: the tables' span.

    Outputs: ``exo_state``, ``human_state`` ([q, v], 4 each), ``positions`` ([q_e, q_h]),
    ``velocity_estimate``, ``torque_command``, ``applied_torque``, ``weight_norms``,
    ``z2_estimate``, ``lambda``, the sEMG impedance estimate (``activation``, ``joint_torque``,
    ``sti``, ``eq11_stiffness``, ``eq11_viscosity``), ``human_activation``, ``excitation``,
    ``muscle_joint_torque``, ``semg_envelope`` and, with eq (18), ``endpoint_stiffness``,
    ``stiffness`` and ``viscosity`` (eq (18) at the exoskeleton's angles).
    """

    def __init__(self, arm: FusedArmConstants, controller: tuple, motor: tuple, observer: tuple,
                 disturbance: tuple, desired, cocontraction, block_s: float, duration_s: float,
                 accuracy: float = DEFAULT_ACCURACY):
        super().__init__()
        muscles, activation, impedance, reference, ctrl, deadzone, transferred = controller
        ff, intent, fb_gain, peak, strength, delay, period = motor
        ticks = block_s / period
        if abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1:
            raise ValueError(f"block_s={block_s!r} must be a whole number of the control "
                             f"period {period!r} s")
        if transferred and arm.eq18 is None:
            raise ValueError("transferred=True needs eq (18)'s constants in arm (endpoint)")
        self._arm, self._ticks, self._period = arm, int(round(ticks)), float(period)
        self._accuracy = float(accuracy)
        basis, basis_tau = controller_bases(ctrl)
        m, n_ctrl = arm.m, 6 + 2 * (basis.size + basis_tau.size)
        sizes = [8, 4, n_ctrl, 2 * m, arm.semg_size, m, 2, 2 * (delay + 1) if delay else 0]
        self._layout = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self._constants = fused_constants(*controller)
        self._match_args = matching_constants(reference)
        self._human_estimate = impedance_estimate_constants(activation, muscles, impedance)
        self._transferred = bool(transferred)
        # tables of the trajectories at the control instants and the sEMG samples
        ticks_t = np.arange(int(math.ceil(duration_s / period)) + self._ticks + 1) * period
        samples_t = np.arange(int(math.ceil(duration_s * arm.samples.fs)) + 2 * int(
            math.ceil(block_s * arm.samples.fs)) + 2) * (1.0 / arm.samples.fs)
        self._span = ticks_t[-self._ticks - 1]

        def table(trajectory, times, derivatives=0):
            rows = [trajectory.vector_values(times)]
            for order in range(1, derivatives + 1):
                rows.append(trajectory.derivative(order).vector_values(times))
            return np.ascontiguousarray(np.vstack(rows).T)

        self._tables = (np.ascontiguousarray(desired(ticks_t)), table(intent, ticks_t, 2),
                        table(ff, ticks_t), table(cocontraction, ticks_t)[:, 0],
                        table(intent, samples_t, 2), table(ff, samples_t),
                        table(cocontraction, samples_t)[:, 0], *arm.samples.tables())
        A, B, C = (np.asarray(a, float) for a in observer)
        self._obs_c = C
        amplitude, frequency, phase = (np.asarray(a, float) for a in disturbance)
        command = (np.asarray(fb_gain, float), np.asarray(peak, float), float(strength))
        # without eq (18), placeholders of its types (the kernels compile once for both)
        self._eq18 = arm.eq18 if arm.eq18 is not None else (1.0, 1.0, np.zeros(2))
        self._args = (self._layout, float(period), 1.0 / arm.samples.fs, *self._tables,
                      *command, amplitude, frequency, phase, A, B, C, arm.arm, arm.human,
                      arm.semg, self._eq18, self._transferred, self._constants)
        self._derivative_constants = (amplitude, frequency, phase, A, B, arm.arm)
        self._step = section_v_block_kernel.for_scalar(float)
        self._motor = (*command, delay > 0)
        controller_rest = np.zeros(n_ctrl)
        if deadzone is not None:
            controller_rest[2:4] = deadzone_kernel(np.zeros(2), *deadzone_constants(deadzone))
        rest = np.concatenate([np.zeros(12), controller_rest, arm.human_rest,
                               np.zeros(arm.semg_size), np.zeros(m), arm.floor,
                               np.zeros(sizes[-1])])
        self._X = self.DeclareDiscreteState(rest)
        self.DeclarePeriodicDiscreteUpdateEvent(block_s, 0.0, self._update)
        self._declare_outputs(m, transferred, 2 * basis.size)

    # ----------------------------------------------------------------------------------------
    def set_rest(self, context, q):
        """Both arms at rest at the joint angles ``q`` (2, rad), the observer settled there."""
        q = np.asarray(q, float)
        ctx = self.GetMyMutableContextFromRoot(context)
        X = ctx.get_discrete_state(self._X).CopyToVector()
        X[:12] = np.concatenate([q, q, np.zeros(4), q, np.zeros(2)])
        ctx.SetDiscreteState(self._X, X)

    def derivative_args(self, applied, human) -> tuple:
        """``loop_derivative``'s arguments after (t, y) for the held torque ``applied`` (2, N m)
        and the activation state ``human`` ([u_n, a])."""
        return (np.asarray(applied, float), np.asarray(human, float),
                *self._derivative_constants)

    def _update(self, context, discrete_state):
        t = context.get_time()
        if t > self._span:
            raise RuntimeError(f"FusedSectionVLoop: t={t:.4f} s is past the tables' span "
                               f"{self._span:.4f} s (duration_s of the scenario)")
        X = self._step(t, self._ticks, context.get_discrete_state(self._X).CopyToVector(),
                       *self._args)
        if X[-1] > self._accuracy:
            raise RuntimeError(
                f"FusedSectionVLoop: an RK3 step between t={t:.4f} s and "
                f"{t + self._ticks * self._period:.4f} s has an error estimate of {X[-1]:.3g}, "
                f"above the accuracy {self._accuracy:g} at which simulate's error control "
                f"takes smaller steps than the fast path's: {TOO_STIFF} here; build it with "
                f"fast=False (the scripts' --modular)")
        discrete_state.set_value(self._X, X[:-1])

    # ----------------------------------------------------------------------------------------
    def _k(self, context):
        return min(int(round(context.get_time() / self._period)),
                   self._tables[0].shape[0] - 1)

    def _declare_outputs(self, m, transferred, w_size):
        calc = section_v_outputs_kernel.for_scalar(float)
        arm, tables = self._arm, self._tables
        constants = (self._layout, *tables[:4], *self._motor, self._obs_c, arm.excitation,
                     arm.hill, arm.g, self._human_estimate, self._match_args, self._eq18,
                     self._transferred, w_size)
        everything = self.DeclareVectorOutputPort(
            "outputs", sum(output_size(name, m) for name in OUTPUT_ORDER),
            lambda c, o: o.SetFromVector(calc(self._k(c), c.get_discrete_state(
                self._X).value(), *constants)),
            prerequisites_of_calc={self.discrete_state_ticket(self._X)})
        ticket = {everything.cache_entry().ticket()}
        lo = 0
        for name in OUTPUT_ORDER:
            size = output_size(name, m)
            if transferred or name not in ("endpoint_stiffness", "stiffness", "viscosity"):
                self.DeclareVectorOutputPort(
                    name, size, lambda c, o, lo=lo, hi=lo + size: o.SetFromVector(
                        everything.Eval(c)[lo:hi]), prerequisites_of_calc=ticket)
            lo += size
