import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from exo_drake.human.gait import gait_trajectory
from exo_drake.piecewise import piecewise_arrays, piecewise_value

T = np.linspace(0.0, 1.0, 11)
TRAJECTORIES = {
    "cubic gait": gait_trajectory(cycles=2),
    "first-order hold": PiecewisePolynomial.FirstOrderHold(T, np.vstack([np.sin(T), T ** 2])),
    "zero-order hold": PiecewisePolynomial.ZeroOrderHold([0.0, 0.3, 2.0],
                                                         np.array([[0.0, 1.0, 1.0]])),
    "shape preserving": PiecewisePolynomial.CubicShapePreserving(
        [0.0, 0.5, 1.0], np.array([[0.3, 0.3, 0.3], [-0.4, -0.4, -0.4]]), True),
}


@pytest.mark.parametrize("name", TRAJECTORIES)
def test_the_value_and_derivatives_are_drakes(name):
    """At the breaks, between them and outside the span (held), against Drake's own
    evaluation of the trajectory and of its derivative trajectories."""
    trajectory = TRAJECTORIES[name]
    breaks, coefficients = piecewise_arrays(trajectory)
    np.testing.assert_array_equal(breaks, trajectory.get_segment_times())
    span = trajectory.end_time() - trajectory.start_time()
    times = np.concatenate([breaks, np.linspace(trajectory.start_time() - 0.1 * span,
                                                trajectory.end_time() + 0.1 * span, 301)])
    expected = np.vstack([trajectory.vector_values(times)] + [
        trajectory.derivative(d).vector_values(times) for d in (1, 2)])
    got = np.array([piecewise_value(breaks, coefficients, float(t), 2) for t in times]).T
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(
        expected).max()))


def test_a_matrix_trajectory_is_refused_by_name():
    with pytest.raises(ValueError, match="2 x 2: only column trajectories"):
        piecewise_arrays(PiecewisePolynomial(np.eye(2)))
