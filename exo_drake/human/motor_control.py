"""Human motor control of a two-link limb: intent, feed-forward, delayed feedback, strength.

The human is a system of its own: it intends a joint trajectory theta_i(t) (for the leg, the
normative gait, ``exo_drake.human.gait``, optionally amplified about its mean by
``intent_scale``) and produces joint torques on its own limb:

    tau_h = strength * sat_peak( ID_h(theta_i, theta_i', theta_i'')                 feed-forward
                                 + Kp_h e(t - delay) + Kd_h e'(t - delay) ),         feedback
    e = theta_i - theta_h

- ID_h is the inverse dynamics of the human's *own* limb (it knows its body; the exoskeleton's
  straps, friction and the robot are what it does not model), evaluated along the intent at build
  time and played back as a trajectory (sampled every ``period_s``, first-order hold).
- Feedback: the error between intent and the sensed limb state, after a neural delay. The
  feedback gains come from one rule: the limb's own inertia matrix (hanging posture) closed at
  ``feedback_bandwidth_hz`` with damping ratio ``feedback_damping_ratio``.
- ``strength`` in [0, 1]: the fraction of the torque a healthy person needs along this motion.
  0 is a limp limb (no active torque), 1 a healthy one. Each joint saturates at ``peak_torque_Nm``
  before the strength scaling, so a weak subject's ceiling is strength x peak.

Sources and readings:
- Neural delay 20 ms: Geyer & Herr 2010 (IEEE TNSRE 18(3):263-273) use one-way signal delays of
  5 ms (hip) and 10 ms (knee) in their reflex walking model, so a sense-and-act loop of about
  10-20 ms; 20 ms, the knee's round trip, for both joints. Longer (voluntary, ~100 ms) corrections
  are not modelled: the feed-forward carries the gait.
- Feedback bandwidth 2 Hz, critically damped: argued (no source gives a swing-phase joint
  stiffness for this subject); with the 20 ms delay the loop keeps a phase margin above 60 deg.
- Peak torques hip 120 N m, knee 100 N m: the order of healthy adults' maximum voluntary hip and
  knee flexion torques (Anderson, Madigan, Nussbaum 2007, J. Biomech. 40(14):3105-3113, report
  peaks of roughly 100-200 N m in young men); the swing phase needs far less (< 20 N m), so the
  ceiling only bites through ``strength``.
- Default strength 0.5, a patient: the paretic leg after stroke keeps about 30-60 % of the
  strength of the other leg (Andrews & Bohannon 2000, Clin. Rehabil. 14(1):79-87).

Built from Drake's C++ primitives (TrajectorySource, Multiplexer, MatrixGain,
DiscreteTimeDelay, Adder, Saturation, Gain) and ``piecewise.trajectory_source``: no per-step
Python, AutoDiff and symbolic for free, and all of it compiles (``exo_drake.compiler``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.primitives import (
    Adder,
    DiscreteTimeDelay,
    Gain,
    MatrixGain,
    Multiplexer,
    Saturation,
)
from pydrake.trajectories import PiecewisePolynomial

from exo_drake.piecewise import trajectory_source
from exo_drake.params import check_positive, check_range, check_size
from exo_drake.robot.plants import TwoLinkParams, inverse_dynamics, mass_matrix


@dataclasses.dataclass(frozen=True)
class HumanParams:
    """The simulated subject's motor control (module docstring for sources)."""

    strength: float = 0.5
    intent_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    neural_delay_s: float = 0.02
    feedback_bandwidth_hz: float = 2.0
    feedback_damping_ratio: float = 1.0
    peak_torque_Nm: list[float] = dataclasses.field(default_factory=lambda: [120.0, 100.0])
    period_s: float = 1e-3
    """Sampling of the delay line and of the feed-forward playback."""

    def __post_init__(self):
        check_range("strength", self.strength, 0.0, 1.0)
        check_size("intent_scale", self.intent_scale, 2)
        check_positive("intent_scale", self.intent_scale)
        check_range("neural_delay_s", self.neural_delay_s, 0.0)
        check_positive("feedback_bandwidth_hz", self.feedback_bandwidth_hz)
        check_positive("feedback_damping_ratio", self.feedback_damping_ratio)
        check_size("peak_torque_Nm", self.peak_torque_Nm, 2)
        check_positive("peak_torque_Nm", self.peak_torque_Nm)
        check_positive("period_s", self.period_s)
        steps = self.neural_delay_s / self.period_s
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(f"neural_delay_s={self.neural_delay_s!r} must be a whole number of "
                             f"period_s={self.period_s!r}")

    @property
    def delay_steps(self) -> int:
        return int(round(self.neural_delay_s / self.period_s))


