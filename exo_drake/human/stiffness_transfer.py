"""Stiffness transfer from sEMG, Li et al. 2017 Section II-D/E, eqs (13)-(18).

  (13) f_j = sum_i alpha_ij A_ago_i - sum_i beta_ij A_anta_i + r_j     endpoint force, j = x, y, z
  (15) K_jj = sum_i |alpha_ij| A_ago_i + sum_i |beta_ij| A_anta_i + r_f  endpoint stiffness
  (16) Delta K_jj = sum_i |alpha_ij| Delta A_ago_i + sum_i |beta_ij| Delta A_anta_i, accumulated
  (17) K_P = diag(K_xx, K_yy, K_zz)
  (18) K_J = J^T K_P J (joint stiffness)

``calibrate`` estimates alpha, beta, r by least squares from isometric trials (the paper: 4, 8,
12, 16 N along +-X, +-Y, +-Z, three repetitions: 72 trials) and reports the fit.
``EndpointStiffnessEstimator`` runs (16)-(17) online; ``fit_stiffness_trend`` identifies eq (11).

Reading: the estimator starts at the robot's initial stiffness and each accumulated step is
floored there (Section II-D: the calibration avoids "sudden fall of stiffness on robot"), so the
transferred stiffness never drops below the robot's own.
"""

from __future__ import annotations

import dataclasses
import math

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
from exo_drake.kernels import kernel
from exo_drake.params import check_finite, check_positive, check_range, check_shape
from exo_drake.scalar import greater, select, vecmat

AXES = ("x", "y", "z")
PROTOCOL_FORCES_N = (4.0, 8.0, 12.0, 16.0)


@dataclasses.dataclass(frozen=True)
class StiffnessModel:
    """Coefficients of eq (13): alpha (n_pairs x n_axes), beta (n_pairs x n_axes), residual r
    (n_axes); n_axes is 3 for the paper's spatial arm, 2 for a planar one."""

    alpha: np.ndarray
    beta: np.ndarray
    residual: np.ndarray

    def __post_init__(self):
        alpha = np.atleast_2d(check_finite("alpha", self.alpha))
        check_shape("beta", self.beta, alpha.shape)
        check_shape("residual", self.residual, (alpha.shape[1],))

    def forces(self, a_ago, a_anta):
        """Eq (13): endpoint forces (..., n_axes) from amplitudes (..., n_pairs)."""
        return np.asarray(a_ago) @ self.alpha - np.asarray(a_anta) @ self.beta + self.residual

    def stiffness(self, a_ago, a_anta, r_f=0.0):
        """Eq (15): endpoint stiffness diagonal (..., n_axes)."""
        return (np.asarray(a_ago) @ np.abs(self.alpha) + np.asarray(a_anta) @ np.abs(self.beta)
                + r_f)


@dataclasses.dataclass(frozen=True)
class CalibrationReport:
    """Result of ``calibrate``: the model and how well it fits."""

    model: StiffnessModel
    r_squared: np.ndarray
    """Coefficient of determination per axis."""
    rms_residual_N: np.ndarray
    condition_number: float
    """Of the design matrix [A_ago, -A_anta, 1]: large means the trials do not separate muscles."""
    n_trials: int
    good: bool
    problems: tuple[str, ...]


