"""The diagram compiler on a loop a user would wire: library blocks, Drake primitives, a block of
their own on the contract, the continuous arm. ``python tests/test_compiler.py [seconds]
[rounds]`` prints the real-time factors of the modular and compiled forms, alternated (not a
test)."""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    Gain,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    PassThrough,
    Saturation,
    Sine,
    ZeroOrderHold,
)

from exo_drake.compiler import NotCompilable, compile_diagram
from exo_drake.control.adaptive import AdaptiveNeuralController
from exo_drake.control.reference_model import ReferenceImpedanceModel, ReferenceModelParams
from exo_drake.robot.actuators import Deadzone
from exo_drake.robot.observers import HighGainObserver, HighGainObserverParams
from exo_drake.robot.plants import GRAVITY, add_plant, model_path, upper_limb_params
from exo_drake.simulation import simulate



def _user_module():
    """``examples/user_loop.py``, the user's own module, imported as ``--loop`` imports it: its
    discrete PD is the block of the user's own these tests compile."""
    import importlib
    from pathlib import Path

    from exo_drake.studies.loops import load_loop
    loop = load_loop(f"{Path(__file__).resolve().parent.parent / 'examples' / 'user_loop.py'}:LOOP")
    return importlib.import_module(loop.build.__module__)


_USER = _user_module()
PDParams, DiscretePD = _USER.PDParams, _USER.DiscretePD

LAMBDA = 5.0
"""The user's filtered-error gain (1/s): q_r' = q_d' - LAMBDA (q - q_d)."""


def _difference(builder, name, plus, minus, gain=1.0):
    """``gain`` (plus - minus) as a user wires it: a Gain of -1 and an Adder, then a Gain."""
    negate = builder.AddNamedSystem(f"{name}_negate", Gain(-1.0, 2))
    builder.Connect(minus, negate.get_input_port())
    total = builder.AddNamedSystem(name, Adder(2, 2))
    builder.Connect(plus, total.get_input_port(0))
    builder.Connect(negate.get_output_port(), total.get_input_port(1))
    if gain == 1.0:
        return total.get_output_port()
    scaled = builder.AddNamedSystem(f"{name}_scaled", Gain(gain, 2))
    builder.Connect(total.get_output_port(), scaled.get_input_port())
    return scaled.get_output_port()


def _parsed_plant(builder):
    """The arm's URDF through Drake's ``Parser``: the same plant, without its closed form."""
    plant = builder.AddSystem(MultibodyPlant(0.0))
    Parser(plant).AddModels(str(model_path(upper_limb_params())))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])
    plant.Finalize()
    return plant


