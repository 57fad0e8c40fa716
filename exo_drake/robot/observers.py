"""High-gain observer, Li et al. 2017 eqs (41)-(42), as a Drake ``LinearSystem``.

  eps pi1' = pi2,   eps pi2' = -lambda pi2 - pi1 + x1,   x2_hat = pi2 / eps        (per joint)

From x1 to pi1 the transfer is 1 / (eps^2 s^2 + lambda eps s + 1), so pi2/eps = eps s pi1 / eps
tends to x1' with an error O(eps) after a transient of a few eps/lambda (eq (43)). Section V:
eps = 0.015, lambda = 2.25 (poles at -40.6 and -109.4 rad/s), pi(0) = 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem

from exo_drake.params import check_positive


@dataclasses.dataclass(frozen=True)
class HighGainObserverParams:
    """Section V's observer design parameters."""

    epsilon: float = 0.015
    lambda_bar: list[float] = dataclasses.field(default_factory=lambda: [2.25, 2.25])

    def __post_init__(self):
        check_positive("epsilon", self.epsilon)
        if not len(self.lambda_bar):
            raise ValueError("lambda_bar must have one entry per joint, got none")
        check_positive("lambda_bar", self.lambda_bar)


def observer_matrices(params: HighGainObserverParams):
    """(A, B, C, D) with state [pi1; pi2], input x1, output x2_hat = pi2 / eps."""
    n = len(params.lambda_bar)
    e = params.epsilon
    eye, zero = np.eye(n), np.zeros((n, n))
    A = np.block([[zero, eye / e], [-eye / e, -np.diag(params.lambda_bar) / e]])
    B = np.vstack([zero, eye / e])
    C = np.hstack([zero, eye / e])
    return A, B, C, np.zeros((n, n))


def HighGainObserver(params: HighGainObserverParams = HighGainObserverParams()):
    """Diagram: input ``joint_angle`` (n, rad) -> output ``velocity_estimate`` (n, rad/s)."""
    builder = DiagramBuilder()
    sys = builder.AddNamedSystem("high_gain_observer_dynamics",
                                 LinearSystem(*observer_matrices(params)))
    builder.ExportInput(sys.get_input_port(), "joint_angle")
    builder.ExportOutput(sys.get_output_port(), "velocity_estimate")
    diagram = builder.Build()
    diagram.set_name("high_gain_observer")
    return diagram
