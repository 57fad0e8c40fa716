"""Hill-type muscle with musculoskeletal geometry, Li et al. 2017 eqs (2)-(8).

For muscle i acting on joint j(i) with angle theta (rad) and activation a in [0, 1]:

  (7)  l_mt = b0 + b1 * theta                    muscle-tendon length (m)
  (8)  r = d l_mt / d theta = b1                 moment arm (m/rad, i.e. m)
  (3)  sin(psi) = l_opt' sin(psi_o) / l_m        pennation: the fibre's height h = l_opt' sin psi_o
                                                 is constant (Lloyd and Besier 2003)
  (6)  l_t = l_mt - l_m cos(psi), with l_t = l_s (tendon slack length, rigid tendon):
       l_m = sqrt((l_mt - l_s)^2 + h^2),  cos(psi) = (l_mt - l_s) / l_m
  (5)  l_opt(a) = l_opt' (gamma (1 - a) + 1),    gamma = 0.15
       l = l_m / l_opt(a)                        normalised fibre length
  (4)  f_l(l) = q0 + q1 l + q2 l^2 on [0.5, 1.5], 0 elsewhere; q = (-2.06, 6.16, -3.13)
       f_p(l) = exp(10 l - 15), f(v) = 1
  (2)  F_mt = F_max (f_l(l) f(v) a + f_p(l)) cos(psi)  (N)
       tau_i = F_mt * r                           (N m), the sign of r says which way it pulls

Readings (the OCR of (6) is garbled; the text says the tendon length "can be set as constant"):
the tendon is rigid at its slack length, which together with (3) gives l_m in closed form. The
fibre height of (3) uses the optimal length at maximum activation l_opt' (anatomy does not change
with activation); (5) only rescales the normalisation. A slack tendon (l_mt < l_s) transmits no
force (documented saturation: cos(psi) is floored at 0). ``force_length="paper"`` keeps (4)'s
jumps at l = 0.5 and 1.5; ``"continuous"`` uses max(0, quadratic), whose roots (0.427, 1.541)
make it continuous, for linearisation near the range ends.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np

from exo_drake.block import Block, InputPort, KernelCall, OutputPort, block_system
from exo_drake.kernels import as_array, kernel
from exo_drake.models import MODELS_DIR
from exo_drake.params import (
    check_choice,
    check_finite,
    check_integer,
    check_positive,
    check_range,
    check_size,
    load_yaml,
)
from exo_drake.scalar import (
    greater,
    greater_equal,
    less_equal,
    positive_part,
    quiet_for_objects,
    result_array,
    select,
)

FORCE_LENGTH_Q = (-2.06, 6.16, -3.13)
FIBER_RANGE = (0.5, 1.5)


@dataclasses.dataclass(frozen=True)
class MuscleSetParams:
    """Per-muscle parameters (one list entry per muscle) and the shared constants of eqs (4)-(5).

    Defaults: the four muscles of Section V from ``models/upper_limb_muscles.yaml`` (sources there).
    ``joint_range_rad`` is the range over which the geometry is checked at construction: every
    normalised fibre length must stay inside [0.5, 1.5] there for every activation;
    ``joint_ranges_rad``, one (low, high) per joint, replaces it joint by joint (a set fitted
    over each joint's own range, ``exo_drake.human.osim_import``).
    """

    names: list[str] = dataclasses.field(default_factory=lambda: ["BILH", "TRIM", "PMJC", "DELS"])
    joint: list[int] = dataclasses.field(default_factory=lambda: [1, 1, 0, 0])
    role: list[str] = dataclasses.field(
        default_factory=lambda: ["agonist", "antagonist", "agonist", "antagonist"])
    max_isometric_force_N: list[float] = dataclasses.field(
        default_factory=lambda: [624.3, 624.3, 364.4, 259.9])
    optimal_fiber_length_m: list[float] = dataclasses.field(
        default_factory=lambda: [0.1157, 0.1138, 0.1443, 0.1367])
    pennation_at_optimal_rad: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.1571, 0.2967, 0.3142])
    tendon_slack_length_m: list[float] = dataclasses.field(
        default_factory=lambda: [0.2723, 0.0908, 0.0028, 0.0385])
    moment_arm_m: list[float] = dataclasses.field(
        default_factory=lambda: [-0.036, 0.020, -0.025, 0.022])
    """b1 of eq (7); negative when flexion shortens the muscle."""
    length_at_zero_m: list[float] = dataclasses.field(default_factory=list)
    """b0 of eq (7); empty: b0 = l_s + l_opt' cos(psi_o) (optimal fibre length at theta = 0)."""
    gamma: float = 0.15
    force_length: str = "paper"
    n_joints: int = 2
    joint_range_rad: tuple[float, float] = (-1.0, 1.0)
    joint_ranges_rad: list[list[float]] = dataclasses.field(default_factory=list)

    def __post_init__(self):
        n = len(self.names)
        if n == 0:
            raise ValueError("names must list at least one muscle")
        for name in ("joint", "role", "max_isometric_force_N", "optimal_fiber_length_m",
                     "pennation_at_optimal_rad", "tendon_slack_length_m", "moment_arm_m"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}={getattr(self, name)!r} must have one entry per muscle "
                                 f"({n}: {self.names})")
        if self.length_at_zero_m and len(self.length_at_zero_m) != n:
            raise ValueError(f"length_at_zero_m={self.length_at_zero_m!r} must be empty or have "
                             f"{n} entries")
        if len(set(self.names)) != n:
            raise ValueError(f"names={self.names!r} must not repeat a muscle")
        check_integer("n_joints", self.n_joints, 1)
        check_integer("joint", self.joint, 0, self.n_joints - 1)
        for r in self.role:
            check_choice("role", r, {"agonist", "antagonist"})
        check_positive("max_isometric_force_N", self.max_isometric_force_N)
        check_positive("optimal_fiber_length_m", self.optimal_fiber_length_m)
        check_range("pennation_at_optimal_rad", self.pennation_at_optimal_rad, 0.0, np.pi / 2,
                    high_open=True)
        check_positive("tendon_slack_length_m", self.tendon_slack_length_m)
        check_finite("moment_arm_m", self.moment_arm_m)
        if self.length_at_zero_m:
            check_positive("length_at_zero_m", self.length_at_zero_m)
        check_range("gamma", self.gamma, 0.0, 1.0, high_open=True)
        check_choice("force_length", self.force_length, {"paper", "continuous"})
        for name, ranges in (("joint_range_rad", [self.joint_range_rad]),
                             ("joint_ranges_rad", self.joint_ranges_rad)):
            for r in ranges:
                check_size(name, r, 2)
                check_finite(name, r)
                if not r[0] < r[1]:
                    raise ValueError(f"{name}={ranges if len(ranges) > 1 else r!r}: each range "
                                     f"must be (low, high)")
        if self.joint_ranges_rad and len(self.joint_ranges_rad) != self.n_joints:
            raise ValueError(f"joint_ranges_rad={self.joint_ranges_rad!r} must be empty or have "
                             f"one (low, high) per joint ({self.n_joints})")
        self._check_geometry()

    @functools.cached_property
    def arrays(self) -> dict:
        """The per-muscle lists as float arrays, built once (hot path of ``hill_muscle``)."""
        l_opt = np.asarray(self.optimal_fiber_length_m, dtype=float)
        return {"joint": np.asarray(self.joint, dtype=np.int64), "b0": self.b0,
                "b1": np.asarray(self.moment_arm_m, dtype=float),
                "l_s": np.asarray(self.tendon_slack_length_m, dtype=float), "l_opt": l_opt,
                "h": l_opt * np.sin(self.pennation_at_optimal_rad),
                "f_max": np.asarray(self.max_isometric_force_N, dtype=float)}

    @property
    def b0(self) -> np.ndarray:
        if self.length_at_zero_m:
            return np.asarray(self.length_at_zero_m, dtype=float)
        return (np.asarray(self.tendon_slack_length_m)
                + np.asarray(self.optimal_fiber_length_m)
                * np.cos(self.pennation_at_optimal_rad))

    @property
    def sign(self) -> np.ndarray:
        """+1 for agonists, -1 for antagonists, eq (9)."""
        return np.where(np.asarray(self.role) == "agonist", 1.0, -1.0)

    def _check_geometry(self):
        for i, name in enumerate(self.names):
            ranges = self.joint_ranges_rad
            where = (f"joint_ranges_rad[{self.joint[i]}]={tuple(ranges[self.joint[i]])}"
                     if ranges else f"joint_range_rad={self.joint_range_rad}")
            theta = np.linspace(*(ranges[self.joint[i]] if ranges else self.joint_range_rad), 41)
            l_mt = self.b0[i] + self.moment_arm_m[i] * theta
            slack = l_mt - self.tendon_slack_length_m[i]
            if np.any(slack <= 0):
                raise ValueError(f"muscle {name}: muscle-tendon length falls below the tendon "
                                 f"slack length within {where}")
            h = self.optimal_fiber_length_m[i] * np.sin(self.pennation_at_optimal_rad[i])
            l_m = np.sqrt(slack ** 2 + h ** 2)
            for a in (0.0, 1.0):
                l_norm = l_m / (self.optimal_fiber_length_m[i] * (self.gamma * (1 - a) + 1))
                if l_norm.min() < FIBER_RANGE[0] or l_norm.max() > FIBER_RANGE[1]:
                    raise ValueError(
                        f"muscle {name}: normalised fibre length {l_norm.min():.3f}-"
                        f"{l_norm.max():.3f} leaves the model's range {FIBER_RANGE} within "
                        f"{where} at activation {a}")


