"""Hardware safety rules of Zhang et al. 2022 Section 5, usable in front of any controller.

- Range of motion (Section 5.1): "the exoskeleton will be forced to stop moving by software" when
  a joint angle passes its allowed range.
- Current threshold (Section 5.2, eq (37)): the joint stops when its current exceeds 4 A, which
  the paper measured at about 200 N m; the current is read as |tau| / (50 N m/A).
- An emergency switch (Section 5.1): input ``estop`` > 0.5 stops every joint.

What a stop does (Section 5: "the exoskeleton will be forced to stop moving"):
- A range, current, consistency or non-finite-signal breach on any joint stops the whole
  exoskeleton: every joint is held at the angle it had when the stop latched, by a holding brake
  modelled as a stiff spring-damper, tau = K_hold (q_latched - q) - D_hold v, clipped to the
  torque limit.
- The emergency stop cuts motor power: every joint receives zero motor torque and is
  back-drivable through its gear (the plant's reflected rotor inertia and joint friction remain),
  so the human can carry on moving the limb against only those.
- A non-finite angle, velocity, torque command or e-stop signal is a breach of its own (cause
  "non-finite signal"), and a non-finite output torque is replaced by zero (power cut): the
  supervisor fails safe.
The checks run at the control rate on the inputs sampled at t_k, and the output switches in the
same sample (the output reads the latch flag updated at t_k together with the inputs), i.e.
within one control period. The discrete state records, per joint, [latched, latch time, cause,
latched angle]; cause 1 = range, 2 = current, 3 = emergency stop, 4 = sensor inconsistency,
5 = non-finite signal, 0 on a joint stopped because another one breached. ``events(context)``
lists the breaches.

An addition beyond Section 5, off by default (``consistency_window_s = 0``): over each window the
change of a measured angle must match the integral of its measured velocity to within
``consistency_tolerance_rad``, else the joint latches with cause 4. A Monte Carlo study showed why:
a frozen angle sensor defeats the range rule, which reads the same sensor. A frozen reading of a
joint that is not moving is consistent, so the rule trips once the joint moves (|v| W > tolerance).

Reading of the range (Section 5.1 prints "20 deg flexion and 40 deg extension for the hip joint,
and 70 deg flexion and 0 deg extension for the knee"): taken literally the hip could not flex past
20 deg, yet normal gait flexes it to 36.7 deg (Schwartz 2008, free speed) and the paper's own
subject walks through full cycles; the hip figures are read swapped: 40 deg flexion, 20 deg
extension. The knee is as printed (0 to 70 deg flexion). In ``exo_drake.robot.plants`` coordinates
the limits are theta1 in [-20, 40] deg and theta2 = -knee in [-70, 0] deg; a margin (default 2 deg)
is added outside each so that a joint tracking a gait at the edge is not stopped by noise.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from exo_drake.block import (
    STATE,
    TIME,
    Block,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.kernels import as_array, double_only, kernel
from exo_drake.params import check_finite, check_positive, check_range

CAUSES = {1: "joint range", 2: "current threshold", 3: "emergency stop",
          4: "sensor inconsistency", 5: "non-finite signal"}
ESTOP = 3


@dataclasses.dataclass(frozen=True)
class SafetyParams:
    """Section 5's limits in plant coordinates (rad, N m)."""

    lower_rad: list[float] = dataclasses.field(
        default_factory=lambda: [float(np.deg2rad(-20.0)), float(np.deg2rad(-70.0))])
    upper_rad: list[float] = dataclasses.field(
        default_factory=lambda: [float(np.deg2rad(40.0)), 0.0])
    margin_rad: float = float(np.deg2rad(2.0))
    current_limit_A: float = 4.0
    torque_per_amp_Nm: float = 50.0
    """200 N m at 4 A (Section 5.2)."""
    hold_stiffness_Nm_per_rad: float = 1000.0
    """The holding brake after a range or current stop (assumed; with ~0.5 kg m^2 at the hip,
    about 7 Hz, damping ratio ~0.7 with ``brake_damping_Nms``)."""
    brake_damping_Nms: float = 30.0
    period_s: float = 1e-3
    consistency_window_s: float = 0.0
    """0: off. Else the window of the angle/velocity consistency rule (module docstring)."""
    consistency_tolerance_rad: float = 0.05

    def __post_init__(self):
        check_finite("lower_rad", self.lower_rad)
        check_finite("upper_rad", self.upper_rad)
        if len(self.lower_rad) != len(self.upper_rad):
            raise ValueError(f"lower_rad={self.lower_rad!r} and upper_rad={self.upper_rad!r} "
                             f"must have one entry per joint")
        if np.any(np.asarray(self.lower_rad) >= np.asarray(self.upper_rad)):
            raise ValueError(f"lower_rad={self.lower_rad!r} must be below upper_rad="
                             f"{self.upper_rad!r}")
        check_range("margin_rad", self.margin_rad, 0.0)
        check_positive("current_limit_A", self.current_limit_A)
        check_positive("torque_per_amp_Nm", self.torque_per_amp_Nm)
        check_range("brake_damping_Nms", self.brake_damping_Nms, 0.0)
        check_range("hold_stiffness_Nm_per_rad", self.hold_stiffness_Nm_per_rad, 0.0)
        check_positive("period_s", self.period_s)
        check_range("consistency_window_s", self.consistency_window_s, 0.0)
        check_positive("consistency_tolerance_rad", self.consistency_tolerance_rad)

    @property
    def torque_limit_Nm(self) -> float:
        return self.current_limit_A * self.torque_per_amp_Nm