def feedback_gains(limb: TwoLinkParams, p: HumanParams):
    """(Kp_h, Kd_h), 2 x 2: the limb's inertia matrix M_h (hanging posture) closed at the
    feedback bandwidth, Kp_h = M_h w^2, Kd_h = 2 zeta M_h w, so both joints' error dynamics have
    the same bandwidth despite the inertial coupling."""
    w = 2.0 * np.pi * p.feedback_bandwidth_hz
    m = mass_matrix(limb, np.zeros(2))
    return m * w * w, 2.0 * p.feedback_damping_ratio * m * w


def feedback_matrix(limb: TwoLinkParams, p: HumanParams) -> np.ndarray:
    """(2 x 10): Kp_h (theta_i - q) + Kd_h (theta_i' - v) from [theta_i, theta_i', theta_i'', q,
    v], the feedback before its delay (``feedback_gains``)."""
    kp, kd = feedback_gains(limb, p)
    return np.hstack([kp, kd, np.zeros((2, 2)), -kp, -kd])




def feedforward_trajectory(limb: TwoLinkParams, intent: PiecewisePolynomial,
                           period_s: float) -> PiecewisePolynomial:
    """ID_h along the intent, sampled every ``period_s`` (first-order hold)."""
    t = np.arange(intent.start_time(), intent.end_time() + 0.5 * period_s, period_s)
    t[-1] = min(t[-1], intent.end_time())
    q, v, vdot = (intent.derivative(k).vector_values(t) if k else intent.vector_values(t)
                  for k in range(3))
    return PiecewisePolynomial.FirstOrderHold(t, inverse_dynamics(limb, q, v, vdot))


def add_human_motor_control(builder, limb: TwoLinkParams, p: HumanParams,
                            intent: PiecewisePolynomial, limb_state):
    """Adds the motor control of ``limb`` intending ``intent`` ([theta1, theta2] in rad).

    ``limb_state``: the output port of the human limb's state [q (2), v (2)]. Returns a dict with
    ``intent`` (the TrajectorySource of [theta_i, theta_i', theta_i'']) and the output ports
    ``torque`` (tau_h, 2, N m) and ``feedforward`` (ID_h along the intent, before strength).
    """
    source = builder.AddNamedSystem("human_intent", trajectory_source(
        intent, output_derivative_order=2))
    ff = builder.AddNamedSystem("human_feedforward", trajectory_source(
        feedforward_trajectory(limb, intent, p.period_s)))
    error_in = builder.AddNamedSystem("human_error_inputs", Multiplexer([6, 4]))
    builder.Connect(source.get_output_port(), error_in.get_input_port(0))
    builder.Connect(limb_state, error_in.get_input_port(1))
    feedback = builder.AddNamedSystem("human_feedback", MatrixGain(feedback_matrix(limb, p)))
    builder.Connect(error_in.get_output_port(), feedback.get_input_port())
    delayed = feedback.get_output_port()
    if p.delay_steps > 0:
        delay = builder.AddNamedSystem("neural_delay", DiscreteTimeDelay(
            p.period_s, p.delay_steps, 2))
        builder.Connect(delayed, delay.get_input_port())
        delayed = delay.get_output_port()
    total = builder.AddNamedSystem("human_command", Adder(2, 2))
    builder.Connect(ff.get_output_port(), total.get_input_port(0))
    builder.Connect(delayed, total.get_input_port(1))
    peak = np.asarray(p.peak_torque_Nm, float)
    sat = builder.AddNamedSystem("human_peak_torque", Saturation(-peak, peak))
    builder.Connect(total.get_output_port(), sat.get_input_port())
    strength = builder.AddNamedSystem("human_strength", Gain(p.strength, 2))
    builder.Connect(sat.get_output_port(), strength.get_input_port())
    return {"intent": source, "torque": strength.get_output_port(),
            "feedforward": ff.get_output_port()}
