"""Zhang et al.'s Section 4 loop as one discrete system: the lower-limb fast path's whole-loop form.

``build_lower_limb(..., fast=True)`` builds, where it can (``whole_loop_fusable`` in
``exo_drake.experiments.lower_limb``), the whole closed loop as one ``FusedLegLoop`` with every
state in one discrete vector,

    X = [y (the plant: [q_e, v_e], or [q_e, q_h, v_e, v_h] with the active human),
         controller memory ([torque command (2), ``LegControlLaw``'s state, the supervisor's
         latch (8) and consistency window (8), the sensor's previous velocity (2, when the robot
         estimates the interaction torque)]),
         the motor control's delay line (2 (N + 1), N = neural delay in control periods)],

advanced one block of control periods per update (a block is the logging period, so the loggers
read X at the instants it holds). Each control period t_k -> t_k+1 does what Drake does to the
modular diagram in that interval, in the same order and with the same functions:

1. the updates due at t_k, each on the values from before them: the torque the joints receive
   (``safe_torque_kernel`` of the held command and latch), the interaction torque the robot
   reads (``interaction_estimate_kernel`` of it, or the straps or the kinematic human's coupling
   read directly), the supervisor's rules on the held command (``supervise_kernel``), the
   controller (``leg_law_kernel``) and the motor control's delay line;
2. one step of Drake's RK3 (``exo_drake.rk3``) of y to t_k+1, the derivative
   ``leg_loop_derivative``: the safe torque (the holding brake reads y at every stage), the
   joint friction, the disturbance A sin(w t + phi) (Drake's ``Sine``), the straps (eqs (6)-(8),
   ``strap_gain``) or the kinematic human's coupling K_imp (theta_d - theta), the human's
   command (``motor_command_kernel``), the effort limits the continuous plant clamps to, and
   each chain's closed-form forward dynamics (``two_link_acceleration_kernel``).

The desired gait, the human's intent and its feed-forward are tables of the same trajectories at
every stage time (the half control period grid), the emergency switch one at the control
instants. So the loop equals its modular diagram to round-off wherever ``simulate``'s
error-controlled RK3 takes exactly the control-period steps, that is, wherever its error estimate
stays within the accuracy; every step's estimate is checked, and the run stops with an error
naming the fix (``TOO_STIFF``, ``--modular``) otherwise. Signals that jump inside a step (the
joint-sensor and actuator faults) make the modular diagram take smaller steps, so the builder
keeps the controller-level fused form (``exo_drake.control.fused_leg``) for them. As in the
Section V loops (``exo_drake.experiments.fused_loop``), the outputs between block starts and the
final context of a run that stops inside a block are up to one block ahead. Double only; the
modular diagram is the one to inspect and linearise.
"""

from __future__ import annotations

import numpy as np

from exo_drake.control.variable_impedance import GAINS_AT, N_FIXED, LegControlLaw, leg_law_kernel
from exo_drake.experiments.fused_arm import STATE_ORDER
from exo_drake.experiments.fused_loop import TOO_STIFF, BlockLoop
from exo_drake.human.motor_control import (
    HumanParams,
    feedback_matrix,
    feedforward_trajectory,
    motor_command_kernel,
)
from exo_drake.kernels import kernel
from exo_drake.rk3 import rk3_adjust, rk3_attempt, rk3_combine, rk3_stage
from exo_drake.robot.interaction_sensor import interaction_estimate_kernel, sensor_noise
from exo_drake.robot.plants import (
    TwoLinkParams,
    two_link_acceleration_kernel,
    two_link_coefficients,
)
from exo_drake.robot.safety import (
    SafetyParams,
    brake_gain,
    safe_torque_kernel,
    stop_events,
    supervise_kernel,
    supervise_limits,
)
from exo_drake.robot.straps import StrapParams, strap_gain
from exo_drake.scalar import clip
from exo_drake.piecewise import piecewise_arrays, piecewise_value
from exo_drake.simulation import DEFAULT_ACCURACY, DEFAULT_MAX_STEP_S, initial_step_target

