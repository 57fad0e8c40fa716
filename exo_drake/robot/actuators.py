"""Actuator deadzone, Li et al. 2017 eq (20) with Section V's parameters.

  D(tau) = h_r(tau)  for tau >= b_r,   0 for b_l < tau < b_r,   h_l(tau) for tau <= b_l
  h_r(tau) = (1 - 0.3 sin tau)(tau - b_r),   h_l(tau) = (0.8 - 0.2 cos tau)(tau - b_l)

per joint, with b_l = (-0.5, -0.3), b_r = (0.5, 0.3) N m (joints 1, 2).

Reading: the OCR of Section V prints h_l with (tau + b_l) and both functions labelled h_r; with
b_l < 0, (tau + b_l) would make D jump at b_l, contradicting eq (20)'s zero band, so the factor is
(tau - b_l) and the second function is h_l. The slopes are dD/dtau = (1 - 0.3 sin tau) -
0.3 cos(tau)(tau - b_r) and (0.8 - 0.2 cos tau) + 0.2 sin(tau)(tau - b_l): Assumption 3 (a
positive, bounded slope) holds near the deadzone but fails once |tau - b| exceeds about 2.3 N m
on the right and 3 N m on the left. ``deadzone_slope_range`` finds where it holds; the block warns
(or, with ``strict=True``, fails) when its declared ``operating_range_Nm`` leaves that range.

``smooth=True`` replaces the kinks at b_l, b_r by softplus ramps of sharpness ``smoothness``
(1/N m) so a linearisation near the deadzone means something; the default is the exact form.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings

import numpy as np

from exo_drake.block import Block, InputPort, KernelCall, OutputPort, block_system
from exo_drake.kernels import as_array, kernel
from exo_drake.params import check_finite, check_positive, check_range, check_size
from exo_drake.scalar import greater_equal, less_equal, result_array, select


@dataclasses.dataclass(frozen=True)
class DeadzoneParams:
    """Eq (20) per joint; defaults are Section V's values."""

    b_left: list[float] = dataclasses.field(default_factory=lambda: [-0.5, -0.3])
    b_right: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.3])
    operating_range_Nm: tuple[float, float] = (-2.5, 2.5)
    """Torque commands the block is expected to see; Assumption 3 is checked over it."""
    strict: bool = False
    smooth: bool = False
    smoothness: float = 50.0

    def __post_init__(self):
        n = len(self.b_left)
        check_size("b_right", self.b_right, n)
        check_range("b_left", self.b_left, high=0.0, high_open=True)
        check_range("b_right", self.b_right, 0.0, low_open=True)
        check_finite("operating_range_Nm", self.operating_range_Nm)
        check_positive("smoothness", self.smoothness)


def deadzone(tau, params: DeadzoneParams):
    """Eq (20) elementwise for any scalar type."""
    return deadzone_kernel(as_array(tau), *deadzone_constants(params))


def deadzone_constants(params: DeadzoneParams) -> tuple:
    """``deadzone_kernel``'s arguments after the torque."""
    return (np.asarray(params.b_left, dtype=float), np.asarray(params.b_right, dtype=float),
            bool(params.smooth), float(params.smoothness))


@kernel
def deadzone_kernel(tau, b_l, b_r, smooth, k):
    """Eq (20) on an array: g_r(tau) (tau - b_r) right of b_r, g_l(tau) (tau - b_l) left of b_l,
    zero between; ``smooth`` replaces the corners by softplus ramps of sharpness ``k``. A loop
    over the joints (compiled, each whole-array operation on the 2 joints would allocate)."""
    out = result_array(tau.shape[0], tau, b_r)
    for i in range(tau.shape[0]):
        t = tau[i]
        g_r = 1.0 - 0.3 * np.sin(t)
        g_l = 0.8 - 0.2 * np.cos(t)
        if smooth:
            ramp_r = np.log(1.0 + np.exp(k * (t - b_r[i]))) / k
            ramp_l = np.log(1.0 + np.exp(k * (b_l[i] - t))) / k
            out[i] = g_r * ramp_r - g_l * ramp_l
        else:
            out[i] = select(greater_equal(t, b_r[i]), g_r * (t - b_r[i]),
                            select(less_equal(t, b_l[i]), g_l * (t - b_l[i]), 0.0 * t))
    return out


