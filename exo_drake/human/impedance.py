"""Human joint impedance from muscle torques, Li et al. 2017 eqs (9)-(12).

For joint j with agonist muscles (flexors) and antagonist muscles (extensors), tau_i = F_i r_i:

  (9)   tau_joint = |sum_agonist tau_i| - |sum_antagonist tau_i|     net joint torque (N m)
  (10)  STI = |sum_agonist tau_i| + |sum_antagonist tau_i|           stiffness trend index (N m)
  (11)  K_l = alpha_l STI + beta_l                                   joint stiffness (N m/rad)
  (12)  C_l = nu sqrt(K_l)                                           joint viscosity (N m s/rad)

alpha_l (1/rad) and beta_l (N m/rad) are identified per subject
(``exo_drake.human.stiffness_transfer.fit_stiffness_trend``); the defaults are illustrative.
nu = 2.0 by default: the reference model's factorisation Lambda + Gamma = C_r/M_r,
Gamma Lambda = K_r/M_r has real roots only when nu >= 2 sqrt(M_r) (1.41 for Section V's
M_r = 0.5), so nu = 2 keeps it real for every K_l.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from exo_drake.block import Block, InputPort, KernelCall, OutputPort, block_system
from exo_drake.human.muscle import MuscleSetParams
from exo_drake.kernels import as_array, kernel
from exo_drake.params import check_finite, check_positive, check_range, check_size
from exo_drake.scalar import vecmat


@dataclasses.dataclass(frozen=True)
class JointImpedanceParams:
    """Eqs (11)-(12) coefficients per joint (shoulder, elbow)."""

    alpha_per_rad: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    beta_Nm_per_rad: list[float] = dataclasses.field(default_factory=lambda: [5.0, 5.0])
    nu: list[float] = dataclasses.field(default_factory=lambda: [2.0, 2.0])

    def __post_init__(self):
        n = len(self.alpha_per_rad)
        check_range("alpha_per_rad", self.alpha_per_rad, 0.0)
        check_size("beta_Nm_per_rad", self.beta_Nm_per_rad, n)
        check_positive("beta_Nm_per_rad", self.beta_Nm_per_rad)
        check_size("nu", self.nu, n)
        check_positive("nu", self.nu)


def pair_matrices(muscles: MuscleSetParams):
    """(n_joints x n_muscles) 0/1 matrices selecting each joint's agonists and antagonists."""
    n = len(muscles.names)
    ago = np.zeros((muscles.n_joints, n))
    anta = np.zeros((muscles.n_joints, n))
    for i, (j, role) in enumerate(zip(muscles.joint, muscles.role)):
        (ago if role == "agonist" else anta)[j, i] = 1.0
    return ago, anta


def joint_impedance(muscle_torque, ago, anta, params: JointImpedanceParams):
    """Eqs (9)-(12) for any scalar type: returns (tau_joint, STI, K_l, C_l) per joint.

    ``muscle_torque`` has the muscles on its last axis (a vector, or one row per sample).
    """
    return joint_impedance_kernel(as_array(muscle_torque), *impedance_constants(
        ago, anta, params))


def impedance_constants(ago, anta, params: JointImpedanceParams) -> tuple:
    """``joint_impedance_kernel``'s arguments after the muscle torques."""
    return (np.ascontiguousarray(np.asarray(ago, dtype=float).T),
            np.ascontiguousarray(np.asarray(anta, dtype=float).T),
            np.asarray(params.alpha_per_rad, dtype=float),
            np.asarray(params.beta_Nm_per_rad, dtype=float), np.asarray(params.nu, dtype=float))


@kernel
def joint_impedance_kernel(muscle_torque, ago_t, anta_t, alpha, beta, nu):
    """Eqs (9)-(12) on arrays (``ago_t``, ``anta_t``: the transposed pair matrices)."""
    s_ago = np.abs(vecmat(muscle_torque, ago_t))
    s_anta = np.abs(vecmat(muscle_torque, anta_t))
    sti = s_ago + s_anta
    stiffness = alpha * sti + beta
    return s_ago - s_anta, sti, stiffness, nu * np.sqrt(stiffness)


@kernel
def impedance_all_kernel(muscle_torque, impedance):
    """Eqs (9)-(12) as one vector [tau_joint, STI, K_l, C_l] (``joint_impedance_kernel``;
    ``impedance``: the tuple of its arguments after the torques, ``impedance_constants``)."""
    return np.concatenate(joint_impedance_kernel(muscle_torque, *impedance))


def check_joint_count(muscles: MuscleSetParams, params: JointImpedanceParams):
    """Refuses coefficients for another number of joints than the muscle set's."""
    if len(params.alpha_per_rad) != muscles.n_joints:
        raise ValueError(f"alpha_per_rad={params.alpha_per_rad!r} must have one entry per joint "
                         f"({muscles.n_joints})")


@block_system("JointImpedance_", check=check_joint_count)
def JointImpedance_(muscles: MuscleSetParams = MuscleSetParams(),
                    params: JointImpedanceParams = JointImpedanceParams()) -> Block:
    """Net torque, STI, stiffness and viscosity of each joint, Li et al. 2017 eqs (9)-(12).

    Input ``muscle_torque`` (n_muscles, N m). Outputs: ``impedance_all`` (4 n_joints, all four
    below, computed once per input change), then (n_joints each, slices of it)
    ``joint_torque`` (N m), ``sti`` (N m), ``stiffness`` K_l (N m/rad), ``viscosity`` C_l
    (N m s/rad). Stateless.
    """
    nj = muscles.n_joints
    every = OutputPort("impedance_all", 4 * nj, call=KernelCall(
        impedance_all_kernel, ("muscle_torque",),
        (impedance_constants(*pair_matrices(muscles), params),)))
    return Block(inputs=(InputPort("muscle_torque", len(muscles.names)),),
                 outputs=(every, *(OutputPort(name, nj, slice_of=(every.name, k * nj,
                                                                  (k + 1) * nj))
                                   for k, name in enumerate(("joint_torque", "sti", "stiffness",
                                                             "viscosity")))))


JointImpedance = JointImpedance_[None]


def joint_impedance_checked(muscle_torque, muscles: MuscleSetParams,
                            params: JointImpedanceParams = JointImpedanceParams()):
    """Offline eqs (9)-(12) on an array of muscle torques (..., n_muscles), with input checks."""
    tau = check_finite("muscle_torque", muscle_torque)
    if tau.shape[-1] != len(muscles.names):
        raise ValueError(f"muscle_torque has {tau.shape[-1]} columns, expected "
                         f"{len(muscles.names)} ({muscles.names})")
    return joint_impedance(tau, *pair_matrices(muscles), params)