HUMAN_MODES = ("kinematic", "active", "none")
"""``FusedLegLoop``'s ``human_model`` codes (``LowerLimbScenario.human_model``)."""
EXO = np.array([0, 1, 4, 5])
"""Where the exoskeleton's [q, v] sits in the active loop's y = [q_e, q_h, v_e, v_h]."""
HUMAN = np.array([2, 3, 6, 7])
MIN_STEP_S = 1e-12
"""Below this step the whole loop gives up (``TOO_STIFF``); Drake's own floor is lower."""


@kernel
def exo_part(y):
    """The exoskeleton's [q, v] of the plant state y."""
    if y.shape[0] == 8:
        return y[EXO]
    return y.copy()


@kernel
def human_feedback_now(t, y, intent, fb_gain):
    """The motor control's feedback before its delay (``feedback_matrix``) at time t, the human
    leg's state in y; ``intent``: (breaks, coefficients) of the intent (``piecewise_arrays``)."""
    return fb_gain @ np.concatenate((piecewise_value(intent[0], intent[1], t, 2), y[HUMAN]))


@kernel
def human_torque(t, y, buffer, ff, intent, fb_gain, peak, strength, delayed):
    """tau_h at time t: the feed-forward plus the delay line's output, or the feedback now
    without a delay (``motor_command_kernel``)."""
    if delayed:
        feedback = buffer[:2]
    else:
        feedback = human_feedback_now(t, y, intent, fb_gain)
    return motor_command_kernel(piecewise_value(ff[0], ff[1], t, 0), feedback, peak, strength)


@kernel
def interaction_now(t, y, mode, gait, k_imp, strap):
    """The true interaction torque on the exoskeleton's joints at time t: the kinematic human's
    coupling K_imp theta_d - K_imp theta, the straps, or zero unloaded."""
    if mode == 0:
        return k_imp * piecewise_value(gait[0], gait[1], t, 0) - k_imp * y[:2]
    if mode == 1:
        return strap @ y
    return np.zeros(2)


@kernel
def leg_loop_derivative(t, y, command, latch, buffer, mode, gait, intent, ff, brake,
                        torque_limit, friction, amplitude, frequency, phase, k_imp, strap,
                        fb_gain, peak, strength, delayed, exo_limit, human_limit, exo, human):
    """dy/dt at time t (module docstring, step 2) with the held ``command``, ``latch`` and
    delay line ``buffer``; ``exo``, ``human``: each chain's ``two_link_coefficients``."""
    xe = exo_part(y)
    tau = (safe_torque_kernel(latch, command, xe, brake, torque_limit) - friction * xe[2:]
           + amplitude * np.sin(frequency * t + phase))
    if mode == 2:
        return np.concatenate((xe[2:], two_link_acceleration_kernel(
            xe[:2], xe[2:], clip(tau, -exo_limit, exo_limit), *exo)))
    coupling = interaction_now(t, y, mode, gait, k_imp, strap)
    acc_e = two_link_acceleration_kernel(xe[:2], xe[2:], clip(tau + coupling, -exo_limit,
                                                              exo_limit), *exo)
    if mode == 0:
        return np.concatenate((xe[2:], acc_e))
    tau_h = clip(human_torque(t, y, buffer, ff, intent, fb_gain, peak, strength, delayed)
                 - coupling, -human_limit, human_limit)
    return np.concatenate((y[4:8], acc_e, two_link_acceleration_kernel(y[2:4], y[6:8], tau_h,
                                                                       *human)))


@kernel
def leg_tick_inputs(t, k, X, layout, mode, estimated, period, gait, noise, brake, torque_limit,
                    k_imp, strap, sensor):
    """(the torque the joints receive, the interaction torque the robot reads) at control
    instant k (time t), from X before its updates."""
    ny, im, il, ilatch, iv = layout[1], layout[1], layout[2], layout[3], layout[5]
    y = X[:ny]
    xe = exo_part(y)
    applied = safe_torque_kernel(X[ilatch:ilatch + 8], X[im:il], xe, brake, torque_limit)
    if estimated:
        measured = interaction_estimate_kernel(
            xe, X[iv:iv + 2], applied + noise[min(k, noise.shape[0] - 1)], period, *sensor)
    else:
        measured = interaction_now(t, y, mode, gait, k_imp, strap)
    return applied, measured


