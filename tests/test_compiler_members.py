"""The compiler's members beyond one period of contract blocks: blocks reading ``TIME``, Drake's
``DiscreteTimeDelay`` and discrete ``LinearSystem``, stateless systems that feed only loggers,
and members at several periods in one group (the upper-limb loop's 1 ms and 1/1024 s), each
compiled against the modular diagram. ``python tests/test_compiler_members.py [seconds]
[rounds]`` prints the real-time factors of the modular and compiled two-rate loop (not a
test)."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.framework import DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import (
    Adder,
    DiscreteTimeDelay,
    LinearSystem,
    LogVectorOutput,
    Sine,
)
from pydrake.systems.scalar_conversion import TemplateSystem
from test_block import Lag
from test_compiler import DiscretePD, PDParams, _dispositions, _finder, _run

from exo_drake.block import STATE, TIME, Block, DiscreteState, InputPort, KernelCall, OutputPort
from exo_drake.block import block_system
from exo_drake.compiler import compile_diagram
from exo_drake.compiler.primitives import (
    discrete_delay_block,
    linear_derivative,
    linear_output,
    linear_system_block,
    sparse,
)
from exo_drake.compiler.system import next_sample
from exo_drake.kernels import kernel
from exo_drake.simulation import simulate

FS = 1024.0
"""The sEMG chain's sampling rate (Hz)."""


@kernel
def stamp_update(u, t, x, gain):
    """x_next = u + gain t (the input plus a ramp in the sample's time)."""
    return u + gain * t[0] + 0.0 * x


@kernel
def stamp_age(t, x, gain):
    """t - x / gain: reads the time and the state."""
    return t[0] - x / gain


@block_system("Stamp_")
def Stamp_(period_s: float = 1e-3, gain: float = 2.0) -> Block:
    """A discrete block reading TIME in its update and in an output."""
    return Block(inputs=(InputPort("u", 2),),
                 state=DiscreteState(np.zeros(2), period_s,
                                     KernelCall(stamp_update, ("u", TIME, STATE), (gain,))),
                 outputs=(OutputPort("y", 2, slice_of=(STATE, 0, 2)),
                          OutputPort("age", 2, call=KernelCall(stamp_age, (TIME, STATE),
                                                               (gain,)))))


@kernel
def weighted_and_more(x, w):
    """[w x, x + 1]: longer than the outputs that call it declare (Drake trims it)."""
    return np.concatenate((w * x, x + 1.0))


@kernel
def halve_and_add(u, x):
    """x_next = x / 2 + u."""
    return 0.5 * x + u


@block_system("Weighed_")
def Weighed_(period_s: float = 1e-3) -> Block:
    """Two outputs calling one kernel with array constants, each trimmed to its size."""
    return Block(inputs=(InputPort("u", 2),),
                 state=DiscreteState(np.array([0.2, -0.1]), period_s,
                                     KernelCall(halve_and_add, ("u", STATE))),
                 outputs=(OutputPort("a", 2, call=KernelCall(weighted_and_more, (STATE,),
                                                             (np.array([1.0, 2.0]),))),
                          OutputPort("b", 2, call=KernelCall(weighted_and_more, (STATE,),
                                                             (np.array([-3.0, 0.5]),)))))


