"""The Section V loop as one discrete system: the fast path's whole-loop form.

``FusedCoupledArm`` and ``FusedUpperLimbController`` (the form ``build_upper_limb(...,
fast=True)`` falls back on, see ``whole_loop_fusable``) still leave Drake integrating the arms and
the high-gain observer, two steps per millisecond with the active human (the 1 kHz control
samples and the 1024 Hz sEMG samples cut the steps), with a Python derivative at every stage.
``FusedSectionVLoop`` holds every state of the active-human loop in one discrete vector,

    X = [x (8: q_e, q_h, v_e, v_h), pi (4: observer), controller (``fused_update_kernel``'s x),
         [u_n, a] (activation state), sEMG filter state, envelope, eq (16)'s K,
         motor delay line (2 (N + 1), N = neural delay in control periods)],

and advances it one block of control periods per update (a block is the logging period, so the
loggers read X at the instants it holds: Drake publishes before it updates). Each control period
t_k -> t_k+1 does what Drake does to the modular diagram in that interval, in the same order and
with the same functions:

1. the updates due at t_k, each on the values from before them: the controller sample
   (``fused_update_kernel``, on eq (18) of the held K), one step of the human's activation
   (``human_activation_kernel``), the motor control's delay line and, when an sEMG sample falls
   on t_k, that sample (``semg_sample_kernel``, reading the delay line before it moves);
2. Drake's RK3 (``RungeKutta3Integrator``: x_a = x_0 + h/2 k_0, x_b = x_0 - h k_0 + 2 h k_a,
   x_1 = x_0 + h/6 (k_0 + 4 k_a + k_b)) of [x, pi] up to each sEMG sample inside the period,
   the sample, and on to t_k+1. The derivative is ``coupled_arm_kernel`` with the held torque
   plus the disturbance A sin(w t + phi) (Drake's ``Sine``) and the observer's A pi + B q_e
   (``observer_matrices``).

The human's command at each sample is ``motor_command_kernel`` of the feed-forward and the delayed
feedback (``feedback_matrix``); the human's intent, feed-forward and co-contraction command are
tables of the same trajectories at the control and sEMG instants. ``FusedEq19Loop`` does the same
for eq (19)'s loop: the arm alone, the controller on the precomputed envelope, one RK3 step per
control period.

So each loop equals its modular diagram to round-off wherever ``simulate``'s error-controlled RK3
takes exactly the event-to-event steps, that is, wherever its error estimate stays within the
accuracy. Both loops check this at every step and stop with an error naming the fix
(``TOO_STIFF``, ``--modular``) otherwise, for instance for a much faster observer. Signals that
jump inside a step (the joint-sensor and actuator faults) make the modular diagram take smaller
steps, so ``build_upper_limb`` keeps the system-level fused form for them. The update at a
block start t_b stores X(t_b + block): the loggers read X at t_b before that update (where it is
exact), but between block starts the outputs, and the final context of a run that stops inside a
block, are up to one block ahead (a recording drawn at 30 Hz runs up to one block early). Float
only, like the modular active loop.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from exo_drake.control.adaptive import controller_bases, weight_norms
from exo_drake.control.fused import applied_at_rest, fused_constants, fused_update_kernel
from exo_drake.control.reference_model import matching_constants, matching_kernel
from exo_drake.experiments.fused_arm import (
    FusedArmConstants,
    coupled_arm_kernel,
    human_activation_kernel,
    semg_sample_kernel,
)
from exo_drake.human.arm_chain import impedance_estimate_constants, impedance_estimate_kernel
from exo_drake.human.motor_control import motor_command_kernel
from exo_drake.human.muscle import hill_constants, hill_kernel
from exo_drake.human.muscle_control import (
    excitations_kernel,
    joint_torque_matrix,
    true_joint_stiffness_kernel,
)
from exo_drake.human.stiffness_transfer import endpoint_truth_kernel, transferred_impedance_kernel
from exo_drake.kernels import kernel
from exo_drake.rk3 import rk3_combine, rk3_stage
from exo_drake.robot.plants import (
    TwoLinkParams,
    two_link_acceleration_kernel,
    two_link_coefficients,
)
from exo_drake.scalar import clip, matvec, result_array, row_dot
from exo_drake.simulation import DEFAULT_ACCURACY, SlicedLogger


TOO_STIFF = "the loop is too stiff for the fast path"
"""In the error of a run whose event-to-event steps are too coarse (module docstring)."""


@kernel
def loop_derivative(t, y, applied, human, amplitude, frequency, phase, obs_a, obs_b, arm):
    """d/dt [x, pi] (module docstring, step 2) with the controller's held torque ``applied``
    and the activation state ``human``; ``arm``: ``coupled_arm_kernel``'s constants. With x of
    4 entries ([q, v] of eq (19)'s arm alone, ``FusedEq19Loop``): that arm's closed form with
    ``arm``'s exoskeleton limit and coefficients (its other entries are placeholders). The
    actuation and the observer's A pi + B q_e as loops (each whole-array operation would
    allocate its result, at every RK3 stage)."""
    tau = result_array(applied.shape[0], y, applied)
    for i in range(applied.shape[0]):
        tau[i] = applied[i] + amplitude[i] * np.sin(frequency[i] * t + phase[i])
    n = y.shape[0] - 4
    if n == 8:
        dx = coupled_arm_kernel(y[:8], tau, human, *arm)
    else:
        limit = arm[1]
        dx = np.concatenate((y[2:4], two_link_acceleration_kernel(
            y[:2], y[2:4], clip(tau, -limit, limit), arm[4], arm[5], arm[6], arm[7], arm[8],
            arm[9])))
    out = result_array(y.shape[0], y, dx)
    for i in range(n):
        out[i] = dx[i]
    for i in range(obs_a.shape[0]):
        out[n + i] = row_dot(obs_a, i, y[n:]) + row_dot(obs_b, i, y[:2])
    return out


@kernel
def rk3_step(t, h, y, applied, human, amplitude, frequency, phase, obs_a, obs_b, arm):
    """One step of Drake's RK3 (``exo_drake.rk3``) of y = [x, pi]: (y_1, its error estimate).
    One call site of the derivative: each call site is compiled (and inlined) once more."""
    k = np.empty((3, y.shape[0]))
    for stage in range(3):
        t_s, y_s = rk3_stage(stage, t, h, y, k)
        k[stage] = loop_derivative(t_s, y_s, applied, human, amplitude, frequency, phase,
                                   obs_a, obs_b, arm)
    return rk3_combine(y, h, k)


@kernel
def human_feedback(k, y, table_intent, fb_gain):
    """The motor control's feedback before its delay at row k of the intent table, with the
    limb state [q_h, v_h] in y (``feedback_matrix``): fb_gain [intent, q_h, v_h], summed in
    that order without building the vector."""
    intent = table_intent[k]
    out = result_array(fb_gain.shape[0], y, fb_gain)
    for i in range(fb_gain.shape[0]):
        total = 0.0 * y[0]
        for j in range(intent.shape[0]):
            total += fb_gain[i, j] * intent[j]
        for j in range(4):
            total += fb_gain[i, intent.shape[0] + j] * y[2 + j + 2 * (j // 2)]
        out[i] = total
    return out


@kernel
def human_command(k, y, buffer, table_ff, table_intent, fb_gain, peak, strength, delayed):
    """The motor control's torque demand at row k of the tables with the limb state in y: the
    feed-forward plus the delay line's output (``delayed``) or the feedback now."""
    if delayed:
        feedback = buffer[:2]
    else:
        feedback = human_feedback(k, y, table_intent, fb_gain)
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
    no_impedance = np.zeros(4)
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
            impedance = no_impedance
        ctrl = fused_update_kernel(y[:2], matvec(obs_c, y[8:12]), desired[k], X[ie:ik], y[:2],
                                   impedance[:2], impedance[2:], X[ic:ih], *ctrl_c)
        human = human_activation_kernel(demand, tick_co[k], y[2:4], X[ih:isg], *human_c)
        feedback = human_feedback(k, y, tick_intent, fb_gain)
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