def load_muscle_set(path: str | Path = MODELS_DIR / "upper_limb_muscles.yaml") -> MuscleSetParams:
    """Reads a ``MuscleSetParams`` from YAML (unknown keys rejected)."""
    return load_yaml(MuscleSetParams, filename=path)


def force_length(l, form: str = "paper"):
    """Eq (4): active normalised force-length curve, any scalar type."""
    out = force_length_kernel(as_array(l), form == "continuous")[0]
    return out if np.ndim(l) else out[0]


@kernel
def force_length_point(l, continuous):
    """Eq (4) at one normalised length ``l``: (f_l, d f_l / d l); ``continuous`` clips the
    quadratic at zero instead of cutting it outside ``FIBER_RANGE``."""
    q0, q1, q2 = FORCE_LENGTH_Q
    quad = q0 + q1 * l + q2 * l * l
    slope = q1 + 2.0 * q2 * l
    if continuous:
        return positive_part(quad), select(greater(quad, 0.0), slope, 0.0 * l)
    lo, hi = greater_equal(l, FIBER_RANGE[0]), less_equal(l, FIBER_RANGE[1])
    zero = 0.0 * l
    return (select(hi, select(lo, quad, zero), zero), select(hi, select(lo, slope, zero), zero))


@kernel
def force_length_kernel(l, continuous):
    """Eq (4) on an array ``l`` (``force_length_point``): rows f_l and its slope."""
    out = result_array((2, l.shape[0]), l, l)
    for i in range(l.shape[0]):
        out[0, i], out[1, i] = force_length_point(l[i], continuous)
    return out


