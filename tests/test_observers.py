import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from exo_drake.robot.observers import HighGainObserver, HighGainObserverParams, observer_matrices


def test_matrices_eq42():
    A, B, C, D = observer_matrices(HighGainObserverParams(epsilon=0.1, lambda_bar=[2.0]))
    np.testing.assert_allclose(A, [[0, 10], [-10, -20]])
    np.testing.assert_allclose(B, [[0], [10]])
    np.testing.assert_allclose(C, [[0, 10]])
    poles = np.linalg.eigvals(observer_matrices(HighGainObserverParams())[0])
    np.testing.assert_allclose(sorted(poles.real)[:2], [-109.4, -109.4], atol=0.1)


@pytest.mark.parametrize("eps", [0.015, 0.005])
def test_reconstructs_velocity_within_order_eps(eps):
    builder = DiagramBuilder()
    src = builder.AddSystem(Sine([0.5, 0.3], [1.0, 2.0], [0.0, 0.0], 2))
    obs = builder.AddSystem(HighGainObserver(HighGainObserverParams(epsilon=eps)))
    builder.Connect(src.get_output_port(0), obs.get_input_port())
    log = LogVectorOutput(obs.get_output_port(), builder, 0.001)
    vel = LogVectorOutput(src.get_output_port(1), builder, 0.001)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(4.0)
    t = log.FindLog(sim.get_context()).sample_times()
    err = log.FindLog(sim.get_context()).data() - vel.FindLog(sim.get_context()).data()
    after = t > 0.5
    # Error of the filter at frequency w: |x2_hat - x1'| ~ lambda eps w |x1'| for small eps w.
    bound = 2.25 * eps * np.array([[0.5 * 1.0], [0.3 * 2.0 * 2.0]]) * 1.5
    assert np.all(np.abs(err[:, after]) <= bound)


def test_bad_parameters():
    with pytest.raises(ValueError, match="epsilon"):
        HighGainObserverParams(epsilon=0.0)
    with pytest.raises(ValueError, match="epsilon"):
        HighGainObserverParams(epsilon=float("inf"))
    with pytest.raises(ValueError, match="lambda_bar"):
        HighGainObserverParams(lambda_bar=[2.25, -1.0])


def test_scalar_conversion():
    obs = HighGainObserver()
    obs.ToAutoDiffXd()
    obs.ToSymbolic()