def user_loop(with_zoh: bool = False, parsed_plant: bool = False,
              observer_params: HighGainObserverParams = HighGainObserverParams()):
    """The arm tracking a sine with the adaptive controller plus the user's PD, through the
    deadzone; the observer estimates the velocity. Returns (diagram, logger names)."""
    builder = DiagramBuilder()
    plant = (_parsed_plant(builder) if parsed_plant
             else add_plant(builder, upper_limb_params(), with_scene_graph=False)[0])
    state = builder.AddNamedSystem("state_split", Demultiplexer([2, 2]))
    builder.Connect(plant.get_state_output_port(), state.get_input_port())
    q = state.get_output_port(0)
    observer = builder.AddNamedSystem("observer", HighGainObserver(observer_params))
    builder.Connect(q, observer.get_input_port())
    v_hat = observer.get_output_port()
    desired = builder.AddNamedSystem("desired", Sine([0.4, 0.3], [2.0, 3.0], [0.0, 0.5], 2))
    qd, qd_dot, qd_ddot = (desired.get_output_port(k) for k in range(3))
    z1 = _difference(builder, "z1", q, qd)
    e_dot = _difference(builder, "e_dot", v_hat, qd_dot)
    qr_dot = builder.AddNamedSystem("qr_dot", Adder(2, 2))
    builder.Connect(qd_dot, qr_dot.get_input_port(0))
    lam_z1 = builder.AddNamedSystem("lambda_z1", Gain(-LAMBDA, 2))
    builder.Connect(z1, lam_z1.get_input_port())
    builder.Connect(lam_z1.get_output_port(), qr_dot.get_input_port(1))
    qr_ddot = builder.AddNamedSystem("qr_ddot", Adder(2, 2))
    builder.Connect(qd_ddot, qr_ddot.get_input_port(0))
    lam_e = builder.AddNamedSystem("lambda_e_dot", Gain(-LAMBDA, 2))
    builder.Connect(e_dot, lam_e.get_input_port())
    builder.Connect(lam_e.get_output_port(), qr_ddot.get_input_port(1))
    ctrl = builder.AddNamedSystem("controller", AdaptiveNeuralController())
    for name, port in (("joint_angle", q), ("velocity_estimate", v_hat),
                       ("qr_dot", qr_dot.get_output_port()), ("qr_ddot", qr_ddot.get_output_port()),
                       ("z1", z1)):
        builder.Connect(port, ctrl.GetInputPort(name))
    pd = builder.AddNamedSystem("user_pd", DiscretePD())
    builder.Connect(z1, pd.GetInputPort("error"))
    builder.Connect(e_dot, pd.GetInputPort("error_rate"))
    command = builder.AddNamedSystem("command", Adder(2, 2))
    builder.Connect(ctrl.GetOutputPort("torque_command"), command.get_input_port(0))
    torque = pd.GetOutputPort("torque")
    if with_zoh:   # a discrete Drake primitive the compiler does not fuse
        zoh = builder.AddNamedSystem("pd_hold", ZeroOrderHold(1e-3, 2))
        builder.Connect(torque, zoh.get_input_port())
        torque = zoh.get_output_port()
    builder.Connect(torque, command.get_input_port(1))
    deadzone = builder.AddNamedSystem("deadzone", Deadzone())
    builder.Connect(command.get_output_port(), deadzone.get_input_port())
    builder.Connect(deadzone.get_output_port(), plant.get_actuation_input_port())
    loggers = {"q": q, "applied_torque": deadzone.get_output_port(), "z1": z1,
               "weight_norms": ctrl.GetOutputPort("weight_norms")}
    for name, port in loggers.items():
        LogVectorOutput(port, builder, 0.01).set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name("user_loop")
    return diagram, [f"log_{name}" for name in loggers]


def _finder(diagram):
    """The system of ``diagram`` named ``name`` (the loggers are top-level systems)."""
    return lambda name: next(s for s in diagram.GetSystems() if s.get_name() == name)


def _run(diagram, find, names, duration_s):
    result = simulate(diagram, duration_s)
    assert result.ok, result.status
    return result, {n: find(n).FindLog(result.context).data() for n in names}


def _dispositions(compiled) -> dict:
    return {e.system.rsplit("::", 1)[-1]: e.disposition for e in compiled.report.entries}


def test_user_loop_compiles_whole_with_the_arm_inside():
    """The plant of ``add_plant`` (its registered closed form) and the observer's
    ``LinearSystem`` are integrated inside the compiled step, the sine evaluated there: no
    continuous state is left to Drake, only the loggers stay, and every log equals the modular
    one (the group advancing one logging period per update)."""
    diagram, names = user_loop()
    compiled = compile_diagram(diagram, block_s=0.01)
    dispositions = _dispositions(compiled)
    assert {n for n, d in dispositions.items() if d == "kept"} == set(names)
    assert compiled.report.integrates and not compiled.group.program.inputs
    assert compiled.diagram.CreateDefaultContext().num_continuous_states() == 0
    _, modular = _run(diagram, _finder(diagram), names, 3.0)
    _, fast = _run(compiled.diagram, compiled.system, names, 3.0)
    for name in names:
        assert modular[name].shape == fast[name].shape == (2, 301)
        np.testing.assert_allclose(fast[name], modular[name], rtol=1e-9, atol=1e-9,
                                   err_msg=name)
    assert np.ptp(modular["log_q"][0]) > 0.3            # the arm moved