@kernel
def hill_point(ai, qi, b0i, b1i, l_si, l_opti, hi, f_maxi, gamma, continuous):
    """Eqs (2)-(8) for one muscle at activation ai on its joint's angle qi: (force F_mt, fibre
    length l_m, normalised length l, cos psi, dF_mt / d theta) (N, m, -, -, N/rad; the slope
    along the muscle's own joint angle: the chain rule through l_mt = b0 + b1 theta, the truth
    of the human's joint stiffness). Compiled callers that keep only the force lose the rest
    when numba inlines it."""
    slack = b0i + b1i * qi - l_si                                        # (7)
    along = positive_part(slack)                                         # (6), rigid tendon;
    l_m = np.sqrt(along * along + hi * hi + 1e-12)                       # slack: no force
    cos_psi = along / l_m                                                # (3)+(6); 1 um floor
    scale = l_opti * (gamma * (1.0 - ai) + 1.0)
    l_norm = l_m / scale                                                 # (5)
    f_l, slope = force_length_point(l_norm, continuous)                  # (4) and its slope
    f_p = np.exp(10.0 * l_norm - 15.0)
    d_along = select(greater(slack, 0.0), b1i, 0.0 * b1i)
    d_l_m = along * d_along / l_m
    d_cos = (d_along - cos_psi * d_l_m) / l_m
    total = f_l * ai + f_p
    force = f_maxi * total * cos_psi                                     # (2)
    d_force = f_maxi * ((slope * ai + 10.0 * f_p) * (d_l_m / scale) * cos_psi + total * d_cos)
    return force, l_m, l_norm, cos_psi, d_force


@kernel
def hill_kernel(a, q, joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous):
    """Eqs (2)-(8) on arrays (``hill_point`` per muscle): rows force F_mt, fibre length l_m,
    normalised length l, cos psi, and dF_mt / d theta. One array: each array a compiled kernel
    returns costs a boxing of about 1.5 us. A loop over the muscles: compiled, each whole-array
    operation would allocate its result (about 2.7 us a call against 0.3)."""
    out = result_array((5, a.shape[0]), a, q)
    for i in range(a.shape[0]):
        out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = hill_point(
            a[i], q[joint[i]], b0[i], b1[i], l_s[i], l_opt[i], h[i], f_max[i], gamma,
            continuous)
    return out