@kernel
def supervise_kernel(latch, window, t, tau, x, estop, limits):
    """One sample of the rules: the latch state [latched, latch time, cause, latched angle] and
    the consistency window (``SafetySupervisor``'s two state groups, n joints) after the sample
    at time ``t`` of the torque command ``tau``, the measured state ``x`` = [q, v] and the
    ``estop`` signal, stacked as one array [latch (4n), window (3n + 2)].

    ``limits`` (``supervise_limits``): [lowest angle (n), highest angle (n), torque limit,
    period, consistency window (0: off), consistency tolerance]. Cause per joint, the first
    that holds: 5 a non-finite signal, 4 the angle and velocity sensors disagree over the
    window, 1 out of range, 2 over the current threshold, 3 the emergency stop; any breach stops
    every joint. The window integrates the velocity by the trapezoid rule."""
    n = tau.shape[0]
    s = latch.copy()
    w = window.copy()
    period, window_s, tolerance = limits[2 * n + 1], limits[2 * n + 2], limits[2 * n + 3]
    inconsistent = np.zeros(n)
    if window_s > 0.0:
        if w[3 * n + 1] == 0.0:                   # first sample: open the first window
            for j in range(n):
                w[j], w[n + j] = x[j], 0.0
            w[3 * n] = t
        else:
            for j in range(n):
                w[n + j] += 0.5 * period * (x[n + j] + w[2 * n + j])
            if t - w[3 * n] >= window_s - 1e-12:
                for j in range(n):
                    if abs((x[j] - w[j]) - w[n + j]) > tolerance:
                        inconsistent[j] = 1.0
                    w[j], w[n + j] = x[j], 0.0
                w[3 * n] = t
        for j in range(n):
            w[2 * n + j] = x[n + j]
        w[3 * n + 1] = 1.0
    estop_finite = np.isfinite(estop)
    breached = False
    cause = np.zeros(n)
    for j in range(n):
        q, v = x[j], x[n + j]
        if not (np.isfinite(q) and np.isfinite(v) and np.isfinite(tau[j]) and estop_finite):
            cause[j] = 5.0
        elif inconsistent[j] > 0.0:
            cause[j] = 4.0
        elif q < limits[j] or q > limits[n + j]:
            cause[j] = 1.0
        elif abs(tau[j]) > limits[2 * n]:
            cause[j] = 2.0
        elif estop > 0.5:
            cause[j] = 3.0
        breached = breached or cause[j] > 0.0
    if breached:
        for j in range(n):
            if not s[j] > 0.0:                    # every joint stops, not only the breached
                s[j], s[n + j] = 1.0, t
                s[3 * n + j] = x[j] if np.isfinite(x[j]) else 0.0
            recorded = s[2 * n + j]
            # an e-stop after a hold still cuts the power: it overrides a recorded hold
            if (recorded == 0.0 and cause[j] > 0.0) or (cause[j] == 3.0 and recorded != 3.0):
                s[2 * n + j] = cause[j]
    return np.concatenate((s, w))