def test_unregistered_plant_stays_and_the_discrete_chain_compiles():
    """The same arm parsed from its URDF has no registered closed form: it stays a Drake
    system (and so does the observer that reads it), named with why; the discrete chain
    compiles as in phase 1, the plant reading the deadzone's torque from state."""
    diagram, names = user_loop(parsed_plant=True)
    compiled = compile_diagram(diagram)
    assert not compiled.report.integrates
    plant, = [e for e in compiled.report.entries if e.type == "MultibodyPlant"]
    assert plant.disposition == "kept" and "no closed form is registered" in plant.reason
    dispositions = _dispositions(compiled)
    for name in ("controller", "user_pd", "deadzone", "command", "z1", "z1_negate", "e_dot",
                 "lambda_z1", "qr_dot", "qr_ddot", "lambda_e_dot"):
        assert dispositions[name] == "fused", name
    for name in ("state_split", "high_gain_observer_dynamics", "desired", "log_q"):
        assert dispositions[name] == "kept", name
    assert not compiled.report.not_compilable
    assert "deadzone.applied_torque" in [o.name for o in compiled.group.program.state_outputs]
    _, modular = _run(diagram, _finder(diagram), names, 1.0)
    _, fast = _run(compiled.diagram, compiled.system, names, 1.0)
    for name in names:
        np.testing.assert_allclose(fast[name], modular[name], rtol=1e-9, atol=1e-9,
                                   err_msg=name)


def test_not_compilable_is_named_and_strict_refuses():
    diagram, _ = user_loop(with_zoh=True)
    compiled = compile_diagram(diagram)
    (entry,) = compiled.report.not_compilable
    assert entry.system.endswith("pd_hold") and entry.type == "ZeroOrderHold"
    assert "not on the block contract" in entry.reason
    plant, = [e for e in compiled.report.entries if e.type == "MultibodyPlant"]
    assert plant.disposition == "kept" and "pd_hold stay outside the group" in plant.reason
    assert compiled.system("pd_hold") is not compiled.group       # kept as a Drake system
    _, modular = _run(diagram, _finder(diagram), ["log_q"], 0.3)
    _, fast = _run(compiled.diagram, compiled.system, ["log_q"], 0.3)
    np.testing.assert_allclose(fast["log_q"], modular["log_q"], rtol=0, atol=1e-9)
    with pytest.raises(NotCompilable, match="pd_hold.*ZeroOrderHold"):
        compile_diagram(diagram, strict=True)


def test_exported_ports_and_member_state():
    """A diagram input feeding two fused ports, a fused output exported; the compiled state
    set through the group recomputes the outputs served from it."""
    builder = DiagramBuilder()
    pd = builder.AddNamedSystem("pd", DiscretePD())
    twice = builder.AddNamedSystem("twice", Gain(2.0, 2))
    builder.Connect(pd.GetOutputPort("torque"), twice.get_input_port())
    builder.ExportInput(pd.GetInputPort("error"), "error")
    builder.ConnectInput("error", pd.GetInputPort("error_rate"))
    builder.ExportOutput(twice.get_output_port(), "command")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    e, p = np.array([0.1, -0.2]), PDParams()
    for d in (diagram, compiled.diagram):
        simulator = Simulator(d)
        d.GetInputPort("error").FixValue(simulator.get_mutable_context(), e)
        simulator.AdvanceTo(1.5e-3)                   # two samples, at 0 and 1 ms
        np.testing.assert_allclose(d.GetOutputPort("command").Eval(simulator.get_context()),
                                   2 * (-np.asarray(p.kp) * e - np.asarray(p.kd) * e),
                                   rtol=1e-15)
    context = compiled.diagram.CreateDefaultContext()
    compiled.diagram.GetInputPort("error").FixValue(context, e)
    group = compiled.group
    group.set_member_state(group.GetMyMutableContextFromRoot(context), "pd", [1.0, 2.0])
    np.testing.assert_array_equal(compiled.diagram.GetOutputPort("command").Eval(context), [2, 4])