@kernel
def leg_block_kernel(t, ticks, X, layout, mode, estimated, period, gait, intent, ff, estop,
                     noise, limits, sensor, law, derivative, stepping):
    """``ticks`` control periods of X from t (module docstring); ``layout``: the start of each
    part of X (y, command, law state, latch, window, previous velocity, delay line, the
    integrator's ideal next step, end); ``law``: ``leg_law_kernel``'s constants;
    ``derivative``: ``leg_loop_derivative``'s from ``brake`` on; ``stepping``: (accuracy,
    largest step, smallest step). Returns X after them with one more entry: 0, or 1 where the
    error control wanted a step below the smallest."""
    ny, im, il, ilatch, iw, iv, ib, ih = (layout[1], layout[1], layout[2], layout[3],
                                          layout[4], layout[5], layout[6], layout[7])
    brake, torque_limit, k_imp, strap = derivative[0], derivative[1], derivative[6], derivative[7]
    fb_gain = derivative[8]
    accuracy, max_step, min_step = stepping
    delayed = ih > ib
    X = X.copy()
    k0 = int(round(t / period))
    for i in range(ticks):
        k = k0 + i
        tk = t if i == 0 else k * period
        y = X[:ny].copy()
        xe = exo_part(y)
        # 1. the updates due at t_k, all on the values from before them
        applied, measured = leg_tick_inputs(tk, k, X, layout, mode, estimated, period, gait,
                                            noise, brake, torque_limit, k_imp, strap, sensor)
        rules = supervise_kernel(X[ilatch:iw], X[iw:iv], tk, X[im:il], xe, estop[k], limits)
        tau, law_next = leg_law_kernel(X[il:ilatch], xe[:2], xe[2:],
                                       piecewise_value(gait[0], gait[1], tk, 2), measured, *law)
        if delayed:
            X[ib:ih] = np.concatenate((X[ib + 2:ih], human_feedback_now(tk, y, intent,
                                                                        fb_gain)))
        X[im:il], X[il:ilatch], X[ilatch:iv] = tau, law_next, rules
        if estimated:
            X[iv:ib] = xe[2:]
        # 2. Drake's error-controlled RK3 to t_k+1 with the commands just updated
        target, tc = (k + 1) * period, tk
        stages = np.empty((3, ny))
        while tc < target:
            h_max = target - tc
            attempt = X[ih]
            while True:
                step, limited = rk3_attempt(h_max, attempt, max_step)
                for stage in range(3):
                    t_s, y_s = rk3_stage(stage, tc, step, y, stages)
                    stages[stage] = leg_loop_derivative(t_s, y_s, tau, rules[:8], X[ib:ih],
                                                        mode, gait, intent, ff, *derivative)
                y_next, error = rk3_combine(y, step, stages)
                accepted, attempt = rk3_adjust(error, step, accuracy, max_step)
                if accepted:
                    if not limited:
                        X[ih] = attempt
                    break
                if attempt < min_step:
                    return np.append(X, 1.0)
            y = y_next
            tc = target if step == h_max or tc + step >= target else tc + step
        X[:ny] = y
    return np.append(X, 0.0)


OUTPUT_ORDER = ("state", "desired", "interaction_torque", "measured_interaction_torque",
                "exo_torque", "gains", "human_state", "human_torque", "intent", "safe_torque")
"""``leg_outputs_kernel``'s entries in order (``OUTPUT_SIZES``)."""
OUTPUT_SIZES = (4, 6, 2, 2, 2, 14, 4, 2, 6, 2)