def supervise_limits(p: SafetyParams) -> np.ndarray:
    """``supervise_kernel``'s ``limits`` from the parameters."""
    return np.concatenate([np.asarray(p.lower_rad) - p.margin_rad,
                           np.asarray(p.upper_rad) + p.margin_rad,
                           [p.torque_limit_Nm, p.period_s, p.consistency_window_s,
                            p.consistency_tolerance_rad]])


@kernel
def torque_parts_kernel(latch, tau, torque_limit):
    """What a latch state makes of the command ``tau``: the rows (passed command, brake limit).
    The safe torque is passed + clip(brake torque, -limit, limit): the command itself while no
    joint is stopped (non-finite entries replaced by zero), the brake clipped to the torque
    limit while holding, zero after an emergency stop."""
    n = tau.shape[0]
    out = np.zeros((2, n))
    held, estop = False, False
    for j in range(n):
        held = held or latch[j] > 0.0
        estop = estop or latch[2 * n + j] == 3.0
    for j in range(n):
        if not held:
            out[0, j] = tau[j] if np.isfinite(tau[j]) else 0.0
        elif latch[j] > 0.0 and not estop:
            out[1, j] = torque_limit
    return out


@kernel
def safe_torque_kernel(latch, tau, x, brake, torque_limit):
    """The safe torque (module docstring) of the command ``tau`` under a latch state: the
    passed command (``torque_parts_kernel``) plus the holding brake ``brake`` [latched angle,
    q, v] at the measured x = [q, v], clipped to the torque limit; a non-finite result is
    replaced by zero (power cut). x is read only while a joint is held."""
    parts = torque_parts_kernel(latch, tau, torque_limit)
    n = tau.shape[0]
    out = parts[0].copy()
    if np.any(parts[1] > 0.0):
        hold = brake @ np.concatenate((latch[3 * n:], x))
        for j in range(n):
            out[j] += min(max(hold[j], -parts[1, j]), parts[1, j])
            if not np.isfinite(out[j]):
                out[j] = 0.0
    return out


def brake_gain(p: SafetyParams) -> np.ndarray:
    """The n x 3n matrix of the holding brake on [latched angle, q, v]:
    K_hold (q_latched - q) - D_hold v."""
    n = len(p.lower_rad)
    k, d = p.hold_stiffness_Nm_per_rad * np.eye(n), p.brake_damping_Nms * np.eye(n)
    return np.hstack([k, -k, -d])


def motor_current(p: SafetyParams, tau) -> np.ndarray:
    """The motor current (A) that torque ``tau`` (N m) draws, eq (37)'s reading."""
    return motor_current_kernel(as_array(tau), p.torque_per_amp_Nm)


@kernel
def motor_current_kernel(tau, torque_per_amp):
    """Eq (37)'s reading: the current |tau| / (torque per amp) (A) of the torque tau (N m)."""
    return np.abs(tau) / torque_per_amp


def stop_events(state, n: int) -> list[dict]:
    """The latched stops recorded in a ``SafetySupervisor``'s state (its latch part, the first
    4 ``n`` entries, for ``n`` joints): time, joint, cause."""
    s = state[:4 * n]
    return [{"time_s": float(s[n + j]), "joint": j, "cause": CAUSES[int(s[2 * n + j])]}
            for j in range(n) if s[j] > 0 and s[2 * n + j] > 0]