def test_every_primitive_as_drake_computes_it():
    """Each supported primitive, fused behind the PD block, gives Drake's numbers."""
    builder = DiagramBuilder()
    pd = builder.AddNamedSystem("pd", DiscretePD())
    builder.ExportInput(pd.GetInputPort("error"), "error")
    builder.ConnectInput("error", pd.GetInputPort("error_rate"))
    torque = pd.GetOutputPort("torque")
    chain = [("mix", MatrixGain(np.array([[1.0, 2.0], [-3.0, 0.5], [0.25, 1.0]]))),
             ("clip", Saturation(np.full(3, -0.5), np.full(3, 0.5))),
             ("pass", PassThrough(3)), ("split", Demultiplexer([1, 2]))]
    port = torque
    for name, system in chain:
        builder.AddNamedSystem(name, system)
        builder.Connect(port, system.get_input_port(0))
        port = system.get_output_port(0)
    stack = builder.AddNamedSystem("stack", Multiplexer([1, 2, 2]))
    builder.Connect(port, stack.get_input_port(0))
    builder.Connect(chain[-1][1].get_output_port(1), stack.get_input_port(1))
    builder.Connect(torque, stack.get_input_port(2))
    total = builder.AddNamedSystem("total", Adder(2, 2))
    builder.Connect(torque, total.get_input_port(0))
    builder.ConnectInput("error", total.get_input_port(1))
    builder.ExportOutput(stack.get_output_port(0), "stack")
    builder.ExportOutput(total.get_output_port(0), "total")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    dispositions = {e.system.rsplit("::", 1)[-1]: e.disposition for e in compiled.report.entries}
    assert dispositions.pop("total") == "kept"    # reads the diagram's input, feeds its output
    assert set(dispositions.values()) == {"fused"}
    values = []
    for d in (diagram, compiled.diagram):
        simulator = Simulator(d)
        d.GetInputPort("error").FixValue(simulator.get_mutable_context(), [0.03, -0.07])
        simulator.AdvanceTo(1.5e-3)
        values.append([d.GetOutputPort(n).Eval(simulator.get_context()) for n in ("stack",
                                                                                  "total")])
    for drake, ours in zip(*values):
        np.testing.assert_allclose(ours, drake, rtol=1e-15, atol=0)
    assert np.ptp(values[0][0][:3]) > 0 and np.max(np.abs(values[0][0][:3])) == 0.5  # clipped


def test_blocks_at_several_periods_or_the_one_asked_for():
    """The group runs its members at each of their periods (one update event per rate); with
    ``period_s`` only the members at that period fuse, a block at another period is named and
    stays a Drake system; the results are the same."""
    builder = DiagramBuilder()
    wave = builder.AddNamedSystem("wave", Sine([1.0, 2.0], [300.0, 500.0], [0.0, 1.0], 2))
    for name, period in (("fast_a", 1e-3), ("fast_b", 1e-3), ("slow", 2e-3)):
        pd = builder.AddNamedSystem(name, DiscretePD(PDParams(period_s=period)))
        builder.Connect(wave.get_output_port(0), pd.GetInputPort("error"))
        builder.Connect(wave.get_output_port(1), pd.GetInputPort("error_rate"))
        builder.ExportOutput(pd.GetOutputPort("torque"), name)
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert not compiled.report.not_compilable
    assert compiled.report.rates == ((1e-3, 0.0), (2e-3, 0.0))
    assert compiled.report.period_s == 1e-3
    chosen = compile_diagram(diagram, period_s=2e-3)
    assert {e.system.rsplit("::", 1)[-1] for e in chosen.report.not_compilable} == {
        "fast_a", "fast_b"}
    assert "period 0.001 s" in chosen.report.not_compilable[0].reason
    outputs = []
    for d in (diagram, compiled.diagram, chosen.diagram):
        simulator = Simulator(d)
        simulator.AdvanceTo(5.5e-3)
        outputs.append(np.concatenate([d.GetOutputPort(n).Eval(simulator.get_context())
                                       for n in ("fast_a", "fast_b", "slow")]))
    np.testing.assert_array_equal(outputs[1], outputs[0])
    np.testing.assert_array_equal(outputs[2], outputs[0])
    assert not np.allclose(outputs[0][:2], outputs[0][4:])    # sampled at 5 and at 4 ms


