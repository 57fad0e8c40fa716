"""The branch helpers give the same answer on single scalars as on arrays, for every scalar type,
and a scalar in gives a scalar out (what loop-form kernels such as ``hill_kernel`` store)."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Formula, Variable

from exo_drake.scalar import (
    clip,
    greater,
    less_equal,
    positive_part,
    result_array,
    row_dot,
    select,
)

VALUES = [-2.0, -0.5, 0.0, 0.7, 3.0]


@pytest.mark.parametrize("x", VALUES)
def test_float_scalars_match_the_array_form(x):
    arr = np.array([x])
    assert positive_part(x) == positive_part(arr)[0] == max(x, 0.0)
    assert clip(x, -1.0, 1.0) == clip(arr, -1.0, 1.0)[0] == min(max(x, -1.0), 1.0)
    assert select(greater(x, 0.0), x, -x) == abs(x)
    for out in (positive_part(x), clip(x, -1.0, 1.0), select(less_equal(x, 0.0), 1.0, 2.0)):
        assert np.ndim(out) == 0 and not isinstance(out, np.ndarray)


@pytest.mark.parametrize("x", VALUES)
def test_autodiff_scalars_keep_their_derivatives(x):
    ad = AutoDiffXd(x, [1.0])
    pos = positive_part(ad)
    assert isinstance(pos, AutoDiffXd)
    assert pos.value() == max(x, 0.0) and pos.derivatives()[0] == (1.0 if x > 0 else 0.0)
    c = clip(ad, -1.0, 1.0)
    assert c.value() == min(max(x, -1.0), 1.0)
    assert c.derivatives()[0] == (1.0 if -1.0 <= x <= 1.0 else 0.0)


def test_symbolic_scalars_stay_branches():
    v = Variable("x")
    x = Expression(v)
    assert isinstance(greater(x, 0.0), Formula)
    pos, c = positive_part(x), clip(x, -1.0, 1.0)
    assert isinstance(pos, Expression) and isinstance(c, Expression)
    for value in VALUES:
        env = {v: value}
        assert pos.Evaluate(env) == max(value, 0.0)
        assert c.Evaluate(env) == min(max(value, -1.0), 1.0)


def test_result_array_holds_objects_only_for_drake_scalars():
    floats = np.zeros(2)
    assert result_array((3, 2), floats, floats).dtype == float
    ad = np.array([AutoDiffXd(1.0, [1.0])], dtype=object)
    assert result_array((3, 2), floats, ad).dtype == object
    assert result_array((3, 2), ad, floats).shape == (3, 2)
    assert result_array(4, floats, floats, ad).dtype == object          # any input decides
    assert result_array(4, floats).dtype == float


def test_row_dot_is_a_row_of_the_product_compiled_and_plain():
    from exo_drake.kernels import kernel, numba

    @kernel
    def rows(A, x):
        """A x, one ``row_dot`` per row."""
        out = result_array(A.shape[0], A, x)
        for i in range(A.shape[0]):
            out[i] = row_dot(A, i, x)
        return out

    rng = np.random.default_rng(4)
    A, x = rng.normal(size=(3, 5)), rng.normal(size=5)
    np.testing.assert_allclose(rows(A, x), A @ x, rtol=1e-14)
    if numba is not None:       # compiled, summed in j's order
        in_order = []
        for row in A:
            total = 0.0
            for a, b in zip(row, x):
                total += a * b
            in_order.append(total)
        assert rows(A, x).tolist() == in_order
    ad = np.array([AutoDiffXd(v, [1.0]) for v in x], dtype=object)
    got = rows(A, ad)
    assert [g.value() for g in got] == pytest.approx(A @ x, rel=1e-14)
    np.testing.assert_allclose([g.derivatives()[0] for g in got], A.sum(axis=1), rtol=1e-14)