def deadzone_slope(tau, params: DeadzoneParams) -> np.ndarray:
    """dD/dtau (float arrays), for Assumption 3."""
    tau = np.asarray(tau, dtype=float)
    b_l, b_r = np.asarray(params.b_left), np.asarray(params.b_right)
    right = (1 - 0.3 * np.sin(tau)) - 0.3 * np.cos(tau) * (tau - b_r)
    left = (0.8 - 0.2 * np.cos(tau)) + 0.2 * np.sin(tau) * (tau - b_l)
    return np.where(tau >= b_r, right, np.where(tau <= b_l, left, 0.0))


def deadzone_slope_range(params: DeadzoneParams, joint: int, search=(-20.0, 20.0),
                         min_slope=0.05):
    """The widest interval around the deadzone where the slope stays above ``min_slope`` (H0).

    Returns (low, high) in N m for ``joint``: Assumption 3 holds for torques inside it.
    """
    tau = np.linspace(*search, 40001)[:, None] * np.ones((1, len(params.b_left)))
    slope = deadzone_slope(tau, params)[:, joint]
    t = tau[:, joint]
    ok = (slope > min_slope) | ((t > params.b_left[joint]) & (t < params.b_right[joint]))
    centre = np.searchsorted(t, 0.0)
    lo = centre
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    hi = centre
    while hi < len(t) - 1 and ok[hi + 1]:
        hi += 1
    return float(t[lo]), float(t[hi])


_ASSUMPTION3: dict = {}


def check_assumption3(params: DeadzoneParams) -> list[str]:
    """Messages for every joint whose operating range leaves the range where Assumption 3 holds
    (once per distinct ``params`` in a process: each build of a loop checks it)."""
    key = repr(params)
    if key not in _ASSUMPTION3:
        _ASSUMPTION3[key] = _assumption3_problems(params)
    return list(_ASSUMPTION3[key])


def _assumption3_problems(params: DeadzoneParams) -> list[str]:
    problems = []
    for j in range(len(params.b_left)):
        lo, hi = deadzone_slope_range(params, j)
        op_lo, op_hi = params.operating_range_Nm
        if op_lo < lo or op_hi > hi:
            problems.append(f"joint {j + 1}: Assumption 3 (positive deadzone slope) holds only "
                            f"for torques in [{lo:.2f}, {hi:.2f}] N m, but operating_range_Nm="
                            f"{params.operating_range_Nm}")
    return problems


def enforce_assumption3(params: DeadzoneParams, stacklevel: int = 2):
    """Warns about (or, with ``params.strict``, refuses) an operating range outside the range
    where Assumption 3 holds (``check_assumption3``)."""
    problems = check_assumption3(params)
    if problems and params.strict:
        raise ValueError("; ".join(problems))
    for p in problems:
        warnings.warn(p, stacklevel=stacklevel + 1)


@block_system("Deadzone_", check=functools.partial(enforce_assumption3, stacklevel=4))
def Deadzone_(params: DeadzoneParams = DeadzoneParams()) -> Block:
    """Actuator deadzone D(tau), Li et al. 2017 eq (20); see ``exo_drake.robot.actuators``.

    Input ``torque_command`` (n, N m); output ``applied_torque`` (n, N m). Stateless.
    """
    n = len(params.b_left)
    return Block(inputs=(InputPort("torque_command", n),),
                 outputs=(OutputPort("applied_torque", n, call=KernelCall(
                     deadzone_kernel, ("torque_command",), deadzone_constants(params))),))


Deadzone = Deadzone_[None]