RULES_IN_DOUBLE = ("Section 5's rules branch on the signals and run in double only; leave the "
                   "supervisor out of a diagram to convert (with_safety=False)")


@double_only(RULES_IN_DOUBLE)
@kernel
def supervisor_update_kernel(state, t, tau, x, estop, limits):
    """``SafetySupervisor``'s next state [latch (4n), consistency window (3n + 2)]: the rules
    (``supervise_kernel``) on the sample at time t (s, one entry) of the command tau (N m), the
    measured x = [q, v] (rad, rad/s) and the estop signal (one entry)."""
    n = tau.shape[0]
    return supervise_kernel(state[:4 * n], state[4 * n:], t[0], tau, x, estop[0], limits)


@double_only(RULES_IN_DOUBLE)
@kernel
def supervisor_torque_kernel(state, tau, x, brake, torque_limit):
    """``SafetySupervisor``'s ``safe_torque`` (N m): ``safe_torque_kernel`` under the latch
    state, the first 4n entries of its state."""
    return safe_torque_kernel(state[:4 * tau.shape[0]], tau, x, brake, torque_limit)


@double_only(RULES_IN_DOUBLE)
@kernel
def supervisor_current_kernel(state, tau, x, brake, torque_limit, torque_per_amp):
    """``SafetySupervisor``'s ``motor_current`` (A): that of its safe torque
    (``supervisor_torque_kernel``, ``motor_current_kernel``)."""
    return motor_current_kernel(supervisor_torque_kernel(state, tau, x, brake, torque_limit),
                                torque_per_amp)


class SupervisorViews:
    """What ``SafetySupervisor`` shows besides its ports: its stops."""

    def events(self, root_context) -> list[dict]:
        """The latched stops recorded in the diagram's root context: time, joint, cause."""
        state = self.GetMyContextFromRoot(root_context).get_discrete_state_vector()
        return stop_events(state.CopyToVector(), len(self.params.lower_rad))


@block_system("SafetySupervisor_", views=SupervisorViews)
def SafetySupervisor_(params: SafetyParams = SafetyParams()) -> Block:
    """Section 5's range, current and emergency-stop rules in front of any torque controller,
    discrete at ``period_s``; the rules and readings are in the module docstring.

    Inputs: ``torque_command`` (n, N m), ``joint_state`` (2n: angles rad, velocities rad/s),
    ``estop`` (1; > 0.5 = pressed). Outputs: ``safe_torque`` (n, N m), ``motor_current``
    (n, A, of the safe torque), ``latched`` (n; 1 = stopped). State, zero at the start:
    [latch (4n: latched, latch time s, cause, latched angle rad; n each), consistency window
    (3n + 2: angle at the window's start (n, rad), integral of the velocity since (n, rad),
    previous velocity (n, rad/s), the window's start time (s), started flag)]. The update reads
    the time (the latch time, the window). Double only (the rules branch on the signals).
    """
    n = len(params.lower_rad)
    reads = (STATE, "torque_command", "joint_state")
    torque = (brake_gain(params), float(params.torque_limit_Nm))
    update = KernelCall(supervisor_update_kernel, (STATE, TIME, "torque_command", "joint_state",
                                                   "estop"), (supervise_limits(params),))
    return Block(
        inputs=(InputPort("torque_command", n), InputPort("joint_state", 2 * n),
                InputPort("estop", 1)),
        state=DiscreteState(np.zeros(4 * n + 3 * n + 2), params.period_s, update),
        outputs=(OutputPort("safe_torque", n, call=KernelCall(supervisor_torque_kernel, reads,
                                                              torque)),
                 OutputPort("motor_current", n, call=KernelCall(
                     supervisor_current_kernel, reads,
                     (*torque, float(params.torque_per_amp_Nm)))),
                 OutputPort("latched", n, slice_of=(STATE, 0, n))))


SafetySupervisor = SafetySupervisor_[None]