@kernel
def leg_outputs_kernel(k, X, layout, mode, estimated, period, gait, intent, ff, noise, sensor,
                       derivative):
    """Every output of ``FusedLegLoop`` (``OUTPUT_ORDER``) from X at control instant k, as the
    modular loop's systems compute them (the human's entries zero without the active human)."""
    ny, il, ib, ih = layout[1], layout[2], layout[6], layout[7]
    brake, torque_limit, k_imp, strap = derivative[0], derivative[1], derivative[6], derivative[7]
    fb_gain, peak, strength = derivative[8], derivative[9], derivative[10]
    t = k * period
    y = X[:ny]
    applied, measured = leg_tick_inputs(t, k, X, layout, mode, estimated, period, gait, noise,
                                        brake, torque_limit, k_imp, strap, sensor)
    if mode == 1:
        human = np.concatenate((y[HUMAN], human_torque(t, y, X[ib:ih], ff, intent, fb_gain,
                                                       peak, strength, ih > ib),
                                piecewise_value(intent[0], intent[1], t, 2)))
    else:
        human = np.zeros(12)
    return np.concatenate((exo_part(y), piecewise_value(gait[0], gait[1], t, 2),
                           interaction_now(t, y, mode, gait, k_imp, strap), measured, applied,
                           X[il + GAINS_AT:il + N_FIXED], human, applied))