def test_outputs_sliced_from_one_output():
    """The reference model's named outputs are slices of one kernel output, which its own
    update reads too: fused, they give the modular numbers."""
    builder = DiagramBuilder()
    ref = builder.AddNamedSystem("reference", ReferenceImpedanceModel(
        ReferenceModelParams(eta_form="interaction")))          # eta_l moves
    pd = builder.AddNamedSystem("pd", DiscretePD())
    builder.Connect(ref.GetOutputPort("z1"), pd.GetInputPort("error"))
    builder.Connect(ref.GetOutputPort("z2_estimate"), pd.GetInputPort("error_rate"))
    values = {"joint_angle": [0.2, -0.1], "velocity_estimate": [0.3, 0.5],
              "desired_state": [0.1, 0.0, 0.4, 0.2, -0.1, 0.05], "stiffness": [8.0, 12.0],
              "viscosity": [6.0, 9.0], "joint_torque": [1.5, -0.5]}
    for name in values:
        builder.ExportInput(ref.GetInputPort(name), name)
    builder.ExportOutput(pd.GetOutputPort("torque"), "torque")
    builder.ExportOutput(ref.GetOutputPort("qr_ddot"), "qr_ddot")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert {e.disposition for e in compiled.report.entries} == {"fused"}
    outputs = []
    for d in (diagram, compiled.diagram):
        simulator = Simulator(d)
        for name, value in values.items():
            d.GetInputPort(name).FixValue(simulator.get_mutable_context(), value)
        simulator.AdvanceTo(2.5e-3)
        if d is diagram:
            eta_l = ref.GetMyContextFromRoot(simulator.get_context()).get_discrete_state_vector(
                ).CopyToVector()
        outputs.append([d.GetOutputPort(n).Eval(simulator.get_context())
                        for n in ("torque", "qr_ddot")])
    for drake, ours in zip(*outputs):
        np.testing.assert_allclose(ours, drake, rtol=1e-15, atol=0)
    assert np.all(np.abs(eta_l) > 0)


@pytest.mark.filterwarnings("ignore:.*Assumption 3")     # the scenario's own deadzone range
def test_library_eq19_loop_compiles_to_the_same_logs():
    """The library's modular eq (19) loop (``build_upper_limb``): every system but the
    loggers fuses, the whole loop integrated in the step; every log is unchanged."""
    from exo_drake.experiments.upper_limb import build_upper_limb, eq19_scenario
    built = build_upper_limb(eq19_scenario(duration_s=0.3))
    compiled = compile_diagram(built.diagram)
    fused = {e.system.rsplit("::", 1)[-1] for e in compiled.report.with_disposition("fused")}
    assert {"reference_model", "controller", "deadzone"} <= fused
    assert not compiled.report.not_compilable and compiled.report.integrates
    modular, fast = simulate(built.diagram, 0.3), simulate(compiled.diagram, 0.3)
    for name, logger in built.loggers.items():
        copy = compiled.system(logger.GetSystemPathname())
        np.testing.assert_allclose(copy.FindLog(fast.context).data(),
                                   logger.FindLog(modular.context).data(), rtol=0, atol=1e-9,
                                   err_msg=name)


def _speed(duration_s: float, rounds: int):
    """The real-time factors of the modular and compiled user loops, alternated ``rounds``
    times, with the load average before each round."""
    diagram, names = user_loop()
    start = time.perf_counter()
    compiled = compile_diagram(diagram, block_s=0.01)          # the loggers' period
    print(f"compile: {time.perf_counter() - start:.2f} s (first time includes numba)")
    forms = (("modular", diagram, _finder(diagram)),
             ("compiled", compiled.diagram, compiled.system))
    for _, d, _ in forms:
        simulate(d, 0.05)                                     # warm: kernels loaded
    for _ in range(rounds):
        logs = []
        for label, d, find in forms:
            load = os.getloadavg()[0]
            result, log = _run(d, find, names, duration_s)
            logs.append(log["log_q"])
            print(f"{label:>9}: {result.realtime_factor:6.2f} x real time over {duration_s} s "
                  f"(load average {load:.2f})")
        print(f"max |q compiled - q modular| = {np.max(np.abs(logs[1] - logs[0])):.3g} rad")


if __name__ == "__main__":
    _speed(float(sys.argv[1]) if len(sys.argv) > 1 else 5.0,
           int(sys.argv[2]) if len(sys.argv) > 2 else 3)
