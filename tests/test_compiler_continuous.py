"""The compiler's continuous members (phase 2): closed forms, the integration inside the
compiled step, its refusals, and sources inside it. The user-style loop and the user's PD block
are ``tests/test_compiler.py``'s."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    LinearSystem,
    LogVectorOutput,
    Sine,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial
from test_compiler import DiscretePD, _dispositions, _finder, _parsed_plant, _run, user_loop

from exo_drake.block import closed_form
from exo_drake.compiler import compile_diagram
from exo_drake.compiler.primitives import time_source
from exo_drake.robot.observers import HighGainObserverParams
from exo_drake.robot.plants import add_plant, upper_limb_params
from exo_drake.simulation import simulate


def test_registered_closed_form_is_the_plant():
    """The closed form registered for ``add_plant``'s arm gives the MultibodyPlant's
    derivatives, its actuation clamped to the effort limits as the plant clamps it; the same
    URDF through ``Parser``, or the plant under another gravity, is not matched."""
    builder = DiagramBuilder()
    plant, _ = add_plant(builder, upper_limb_params(), with_scene_graph=False)
    form = closed_form(plant)
    assert closed_form(_parsed_plant(DiagramBuilder())) is None
    moon, _ = add_plant(DiagramBuilder(), upper_limb_params(), with_scene_graph=False)
    moon.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -1.62])
    assert closed_form(moon) is None
    context = plant.CreateDefaultContext()
    derivative = form.block.state.derivative
    for x, tau in (([0.3, 0.5, 0.2, -0.1], [3.0, -2.0]), ([1.2, 0.4, -1.0, 2.0], [90.0, -70.0])):
        plant.SetPositionsAndVelocities(context, x)
        plant.get_actuation_input_port().FixValue(context, tau)
        np.testing.assert_allclose(derivative.kernel(np.array(tau), np.array(x),
                                                     *derivative.constants),
                                   plant.EvalTimeDerivatives(context).CopyToVector(),
                                   rtol=1e-11, atol=1e-11)


def test_error_control_shrinking_the_steps_is_followed():
    """A 40 times faster observer: Drake's error control rejects steps and takes several per
    millisecond; the compiled step follows it step for step (rejections, the ideal step carried
    from update to update) and logs what the modular diagram logs (over 30 ms: the loop with
    this observer amplifies round-off, so that two runs of the modular diagram, its kernels
    compiled and not, part by 1e-6 after 50 ms)."""
    diagram, names = user_loop(observer_params=HighGainObserverParams(epsilon=0.015 / 40))
    compiled = compile_diagram(diagram, block_s=0.01)
    assert compiled.report.integrates
    result, modular = _run(diagram, _finder(diagram), names, 0.03)
    fast_result, fast = _run(compiled.diagram, compiled.system, names, 0.03)
    for name in names:
        np.testing.assert_allclose(fast[name], modular[name], rtol=1e-9, atol=1e-9,
                                   err_msg=name)
    ideal = compiled.group.GetMyContextFromRoot(fast_result.context).get_discrete_state(
        1).GetAtIndex(1)
    assert ideal < 1e-3                          # smaller than a period: several steps each


def _lag_loop(log_period_s: float, trajectory: bool = False, pushed: bool = False):
    """The user's PD closing a loop around a continuous first-order lag (a LinearSystem),
    its error offset by a sine (or a trajectory); ``pushed``: the lag's input is the PD's
    torque plus the offset."""
    builder = DiagramBuilder()
    lag = builder.AddNamedSystem("lag", LinearSystem(-3.0 * np.eye(2), np.eye(2),
                                                     np.eye(2), np.zeros((2, 2))))
    pd = builder.AddNamedSystem("pd", DiscretePD())
    offset = builder.AddNamedSystem("offset", TrajectorySource(
        PiecewisePolynomial.FirstOrderHold([0.0, 0.2, 0.5], [[1.0, -1.0, 0.5], [0.0, 2.0, 1.0]]))
        if trajectory else Sine([1.0, 0.5], [3.0, 7.0], [0.3, 0.0], 2))
    error = builder.AddNamedSystem("error", Adder(2, 2))
    builder.Connect(lag.get_output_port(), error.get_input_port(0))
    builder.Connect(offset.get_output_port(0), error.get_input_port(1))
    builder.Connect(error.get_output_port(), pd.GetInputPort("error"))
    builder.Connect(lag.get_output_port(), pd.GetInputPort("error_rate"))
    if pushed:
        push = builder.AddNamedSystem("push", Adder(2, 2))
        builder.Connect(pd.GetOutputPort("torque"), push.get_input_port(0))
        builder.Connect(offset.get_output_port(0), push.get_input_port(1))
        builder.Connect(push.get_output_port(), lag.get_input_port())
    else:
        builder.Connect(pd.GetOutputPort("torque"), lag.get_input_port())
    LogVectorOutput(lag.get_output_port(), builder, log_period_s).set_name("log_y")
    return builder.Build()


def test_linear_system_integrated_and_reads_between_events_refused():
    """A continuous LinearSystem inside the group gives Drake's numbers at the group's
    events; a logger between them would read states the group does not hold: refused."""
    diagram = _lag_loop(2e-3)
    compiled = compile_diagram(diagram)
    assert compiled.report.integrates
    logs, y0 = [], [0.4, -0.2]
    for d, find in ((diagram, _finder(diagram)), (compiled.diagram, compiled.system)):
        context = d.CreateDefaultContext()
        if d is diagram:
            find("lag").GetMyMutableContextFromRoot(context).SetContinuousState(y0)
        else:
            compiled.group.set_member_state(
                compiled.group.GetMyMutableContextFromRoot(context), "lag", y0)
        result = simulate(d, 0.5, context=context)
        logs.append(find("log_y").FindLog(result.context).data())
    np.testing.assert_allclose(logs[1], logs[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(logs[0][:, 0], y0)
    off_events = compile_diagram(_lag_loop(1.5e-3))
    result = simulate(off_events.diagram, 0.01)
    assert result.status == "error" and "stopped for another system's event" in result.message
    assert "at t=0.001500000 s" in result.message and result.final_time_s == 0.0015


def test_time_sources_from_their_symbolic_form():
    """A Sine and a ConstantVectorSource as code from their symbolic form give Drake's
    values (to the last bits of the sine); a trajectory source has none."""
    sine = Sine([0.4, -1.5], [2.0, 30.0], [0.0, 0.5], 2)
    for system in (sine, ConstantVectorSource([1.0, -2.5, 3.0])):
        primitive = time_source(system)
        context = system.CreateDefaultContext()
        for t in (0.0, 0.37, 12.9):
            context.SetTime(t)
            for k, (_, template) in enumerate(primitive.outputs):
                code = template.format(t="t", **{f"c{j}": repr(c)
                                                 for j, c in enumerate(primitive.constants)})
                np.testing.assert_allclose(eval(code, {"np": np, "t": t}),
                                           system.get_output_port(k).Eval(context),
                                           rtol=1e-14, atol=1e-14)
    assert len(time_source(sine).outputs) == 3
    assert time_source(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], [[0.0, 1.0]]))) is None


def test_source_without_symbolic_form_read_at_every_period():
    """A trajectory source has no symbolic form: it stays, and a group advancing four periods
    per update has Drake evaluate it at each of them."""
    diagram = _lag_loop(4e-3, trajectory=True)
    compiled = compile_diagram(diagram, block_s=4e-3)
    assert compiled.report.integrates and _dispositions(compiled)["offset"] == "kept"
    _, modular = _run(diagram, _finder(diagram), ["log_y"], 0.5)
    _, fast = _run(compiled.diagram, compiled.system, ["log_y"], 0.5)
    np.testing.assert_allclose(fast["log_y"], modular["log_y"], rtol=0, atol=1e-12)
    assert modular["log_y"].shape == (2, 126)


def test_derivative_reading_a_kept_source_stays_with_drake():
    """A trajectory pushing the lag changes between the group's events: the lag stays a
    Drake system, named with why, and the PD compiles as in phase 1."""
    diagram = _lag_loop(4e-3, trajectory=True, pushed=True)
    compiled = compile_diagram(diagram, block_s=4e-3)
    assert not compiled.report.integrates
    lag, = [e for e in compiled.report.entries if e.system.endswith("lag")]
    assert lag.disposition == "kept" and "the derivatives read ['offset.y0']" in lag.reason
    _, modular = _run(diagram, _finder(diagram), ["log_y"], 0.3)
    _, fast = _run(compiled.diagram, compiled.system, ["log_y"], 0.3)
    np.testing.assert_allclose(fast["log_y"], modular["log_y"], rtol=0, atol=1e-12)