class FusedLegLoop(BlockLoop):
    """The whole lower-limb loop in one discrete state (module docstring).

    ``human_model``: one of ``HUMAN_MODES``; ``plant``: the exoskeleton's chain (with the leg's
    mass for the kinematic human); ``human``: the human leg's (active) or None; ``law``: the
    controller's ``LegControlLaw``; ``safety``: the supervisor's parameters; ``sensor``: (the
    robot's model, ``InteractionSensorParams``) when it estimates the interaction torque, else
    None; ``straps``; ``motor``: (``HumanParams``, the intent trajectory) with the active human;
    ``gait``: the desired gait [theta_d] as a trajectory (its derivatives are theta_d',
    theta_d''); ``friction_Nms`` (2);
    ``disturbance``: (amplitude, frequency, phase) of Drake's ``Sine``; ``estop``: the emergency
    switch as a trajectory, or None (never pressed); ``block_s``: the update period (a whole
    number of control periods); ``duration_s``: the tables' span.

    Outputs (``OUTPUT_ORDER``, the human's only with the active human): ``state``, ``desired``,
    ``interaction_torque`` (the true one), ``measured_interaction_torque``, ``exo_torque`` and
    ``safe_torque`` (the torque the joints receive), ``gains`` (as ``LegController``'s),
    ``human_state``, ``human_torque`` and ``intent``. ``events(root_context)`` lists the
    supervisor's stops as ``SafetySupervisor.events`` does.
    """

    def __init__(self, human_model: str, plant: TwoLinkParams, human: TwoLinkParams | None,
                 law: LegControlLaw, safety: SafetyParams, sensor, straps: StrapParams, motor,
                 gait, friction_Nms, disturbance, estop, block_s: float, duration_s: float,
                 accuracy: float = DEFAULT_ACCURACY, max_step_s: float = DEFAULT_MAX_STEP_S):
        period = law.p.period_s
        periods = {"safety.period_s": safety.period_s}
        if sensor is not None:
            periods["sensor.period_s"] = sensor[1].period_s
        if motor is not None:
            periods["human.period_s"] = motor[0].period_s
        for name, value in periods.items():
            if value != period:
                raise ValueError(f"the whole-loop fast path updates every 1 kHz piece together: "
                                 f"{name}={value} must equal the controller's period_s={period}")
        if len(safety.lower_rad) != 2:
            raise ValueError(f"safety.lower_rad={safety.lower_rad!r}: the leg has 2 joints")
        if (human_model == "active") != (motor is not None and human is not None):
            raise ValueError("the active human needs motor=(HumanParams, intent) and human; the "
                             f"{human_model!r} one neither")
        super().__init__(block_s, period, duration_s, accuracy)
        self._mode = HUMAN_MODES.index(human_model)
        self._estimated = sensor is not None
        self.law, self.safety = law, safety
        ny = 8 if self._mode == 1 else 4
        hp: HumanParams | None = motor[0] if motor is not None else None
        delay = 2 * (hp.delay_steps + 1) if hp is not None and hp.delay_steps else 0
        sizes = [ny, 2, law.size, 8, 8, 2 if self._estimated else 0, delay, 1]
        self._layout = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self._gait = piecewise_arrays(gait)
        if hp is not None:
            intent = motor[1]
            self._intent = piecewise_arrays(intent)
            ff = piecewise_arrays(feedforward_trajectory(human, intent, hp.period_s))
            command = (feedback_matrix(human, hp), np.asarray(hp.peak_torque_Nm, float),
                       float(hp.strength))
        else:           # placeholders of the kernels' types
            self._intent = ff = (np.array([0.0, 1.0]), np.zeros((1, 2, 1)))
            command = (np.zeros((2, 10)), np.zeros(2), 0.0)
        estop_table = (np.zeros(self._ticks_t.shape[0]) if estop is None
                       else np.ascontiguousarray(estop.vector_values(self._ticks_t)[0]))
        noise = sensor_noise(sensor[1], duration_s) if sensor is not None else None
        noise = noise if noise is not None else np.zeros((1, 2))
        sensor_c = two_link_coefficients(sensor[0] if sensor is not None else plant)
        strap = (strap_gain(straps)[:, np.argsort(STATE_ORDER)].copy() if self._mode == 1
                 else np.zeros((2, ny)))
        amplitude, frequency, phase = (np.asarray(a, float) for a in disturbance)
        other = human if human is not None else plant        # placeholders without a human
        self._derivative = (brake_gain(safety), float(safety.torque_limit_Nm),
                            np.asarray(friction_Nms, float), amplitude, frequency, phase,
                            float(straps.stiffness_Nm_per_rad), strap, *command,
                            bool(delay), np.asarray(plant.effort_limit, float),
                            np.asarray(other.effort_limit, float), two_link_coefficients(plant),
                            two_link_coefficients(other))
        trajectories = (self._gait, self._intent, ff)
        self._args = (self._layout, self._mode, self._estimated, float(period), *trajectories,
                      estop_table, noise, supervise_limits(safety), sensor_c,
                      law.kernel_arguments, self._derivative,
                      (float(accuracy), float(max_step_s), MIN_STEP_S))
        self._step = leg_block_kernel.for_scalar(float)
        rest = np.zeros(self._layout[-1])
        rest[self._layout[2]:self._layout[3]] = law.initial_state()
        rest[-1] = initial_step_target(max_step_s, accuracy)
        self._declare_state(rest)
        self._declare_outputs(
            leg_outputs_kernel.for_scalar(float),
            (self._layout, self._mode, self._estimated, float(period), *trajectories, noise,
             sensor_c, self._derivative), OUTPUT_ORDER, OUTPUT_SIZES,
            () if self._mode == 1 else ("human_state", "human_torque", "intent"))

    def _check(self, t, flag):
        if flag > 0:
            raise RuntimeError(
                f"FusedLegLoop: between t={t:.4f} s and {t + self._ticks * self._period:.4f} s "
                f"the error control wanted a step below {MIN_STEP_S:g} s: {TOO_STIFF} here; "
                f"build it with fast=False (the scripts' --modular)")

    def set_posture(self, context, q, v, q_human=None, v_human=None):
        """The exoskeleton at joint angles q, velocities v (the human leg, if any, at q_human,
        v_human: default the same); the sensor's previous velocity v."""
        q, v = np.asarray(q, float), np.asarray(v, float)
        q_h = q if q_human is None else np.asarray(q_human, float)
        v_h = v if v_human is None else np.asarray(v_human, float)
        y = np.concatenate([q, q_h, v, v_h]) if self._mode == 1 else np.concatenate([q, v])
        X = self._state_of(context)
        X[:y.shape[0]] = y
        if self._estimated:
            X[self._layout[5]:self._layout[5] + 2] = v
        self._set_X(context, X)

    def start(self) -> tuple:
        """(the desired gait [theta_d, theta_d', theta_d''] at t = 0, the intent's or None)."""
        return (piecewise_value(*self._gait, 0.0, 2),
                piecewise_value(*self._intent, 0.0, 2) if self._mode == 1 else None)

    def events(self, root_context) -> list[dict]:
        """The latched stops recorded in the diagram's root context: time, joint, cause."""
        X = self.GetMyContextFromRoot(root_context).get_discrete_state(self._X).get_value()
        return stop_events(X[self._layout[3]:self._layout[3] + 8])
