"""Li et al. 2017 Section II-E's stiffness calibration (eqs (13)-(15)), run on the simulated human.

The protocol: the exoskeleton is locked with the arm at ``posture_rad``; the subject produces
4, 8, 12 and 16 N at the handle along each direction, three repetitions, while the sEMG of its four
muscles is recorded; eq (13) is fitted by least squares (``calibrate``) and the stiffness index
(15) built from the fitted coefficients is compared with the simulated human's true endpoint
stiffness.

Readings:
- The arm is planar (sagittal x-z plane), so the paper's +-X, +-Y, +-Z become the plane's +-x and
  +-z: a planar arm cannot push out of its plane. 4 levels x 4 directions x 3 repetitions = 48
  trials instead of 72, and eq (13) has two force axes.
- Each trial is a static equilibrium: the exoskeleton is locked and the arm still, so the human's
  muscles carry its own arm's gravity plus the handle force, tau* = G_h(q) + J(q)^T f, and the
  force/torque sensor at the handle reads what the muscles actually deliver,
  f = J^-T (tau_m(a, q) - G_h(q)) plus sensor noise. Every trial has its own co-contraction level,
  drawn uniformly from ``cocontraction`` (the paper's subject cannot hold one exactly either).
- Excitations come from the human model (``exo_drake.human.muscle_control``) and are held for
  ``trial_s``; activations are at their steady state. The raw sEMG of each trial is synthesised
  from the excitations (``synthetic_semg``) and processed with the same offline function a user
  would run on a recording (``semg_envelope``, normalised by the synthetic MVC); the amplitude is
  the envelope's mean over the trial's second half.
- The simulated shoulder has only two muscles (PMJC, DELS); at the larger forces one of them
  saturates and the handle force falls short of the target. Such a trial measures the muscle's
  ceiling, not the sEMG-force relation eq (13) models, so it is left out of the fit (which uses
  the *measured* forces of the others, as the paper's would) and counted
  (``saturated_trials``, ``fitted_trials``, and a line in ``warnings``); when too few trials are
  left to determine eq (13)'s coefficients the calibration is an error naming the protocol's
  forces. Eq (15) is then compared with the truth on every trial.
- Eq (11) identified from the same trials: the true joint stiffness K_q against the STI of eq (10)
  computed, as the robot would, from the sEMG amplitudes (eq 1, the Hill muscles at the posture).
- True endpoint stiffness: K_x = J^-T K_q J^-1 with K_q = diag(-d tau_m / d q) of the muscles at
  the trial's activations (the geometric term of the handle force is left out). Its diagonal
  (K_xx, K_zz) is compared with eq (15), whose offset r_f the paper leaves free: it is fitted as
  the mean difference and reported.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.human.arm_chain import HumanArmParams, synthetic_mvc
from exo_drake.human.muscle_control import excitations, muscle_joint_torque, true_joint_stiffness
from exo_drake.human.semg import activation, semg_envelope, synthetic_semg
from exo_drake.human.impedance import joint_impedance, pair_matrices
from exo_drake.human.muscle import hill_muscle
from exo_drake.human.stiffness_transfer import (
    calibrate,
    fit_stiffness_trend,
    planar_two_link_jacobian,
)
from exo_drake.stats import correlation
from exo_drake.params import check_integer, check_positive, check_range, check_size
from exo_drake.robot.plants import gravity_torque, human_arm_params

PLANE_AXES = ("x", "z")


@dataclasses.dataclass(frozen=True)
class CalibrationScenario:
    """The simulated calibration protocol (module docstring)."""

    posture_rad: list[float] = dataclasses.field(default_factory=lambda: [0.5, 1.2])
    forces_N: list[float] = dataclasses.field(default_factory=lambda: [4.0, 8.0, 12.0, 16.0])
    directions: list[str] = dataclasses.field(default_factory=lambda: ["+x", "-x", "+z", "-z"])
    repetitions: int = 3
    cocontraction: tuple[float, float] = (0.05, 0.2)
    trial_s: float = 2.0
    force_noise_N: float = 0.2
    seed: int = 0
    human: HumanArmParams = HumanArmParams()

    def __post_init__(self):
        check_size("posture_rad", self.posture_rad, 2)
        check_range("posture_rad", self.posture_rad, -1.5, 2.5)
        check_positive("forces_N", self.forces_N)
        for d in self.directions:
            if d not in ("+x", "-x", "+z", "-z"):
                raise ValueError(f"directions entry {d!r} is not one of +x, -x, +z, -z")
        if not self.directions:
            raise ValueError("directions must name at least one direction")
        check_integer("repetitions", self.repetitions, 1)
        check_size("cocontraction", self.cocontraction, 2)
        check_range("cocontraction", self.cocontraction, 0.0, 1.0)
        if self.cocontraction[0] > self.cocontraction[1]:
            raise ValueError(f"cocontraction={self.cocontraction!r} must be (low, high)")
        check_positive("trial_s", self.trial_s)
        check_range("force_noise_N", self.force_noise_N, 0.0)
        check_integer("seed", self.seed, 0)

    def targets(self) -> np.ndarray:
        """(n_trials, 2) target handle forces [f_x, f_z] (N)."""
        unit = {"+x": (1, 0), "-x": (-1, 0), "+z": (0, 1), "-z": (0, -1)}
        one = np.array([f * np.asarray(unit[d], float) for d in self.directions
                        for f in self.forces_N])
        return np.tile(one, (self.repetitions, 1))


def _jacobian(q) -> np.ndarray:
    arm = human_arm_params()
    return planar_two_link_jacobian(q, *arm.length)[[0, 2]]       # rows x, z


def run_calibration(s: CalibrationScenario = CalibrationScenario()) -> dict:
    """Runs every trial, fits eq (13), compares eq (15) with the truth; returns plain numbers."""
    arm, muscles = human_arm_params(), s.human.muscles
    q = np.asarray(s.posture_rad, float)
    J = _jacobian(q)
    J_inv = np.linalg.inv(J)
    g = gravity_torque(arm, q)
    mvc = synthetic_mvc(s.human)
    fs, shape = s.human.fs, s.human.activation.shape_factor
    ago = [i for i, r in enumerate(muscles.role) if r == "agonist"]
    anta = [i for i, r in enumerate(muscles.role) if r == "antagonist"]
    rng = np.random.default_rng(s.seed)
    n_samples = int(round(s.trial_s * fs))
    amplitudes, measured, true_k, cocontractions = [], [], [], []
    saturated = []
    joint_k, sti = [], []
    pairs = pair_matrices(muscles)
    for k, f in enumerate(s.targets()):
        c = rng.uniform(*s.cocontraction)
        u = np.clip(excitations(g + J.T @ f, c, q, muscles, shape), 0.0, 1.0)
        a = activation(u, shape)
        saturated.append(bool(np.any(u >= 0.999)))
        tau = muscle_joint_torque(a, q, muscles)
        measured.append(J_inv.T @ (tau - g) + s.force_noise_N * rng.standard_normal(2))
        raw = synthetic_semg(np.tile(u, (n_samples, 1)), fs, s.seed * 1000 + k + 2,
                             s.human.synthetic)
        env = semg_envelope(raw, fs, mvc, s.human.filters)
        amplitudes.append(env[n_samples // 2:].mean(axis=0))
        k_q = true_joint_stiffness(a, q, muscles)
        joint_k.append(k_q)
        a_hat = activation(np.clip(amplitudes[-1], 0.0, 1.0), shape)
        sti.append(joint_impedance(hill_muscle(a_hat, q, muscles)["torque"], *pairs,
                                   s.human.impedance)[1])
        K_x = J_inv.T @ np.diag(k_q) @ J_inv
        true_k.append(np.diag(K_x))
        cocontractions.append(c)
    A = np.array(amplitudes)
    forces, true_k = np.array(measured), np.array(true_k)
    fitted = ~np.array(saturated)
    if fitted.sum() < 2 * len(ago) + 1:
        raise ValueError(f"forces_N={list(s.forces_N)}: {sum(saturated)} of {len(saturated)} "
                         f"trials saturate a muscle, leaving {int(fitted.sum())} to fit eq (13)'s "
                         f"{2 * len(ago) + 1} coefficients per axis; the protocol's forces exceed "
                         f"this subject's strength")
    report = calibrate(A[fitted][:, ago], A[fitted][:, anta], forces[fitted], axes=PLANE_AXES)
    raw_index = report.model.stiffness(A[:, ago], A[:, anta])
    r_f = (true_k - raw_index).mean(axis=0)
    est = raw_index + r_f
    corr = [correlation(true_k[:, j], est[:, j]) for j in range(2)]
    joint_k, sti = np.array(joint_k), np.array(sti)
    eq11 = {}
    for j in range(2):
        alpha, beta, r2 = fit_stiffness_trend(sti[:, j], joint_k[:, j])
        eq11[f"joint_{j}"] = {"alpha_per_rad": alpha, "beta_Nm_per_rad": beta, "r2": r2}
    return {
        "eq11_fit": eq11,
        "protocol": {"posture_rad": q, "trials": int(len(forces)), "axes": list(PLANE_AXES),
                     "directions": list(s.directions), "forces_N": list(s.forces_N),
                     "repetitions": s.repetitions},
        "coefficients": {"alpha": report.model.alpha, "beta": report.model.beta,
                         "residual_N": report.model.residual,
                         "pairs": [[muscles.names[i], muscles.names[j]]
                                   for i, j in zip(ago, anta)]},
        "r_squared": report.r_squared,
        "rms_residual_N": report.rms_residual_N,
        "condition_number": report.condition_number,
        "n_trials": report.n_trials,
        "saturated_trials": int(sum(saturated)),
        "fitted_trials": int(fitted.sum()),
        "good": report.good,
        "problems": list(report.problems),
        "warnings": ([f"{sum(saturated)} of {len(saturated)} trials saturate a muscle and are "
                      f"left out of eq (13)'s fit: it describes the sEMG-force relation below "
                      f"full activation"] if any(saturated) else []),
        "endpoint_stiffness": {
            "true_mean_N_per_m": true_k.mean(axis=0),
            "eq15_offset_r_f_N_per_m": r_f,
            "estimate_rms_error_N_per_m": np.sqrt(np.mean((est - true_k) ** 2, axis=0)),
            "correlation": corr,
            "per_trial": {"true_N_per_m": true_k, "estimated_N_per_m": est,
                          "cocontraction": cocontractions, "saturated": saturated,
                          "target_N": s.targets(),
                          "measured_N": forces},
        },
        "report": report,
    }