@TemplateSystem.define("Slope_")
def Slope_(T):
    """d/dy of y sin(y), entry by entry, through AutoDiff: a truth observer's kind of system
    (stateless, Python, not a kernel)."""

    class Impl(LeafSystem_[T]):
        def _construct(self, converter=None):
            LeafSystem_[T].__init__(self, converter)
            y = self.DeclareVectorInputPort("y", 2)
            self.DeclareVectorOutputPort("slope", 2, self._calc,
                                         prerequisites_of_calc={y.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, converter=converter)

        def _calc(self, context, output):
            y = InitializeAutoDiff(np.asarray(self.get_input_port().Eval(context), float))
            output.SetFromVector(np.diag(ExtractGradient(y * np.sin(y))))
    return Impl


def _lag(builder, name="lag"):
    return builder.AddNamedSystem(name, LinearSystem(-3.0 * np.eye(2), np.eye(2), np.eye(2),
                                                     np.zeros((2, 2))))


def _compare(diagram, compiled, names, duration_s, atol):
    _, modular = _run(diagram, _finder(diagram), names, duration_s)
    _, fast = _run(compiled.diagram, compiled.system, names, duration_s)
    for name in names:
        assert modular[name].shape == fast[name].shape
        np.testing.assert_allclose(fast[name], modular[name], rtol=0, atol=atol, err_msg=name)
    return modular


def _logs_from(diagram, compiled, member, state, logger: str, duration_s: float) -> list:
    """The data of ``logger`` in the modular and the compiled run from ``state`` of the
    ``member`` system, set in the original's context and through the group by its name."""
    logs = []
    for d, find in ((diagram, _finder(diagram)), (compiled.diagram, compiled.system)):
        context = d.CreateDefaultContext()
        if d is diagram:
            own = member.GetMyMutableContextFromRoot(context)
            if member.num_continuous_states():
                own.SetContinuousState(state)
            else:
                own.SetDiscreteState(state)
        else:
            compiled.group.set_member_state(compiled.group.GetMyMutableContextFromRoot(context),
                                            member.get_name(), state)
        result = simulate(d, duration_s, context=context)
        assert result.ok, result.message
        logs.append(find(logger).FindLog(result.context).data())
    return logs


def test_time_reads_in_the_update_and_the_outputs():
    """A block reading TIME in its update and an output: fused in phase 1 (the output computed
    when read, with the time) and in a whole loop (the update at each event's time)."""
    builder = DiagramBuilder()
    stamp = builder.AddNamedSystem("stamp", Stamp_[None]())
    wave = builder.AddNamedSystem("wave", Sine([1.0, 0.5], [3.0, 7.0], [0.3, 0.0], 2))
    builder.Connect(wave.get_output_port(0), stamp.get_input_port())
    LogVectorOutput(stamp.GetOutputPort("age"), builder, 2.5e-3).set_name("log_age")
    LogVectorOutput(stamp.GetOutputPort("y"), builder, 2.5e-3).set_name("log_y")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert _dispositions(compiled)["stamp"] == "fused"
    modular = _compare(diagram, compiled, ["log_age", "log_y"], 0.3, 1e-12)
    assert np.ptp(modular["log_age"]) > 0.1

    builder = DiagramBuilder()                        # the whole loop: lag -> stamp -> lag
    stamp = builder.AddNamedSystem("stamp", Stamp_[None](gain=-0.5))
    lag = _lag(builder)
    builder.Connect(lag.get_output_port(), stamp.get_input_port())
    builder.Connect(stamp.GetOutputPort("y"), lag.get_input_port())
    LogVectorOutput(lag.get_output_port(), builder, 1e-3).set_name("log_lag")
    LogVectorOutput(stamp.GetOutputPort("age"), builder, 1e-3).set_name("log_age")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert compiled.report.integrates      # an output of the time too is served from C++
    assert "stamp.age" in [o.name for o in compiled.group.program.state_outputs]
    assert not compiled.group.program.read_outputs
    modular = _compare(diagram, compiled, ["log_lag", "log_age"], 0.3, 1e-12)
    assert np.ptp(modular["log_lag"]) > 0.01


def test_outputs_of_one_kernel_with_array_constants_trimmed_as_drake_does():
    """Two outputs of one block calling the same kernel with array constants, which returns
    more than they declare: each its own call, trimmed to its size as the block's Drake system
    does, in phase 1 (a sine outside) and in a whole loop (a lag)."""
    builder = DiagramBuilder()
    weighed = builder.AddNamedSystem("weighed", Weighed_[None]())
    wave = builder.AddNamedSystem("wave", Sine([1.0, 0.5], [3.0, 7.0], [0.3, 0.0], 2))
    builder.Connect(wave.get_output_port(0), weighed.get_input_port())
    for name in ("a", "b"):
        LogVectorOutput(weighed.GetOutputPort(name), builder, 1e-3).set_name(f"log_{name}")
    diagram = builder.Build()
    modular = _compare(diagram, compile_diagram(diagram), ["log_a", "log_b"], 0.1, 1e-12)
    assert modular["log_a"].shape == (2, 101)
    assert not np.allclose(modular["log_a"], modular["log_b"])

    builder = DiagramBuilder()
    weighed = builder.AddNamedSystem("weighed", Weighed_[None]())
    lag = _lag(builder)
    builder.Connect(lag.get_output_port(), weighed.get_input_port())
    builder.Connect(weighed.GetOutputPort("b"), lag.get_input_port())
    for name, port in (("log_a", weighed.GetOutputPort("a")),
                       ("log_lag", lag.get_output_port())):
        LogVectorOutput(port, builder, 1e-3).set_name(name)
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert compiled.report.integrates
    modular = _compare(diagram, compiled, ["log_a", "log_lag"], 0.1, 1e-12)
    assert np.ptp(modular["log_lag"]) > 1e-4


def test_discrete_time_delay_is_drakes():
    """Drake's DiscreteTimeDelay as a member: its parameters read from the system, Drake's
    buffer layout (oldest first), the delayed output equal to Drake's; an initial buffer set
    through the group by the delay's name gives the run Drake gives from it."""
    delay = DiscreteTimeDelay(1e-3, 3, 2)
    form = discrete_delay_block(delay)
    assert form.block.state.period_s == 1e-3 and len(form.block.state.initial) == 8
    context = delay.CreateDefaultContext()
    buffer, u = np.arange(8.0), np.array([-1.0, -2.0])
    context.SetDiscreteState(buffer)
    delay.get_input_port().FixValue(context, u)
    update = form.block.state.update
    np.testing.assert_array_equal(update.kernel(u, buffer, *update.constants),
                                  delay.EvalUniquePeriodicDiscreteUpdate(context).value())
    builder = DiagramBuilder()
    wave = builder.AddNamedSystem("wave", Sine([1.0, 0.5], [30.0, 70.0], [0.3, 0.0], 2))
    delay = builder.AddNamedSystem("neural_delay", DiscreteTimeDelay(1e-3, 3, 2))
    builder.Connect(wave.get_output_port(0), delay.get_input_port())
    LogVectorOutput(delay.get_output_port(), builder, 1e-3).set_name("log_delayed")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert _dispositions(compiled)["neural_delay"] == "fused"
    assert compiled.system("neural_delay") is compiled.group
    logs = _logs_from(diagram, compiled, delay, buffer, "log_delayed", 0.1)
    np.testing.assert_array_equal(logs[1], logs[0])
    np.testing.assert_array_equal(logs[0][:, :4], [[0, 2, 4, 6], [1, 3, 5, 7]])


def test_sparse_products_are_the_dense_loops_floats():
    """A LinearSystem's matrices are held as their nonzeros (``sparse``): A x + B u and
    C x + D u equal the dense loops (every term, in column order, as compiled ``matvec``) bit
    for bit, for a block-diagonal A with an empty row and a zero D."""
    def dense(M, v):
        out = np.zeros(M.shape[0])
        for i in range(M.shape[0]):
            for j in range(M.shape[1]):
                out[i] += M[i, j] * v[j]
        return out

    rng = np.random.default_rng(3)
    A = np.kron(np.eye(3), rng.normal(size=(4, 4)))
    A[5] = 0.0
    B, C, D = rng.normal(size=(12, 2)), rng.normal(size=(3, 12)), np.zeros((3, 2))
    x, u = rng.normal(size=12), rng.normal(size=2)
    starts, cols, values = sparse(A)
    assert values.size == np.count_nonzero(A) == 44 and starts[-1] == 44
    assert np.array_equal(linear_derivative(u, x, sparse(A), sparse(B)),
                          dense(A, x) + dense(B, u))
    assert np.array_equal(linear_output(u, x, sparse(C), sparse(D)), dense(C, x) + dense(D, u))


def test_discrete_linear_system_is_drakes():
    """A discrete LinearSystem (x[n+1] = A x + B u at 1/1024 s, as the sEMG filters) as a
    member, with feedthrough (D != 0)."""
    A = np.array([[0.9, 0.05], [-0.1, 0.8]])
    B = np.array([[0.1, 0.0], [0.02, 0.2]])
    C, D = np.array([[1.0, 0.5], [0.0, 1.0]]), np.array([[0.0, 0.1], [0.3, 0.0]])
    fir = LinearSystem(A, B, C, D, 1.0 / FS)
    form = linear_system_block(fir)
    assert form.block.state.period_s == 1.0 / FS
    builder = DiagramBuilder()
    wave = builder.AddNamedSystem("wave", Sine([1.0, 0.5], [30.0, 70.0], [0.3, 0.0], 2))
    fir = builder.AddNamedSystem("filter", LinearSystem(A, B, C, D, 1.0 / FS))
    builder.Connect(wave.get_output_port(0), fir.get_input_port())
    LogVectorOutput(fir.get_output_port(), builder, 1.0 / FS).set_name("log_filtered")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    assert _dispositions(compiled)["filter"] == "fused"
    modular = _compare(diagram, compiled, ["log_filtered"], 0.2, 1e-14)
    assert np.ptp(modular["log_filtered"]) > 0.1


def two_rate_loop(exported_push: bool = False):
    """A continuous lag closed through a discrete filter at 1/1024 s (the sEMG chain's rate), a
    DiscreteTimeDelay and the user's PD at 1 ms; a stateless AutoDiff system of the lag's
    output feeds only a logger. ``exported_push``: the lag's input also adds a diagram input
    (so the group cannot integrate: phase 1)."""
    builder = DiagramBuilder()
    lag = _lag(builder)
    fir = builder.AddNamedSystem("filter", LinearSystem(0.8 * np.eye(2), 0.2 * np.eye(2),
                                                        np.eye(2), np.zeros((2, 2)), 1.0 / FS))
    delay = builder.AddNamedSystem("neural_delay", DiscreteTimeDelay(1e-3, 2, 2))
    pd = builder.AddNamedSystem("pd", DiscretePD(PDParams(kp=(40.0, 30.0), kd=(0.5, 0.4))))
    wave = builder.AddNamedSystem("wave", Sine([1.0, 0.5], [3.0, 7.0], [0.3, 0.0], 2))
    error = builder.AddNamedSystem("error", Adder(2, 2))
    builder.Connect(lag.get_output_port(), fir.get_input_port())
    builder.Connect(fir.get_output_port(), error.get_input_port(0))
    builder.Connect(wave.get_output_port(0), error.get_input_port(1))
    builder.Connect(error.get_output_port(), delay.get_input_port())
    builder.Connect(delay.get_output_port(), pd.GetInputPort("error"))
    builder.Connect(fir.get_output_port(), pd.GetInputPort("error_rate"))
    torque = pd.GetOutputPort("torque")
    if exported_push:
        push = builder.AddNamedSystem("push", Adder(2, 2))
        builder.Connect(torque, push.get_input_port(0))
        builder.ExportInput(push.get_input_port(1), "push")
        torque = push.get_output_port()
    builder.Connect(torque, lag.get_input_port())
    slope = builder.AddNamedSystem("slope", Slope_[None]())
    builder.Connect(lag.get_output_port(), slope.get_input_port())
    for name, port in (("lag", lag.get_output_port()), ("slope", slope.get_output_port()),
                       ("filter", fir.get_output_port())):
        LogVectorOutput(port, builder, 1e-2).set_name(f"log_{name}")
    return builder.Build(), ["log_lag", "log_slope", "log_filter"]


def test_two_rates_in_one_whole_loop():
    """Members at 1 ms and 1/1024 s in one group that integrates: the events are the union of
    both rates' sample times as Drake computes each, the updates due at one instant read the
    same state, Drake's RK3 steps between; the AutoDiff system feeding only a logger stays a
    Drake system and does not keep the plant out; the logs equal the modular ones."""
    diagram, names = two_rate_loop()
    compiled = compile_diagram(diagram, block_s=1e-2)
    assert compiled.report.integrates
    assert compiled.report.rates == ((1.0 / FS, 0.0), (1e-3, 0.0))
    slope, = [e for e in compiled.report.entries if e.system.endswith("::slope")]
    assert slope.disposition == "kept" and "feeds only loggers" in slope.reason
    dispositions = _dispositions(compiled)
    for name in ("lag", "filter", "neural_delay", "pd", "error", "wave"):
        assert dispositions[name] == "fused", name
    modular = _compare(diagram, compiled, names, 0.5, 1e-9)
    assert np.ptp(modular["log_lag"]) > 0.05
    # 0.125 s is a sample of both; 125 * 1e-3 is exactly 0.125 in floating point
    assert next_sample(1e-3, 0.0, 0.124) == next_sample(1.0 / FS, 0.0, 0.1249) == 0.125


def test_two_rates_in_phase_one():
    """The same loop with a diagram input pushing the lag: the lag stays with Drake, the
    discrete members at both rates are one group with an update event per rate."""
    diagram, names = two_rate_loop(exported_push=True)
    compiled = compile_diagram(diagram)
    assert not compiled.report.integrates
    assert compiled.report.rates == ((1.0 / FS, 0.0), (1e-3, 0.0))
    dispositions = _dispositions(compiled)
    assert dispositions["lag"] == "kept"
    for name in ("filter", "neural_delay", "pd"):
        assert dispositions[name] == "fused", name
    logs = []
    for d, find in ((diagram, _finder(diagram)), (compiled.diagram, compiled.system)):
        context = d.CreateDefaultContext()
        d.get_input_port().FixValue(context, [0.2, -0.1])
        result = simulate(d, 0.5, context=context)
        assert result.ok
        logs.append({n: find(n).FindLog(result.context).data() for n in names})
    for name in names:
        np.testing.assert_allclose(logs[1][name], logs[0][name], rtol=0, atol=1e-12,
                                   err_msg=name)


def test_a_rate_with_an_offset_in_a_whole_loop():
    """A block at 10 ms from 5 ms beside the PD at 1 ms, closing a continuous lag: their samples
    0.005 + 0.03 and 35 * 0.001 differ by an ulp, two events Drake takes an ulp apart (a
    step of 7e-18 s between), as the compiled step does."""
    builder = DiagramBuilder()
    cont = _lag(builder, "cont")
    lag = builder.AddNamedSystem("offset_lag", Lag())          # period 0.01 s, offset 0.005 s
    pd = builder.AddNamedSystem("pd", DiscretePD())
    builder.Connect(cont.get_output_port(), lag.get_input_port())
    builder.Connect(lag.GetOutputPort("y"), pd.GetInputPort("error"))
    builder.Connect(lag.GetOutputPort("lead"), pd.GetInputPort("error_rate"))
    builder.Connect(pd.GetOutputPort("torque"), cont.get_input_port())
    LogVectorOutput(cont.get_output_port(), builder, 1e-2).set_name("log_cont")
    diagram = builder.Build()
    compiled = compile_diagram(diagram, block_s=1e-2)
    assert compiled.report.integrates and compiled.report.rates == ((1e-3, 0.0), (1e-2, 5e-3))
    assert 0.005 + 3 * 0.01 != 35 * 0.001
    logs = _logs_from(diagram, compiled, cont, [0.4, -0.2], "log_cont", 0.5)
    np.testing.assert_allclose(logs[1], logs[0], rtol=0, atol=1e-12)
    assert np.ptp(logs[0]) > 0.1


def _speed(duration_s: float, rounds: int):
    """The real-time factors of the modular and compiled two-rate loops, alternated."""
    import os
    diagram, names = two_rate_loop()
    compiled = compile_diagram(diagram, block_s=1e-2)
    forms = (("modular", diagram, _finder(diagram)),
             ("compiled", compiled.diagram, compiled.system))
    for _, d, _ in forms:
        simulate(d, 0.05)                                     # warm: kernels loaded
    for _ in range(rounds):
        for label, d, find in forms:
            load = os.getloadavg()[0]
            result, _ = _run(d, find, names, duration_s)
            print(f"{label:>9}: {result.realtime_factor:6.2f} x real time over {duration_s} s "
                  f"(load average {load:.2f})")


if __name__ == "__main__":
    import sys
    _speed(float(sys.argv[1]) if len(sys.argv) > 1 else 3.0,
           int(sys.argv[2]) if len(sys.argv) > 2 else 3)
