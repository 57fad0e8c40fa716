"""The interaction torque as the exoskeleton measures it (Zhang et al. 2022 Section 3.3).

"The human-machine interaction force can be calculated by solving the difference between the
measured value of the torque sensor installed at the robot joint and the value calculated by the
dynamic model." Reading: the joint torque sensor reads the motor's torque on the link,
tau_sensor = tau_m + noise; the dynamic model is the robot's own model of its links (no human),
so the estimate is

    tau_int_hat = M_hat_e(q) v'_hat + C_hat_e(q, v) v + G_hat_e(q) - tau_sensor,
    v'_hat = (v_k - v_(k-1)) / T                       (backward difference at the sample rate)

which equals the strap torque plus whatever the model leaves out: the model's mass error, the
joint friction and the disturbance, and the lag of the backward difference. The true strap torque
is logged beside it (``exo_drake.experiments.lower_limb``). Noise: Gaussian with standard deviation
``noise_Nm`` per sample, seeded, drawn once for the run (0: none).

Consequence, measured: a controller that feeds this estimate back with a large gain closes a
loop through tau_m, one sample late, whose gain is the model's relative inertia error (M_hat
M^-1 - 1: -0.13 at the hip for the default 20 % light model) times the feedback's gain at the
Nyquist frequency. Table II's torque feedback (Kp = 1.5, Kd = 3 s) has 1.5 + 2 Kd / T = 6000 with
the raw 1 kHz difference and 1.5 + 2 Kd N / (2 + N T) = 287 through Simulink's filtered derivative
(N = 100 rad/s, Backward Euler), so it diverges within milliseconds either way; a gain scale
below about 1 / (0.13 x 287) = 0.027 (filtered) keeps it bounded. ``source="strap"`` (a load cell
in the straps) is the alternative for such controllers.

The output is computed from the inputs at the sample (direct feed-through of ``joint_state`` and
``motor_torque``) and the velocity of the previous sample (discrete state), so a controller
sampling at the same instants reads the estimate without lag. The previous velocity starts at 0;
a run starting in motion sets it with ``set_previous_velocity``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from exo_drake.params import check_choice, check_integer, check_positive, check_range
from exo_drake.kernels import kernel
from exo_drake.robot.plants import (
    TwoLinkParams,
    two_link_coefficients,
    two_link_inverse_dynamics_kernel,
)


@dataclasses.dataclass(frozen=True)
class InteractionSensorParams:
    """Sampling and noise of the interaction-torque estimate."""

    source: str = "estimate"
    """``estimate``: sensor minus model (the paper's); ``strap``: a load cell in the straps reads
    the strap torque itself (plus the same noise)."""
    period_s: float = 1e-3
    noise_Nm: float = 0.0
    seed: int = 0

    def __post_init__(self):
        check_choice("source", self.source, {"estimate", "strap"})
        check_positive("period_s", self.period_s)
        check_range("noise_Nm", self.noise_Nm, 0.0)
        check_integer("seed", self.seed, 0)


def sensor_noise(params: InteractionSensorParams, duration_s: float):
    """The run's pre-drawn sensor noise, one row per sample (N m), or None without noise."""
    if params.noise_Nm <= 0:
        return None
    n = int(np.ceil(duration_s / params.period_s)) + 2
    return params.noise_Nm * np.random.default_rng(params.seed).standard_normal((n, 2))


def interaction_estimate(model: TwoLinkParams, period_s: float, noise, t: float, x, v_prev,
                         tau):
    """The estimate (module docstring) at time ``t`` from the measured state ``x`` = [q, v], the
    previous sample's velocity and the motor torque ``tau`` the sensor reads (plus ``noise``'s
    row of this sample)."""
    if noise is not None:
        tau = tau + noise[min(int(round(t / period_s)), noise.shape[0] - 1)]
    return interaction_estimate_kernel(x, v_prev, tau, period_s, *two_link_coefficients(model))


@kernel
def interaction_estimate_kernel(x, v_prev, tau, period_s, a11, a12, a22, b, g1, g2):
    """The estimate (module docstring) from the measured x = [q, v], the previous sample's
    velocity and the torque the sensor reads (noise included), with the model's
    ``two_link_coefficients``."""
    v = x[2:]
    return two_link_inverse_dynamics_kernel(x[:2], v, (v - v_prev) / period_s, a11, a12, a22, b,
                                            g1, g2) - tau


@TemplateSystem.define("InteractionTorqueEstimator_")
def InteractionTorqueEstimator_(T):
    class Impl(LeafSystem_[T]):
        """Interaction torque from the joint torque sensor and the robot's model (module doc).

        Inputs ``joint_state`` (4: q rad, v rad/s, measured) and ``motor_torque`` (2, N m).
        Output ``interaction_torque`` (2, N m). ``model``: the robot links' model (with the
        scenario's model error); ``duration_s`` sizes the pre-drawn noise.
        """

        def _construct(self, model: TwoLinkParams, params=InteractionSensorParams(),
                       duration_s: float = 1.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.model, self.params, self.duration_s = model, params, duration_s
            self._noise = sensor_noise(params, duration_s)
            self._x = self.DeclareVectorInputPort("joint_state", 4)
            self._tau = self.DeclareVectorInputPort("motor_torque", 2)
            self._v_prev = self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(params.period_s, 0.0, self._update)
            self.DeclareVectorOutputPort(
                "interaction_torque", 2, self._calc, prerequisites_of_calc={
                    self._x.ticket(), self._tau.ticket(), self.xd_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.params, other.duration_s,
                            converter=converter)

        def _update(self, context, discrete_state):
            discrete_state.set_value(self._v_prev, self._x.Eval(context)[2:])

        def set_previous_velocity(self, context, v):
            """Sets the velocity the first sample differences against (the initial one)."""
            context.SetDiscreteState(self._v_prev, np.asarray(v, float))

        def _calc(self, context, output):
            output.SetFromVector(interaction_estimate(
                self.model, self.params.period_s, self._noise, context.get_time(),
                self._x.Eval(context), context.get_discrete_state(self._v_prev).CopyToVector(),
                self._tau.Eval(context)))

    return Impl


InteractionTorqueEstimator = InteractionTorqueEstimator_[None]
