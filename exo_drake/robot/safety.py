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
from pydrake.systems.framework import LeafSystem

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


class SafetySupervisor(LeafSystem):
    """Section 5's range, current and emergency-stop rules in front of any torque controller.

    Inputs: ``torque_command`` (n, N m), ``joint_state`` (2n: angles rad, velocities rad/s),
    ``estop`` (1; > 0.5 = pressed). Outputs: ``safe_torque`` (n, N m), ``motor_current``
    (n, A, of the safe torque),
    ``latched`` (n; 1 = stopped). The rules and readings are in the module docstring.
    """

    def __init__(self, params: SafetyParams = SafetyParams()):
        super().__init__()
        self.params = p = params
        n = len(p.lower_rad)
        self._n = n
        self._tau = self.DeclareVectorInputPort("torque_command", n)
        self._x = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._stop = self.DeclareVectorInputPort("estop", 1)
        self._state = self.DeclareDiscreteState(4 * n)
        # consistency rule: [angle at window start (n), integral of velocity (n),
        #                    previous velocity (n), window start time, started flag]
        self._window = self.DeclareDiscreteState(3 * n + 2)
        self.DeclarePeriodicDiscreteUpdateEvent(p.period_s, 0.0, self._update)
        reads = {self._tau.ticket(), self._x.ticket(), self.discrete_state_ticket(self._state)}
        safe = self.DeclareVectorOutputPort("safe_torque", n, self._calc_torque,
                                            prerequisites_of_calc=reads)
        self.DeclareVectorOutputPort("motor_current", n, lambda c, o: o.SetFromVector(
            np.abs(safe.Eval(c)) / p.torque_per_amp_Nm), prerequisites_of_calc=reads)
        self.DeclareVectorOutputPort("latched", n, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._state).get_value()[:n]),
            prerequisites_of_calc={self.discrete_state_ticket(self._state)})

    def breaches(self, tau, x, estop, inconsistent=None) -> np.ndarray:
        """Cause code per joint (0 = none) for one sample of the inputs."""
        p, n = self.params, self._n
        q, v = x[:n], x[n:]
        cause = np.zeros(n)
        non_finite = ~(np.isfinite(q) & np.isfinite(v) & np.isfinite(tau)) | (
            not np.isfinite(estop[0]))
        cause[non_finite] = 5
        if inconsistent is not None:
            cause[(cause == 0) & inconsistent] = 4
        with np.errstate(invalid="ignore"):
            out_of_range = (q < np.asarray(p.lower_rad) - p.margin_rad) | (
                q > np.asarray(p.upper_rad) + p.margin_rad)
            cause[(cause == 0) & out_of_range] = 1
            cause[(cause == 0) & (np.abs(tau) > p.torque_limit_Nm)] = 2
        if estop[0] > 0.5:
            cause[cause == 0] = ESTOP
        return cause

    def _consistency(self, context, discrete_state, x):
        """Advances the angle/velocity window; returns the joints whose sensors disagree.

        The velocity is integrated by the trapezoid rule over each control period.
        """
        p, n = self.params, self._n
        w = context.get_discrete_state(self._window).get_value().copy()
        t, q, v = context.get_time(), x[:n], x[n:]
        inconsistent = np.zeros(n, dtype=bool)
        if w[3 * n + 1] == 0.0:                       # first sample: open the first window
            w[:n], w[n:2 * n], w[3 * n] = q, 0.0, t
        else:
            w[n:2 * n] += 0.5 * p.period_s * (v + w[2 * n:3 * n])
            if t - w[3 * n] >= p.consistency_window_s - 1e-12:
                inconsistent = np.abs((q - w[:n]) - w[n:2 * n]) > p.consistency_tolerance_rad
                w[:n], w[n:2 * n], w[3 * n] = q, 0.0, t
        w[2 * n:3 * n], w[3 * n + 1] = v, 1.0
        discrete_state.set_value(self._window, w)
        return inconsistent

    def _update(self, context, discrete_state):
        n = self._n
        s = context.get_discrete_state(self._state).get_value().copy()
        x = self._x.Eval(context)
        inconsistent = (self._consistency(context, discrete_state, x)
                        if self.params.consistency_window_s > 0 else None)
        cause = self.breaches(self._tau.Eval(context), x, self._stop.Eval(context), inconsistent)
        latched, causes = s[:n] > 0, s[2 * n:3 * n]
        if np.any(cause > 0):
            new = ~latched
            s[:n][new] = 1.0                        # every joint stops, not only the breached
            s[n:2 * n][new] = context.get_time()
            s[3 * n:][new] = np.where(np.isfinite(x[:n]), x[:n], 0.0)[new]
            record = (causes == 0) & (cause > 0)
            # an e-stop after a hold still cuts the power: it overrides a recorded hold
            record |= (cause == ESTOP) & (causes != ESTOP)
            causes[record] = cause[record]
        discrete_state.set_value(self._state, s)

    def _calc_torque(self, context, output):
        p, n = self.params, self._n
        s = context.get_discrete_state(self._state).get_value()
        latched, causes, q_hold = s[:n] > 0, s[2 * n:3 * n], s[3 * n:]
        tau = self._tau.Eval(context)
        if np.any(latched):
            if np.any(causes == ESTOP):
                tau = np.zeros(n)
            else:
                x = self._x.Eval(context)       # read only while holding: it costs a call
                hold = p.hold_stiffness_Nm_per_rad * (q_hold - x[:n]) - p.brake_damping_Nms * x[n:]
                tau = np.where(latched, np.clip(hold, -p.torque_limit_Nm, p.torque_limit_Nm), tau)
        output.SetFromVector(np.where(np.isfinite(tau), tau, 0.0))

    def events(self, root_context) -> list[dict]:
        """The latched stops recorded in the diagram's root context: time, joint, cause."""
        context = self.GetMyContextFromRoot(root_context)
        n = self._n
        s = context.get_discrete_state(self._state).get_value()
        return [{"time_s": float(s[n + j]), "joint": j, "cause": CAUSES[int(s[2 * n + j])]}
                for j in range(n) if s[j] > 0 and s[2 * n + j] > 0]