def calibrate(a_ago, a_anta, forces, *, min_r_squared=0.8, max_condition=1e4,
              axes=AXES) -> CalibrationReport:
    """Least-squares estimate of eq (13) from isometric trials.

    Args:
      a_ago, a_anta: (n_trials, n_pairs) preprocessed sEMG amplitudes of agonists/antagonists.
      forces: (n_trials, n_axes) measured endpoint forces (N), n_axes = len(axes).
      axes: the names of the force axes (the paper's x, y, z; a planar arm's two).
    The fit is reported ``good`` when every axis has R^2 >= ``min_r_squared``, every axis's force
    varies across the trials (a constant axis has no R^2: reported as NaN) and the design matrix's
    condition number is at most ``max_condition``; ``problems`` says what failed.
    """
    a_ago = check_finite("a_ago", a_ago)
    a_anta = check_finite("a_anta", a_anta)
    forces = check_finite("forces", forces)
    if a_ago.ndim != 2 or a_anta.shape != a_ago.shape:
        raise ValueError(f"a_ago {a_ago.shape} and a_anta {a_anta.shape} must both be "
                         f"(n_trials, n_pairs)")
    if forces.shape != (a_ago.shape[0], len(axes)):
        raise ValueError(f"forces must have shape ({a_ago.shape[0]}, {len(axes)}) for axes "
                         f"{tuple(axes)}, got {forces.shape}")
    n_trials, n = a_ago.shape
    if n_trials < 2 * n + 1:
        raise ValueError(f"{n_trials} trials cannot determine {2 * n + 1} coefficients per axis")
    X = np.hstack([a_ago, -a_anta, np.ones((n_trials, 1))])
    coef, *_ = np.linalg.lstsq(X, forces, rcond=None)
    pred = X @ coef
    ss_res = ((forces - pred) ** 2).sum(axis=0)
    ss_tot = ((forces - forces.mean(axis=0)) ** 2).sum(axis=0)
    varies = ss_tot > 1e-12 * max(1.0, float(ss_tot.max()))
    r2 = np.where(varies, 1.0 - ss_res / np.where(varies, ss_tot, 1.0), np.nan)
    cond = float(np.linalg.cond(X))
    problems = []
    for axis, value, ok in zip(axes, r2, varies):
        if not ok:
            problems.append(f"the force on {axis} does not vary across the trials: the protocol "
                            f"cannot identify it")
        elif value < min_r_squared:
            problems.append(f"R^2 on {axis} is {value:.2f} < {min_r_squared}")
    if cond > max_condition:
        problems.append(f"condition number {cond:.3g} > {max_condition:.3g}: the trials do not "
                        f"separate the muscles")
    model = StiffnessModel(alpha=coef[:n], beta=coef[n:2 * n], residual=coef[2 * n])
    return CalibrationReport(model=model, r_squared=r2, rms_residual_N=np.sqrt(ss_res / n_trials),
                             condition_number=cond, n_trials=n_trials, good=not problems,
                             problems=tuple(problems))


def isometric_protocol(repetitions: int = 3, forces_N=PROTOCOL_FORCES_N):
    """Target endpoint forces of the calibration: each level along +-X, +-Y, +-Z, repeated.

    Returns (n_trials, 3); the paper's protocol gives 4 levels x 6 directions x 3 = 72 trials.
    """
    check_range("repetitions", repetitions, 1)
    check_positive("forces_N", forces_N)
    dirs = np.vstack([np.eye(3), -np.eye(3)])
    one = np.array([f * d for d in dirs for f in forces_N])
    return np.tile(one, (repetitions, 1))


def synthetic_trials(model: StiffnessModel, targets, seed: int, *, cocontraction=(0.05, 0.2),
                     amplitude_noise=0.01, force_noise_N=0.3):
    """Synthetic calibration data: sEMG amplitudes that produce ``targets`` under ``model``.

    Each trial has a random co-contraction baseline; the muscle drive reaching the target is the
    least-norm solution of eq (13) with negative parts moved to the opposite muscle (a muscle pulls,
    never pushes). Measured forces are eq (13) of the noisy amplitudes plus sensor noise.
    Returns (a_ago, a_anta, forces).
    """
    rng = np.random.default_rng(seed)
    targets = check_finite("targets", targets)
    n = model.alpha.shape[0]
    G = np.hstack([model.alpha.T, -model.beta.T])          # forces = G [a_ago; a_anta] + r
    base = rng.uniform(*cocontraction, size=(targets.shape[0], 2 * n))
    drive = (targets - model.residual - base @ G.T) @ np.linalg.pinv(G).T
    amps = base + np.maximum(drive, 0.0)
    amps[:, :n] += np.maximum(-drive[:, n:], 0.0) * np.abs(model.beta).sum(1) / np.maximum(
        np.abs(model.alpha).sum(1), 1e-9)
    amps[:, n:] += np.maximum(-drive[:, :n], 0.0) * np.abs(model.alpha).sum(1) / np.maximum(
        np.abs(model.beta).sum(1), 1e-9)
    amps = np.clip(amps + amplitude_noise * rng.standard_normal(amps.shape), 0.0, None)
    a_ago, a_anta = amps[:, :n], amps[:, n:]
    forces = model.forces(a_ago, a_anta) + force_noise_N * rng.standard_normal(targets.shape)
    return a_ago, a_anta, forces


