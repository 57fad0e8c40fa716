"""Scalar-type-generic helpers so one equation serves float, AutoDiffXd and symbolic Expression.

NumPy's ufuncs (``np.exp``, ``np.sqrt``, ``np.tanh``, ...) already dispatch on Drake's scalar types;
what they lack is a branch that stays a branch in symbolic form. ``where`` is that branch.

Every helper takes arrays or single scalars; on scalars it returns a scalar (a kernel written as a
loop over elements, such as ``hill_kernel``, stores them into a ``result_array``).
"""

from __future__ import annotations

import functools
import operator as op

import numpy as np
from pydrake.symbolic import Formula, if_then_else


def where(condition, if_true, if_false):
    """Elementwise ``if_true if condition else if_false`` for any Drake scalar type.

    A boolean condition (float or AutoDiffXd comparisons) picks a branch; a symbolic ``Formula``
    becomes ``if_then_else`` so the piecewise definition survives symbolic conversion.
    """
    cond, a, b = np.broadcast_arrays(np.asarray(condition, dtype=object),
                                     np.asarray(if_true, dtype=object),
                                     np.asarray(if_false, dtype=object))
    out = np.empty(cond.shape, dtype=object)
    for idx in np.ndindex(cond.shape):
        c = cond[idx]
        out[idx] = if_then_else(c, a[idx], b[idx]) if isinstance(c, Formula) else (
            a[idx] if bool(c) else b[idx])
    return out


def _scalars(*xs) -> bool:
    return all(np.ndim(x) == 0 for x in xs)


def result_array(shape, *inputs):
    """An uninitialised array of ``shape`` for results computed from ``inputs``: of floats, or
    of objects when any holds Drake's AutoDiff or symbolic scalars."""
    floats = all(is_float_array(x) for x in inputs)
    return np.empty(shape, dtype=float if floats else object)


def is_float_array(x) -> bool:
    """True when ``x`` holds plain floats (the fast path may use vectorised ``np.where``)."""
    return np.asarray(x).dtype != object


def select(condition, if_true, if_false):
    """``np.where`` for float arrays, ``where`` for Drake's AutoDiff and symbolic scalars."""
    if _scalars(condition, if_true, if_false):
        if isinstance(condition, Formula):
            return if_then_else(condition, if_true, if_false)
        return if_true if bool(condition) else if_false
    if is_float_array(condition) and is_float_array(if_true) and is_float_array(if_false):
        return np.where(condition, if_true, if_false)
    return where(condition, if_true, if_false)


def _compare(ufunc, operator, a, b):
    if _scalars(a, b):
        return operator(a, b)                    # a bool, or a Formula of symbolic scalars
    if is_float_array(a) and is_float_array(b):
        return ufunc(a, b)
    with np.errstate(invalid="ignore"):  # NumPy flags object loops over symbolic Formulas
        return ufunc(a, b, dtype=object)


def greater(a, b):
    """``a > b`` elementwise, keeping symbolic ``Formula``s (NumPy would coerce them to bool)."""
    return _compare(np.greater, op.gt, a, b)


def less(a, b):
    """``a < b`` elementwise, keeping symbolic ``Formula``s."""
    return _compare(np.less, op.lt, a, b)


def greater_equal(a, b):
    """``a >= b`` elementwise, keeping symbolic ``Formula``s."""
    return _compare(np.greater_equal, op.ge, a, b)


def less_equal(a, b):
    """``a <= b`` elementwise, keeping symbolic ``Formula``s."""
    return _compare(np.less_equal, op.le, a, b)


def clip(x, low, high):
    """``np.clip`` for any Drake scalar type (documented saturations)."""
    if _scalars(x, low, high):
        if is_float_array(x):
            return min(max(x, low), high)
        x = select(less(x, low), 0.0 * x + low, x)
        return select(greater(x, high), 0.0 * x + high, x)
    x = np.asarray(x)
    if is_float_array(x):
        return np.clip(x, low, high)
    x = select(less(x, low), 0.0 * x + low, x)
    return select(greater(x, high), 0.0 * x + high, x)


def positive_part(x):
    """max(x, 0) elementwise for any Drake scalar type."""
    if np.ndim(x) == 0:
        return max(x, 0.0) if is_float_array(x) else select(greater(x, 0.0), x, 0.0 * x)
    x = np.asarray(x)
    return np.maximum(x, 0.0) if is_float_array(x) else select(greater(x, 0.0), x, 0.0 * x)


def matvec(A, x):
    """``A @ x`` for a matrix and a vector, any scalar type. Compiled, a plain loop: numba's
    ``@`` calls BLAS, whose call costs more than the whole product of the small matrices here
    (about 0.2 us against 0.08 for 2 x 4). With a matrix x it is the matrix product."""
    return A @ x


def row_dot(A, i, x):
    """Row i of A times x, sum_j A[i, j] x[j], any scalar type: a loop writes a small
    matrix-vector product into its own result with it (compiled, summed in j's order, as
    ``matvec``)."""
    return A[i] @ x


def vecmat(x, A):
    """``x @ A`` for a vector and a matrix, any scalar type (compiled as ``matvec``)."""
    return x @ A


def table_entry(table, k):
    """Entry min(max(k, 0), len - 1) of the 1-D float ``table`` for a count ``k`` held as a
    scalar of any type (a sample counter in a block's state): a float's integer part, an
    AutoDiffXd's value, a symbolic Expression's value (which must then be a constant)."""
    if not isinstance(k, (float, int, np.floating, np.integer)):
        k = k.value() if hasattr(k, "value") else k.Evaluate()
    return table[min(max(int(k), 0), table.shape[0] - 1)]


def quiet_for_objects(fn):
    """Runs ``fn`` under ``np.errstate(all="ignore")`` when any argument is an object array.

    NumPy raises spurious floating-point flags for object loops over Drake's symbolic scalars,
    e.g. when ``DiagramBuilder.Build()`` probes a system symbolically for direct feedthrough.
    Float calls run untouched, so a real NaN in a simulation still warns.
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        for a in args:
            if type(a) is np.ndarray and a.dtype == object:
                with np.errstate(all="ignore"):
                    return fn(*args, **kwargs)
        return fn(*args, **kwargs)
    return wrapper