@kernel
def eq19_block_kernel(t, ticks, X, layout, period, desired, envelope, placeholder, amplitude,
                      frequency, phase, obs_a, obs_b, obs_c, arm, ctrl_c):
    """``ticks`` control periods of eq (19)'s loop, X = [q, v, pi, controller] (``layout``: the
    start of each part), from t: the controller sample on the held envelope (``envelope``, one
    row per control instant: the recording is open loop) and one RK3 step of [q, v, pi] per
    period (nothing else cuts the steps). Returns X after them and the largest error estimate."""
    ic, iend = layout[2], layout[3]
    X = X.copy()
    worst = 0.0
    k0 = int(round(t / period))
    zero = np.zeros(2)
    for i in range(ticks):
        k = k0 + i
        tk = t if i == 0 else k * period
        y = X[:ic].copy()
        ctrl = fused_update_kernel(y[:2], matvec(obs_c, y[4:8]), desired[k], envelope[k], y[:2],
                                   zero, zero, X[ic:iend], *ctrl_c)
        X[ic:iend] = ctrl
        y, error = rk3_step(tk, (k + 1) * period - tk, y, ctrl[2:4], placeholder, amplitude,
                            frequency, phase, obs_a, obs_b, arm)
        worst = max(worst, error)
        X[:ic] = y
    return np.append(X, worst)