def fit_stiffness_trend(sti, stiffness):
    """Least-squares alpha_l, beta_l of eq (11), K_l = alpha_l STI + beta_l, and R^2."""
    sti = check_finite("sti", sti).reshape(-1)
    stiffness = check_finite("stiffness", stiffness).reshape(-1)
    if sti.size != stiffness.size or sti.size < 2:
        raise ValueError("sti and stiffness must be equal-length with at least 2 samples")
    X = np.column_stack([sti, np.ones_like(sti)])
    (alpha, beta), *_ = np.linalg.lstsq(X, stiffness, rcond=None)
    resid = stiffness - X @ [alpha, beta]
    ss_tot = ((stiffness - stiffness.mean()) ** 2).sum()
    # constant stiffness: no variance to explain, R^2 is undefined (NaN), not a perfect fit
    r2 = float(1.0 - (resid ** 2).sum() / ss_tot) if ss_tot else math.nan
    return float(alpha), float(beta), r2


@kernel
def planar_two_link_jacobian(q, l1, l2):
    """Translational Jacobian (3 x 2) of a planar 2-link arm's endpoint in the x-z plane.

    Angles from the downward vertical (q = 0: arm hanging), positive = flexion (forward):
    p = [l1 sin q1 + l2 sin(q1+q2), 0, -l1 cos q1 - l2 cos(q1+q2)].
    """
    q1, q12 = q[0], q[0] + q[1]
    return np.array([[l1 * np.cos(q1) + l2 * np.cos(q12), l2 * np.cos(q12)],
                     [0.0 * q1, 0.0 * q1],
                     [l1 * np.sin(q1) + l2 * np.sin(q12), l2 * np.sin(q12)]])


def endpoint_stiffness_from_joint(joint_stiffness, jacobian) -> np.ndarray:
    """The inverse map of eq (18) for a square Jacobian: K_P = J^-T diag(K_q) J^-1 (full)."""
    J_inv = np.linalg.inv(np.asarray(jacobian, float))
    return J_inv.T @ np.diag(np.asarray(joint_stiffness, float)) @ J_inv


@kernel
def endpoint_truth_kernel(tau, joint_stiffness, q, l1, l2):
    """[f_x, f_z, K_xx, K_zz]: the handle force J^-T tau (N) of the joint torque ``tau`` and the
    diagonal of ``endpoint_stiffness_from_joint`` (N/m) for a planar two-link arm at q, J the x
    and z rows of ``planar_two_link_jacobian``, inverted in closed form: with J = [[a, b],
    [c, d]], J^-1 = [[d, -b], [-c, a]] / (a d - b c)."""
    J = planar_two_link_jacobian(q, l1, l2)
    a, b, c, d = J[0, 0], J[0, 1], J[2, 0], J[2, 1]
    det = a * d - b * c
    k1, k2 = joint_stiffness[0], joint_stiffness[1]
    return np.array([(d * tau[0] - c * tau[1]) / det, (a * tau[1] - b * tau[0]) / det,
                     (d * d * k1 + c * c * k2) / (det * det),
                     (b * b * k1 + a * a * k2) / (det * det)])


