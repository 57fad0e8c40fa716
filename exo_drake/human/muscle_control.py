"""A muscle-driven human limb: excitations from a torque demand and a co-contraction command,
activation dynamics, muscle torques on the joints, and the limb's true joint stiffness.

The chain (Li et al. 2017's muscles, ``exo_drake.human.muscle``, acting on the human's own joints):

    torque demand tau* (motor control) + co-contraction c  --MuscleExcitation-->  excitations u
    u --ActivationDynamics--> neural activation u_n --eq (1)--> muscle activation a
    a, q_h --HillMuscles--> F_i --(virtual work)--> tau_h,j = -sum_i F_i b1_i   (joint j of i)

- ``MuscleExcitation``: per joint, the flexor f and extensor e get equal active torques
  c x min(cap_f, cap_e) (co-contraction, no net torque), then the demand net of the passive
  torque goes to the muscle on its side: a_f += max(d, 0) / cap_f, a_e += max(-d, 0) / cap_e;
  cap_i(q) is muscle i's active torque at full activation (the Hill model at a = 1 minus a = 0).
  The activations are clipped to [0, 1] (documented saturation) and mapped back through the
  inverse of eq (1), u = ln(1 + a (e^A - 1)) / A. Because eq (5) makes the fibre's optimal length
  depend on activation, cap_i is exact only at full activation; the feedback of the motor control
  closes the small remainder.
- ``ActivationDynamics``: first order with the activation time constant when u > u_n and the
  deactivation one otherwise, discrete (exact step of the linear ODE over one period):
  u_n <- u_n + (1 - exp(-T / tau)) (u - u_n). Time constants 15 ms and 50 ms: the defaults of
  OpenSim's Thelen2003Muscle (Thelen 2003, J. Biomech. Eng. 125(1):70-77).
- ``TrueJointStiffness``: the truth the sEMG estimate is compared with, K_j = -d tau_h,j / d q_j of
  the muscle torques at the current activations (active and passive): -G dF/dtheta, the
  chain rule through eqs (2)-(8) (``hill_kernel``'s slope row, checked against AutoDiff).
Passive joint structures other than the muscles' parallel elastic element (f_p of eq 4) are not
modelled.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.block import (
    STATE,
    Block,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.human.muscle import (
    MuscleSetParams,
    hill_constants,
    hill_force_kernel,
    hill_kernel,
    hill_muscle,
)
from exo_drake.kernels import as_array, kernel
from exo_drake.params import check_positive
from exo_drake.scalar import clip, greater, matvec, quiet_for_objects, result_array, select


@dataclasses.dataclass(frozen=True)
class ActivationDynamicsParams:
    """First-order activation dynamics (module docstring for the source)."""

    activation_time_s: float = 0.015
    deactivation_time_s: float = 0.050
    period_s: float = 1e-3

    def __post_init__(self):
        check_positive("activation_time_s", self.activation_time_s)
        check_positive("deactivation_time_s", self.deactivation_time_s)
        check_positive("period_s", self.period_s)


def joint_torque_matrix(muscles: MuscleSetParams) -> np.ndarray:
    """(n_joints x n_muscles): tau_h = G F with G[j, i] = -b1_i for muscle i on joint j."""
    g = np.zeros((muscles.n_joints, len(muscles.names)))
    for i, j in enumerate(muscles.joint):
        g[j, i] = -muscles.moment_arm_m[i]
    return g


@quiet_for_objects
def muscle_joint_torque(activation, joint_angles, muscles: MuscleSetParams):
    """tau_h per joint from the muscles at ``activation`` and ``joint_angles`` (any scalar)."""
    return joint_torque_matrix(muscles) @ hill_muscle(activation, joint_angles, muscles)["force"]


def inverse_activation(a, shape_factor: float):
    """The excitation u whose eq (1) activation is a: u = ln(1 + a (e^A - 1)) / A."""
    return np.log(1.0 + np.asarray(a) * (np.exp(shape_factor) - 1.0)) / shape_factor


def excitation_constants(muscles: MuscleSetParams) -> tuple:
    """The muscle set's constants that ``excitations_kernel`` takes after its three signals,
    (hill, split): ``hill_kernel``'s constants (``hill_constants``), and (G
    (``joint_torque_matrix``), each muscle's partner on its joint, its side (+1 flexor, pulls
    toward +q; -1 extensor))."""
    n = len(muscles.names)
    joint = np.asarray(muscles.joint)
    partner = np.argmax((joint[:, None] == joint[None, :]) & ~np.eye(n, dtype=bool), axis=1)
    side = np.where(np.asarray(muscles.moment_arm_m) < 0, 1.0, -1.0)
    return hill_constants(muscles), (joint_torque_matrix(muscles), partner.astype(np.int64), side)


@kernel
def toward_point(error, side, cap):
    """Activation one muscle (``side``: +1 flexor, -1 extensor; ``cap``: its active torque
    range) adds for a torque error on its joint: its share when the error is on its side; none
    from a muscle with no active range at this posture (its fibres off the force-length curve,
    eq (4): no activation changes its force)."""
    e = side * error
    has_range = greater(cap, 0.0)
    share = select(greater(e, 0.0), e, 0.0 * e) / select(has_range, cap, 0.0 * cap + 1.0)
    return select(has_range, share, 0.0 * share)


CORRECTIONS = 2
"""The correction passes of ``excitations`` that ``MuscleExcitation`` makes."""


@kernel
def excitations_kernel(demand, cocontraction, q, hill, split, shape_factor, corrections):
    """``excitations`` on arrays (its docstring), a loop over the muscles (compiled,
    whole-array operations on four entries cost more than the arithmetic). ``hill``:
    ``hill_kernel``'s constants after a and q (``hill_constants``); ``split``: (G, partner,
    side) (``excitation_constants``); ``shape_factor``: A of eq (1)."""
    joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous = hill
    g, partner, side = split
    m = b0.shape[0]
    zero = 0.0 * b1
    f0 = hill_force_kernel(zero, q, joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous)
    f1 = hill_force_kernel(zero + 1.0, q, joint, b0, b1, l_s, l_opt, h, f_max, gamma,
                           continuous)
    d = demand - matvec(g, f0)                                    # demand net of passive
    cap = result_array(m, f0, f1)
    for i in range(m):
        total = 0.0
        for j in range(g.shape[0]):
            total += g[j, i]
        cap[i] = np.abs(total) * (f1[i] - f0[i])
    a = result_array(m, f0, cocontraction * demand)
    for i in range(m):                                            # c min(cap) / cap_i + toward
        # a muscle without an active range (cap 0: no activation changes its force) takes the
        # whole co-contraction drive, the ratio's limit as its own range shrinks
        ratio = select(greater(cap[i], 0.0), cap[partner[i]] / select(
            greater(cap[i], 0.0), cap[i], 0.0 * cap[i] + 1.0), 0.0 * cap[i] + 1.0)
        base = cocontraction * clip(ratio, 0.0, 1.0)
        a[i] = clip(base + toward_point(d[joint[i]], side[i], cap[i]), 0.0, 1.0)
    for _ in range(corrections):
        force = hill_force_kernel(a, q, joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous)
        error = demand - matvec(g, force)
        for i in range(m):
            a[i] = clip(a[i] + toward_point(error[joint[i]], side[i], cap[i]), 0.0, 1.0)
    return np.log(1.0 + a * (np.exp(shape_factor) - 1.0)) / shape_factor    # inverse of (1)


def excitations(demand, cocontraction, joint_angles, muscles: MuscleSetParams,
                shape_factor: float, corrections: int = CORRECTIONS):
    """The excitation of every muscle for a joint-torque demand (module docstring).

    After the first split, ``corrections`` passes add the remaining torque error (the Hill model
    evaluated at the activations found) to the muscle on the error's side, which removes most of
    the drift that eq (5)'s activation-dependent optimal length causes.
    """
    return excitations_kernel(as_array(demand), cocontraction, as_array(joint_angles),
                              *excitation_constants(muscles), float(shape_factor),
                              int(corrections))


@kernel
def excitation_port_kernel(demand, cocontraction, q, constants):
    """``excitations_kernel`` on the block's ports: ``cocontraction`` is a vector of one entry,
    ``constants`` the tuple of ``excitations_kernel``'s arguments after its three signals
    (hill, split, shape_factor, corrections)."""
    return excitations_kernel(demand, cocontraction[0], q, *constants)


@block_system("MuscleExcitation_")
def MuscleExcitation_(muscles: MuscleSetParams = MuscleSetParams(),
                      shape_factor: float = -1.5) -> Block:
    """Excitations for a joint-torque demand with co-contraction (module docstring).

    Inputs ``torque_demand`` (n_joints, N m), ``cocontraction`` (1, in [0, 1]),
    ``joint_angle`` (n_joints, rad, the human's). Output ``excitation`` (n_muscles, in [0, 1]),
    with ``CORRECTIONS`` passes (``excitations``); ``shape_factor``: A of eq (1). Stateless.
    """
    nj = muscles.n_joints
    constants = (*excitation_constants(muscles), float(shape_factor), CORRECTIONS)
    return Block(inputs=(InputPort("torque_demand", nj), InputPort("cocontraction", 1),
                         InputPort("joint_angle", nj)),
                 outputs=(OutputPort("excitation", len(muscles.names), call=KernelCall(
                     excitation_port_kernel, ("torque_demand", "cocontraction", "joint_angle"),
                     (constants,))),))


MuscleExcitation = MuscleExcitation_[None]


def activation_rates(params: ActivationDynamicsParams) -> tuple[float, float]:
    """``activation_step_kernel``'s (rise, fall): 1 - exp(-T / tau) for activation and
    deactivation (module docstring)."""
    return (float(1.0 - np.exp(-params.period_s / params.activation_time_s)),
            float(1.0 - np.exp(-params.period_s / params.deactivation_time_s)))


@kernel
def activation_step_kernel(u, a, rise, fall):
    """One exact step of the activation dynamics (module docstring): rise when u > a. A loop
    over the muscles (compiled, whole-array operations would allocate)."""
    out = result_array(a.shape[0], u, a)
    for i in range(a.shape[0]):
        rate = select(greater(u[i], a[i]), rise + 0.0 * a[i], fall + 0.0 * a[i])
        out[i] = a[i] + rate * (u[i] - a[i])
    return out


@block_system("ActivationDynamics_")
def ActivationDynamics_(n: int = 4, params: ActivationDynamicsParams = ActivationDynamicsParams()
                        ) -> Block:
    """First-order activation dynamics of ``n`` muscles, discrete (module docstring).

    Input ``excitation`` u (n, in [0, 1]); state and output ``neural_activation`` u_n (n),
    u_n(0) = 0, updated every ``params.period_s`` (``activation_step_kernel``). The system's
    ``params`` is its first argument, ``n``; ``arguments["params"]`` holds the time constants.
    """
    update = KernelCall(activation_step_kernel, ("excitation", STATE), activation_rates(params))
    return Block(inputs=(InputPort("excitation", n),),
                 state=DiscreteState(np.zeros(n), params.period_s, update),
                 outputs=(OutputPort("neural_activation", n, slice_of=(STATE, 0, n)),))


ActivationDynamics = ActivationDynamics_[None]


@kernel
def true_joint_stiffness_kernel(a, q, g, joint, b0, b1, l_s, l_opt, h, f_max, gamma,
                                continuous):
    """K_j = -d tau_h,j / d q_j at the activations a: -G dF/dtheta (``hill_kernel``'s slope
    row; each muscle spans one joint, so G's row j sums joint j's muscles)."""
    return -matvec(g, hill_kernel(a, q, joint, b0, b1, l_s, l_opt, h, f_max, gamma,
                                  continuous)[4])


def true_joint_stiffness(activation, joint_angles, muscles: MuscleSetParams) -> np.ndarray:
    """``true_joint_stiffness_kernel`` for ``muscles`` (float)."""
    return true_joint_stiffness_kernel(np.asarray(activation, float),
                                       np.asarray(joint_angles, float),
                                       joint_torque_matrix(muscles), *hill_constants(muscles))


@block_system("TrueJointStiffness_")
def TrueJointStiffness_(muscles: MuscleSetParams = MuscleSetParams()) -> Block:
    """The human's true joint stiffness, logged beside the sEMG estimate (a measurement).

    Inputs ``activation`` a (n_muscles), ``joint_angle`` q_h (n_joints, rad). Output
    ``stiffness`` K_j = -d tau_h,j / d q_j (n_joints, N m/rad, ``true_joint_stiffness_kernel``:
    the analytic derivative of eqs (2)-(8)). Stateless.
    """
    return Block(inputs=(InputPort("activation", len(muscles.names)),
                         InputPort("joint_angle", muscles.n_joints)),
                 outputs=(OutputPort("stiffness", muscles.n_joints, call=KernelCall(
                     true_joint_stiffness_kernel, ("activation", "joint_angle"),
                     (joint_torque_matrix(muscles), *hill_constants(muscles)))),))


TrueJointStiffness = TrueJointStiffness_[None]