EQ19_OUTPUTS = ("state", "velocity_estimate", "torque_command", "applied_torque",
                "weight_norms", "z2_estimate", "lambda", "activation", "joint_torque", "sti",
                "eq11_stiffness", "eq11_viscosity")
"""``eq19_outputs_kernel``'s entries in order (``output_size``)."""


@kernel
def eq19_outputs_kernel(k, X, layout, desired, envelope, obs_c, human_estimate, match, w_size):
    """Every output of ``FusedEq19Loop`` (``EQ19_OUTPUTS``) from X at control instant k."""
    ic = layout[2]
    q = X[:2]
    v_hat = obs_c @ X[4:8]
    ctrl = X[ic:layout[3]]
    a, torque, sti, k_l, c_l = impedance_estimate_kernel(envelope[k], q, *human_estimate)
    quantities = matching_kernel(q, v_hat, desired[k], k_l, c_l, torque, ctrl[4:6], *match)
    weights = ctrl[6:]
    return np.concatenate((X[:4], v_hat, ctrl[:4], weight_norms(weights[:w_size],
                           weights[w_size:]), quantities[6:10], a, torque, sti, k_l, c_l))


OUTPUT_ORDER = ("exo_state", "human_state", "positions", "velocity_estimate", "torque_command",
                "applied_torque", "weight_norms", "z2_estimate", "lambda", "activation",
                "joint_torque", "sti", "eq11_stiffness", "eq11_viscosity", "human_activation",
                "excitation", "muscle_joint_torque", "semg_envelope", "cuff_torque",
                "true_stiffness", "handle_force", "true_endpoint_stiffness", "endpoint_stiffness",
                "stiffness", "viscosity")
"""``section_v_outputs_kernel``'s entries in order (``output_size``)."""


def output_size(name: str, m: int) -> int:
    """The size of output ``name`` with m muscles."""
    if name in ("activation", "human_activation", "excitation", "semg_envelope"):
        return m
    return 4 if name in ("exo_state", "human_state", "positions", "state") else 2


@kernel
def section_v_outputs_kernel(k, X, layout, desired, tick_intent, tick_ff, tick_co, fb_gain, peak,
                             strength, delayed, obs_c, excitation, hill, g, strap, lengths,
                             human_estimate, match, eq18, transferred, w_size):
    """Every output of ``FusedSectionVLoop`` (``OUTPUT_ORDER``) from X at control instant k,
    as the modular blocks compute them: the arms' states, the observer's x2_hat, the
    controller's torques and weight norms, the reference model's z2_hat and Lambda
    (``matching_kernel``), eqs (1), (9)-(12) of the envelope, the human's activation,
    excitations and muscle torque, the envelope, the truth the modular loop logs (the cuffs'
    torque ``strap`` x, ``true_joint_stiffness_kernel``, ``endpoint_truth_kernel`` of the
    human arm's link ``lengths``), eq (16)'s K and eq (18)."""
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
    cuff = strap @ y[:8]
    true_k = true_joint_stiffness_kernel(a_h, q_h, g, *hill)
    weights = ctrl[6:]
    return np.concatenate((
        y[np.array([0, 1, 4, 5])], y[np.array([2, 3, 6, 7])], y[:4], v_hat, ctrl[:4],
        weight_norms(weights[:w_size], weights[w_size:]), quantities[6:10], a, torque, sti, k_l,
        c_l, a_h, u, g @ force, env, cuff, true_k,
        endpoint_truth_kernel(cuff, true_k, q_h, lengths[0], lengths[1]), K, eq18_out))