def joint_stiffness_from_endpoint(endpoint_stiffness, jacobian):
    """Eq (18): K_J = J^T K_P J with K_P = diag(endpoint_stiffness) (eq 17)."""
    J = np.asarray(jacobian)
    return J.T @ (np.asarray(endpoint_stiffness)[:, None] * J)


def endpoint_stiffness_gain(model: StiffnessModel, agonists, antagonists,
                            n_channels: int) -> np.ndarray:
    """(n_channels x n_axes): the increment of eq (16) per unit change of each channel's
    amplitude, |alpha| on the agonists' rows and |beta| on the antagonists'."""
    gain = np.zeros((n_channels, model.alpha.shape[1]))
    gain[list(agonists)] = np.abs(model.alpha)
    gain[list(antagonists)] = np.abs(model.beta)
    return gain


@kernel
def transferred_stiffness_kernel(k_endpoint, q, l1, l2):
    """Eq (18)'s diagonal for a planar two-link arm, K_J,jj = sum_a K_a J_aj^2 (N m/rad) with
    J = ``planar_two_link_jacobian``'s x and z rows at the joint angles q (rad) and
    K_P = diag(K_xx, K_zz) (N/m), any scalar type."""
    J = planar_two_link_jacobian(q, l1, l2)
    return k_endpoint[0] * J[0] * J[0] + k_endpoint[1] * J[2] * J[2]


@kernel
def transferred_viscosity_kernel(k_endpoint, q, l1, l2, nu):
    """The viscosity of eq (12)'s form for the transferred stiffness, C_j = nu_j sqrt(K_J,jj)
    (N m s/rad, ``transferred_stiffness_kernel``), any scalar type."""
    return nu * np.sqrt(transferred_stiffness_kernel(k_endpoint, q, l1, l2))




@kernel
def endpoint_stiffness_step(k, u, u_previous, gain, floor):
    """One sample of eq (16)-(17) (any scalar type): K <- max(K_floor, K + (u - u_previous) G),
    G from ``endpoint_stiffness_gain``; u the channels' envelope now, u_previous at the last
    sample."""
    k = k + vecmat(u - u_previous, gain)
    return select(greater(k, floor), k, 0.0 * k + floor)


@kernel
def endpoint_stiffness_update(u, x, gain, floor):
    """The next state [K (n_axes, N/m), u (n_channels)] of ``EndpointStiffnessEstimator`` from
    its state x = [K, u_previous]: one ``endpoint_stiffness_step``, and the envelope u kept for
    the next sample's increment."""
    n = floor.shape[0]
    return np.concatenate((endpoint_stiffness_step(x[:n], u, x[n:], gain, floor), u))


@block_system("EndpointStiffnessEstimator_")
def EndpointStiffnessEstimator_(model: StiffnessModel | None = None, agonists=(0, 2),
                                antagonists=(1, 3), initial_stiffness=(200.0, 200.0, 200.0),
                                period: float = 1.0 / 1024, n_channels: int = 4) -> Block:
    """Incremental endpoint stiffness from sEMG, eqs (16)-(17), sampled at ``period`` s.

    Input ``semg_envelope`` (n_channels); ``agonists`` / ``antagonists`` index its channels.
    Discrete state [K_jj per axis, A_previous]; each sample
    K <- max(K_floor, K + |alpha|^T Delta A_ago + |beta|^T Delta A_anta)
    (``endpoint_stiffness_update``). Output ``endpoint_stiffness`` (n_axes, N/m; n_axes from the
    model): the diagonal of K_P. ``initial_stiffness`` (n_axes, N/m) is the robot's initial
    stiffness and the floor.
    """
    if model is None:
        raise ValueError("model: a calibrated StiffnessModel is required (see calibrate)")
    check_positive("initial_stiffness", initial_stiffness)
    check_positive("period", period)
    n_axes = model.alpha.shape[1]
    if len(initial_stiffness) != n_axes:
        raise ValueError(f"initial_stiffness={initial_stiffness!r} must have one entry "
                         f"per force axis of the model ({n_axes})")
    floor = np.asarray(initial_stiffness, dtype=float)
    gain = endpoint_stiffness_gain(model, agonists, antagonists, n_channels)
    update = KernelCall(endpoint_stiffness_update, ("semg_envelope", STATE), (gain, floor))
    return Block(inputs=(InputPort("semg_envelope", n_channels),),
                 state=DiscreteState(np.concatenate([floor, np.zeros(n_channels)]), period,
                                     update),
                 outputs=(OutputPort("endpoint_stiffness", n_axes, slice_of=(STATE, 0, n_axes)),))


