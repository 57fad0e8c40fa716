"""One step of Drake's ``RungeKutta3Integrator``, as kernels for the whole-loop fast paths.

    k_0 = f(t, y_0),  y_a = y_0 + h/2 k_0,  k_a = f(t + h/2, y_a),
    y_b = y_0 - h k_0 + 2 h k_a,  k_b = f(t + h, y_b),
    y_1 = y_0 + h/6 (k_0 + 4 k_a + k_b),  error estimate max |y_0 + h k_a - y_1|

(Drake's ``runge_kutta3_integrator.cc``: the second-order midpoint solution against the third;
``simulate``'s error control accepts a step when that infinity norm is within the accuracy). A
loop writes its stage loop once, around its own derivative:

    k = np.empty((3, y.shape[0]))
    for stage in range(3):
        t_s, y_s = rk3_stage(stage, t, h, y, k)
        k[stage] = derivative(t_s, y_s, ...)
    y_1, error = rk3_combine(y, h, k)
"""

from __future__ import annotations

import numpy as np

from exo_drake.kernels import kernel
from exo_drake.scalar import result_array


@kernel
def rk3_stage(stage, t, h, y, k):
    """(time, state) of stage 0, 1 or 2 of the step of h from (t, y), given the derivatives k
    (3 x n) of the stages before it. Loops, as ``rk3_combine``."""
    if stage == 0:
        return t, y
    y_s = result_array(y.shape[0], y, k)
    if stage == 1:
        for i in range(y.shape[0]):
            y_s[i] = y[i] + (h / 2) * k[0, i]
        return t + h / 2, y_s
    for i in range(y.shape[0]):
        y_s[i] = y[i] - h * k[0, i] + (2 * h) * k[1, i]
    return t + h, y_s


@kernel
def rk3_combine(y, h, k):
    """(y_1, its error norm) of the step of h from y with the stage derivatives k: the error
    estimate's infinity norm over every state (Drake's ``CalcStateChangeNorm`` with its default
    unit weights; NaN when any entry is). A loop: compiled, each whole-array operation would
    allocate its result, and these run at every stage of every step."""
    h6 = h / 6.0
    y1 = result_array(y.shape[0], y, k)
    worst = 0.0 * h
    for i in range(y.shape[0]):
        y1[i] = y[i] + h6 * k[0, i] + (4 * h6) * k[1, i] + h6 * k[2, i]
        e = np.abs(y[i] + h * k[1, i] - y1[i])
        if e != e or e > worst:     # NaN sticks, as in np.max
            worst = e
    return y1, worst


@kernel
def rk3_attempt(h_max, ideal, max_step):
    """The step Drake's ``StepOnceErrorControlledAtMost`` attempts toward an event ``h_max``
    away, from the ideal next step: (step, whether h_max cut it short, in which case a success
    leaves the ideal step as it was)."""
    limited = False
    step = ideal
    if h_max < 0.95 * step:
        limited, step = True, h_max
    elif h_max < 1.001 * step:       # roughly the step: take it whole, leave no sliver
        step = h_max
    return min(step, max_step), limited


@kernel
def rk3_adjust(err, step, accuracy, max_step):
    """Drake's ``CalcAdjustedStepSize`` (Simbody's constants) for an error estimate of order 3:
    (whether the step of ``step`` with error norm ``err`` is accepted, the next step size)."""
    if not np.isfinite(err):
        return False, 0.1 * step
    if err == 0.0:
        new = 5.0 * step
    else:
        new = 0.9 * step * (accuracy / err) ** (1.0 / 3.0)
    if new > step and new < 1.2 * step:
        new = step
    if new < step:
        new = step if err <= accuracy else min(new, 0.9 * step)
    new = max(min(new, 5.0 * step), 0.1 * step)
    new = min(new, max_step)
    return new >= step, new