def trajectory_table(trajectory, times, derivatives: int = 0) -> np.ndarray:
    """(len(times), size x (derivatives + 1)): the trajectory and its first ``derivatives``
    derivatives at ``times``, one row per time (held at the ends, as a ``TrajectorySource``)."""
    rows = [trajectory.vector_values(times)]
    for order in range(1, derivatives + 1):
        rows.append(trajectory.derivative(order).vector_values(times))
    return np.ascontiguousarray(np.vstack(rows).T)


def control_instants(duration_s: float, period: float, ticks: int) -> np.ndarray:
    """The control instants a ``BlockLoop`` of ``ticks`` periods per block tabulates over
    ``duration_s``: one block past the end."""
    return np.arange(int(math.ceil(duration_s / period)) + ticks + 1) * period


def semg_instants(duration_s: float, block_s: float, fs: float) -> np.ndarray:
    """The sEMG sample instants ``FusedSectionVLoop`` tabulates: two blocks past the end."""
    return np.arange(int(math.ceil(duration_s * fs)) + 2 * int(math.ceil(block_s * fs))
                     + 2) * (1.0 / fs)


def section_v_human_tables(desired, intent, ff, cocontraction, ticks_t, samples_t) -> tuple:
    """``FusedSectionVLoop``'s tables of the human's plan: the desired state (``desired(t)``),
    the intent with two derivatives, the feed-forward and the co-contraction command at the
    control instants ``ticks_t`` and then (but the desired state) at the sEMG samples
    ``samples_t``."""
    table = trajectory_table
    return (np.ascontiguousarray(desired(ticks_t)), table(intent, ticks_t, 2), table(ff, ticks_t),
            table(cocontraction, ticks_t)[:, 0], table(intent, samples_t, 2),
            table(ff, samples_t), table(cocontraction, samples_t)[:, 0])


def _controller_rest(n_ctrl: int, deadzone) -> np.ndarray:
    """``fused_update_kernel``'s state at rest: zero torques, the deadzone's output of zero."""
    rest = np.zeros(n_ctrl)
    rest[2:4] = applied_at_rest(deadzone)
    return rest