EndpointStiffnessEstimator = EndpointStiffnessEstimator_[None]


@block_system("JointStiffnessFromEndpoint_")
def JointStiffnessFromEndpoint_(lengths, nu=(2.0, 2.0)) -> Block:
    """Eq (18) for a planar two-link arm: K_J = J^T diag(K_xx, K_zz) J at the joint angles.

    ``lengths`` (2, m): the arm's links; ``nu`` (2): eq (12)'s viscosity factors.
    Inputs ``endpoint_stiffness`` (2: K_xx, K_zz in N/m) and ``joint_angle`` (2, rad).
    Outputs ``stiffness`` (2, N m/rad, ``transferred_stiffness_kernel``) and ``viscosity``
    (2, N m s/rad, ``transferred_viscosity_kernel``). Reading: the reference impedance model is
    diagonal per joint (eqs 23-29), so it receives the diagonal of K_J; the viscosity follows
    eq (12)'s form, nu sqrt(K). Stateless.
    """
    check_positive("lengths", lengths)
    check_positive("nu", nu)
    l1, l2 = (float(v) for v in lengths)
    reads = ("endpoint_stiffness", "joint_angle")
    return Block(inputs=(InputPort("endpoint_stiffness", 2), InputPort("joint_angle", 2)),
                 outputs=(OutputPort("stiffness", 2, call=KernelCall(
                              transferred_stiffness_kernel, reads, (l1, l2))),
                          OutputPort("viscosity", 2, call=KernelCall(
                              transferred_viscosity_kernel, reads,
                              (l1, l2, np.asarray(nu, float))))))


JointStiffnessFromEndpoint = JointStiffnessFromEndpoint_[None]


@block_system("EndpointTruth_")
def EndpointTruth_(lengths) -> Block:
    """The simulated human's handle force and true endpoint stiffness, for logging.

    ``lengths`` (2, m): the human arm's links. Inputs ``joint_torque`` (2: the torque the human
    applies to the exoskeleton's joints through the cuffs, N m), ``joint_stiffness`` (2: the
    human's true joint stiffness, N m/rad) and ``joint_angle`` (2, rad). Outputs ``truth``
    [handle_force, endpoint_stiffness] (4, ``endpoint_truth_kernel``) and its slices
    ``handle_force`` (2: f_x, f_z in N, J^-T tau: what a force/torque sensor at the handle would
    read if the cuffs' load went through it) and ``endpoint_stiffness`` (2: K_xx, K_zz in N/m,
    the diagonal of J^-T K_q J^-1, the inverse of eq (18)). Stateless.
    """
    check_positive("lengths", lengths)
    names = ("joint_torque", "joint_stiffness", "joint_angle")
    truth = OutputPort("truth", 4, call=KernelCall(endpoint_truth_kernel, names,
                                                   tuple(float(v) for v in lengths)))
    return Block(inputs=tuple(InputPort(name, 2) for name in names),
                 outputs=(truth, OutputPort("handle_force", 2, slice_of=("truth", 0, 2)),
                          OutputPort("endpoint_stiffness", 2, slice_of=("truth", 2, 4))))


EndpointTruth = EndpointTruth_[None]
