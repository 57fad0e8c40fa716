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
a run starting in motion sets it with ``set_previous_velocity``. The noise of the sample at time
t is row round(t / T) of the table (its last row past its end): the block reads the time
(``exo_drake.block.TIME``), so its output between samples is that of the nearest sample's row.
With noise the block converts to AutoDiff but not to symbolic form (a symbolic time cannot pick
a row); without noise it reads no time and converts to both.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.block import (STATE, TIME, Block, DiscreteState, InputPort, KernelCall,
                             OutputPort, block_system)
from exo_drake.kernels import kernel
from exo_drake.params import check_choice, check_integer, check_positive, check_range
from exo_drake.robot.plants import (
    TwoLinkParams,
    lower_limb_exo_params,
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
    row of this sample, ``noise_row_kernel``)."""
    if noise is not None:
        tau = tau + noise_row_kernel(np.array([t]), noise, period_s)
    return interaction_estimate_kernel(x, v_prev, tau, period_s, *two_link_coefficients(model))


@kernel
def interaction_estimate_kernel(x, v_prev, tau, period_s, a11, a12, a22, b, g1, g2):
    """The estimate (module docstring) from the measured x = [q, v], the previous sample's
    velocity and the torque the sensor reads (noise included), with the model's
    ``two_link_coefficients``."""
    v = x[2:]
    return two_link_inverse_dynamics_kernel(x[:2], v, (v - v_prev) / period_s, a11, a12, a22, b,
                                            g1, g2) - tau


@kernel
def noise_row_kernel(t, noise, period_s):
    """Row min(round(t / period_s), last) of the noise table (N m), ``t`` = [time] (s); rounding
    half to even as Python's ``round``, found by comparisons (bisection), so an AutoDiff time
    picks it too."""
    r = t[0] / period_s
    lo, hi = 0, noise.shape[0] - 1
    while lo < hi:               # the largest row k with round(r) >= k
        mid = (lo + hi + 1) // 2
        if r > mid - 0.5 or (r == mid - 0.5 and mid % 2 == 0):
            lo = mid
        else:
            hi = mid - 1
    return noise[lo]


@kernel
def noisy_interaction_estimate_kernel(x, v_prev, tau, t, noise, period_s, a11, a12, a22, b, g1,
                                      g2):
    """``interaction_estimate_kernel`` with the sensor's torque plus the noise of the sample at
    time ``t`` = [time] (``noise_row_kernel``)."""
    return interaction_estimate_kernel(x, v_prev, tau + noise_row_kernel(t, noise, period_s),
                                       period_s, a11, a12, a22, b, g1, g2)


@kernel
def previous_velocity_kernel(x):
    """The next state: the measured velocity v of x = [q, v] at this sample (rad/s)."""
    return x[2:4].copy()


class EstimatorViews:
    """What ``InteractionTorqueEstimator`` shows besides its ports."""

    @property
    def model(self) -> TwoLinkParams:
        return self.arguments["model"]

    @property
    def sensor(self) -> InteractionSensorParams:
        return self.arguments["params"]

    def set_previous_velocity(self, context, v):
        """Sets the velocity the first sample differences against (the initial one)."""
        context.SetDiscreteState(0, np.asarray(v, float))


@block_system("InteractionTorqueEstimator_", views=EstimatorViews)
def InteractionTorqueEstimator_(model: TwoLinkParams = lower_limb_exo_params(),
                                params: InteractionSensorParams = InteractionSensorParams(),
                                duration_s: float = 1.0) -> Block:
    """Interaction torque from the joint torque sensor and the robot's model (module doc).

    Inputs ``joint_state`` (4: q rad, v rad/s, measured) and ``motor_torque`` (2, N m).
    Output ``interaction_torque`` (2, N m). Discrete state: the previous sample's velocity
    (2, rad/s), every ``params.period_s``. ``model``: the robot links' model (with the
    scenario's model error); ``duration_s`` sizes the pre-drawn noise. ``params`` of the system
    is its first argument, ``model``; ``sensor`` is ``params`` here.
    """
    noise = sensor_noise(params, duration_s)
    reads = ("joint_state", STATE, "motor_torque")
    constants = (params.period_s, *two_link_coefficients(model))
    estimate = (KernelCall(interaction_estimate_kernel, reads, constants) if noise is None else
                KernelCall(noisy_interaction_estimate_kernel, (*reads, TIME), (noise, *constants)))
    return Block(inputs=(InputPort("joint_state", 4), InputPort("motor_torque", 2)),
                 state=DiscreteState(np.zeros(2), params.period_s,
                                     KernelCall(previous_velocity_kernel, ("joint_state",))),
                 outputs=(OutputPort("interaction_torque", 2, call=estimate),))


InteractionTorqueEstimator = InteractionTorqueEstimator_[None]