class BlockLoop(LeafSystem):
    """What the fused loops share: one discrete state X advanced by ``self._step(t, ticks, X,
    *self._args)`` once per block of ``ticks`` control periods (the kernel returns X and its
    largest RK3 error estimate), tables indexed by the control instant, and every output sliced
    from one kernel's vector Y = calc(k, X) (``_declare_outputs``).

    Y is discrete state too, computed wherever X is set: by each update for the instant its X
    holds, and by ``_set_X`` (``set_rest``, ``set_posture``; in a default context, Y of the
    default X, or NaN where the kernel cannot evaluate it). So the loggers and every output
    port read state, with no Python callback at the log instants (the callback, the kernel's
    dispatch and the copy into the output cost about twice the kernel's own work at every
    10 ms log of the Section V loop). Y equals calc(k(t), X) at the block starts, where the
    loggers read it; inside a block both are up to a block ahead (the class docstrings)."""

    def __init__(self, block_s: float, period: float, duration_s: float, accuracy: float):
        super().__init__()
        ticks = block_s / period
        if abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1:
            raise ValueError(f"block_s={block_s!r} must be a whole number of the control "
                             f"period {period!r} s")
        self._block, self._ticks, self._period = float(block_s), int(round(ticks)), float(period)
        self._accuracy = float(accuracy)
        self._ticks_t = control_instants(duration_s, period, self._ticks)
        self._span = self._ticks_t[-self._ticks - 1]

    def _declare_state(self, rest):
        self._rest = np.asarray(rest, float)
        self._X = self.DeclareDiscreteState(self._rest)
        self.DeclarePeriodicDiscreteUpdateEvent(self._block, 0.0, self._update)

    def _update(self, context, discrete_state):
        t, name = context.get_time(), type(self).__name__
        if t > self._span:
            raise RuntimeError(f"{name}: t={t:.4f} s is past the tables' span "
                               f"{self._span:.4f} s (duration_s of the scenario)")
        X = self._step(t, self._ticks, context.get_discrete_state(self._X).CopyToVector(),
                       *self._args)
        self._check(t, X[-1])
        X = X[:-1]
        discrete_state.set_value(self._X, X)
        discrete_state.set_value(self._Y, self._outputs_of(t + self._block, X))

    def _check(self, t, worst):
        """Raises unless the block's largest RK3 error estimate ``worst`` is within the
        accuracy (the kernels' extra entry)."""
        if worst > self._accuracy:
            raise RuntimeError(
                f"{type(self).__name__}: an RK3 step between t={t:.4f} s and "
                f"{t + self._ticks * self._period:.4f} s has an error estimate of {worst:.3g}, "
                f"above the accuracy {self._accuracy:g} at which simulate's error control "
                f"takes smaller steps than the fast path's: {TOO_STIFF} here; build it with "
                f"fast=False (the scripts' --modular)")

    def _outputs_of(self, t, X):
        """Y of the state X at time t: the outputs kernel at the control instant of t (held at
        the tables' end)."""
        k = min(int(round(t / self._period)), self._ticks_t.shape[0] - 1)
        return self._calc(k, X, *self._calc_constants)

    def _declare_outputs(self, calc, constants, names, sizes, skip=()):
        """Y = ``calc(k, X, *constants)`` as discrete state, an ``outputs`` port of it and one
        port per entry of ``names`` (of ``sizes``) but ``skip``."""
        self._calc, self._calc_constants = calc, constants
        try:
            rest = self._outputs_of(0.0, self._rest)
        except ArithmeticError:     # e.g. the arms straight, where eq (16)'s inverse is singular
            rest = np.full(sum(sizes), np.nan)
        self._Y = self.DeclareDiscreteState(rest)
        self.DeclareStateOutputPort("outputs", self._Y)
        ticket = {self.discrete_state_ticket(self._Y)}
        lo = 0
        self._slices = {}
        for name, size in zip(names, sizes):
            self._slices[name] = (lo, lo + size)
            if name not in skip:
                self.DeclareVectorOutputPort(
                    name, size, lambda c, o, lo=lo, hi=lo + size: o.SetFromVector(
                        c.get_discrete_state(self._Y).value()[lo:hi]),
                    prerequisites_of_calc=ticket)
            lo += size

    def add_loggers(self, builder, period_s: float, names: dict) -> dict:
        """One Drake logger of the ``outputs`` port, read as one log per entry of ``names``
        (log name -> output name; ``SlicedLogger``)."""
        logger = LogVectorOutput(self.GetOutputPort("outputs"), builder, period_s)
        return {log: SlicedLogger(logger, *self._slices[output]) for log, output in names.items()}

    def _state_of(self, context) -> np.ndarray:
        """A copy of X in ``context`` (this system's or the root's)."""
        return self.GetMyContextFromRoot(context).get_discrete_state(self._X).CopyToVector()

    def _set_X(self, context, X):
        """X in the root ``context`` and the outputs Y of it at the context's time."""
        ctx = self.GetMyMutableContextFromRoot(context)
        X = np.asarray(X, float)
        ctx.SetDiscreteState(self._X, X)
        ctx.SetDiscreteState(self._Y, self._outputs_of(ctx.get_time(), X))

    def _set_rest(self, context, y):
        X = self._state_of(context)
        X[:y.shape[0]] = y
        self._set_X(context, X)


