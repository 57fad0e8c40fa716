"""A Drake ``PiecewisePolynomial`` as arrays a compiled kernel evaluates at any time.

A fast path that integrates with Drake's error-controlled steps (``exo_drake.rk3``) reads its
trajectories at stage times no table can know in advance; ``piecewise_arrays`` takes the
trajectory's breaks and each segment's polynomial coefficients (Drake's own, in the segment's
local time t - t_i), and ``piecewise_value`` evaluates them as ``PiecewisePolynomial.value``
and its derivatives do: the segment i with t_i <= t < t_i+1 (the last one at the end time), t
held within the trajectory's span, to round-off (Horner's rule instead of Drake's sum of
powers).

``trajectory_source`` makes Drake's ``TrajectorySource`` of a trajectory and records its arrays,
so that ``exo_drake.compiler`` can evaluate it inside a compiled step (its registered closed
form: a block with no inputs whose output reads the time, ``trajectory_source_kernel``):
a loop that reads a trajectory between its events (a human's feed-forward torque at every
integration stage) then still compiles whole. Drake's own source computes the diagram's
output; Drake exposes no getter for a source's trajectory, hence the record (a later
``UpdateTrajectory`` is not seen by it: the compiler refuses such a source).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.primitives import TrajectorySource

from exo_drake.block import TIME, Block, ClosedForm, KernelCall, OutputPort, register_closed_form
from exo_drake.kernels import kernel


def piecewise_arrays(trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(breaks (n + 1), coefficients (n segments, rows, degree + 1)) of a column trajectory.

    Coefficient j of segment i is the trajectory's j-th derivative at the segment's start
    divided by j! (Drake evaluates a break with the segment that starts there): Drake's own
    coefficients, to round-off, read in one vectorised call per derivative instead of one
    ``getPolynomial`` per segment and row (a 20 s human's plan has thousands)."""
    if trajectory.cols() != 1:
        raise ValueError(f"a trajectory of {trajectory.rows()} x {trajectory.cols()}: "
                         f"only column trajectories (cols = 1) are evaluated here")
    n, rows = trajectory.get_number_of_segments(), trajectory.rows()
    degree = max(trajectory.getSegmentPolynomialDegree(i) for i in range(n))
    breaks = np.asarray(trajectory.get_segment_times(), float)
    coefficients = np.zeros((n, rows, degree + 1))
    derivative = trajectory
    for j in range(degree + 1):
        if j:
            derivative = derivative.derivative(1)
        values = np.asarray(derivative.vector_values(breaks[:-1])).reshape(rows, n)
        coefficients[:, :, j] = values.T / math.factorial(j)
    return breaks, coefficients


@kernel
def piecewise_value(breaks, coefficients, t, derivatives):
    """[value (rows), first derivative (rows), ..., ``derivatives``-th] of the trajectory of
    ``piecewise_arrays`` at t (module docstring)."""
    n, rows, order = coefficients.shape[0], coefficients.shape[1], coefficients.shape[2]
    t = min(max(t, breaks[0]), breaks[n])
    lo, hi = 0, n - 1
    while lo < hi:                                  # the last break at or before t
        mid = (lo + hi + 1) // 2
        if breaks[mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    tau = t - breaks[lo]
    out = np.zeros(rows * (derivatives + 1))
    for d in range(derivatives + 1):
        for r in range(rows):
            value = 0.0
            for j in range(order - 1, d - 1, -1):
                factor = 1.0
                for m in range(d):
                    factor *= j - m
                value = value * tau + factor * coefficients[lo, r, j]
            out[d * rows + r] = value
    return out


@kernel
def trajectory_source_kernel(t, breaks, coefficients, derivatives, zero_beyond):
    """``TrajectorySource``'s output at the time t[0]: [value, its ``derivatives`` derivatives]
    (``piecewise_value``), the derivatives zero outside the trajectory's span when
    ``zero_beyond`` (Drake's ``zero_derivatives_beyond_limits``)."""
    out = piecewise_value(breaks, coefficients, t[0], derivatives)
    if zero_beyond and (t[0] < breaks[0] or t[0] > breaks[breaks.shape[0] - 1]):
        out[coefficients.shape[1]:] = 0.0
    return out


def trajectory_source(trajectory, output_derivative_order: int = 0,
                      zero_derivatives_beyond_limits: bool = True) -> TrajectorySource:
    """Drake's ``TrajectorySource`` of the column ``trajectory`` (same arguments), with the
    record its closed form reads (module docstring)."""
    source = TrajectorySource(trajectory, output_derivative_order,
                              zero_derivatives_beyond_limits)
    source._exo_drake_trajectory = (piecewise_arrays(trajectory), int(output_derivative_order),
                                    bool(zero_derivatives_beyond_limits))
    return source


def _recorded_source(system) -> bool:
    return isinstance(system, TrajectorySource) and hasattr(system, "_exo_drake_trajectory")


def _source_closed_form(source) -> ClosedForm:
    (breaks, coefficients), order, zero = source._exo_drake_trajectory
    call = KernelCall(trajectory_source_kernel, (TIME,), (breaks, coefficients, order, zero))
    size = coefficients.shape[1] * (order + 1)
    return ClosedForm(Block(inputs=(), outputs=(OutputPort("y0", size, call=call),)),
                      inputs=(), outputs={0: 0})


register_closed_form(_recorded_source, _source_closed_form)
