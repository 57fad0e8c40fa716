"""Injected faults: ``apply_semg_fault`` and the ``SignalFault`` block (sampled at 1 kHz)."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from exo_drake.compiler import compile_diagram
from exo_drake.faults import Fault, SignalFault, onset_sample

PERIOD = 1e-3


def _samples(fault, u, times):
    """The block's output just after each sample at ``times`` (the updates run first)."""
    block = SignalFault(2, fault, 0.01)
    context = block.CreateDefaultContext()
    block.get_input_port().FixValue(context, u)
    out = []
    for t in times:
        context.SetTime(t)
        context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context).get_vector()
                                 .CopyToVector())
        out.append(block.get_output_port().Eval(context).copy())
    return block, np.array(out)


def test_onset_is_the_first_sample_at_or_after_it():
    assert onset_sample(Fault("actuator_loss", onset_s=0.0025), PERIOD) == 3
    assert onset_sample(Fault("actuator_loss", onset_s=0.003), PERIOD) == 3   # 3.0000000000000004
    assert onset_sample(Fault("actuator_loss", onset_s=0.0), PERIOD) == 0


@pytest.mark.parametrize("kind", ["sensor_noise", "sensor_freeze", "actuator_loss"])
def test_each_kind_at_hand_computed_samples(kind):
    fault = Fault(kind, channel=1, onset_s=0.0025, magnitude=0.25, bias=0.01, seed=3)
    times = np.arange(6) * PERIOD
    block, y = _samples(fault, [1.0, 2.0], times)
    np.testing.assert_array_equal(y[:, 0], 1.0)            # other channels untouched
    np.testing.assert_array_equal(y[:3, 1], 2.0)           # before the onset sample 3
    noise = np.random.default_rng(3).standard_normal(12) * 0.25
    expected = {"sensor_noise": 2.0 + 0.01 + noise[3:6], "sensor_freeze": [2.0, 2.0, 2.0],
                "actuator_loss": [1.5, 1.5, 1.5]}[kind]
    np.testing.assert_allclose(y[3:, 1], expected, rtol=1e-15)


def test_a_frozen_sensor_keeps_the_onset_samples_reading():
    fault = Fault("sensor_freeze", channel=0, onset_s=0.002)
    block = SignalFault(1, fault, 0.01)
    context = block.CreateDefaultContext()
    readings = []
    for k in range(5):
        block.get_input_port().FixValue(context, [10.0 + k])
        context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context).get_vector()
                                 .CopyToVector())
        readings.append(block.get_output_port().Eval(context)[0])
    assert readings == [10.0, 11.0, 12.0, 12.0, 12.0]


def test_converts_to_autodiff_and_symbolic(scalar_conversion):
    fault = Fault("actuator_loss", channel=0, onset_s=0.0, magnitude=0.4)
    _, grads = scalar_conversion(SignalFault(2, fault, 0.01), [np.array([1.0, -2.0])])
    np.testing.assert_array_equal(grads[0], np.eye(2))    # no sample taken yet: inactive
    ad = SignalFault(2, fault, 0.01).ToAutoDiffXd()
    context = ad.CreateDefaultContext()
    context.SetDiscreteState([1.0, 0.0])                   # the onset sample taken
    ad.get_input_port().FixValue(context, InitializeAutoDiff(np.array([1.0, -2.0])).reshape(-1))
    np.testing.assert_allclose(ExtractGradient(ad.get_output_port().Eval(context)),
                               np.diag([0.6, 1.0]))


def test_bad_channel_is_named():
    with pytest.raises(ValueError, match="fault channel=2 but the signal has 2 entries"):
        SignalFault(2, Fault("sensor_noise", channel=2), 1.0)


def test_compiles_and_equals_the_modular_diagram():
    builder = DiagramBuilder()
    sine = builder.AddNamedSystem("sine", Sine([1.0, 2.0], [7.0, 3.0], [0.0, 0.5]))
    fault = builder.AddNamedSystem("fault", SignalFault(
        2, Fault("sensor_noise", channel=1, onset_s=0.0104, magnitude=0.1, seed=1), 0.05))
    builder.Connect(sine.get_output_port(0), fault.get_input_port())
    log = LogVectorOutput(fault.get_output_port(), builder, 1e-3)
    log.set_name("log")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert {e.system.rsplit("::", 1)[-1]: e.disposition
            for e in compiled.report.entries}["fault"] == "fused"
    logs = []
    for d, find in ((diagram, lambda n: log), (compiled.diagram, compiled.system)):
        simulator = Simulator(d)
        simulator.AdvanceTo(0.05)
        logs.append(find("log").FindLog(simulator.get_context()).data())
    np.testing.assert_allclose(logs[1], logs[0], rtol=0, atol=1e-12)
    assert np.ptp(logs[0][1, 12:] - 2 * np.sin(3 * np.arange(12, 51) * 1e-3 + 0.5)) > 0.05