class FusedSectionVLoop(BlockLoop):
    """The whole active-human Section V loop in one discrete state (module docstring).

    ``arm``: ``FusedArmConstants`` of the arms, the human's muscles and the sEMG chain;
    ``controller``: ``FusedUpperLimbController``'s arguments (muscles, activation, impedance,
    reference, controller, deadzone, transferred); ``motor``: (feed-forward trajectory, intent
    trajectory, feedback matrix, peak torque, strength, delay steps, period); ``observer``:
    (A, B, C) of the high-gain observer; ``disturbance``: (amplitude, frequency, phase) of
    Drake's ``Sine``; ``desired``: a function t -> [q_d, q_d', q_d''] (vectorised over t, (n, 6));
    ``cocontraction``: the co-contraction command trajectory; ``block_s``: the update period
    (a whole number of control periods); ``duration_s``: the tables' span; ``human_tables``:
    ``section_v_human_tables`` of these trajectories at ``control_instants`` and
    ``semg_instants``, when the caller already has them (a study's runs share one plan:
    ``exo_drake.experiments.upper_limb.section_v_loop``), else computed here.

    Outputs: ``exo_state``, ``human_state`` ([q, v], 4 each), ``positions`` ([q_e, q_h]),
    ``velocity_estimate``, ``torque_command``, ``applied_torque``, ``weight_norms``,
    ``z2_estimate``, ``lambda``, the sEMG impedance estimate (``activation``, ``joint_torque``,
    ``sti``, ``eq11_stiffness``, ``eq11_viscosity``), ``human_activation``, ``excitation``,
    ``muscle_joint_torque``, ``semg_envelope``, the truth beside the estimates (``cuff_torque``
    on the exoskeleton's joints, ``true_stiffness`` of the human's joints, ``handle_force``,
    ``true_endpoint_stiffness``: ``exo_drake.robot.straps``, ``TrueJointStiffness`` and
    ``EndpointTruth`` in the modular loop) and, with eq (18), ``endpoint_stiffness``,
    ``stiffness`` and ``viscosity`` (eq (18) at the exoskeleton's angles).
    """

    def __init__(self, arm: FusedArmConstants, controller: tuple, motor: tuple, observer: tuple,
                 disturbance: tuple, desired, cocontraction, block_s: float, duration_s: float,
                 accuracy: float = DEFAULT_ACCURACY, human_tables: tuple | None = None):
        muscles, activation, impedance, reference, ctrl, deadzone, transferred = controller
        ff, intent, fb_gain, peak, strength, delay, period = motor
        super().__init__(block_s, period, duration_s, accuracy)
        if transferred and arm.eq18 is None:
            raise ValueError("transferred=True needs eq (18)'s constants in arm (endpoint)")
        self._arm = arm
        basis, basis_tau = controller_bases(ctrl)
        m, n_ctrl = arm.m, 6 + 2 * (basis.size + basis_tau.size)
        sizes = [8, 4, n_ctrl, 2 * m, arm.semg_size, m, 2, 2 * (delay + 1) if delay else 0]
        self._layout = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self._constants = fused_constants(*controller)
        self._match_args = matching_constants(reference)
        self._human_estimate = impedance_estimate_constants(activation, muscles, impedance)
        self._transferred = bool(transferred)
        if human_tables is None:
            human_tables = section_v_human_tables(
                desired, intent, ff, cocontraction, self._ticks_t,
                semg_instants(duration_s, block_s, arm.samples.fs))
        self._tables = (*human_tables, *arm.samples.tables())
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
        self._declare_state(np.concatenate([
            np.zeros(12), _controller_rest(n_ctrl, deadzone), arm.human_rest,
            np.zeros(arm.semg_size), np.zeros(m), arm.floor, np.zeros(sizes[-1])]))
        self._declare_outputs(
            section_v_outputs_kernel.for_scalar(float),
            (self._layout, *self._tables[:4], *self._motor, self._obs_c, arm.excitation,
             arm.hill, arm.g, arm.arm[0], arm.lengths, self._human_estimate, self._match_args,
             self._eq18,
             self._transferred, 2 * basis.size), OUTPUT_ORDER,
            [output_size(name, m) for name in OUTPUT_ORDER],
            () if transferred else ("endpoint_stiffness", "stiffness", "viscosity"))

    # ----------------------------------------------------------------------------------------
    def set_rest(self, context, q):
        """Both arms at rest at the joint angles ``q`` (2, rad), the observer settled there."""
        q = np.asarray(q, float)
        self._set_rest(context, np.concatenate([q, q, np.zeros(4), q, np.zeros(2)]))

    def derivative_args(self, applied, human) -> tuple:
        """``loop_derivative``'s arguments after (t, y) for the held torque ``applied`` (2, N m)
        and the activation state ``human`` ([u_n, a])."""
        return (np.asarray(applied, float), np.asarray(human, float),
                *self._derivative_constants)