@kernel
def hill_force_kernel(a, q, joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous):
    """``hill_kernel``'s first row alone, F_mt of every muscle (N): what the human's dynamics
    and excitations read at every integration stage."""
    out = result_array(a.shape[0], a, q)
    for i in range(a.shape[0]):
        out[i] = hill_point(a[i], q[joint[i]], b0[i], b1[i], l_s[i], l_opt[i], h[i], f_max[i],
                            gamma, continuous)[0]
    return out


def hill_constants(params: MuscleSetParams) -> tuple:
    """``hill_kernel``'s arguments after the activation and the joint angles."""
    arr = params.arrays
    return (arr["joint"], arr["b0"], arr["b1"], arr["l_s"], arr["l_opt"], arr["h"],
            arr["f_max"], float(params.gamma), params.force_length == "continuous")


def hill_arguments(activation, joint_angles, params: MuscleSetParams) -> tuple:
    """``hill_kernel``'s arguments for ``params`` (activation and angles as arrays)."""
    return (as_array(activation), as_array(joint_angles), *hill_constants(params))


@quiet_for_objects
def hill_muscle(activation, joint_angles, params: MuscleSetParams):
    """Eqs (2)-(8) for every muscle at once, any scalar type (``hill_kernel``).

    Returns a dict of arrays (one entry per muscle): ``force`` F_mt (N), ``torque`` tau_i (N m),
    ``moment_arm`` (m), ``fiber_length`` l_m (m), ``normalized_length`` l, ``pennation_cos``,
    ``force_slope`` dF_mt / d theta along the muscle's joint (N/rad).
    """
    force, l_m, l_norm, cos_psi, slope = hill_kernel(*hill_arguments(activation, joint_angles,
                                                                     params))
    b1 = params.arrays["b1"]
    return {"force": force, "torque": force * b1, "moment_arm": b1, "fiber_length": l_m,
            "normalized_length": l_norm, "pennation_cos": cos_psi, "force_slope": slope}


def hill_muscle_checked(activation, joint_angles, params: MuscleSetParams):
    """``hill_muscle`` for float arrays, with input checks (offline use)."""
    n = len(params.names)
    a = check_finite("activation", activation).reshape(-1)
    q = check_finite("joint_angles", joint_angles).reshape(-1)
    if a.size != n:
        raise ValueError(f"activation has {a.size} entries, expected {n} ({params.names})")
    if q.size != params.n_joints:
        raise ValueError(f"joint_angles has {q.size} entries, expected {params.n_joints}")
    check_range("activation", a, 0.0, 1.0)
    return hill_muscle(a, q, params)


@kernel
def muscle_force_kernel(a, q, hill):
    """Eq (2): F_mt of every muscle (N), ``hill_kernel``'s first row; ``hill``: the tuple of
    its arguments after a and q (``hill_constants``)."""
    return hill_force_kernel(a, q, *hill)


@kernel
def muscle_torque_kernel(a, q, r, hill):
    """tau_i = F_mt r (N m) of every muscle, r = b1 its moment arm by eq (8) (m)."""
    return r * muscle_force_kernel(a, q, hill)


@block_system("HillMuscles_")
def HillMuscles_(params: MuscleSetParams = MuscleSetParams()) -> Block:
    """A set of Hill muscles on the joints of a limb, Li et al. 2017 eqs (2)-(8).

    Inputs: ``activation`` (n_muscles, [0, 1]), ``joint_angle`` (n_joints, rad).
    Outputs: ``muscle_force`` (n_muscles, N), ``muscle_torque`` (n_muscles, N m, tau_i = F r).
    Stateless; both outputs are direct feedthrough of both inputs; the equations and readings
    are in ``exo_drake.human.muscle``'s module docstring.
    """
    n, reads, hill = len(params.names), ("activation", "joint_angle"), hill_constants(params)
    return Block(inputs=(InputPort("activation", n), InputPort("joint_angle", params.n_joints)),
                 outputs=(OutputPort("muscle_force", n, call=KernelCall(
                              muscle_force_kernel, reads, (hill,))),
                          OutputPort("muscle_torque", n, call=KernelCall(
                              muscle_torque_kernel, reads, (params.arrays["b1"], hill)))))


HillMuscles = HillMuscles_[None]
