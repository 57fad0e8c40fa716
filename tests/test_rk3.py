import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import BasicVector, LeafSystem

from exo_drake.rk3 import rk3_adjust, rk3_attempt, rk3_combine, rk3_stage
from exo_drake.simulation import DEFAULT_ACCURACY, DEFAULT_MAX_STEP_S, initial_step_target

W, ZETA, PERIOD = 300.0, 0.05, 1e-3


def derivative(y, u):
    """A lightly damped 48 Hz oscillator driven by a square wave that flips at every 1 ms event:
    fast enough that 1 ms steps after each flip miss the accuracy."""
    return np.array([y[1], -W * W * y[0] - 2 * ZETA * W * y[1] + u])


class SquareWaveOscillator(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(1, 1, 0)
        self._u = self.DeclareDiscreteState(BasicVector([40.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, self._flip)

    def _flip(self, context, discrete_state):
        discrete_state.set_value(self._u, -context.get_discrete_state(self._u).get_value())

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(derivative(
            context.get_continuous_state_vector().CopyToVector(),
            context.get_discrete_state(self._u).get_value()[0]))


def drive(duration_s):
    """The same run by hand with the kernels: (final y, steps, rejected steps)."""
    y, u, ideal = np.zeros(2), 40.0, initial_step_target()
    steps = rejected = 0
    for k in range(int(round(duration_s / PERIOD))):
        u = -u
        tc, target = k * PERIOD, (k + 1) * PERIOD
        while tc < target:
            h_max, attempt = target - tc, ideal
            while True:
                step, limited = rk3_attempt(h_max, attempt, DEFAULT_MAX_STEP_S)
                stages = np.empty((3, 2))
                for stage in range(3):
                    stages[stage] = derivative(rk3_stage(stage, tc, step, y, stages)[1], u)
                y_next, error = rk3_combine(y, step, stages)
                accepted, attempt = rk3_adjust(error, step, DEFAULT_ACCURACY,
                                               DEFAULT_MAX_STEP_S)
                if accepted:
                    ideal = ideal if limited else attempt
                    break
                rejected += 1
            y, steps = y_next, steps + 1
            tc = target if step == h_max or tc + step >= target else tc + step
    return y, steps, rejected


@pytest.mark.parametrize("duration_s", [0.003, 0.05])
def test_the_step_control_takes_drakes_steps(duration_s):
    """Against Drake's error-controlled RK3 as ``simulate`` configures it: the same number of
    steps and of rejected steps, and the same state."""
    system = SquareWaveOscillator()
    simulator = Simulator(system)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                         max_step_size=DEFAULT_MAX_STEP_S,
                                         accuracy=DEFAULT_ACCURACY, use_error_control=True),
                         simulator)
    simulator.AdvanceTo(duration_s)
    integrator = simulator.get_integrator()
    y, steps, rejected = drive(duration_s)
    assert rejected > 0, "the case must make the error control reject steps"
    assert (steps, rejected) == (integrator.get_num_steps_taken(),
                                 integrator.get_num_step_shrinkages_from_error_control())
    np.testing.assert_allclose(
        y, simulator.get_context().get_continuous_state_vector().CopyToVector(), rtol=0,
        atol=1e-14)


def test_the_step_size_rules_at_hand_computed_points():
    """Drake's CalcAdjustedStepSize (order 3, safety 0.9, hysteresis 1.2 upward, an accurate step
    kept, growth within [0.1, 5] and the largest step) and the attempt's stretch onto an event
    within 0.1 %."""
    acc, top = 1e-4, 0.01
    assert rk3_adjust(1e-4 / 8, 1e-3, acc, top) == (True, pytest.approx(1.8e-3))   # 0.9 x 2
    assert rk3_adjust(1e-4 / 1.5, 1e-3, acc, top) == (True, 1e-3)   # 1.03 x: within 1.2, kept
    assert rk3_adjust(0.9e-4, 1e-3, acc, top) == (True, 1e-3)       # smaller, but accurate
    assert rk3_adjust(8e-4, 1e-3, acc, top) == (False, pytest.approx(0.45e-3))  # 0.9 x 0.5
    assert rk3_adjust(1.2e-4, 1e-3, acc, top) == (False, pytest.approx(0.9e-3 / 1.2 ** (1 / 3)))
    assert rk3_adjust(1.0, 1e-3, acc, top) == (False, pytest.approx(1e-4))  # at least 0.1 x
    assert rk3_adjust(0.0, 1e-3, acc, top) == (True, 5e-3)
    assert rk3_adjust(0.0, 4e-3, acc, top) == (True, top)
    assert rk3_adjust(float("nan"), 1e-3, acc, top) == (False, pytest.approx(1e-4))
    assert rk3_attempt(1e-3, 5e-3, top) == (1e-3, True)        # cut short by the event
    assert rk3_attempt(1e-3, 0.9995e-3, top) == (1e-3, False)  # stretched onto it
    assert rk3_attempt(1e-3, 0.5e-3, top) == (0.5e-3, False)
    assert rk3_attempt(0.1, 0.05, top) == (top, False)


def test_combination_is_drakes_formula_and_keeps_nan():
    """``rk3_combine`` against the module docstring's formula on random stages, and an error
    norm that is NaN when any stage is (so ``rk3_adjust`` rejects the step, as with np.max)."""
    rng = np.random.default_rng(2)
    y, k, h = rng.normal(size=5), rng.normal(size=(3, 5)), 1e-3
    y1, error = rk3_combine(y, h, k)
    want = y + h / 6 * k[0] + (4 * h / 6) * k[1] + h / 6 * k[2]
    np.testing.assert_allclose(y1, want, rtol=1e-15, atol=1e-15)
    assert error == pytest.approx(np.max(np.abs(y + h * k[1] - want)), rel=1e-12)
    _, y_a = rk3_stage(1, 0.0, h, y, k)
    _, y_b = rk3_stage(2, 0.0, h, y, k)
    np.testing.assert_allclose(y_a, y + h / 2 * k[0], rtol=1e-15)
    np.testing.assert_allclose(y_b, y - h * k[0] + 2 * h * k[1], rtol=1e-15)
    for column in (0, 4):
        bad = k.copy()
        bad[1, column] = np.nan
        _, error = rk3_combine(y, h, bad)
        assert np.isnan(error)
        assert not rk3_adjust(error, h, DEFAULT_ACCURACY, DEFAULT_MAX_STEP_S)[0]