class FusedEq19Loop(BlockLoop):
    """Eq (19)'s Section V loop (the human as added mass, its sEMG open loop) in one discrete
    state X = [q, v (the arm), pi (the observer), the controller's state], advanced by
    ``eq19_block_kernel``: each control period the controller sample and one RK3 step of
    ``loop_derivative`` on the arm alone, as Drake steps the modular diagram (the control
    instants are its only events).

    ``plant``: the exoskeleton with the human's mass (``UpperLimbScenario.plant_params()``);
    ``controller``: ``FusedUpperLimbController``'s arguments (``transferred=False``);
    ``observer``, ``disturbance``, ``desired``, ``block_s``, ``duration_s``: as
    ``FusedSectionVLoop``; ``envelope``: the processed sEMG as a trajectory (the precomputed
    envelope's playback); ``period``: the control period.
    Outputs (``EQ19_OUTPUTS``): ``state`` [q, v], ``velocity_estimate``, ``torque_command``,
    ``applied_torque``, ``weight_norms``, ``z2_estimate``, ``lambda`` and eqs (1), (9)-(12) of
    the envelope.
    """

    def __init__(self, plant: TwoLinkParams, controller: tuple, observer: tuple,
                 disturbance: tuple, desired, envelope, block_s: float, duration_s: float,
                 period: float, accuracy: float = DEFAULT_ACCURACY):
        muscles, activation, impedance, reference, ctrl, deadzone, transferred = controller
        if transferred:
            raise ValueError("eq (19)'s loop reads eqs (11)-(12): transferred must be False")
        super().__init__(block_s, period, duration_s, accuracy)
        basis, basis_tau = controller_bases(ctrl)
        n_ctrl, m = 6 + 2 * (basis.size + basis_tau.size), len(muscles.names)
        self._layout = np.array([0, 4, 8, 8 + n_ctrl], dtype=np.int64)
        tables = (np.ascontiguousarray(desired(self._ticks_t)),
                  np.ascontiguousarray(envelope.vector_values(self._ticks_t).T))
        limit = np.asarray(plant.effort_limit, float)
        coefficients = two_link_coefficients(plant)
        # coupled_arm_kernel's argument types, the human's entries placeholders: one compiled
        # loop_derivative serves both loops
        arm = (np.zeros((2, 8)), limit, limit, joint_torque_matrix(muscles), *coefficients,
               *coefficients, *hill_constants(muscles))
        A, B, C = (np.asarray(a, float) for a in observer)
        amplitude, frequency, phase = (np.asarray(a, float) for a in disturbance)
        self._args = (self._layout, float(period), *tables, np.zeros(2 * m), amplitude,
                      frequency, phase, A, B, C, arm, fused_constants(*controller))
        self._step = eq19_block_kernel.for_scalar(float)
        self._declare_state(np.concatenate([np.zeros(8), _controller_rest(n_ctrl, deadzone)]))
        self._declare_outputs(
            eq19_outputs_kernel.for_scalar(float),
            (self._layout, *tables, C, impedance_estimate_constants(activation, muscles,
                                                                    impedance),
             matching_constants(reference), 2 * basis.size), EQ19_OUTPUTS,
            [output_size(name, m) for name in EQ19_OUTPUTS])

    def set_rest(self, context, q):
        """The arm at rest at the joint angles ``q`` (2, rad), the observer settled there."""
        q = np.asarray(q, float)
        self._set_rest(context, np.concatenate([q, np.zeros(2), q, np.zeros(2)]))
