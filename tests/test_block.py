"""The block contract: a block declared once becomes a LeafSystem with the declared ports,
state, update and feedthrough, for float, AutoDiffXd and symbolic scalars."""

import dataclasses

import numpy as np
import pytest
from pydrake.symbolic import Evaluate, Expression, Variable

from exo_drake.block import (
    STATE,
    TIME,
    Block,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.kernels import kernel


@dataclasses.dataclass(frozen=True)
class LagParams:
    a: float = 0.9
    b: float = 0.25
    period_s: float = 0.01


@kernel
def lag_update(u, x, a):
    """x_next = a x + (1 - a) u."""
    return a * x + (1.0 - a) * u


@kernel
def lead_output(u, x, b):
    """x + b (u - x): reads the input, so the output has direct feedthrough."""
    return x + b * (u - x)


@block_system("Lag_")
def Lag_(params: LagParams = LagParams()) -> Block:
    return Block(inputs=(InputPort("u", 2),),
                 state=DiscreteState(np.array([1.0, -2.0]), params.period_s,
                                     KernelCall(lag_update, ("u", STATE), (params.a,)),
                                     offset_s=0.005),
                 outputs=(OutputPort("y", 2, slice_of=(STATE, 0, 2)),
                          OutputPort("lead", 2, call=KernelCall(lead_output, ("u", STATE),
                                                                (params.b,)))))


Lag = Lag_[None]


@kernel
def clock_update(t, x, period):
    """[samples so far + 1, the time of this sample]."""
    return np.array([x[0] + 1.0, t[0]]) + 0.0 * period


@kernel
def time_since_sample(t, x):
    """The time since the last sample (s)."""
    return t - x[1:2]


@block_system("Clock_")
def Clock_(params: LagParams = LagParams()) -> Block:
    return Block(inputs=(),
                 state=DiscreteState(np.zeros(2), params.period_s,
                                     KernelCall(clock_update, (TIME, STATE), (params.period_s,))),
                 outputs=(OutputPort("since", 1, call=KernelCall(time_since_sample,
                                                                 (TIME, STATE))),))


def test_a_block_reads_the_time():
    clock = Clock_[None]()
    context = clock.CreateDefaultContext()
    context.SetTime(0.03)
    x = clock.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_array_equal(x, [1.0, 0.03])
    context.SetDiscreteState(x)
    context.SetTime(0.035)
    np.testing.assert_allclose(clock.GetOutputPort("since").Eval(context), [0.005], rtol=1e-12)


def test_declared_ports_state_and_update():
    lag = Lag()
    context = lag.CreateDefaultContext()
    np.testing.assert_array_equal(context.get_discrete_state_vector().CopyToVector(), [1, -2])
    lag.GetInputPort("u").FixValue(context, [3.0, 4.0])
    x = lag.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_allclose(x, [0.9 * 1 + 0.1 * 3, 0.9 * -2 + 0.1 * 4], rtol=1e-15)
    np.testing.assert_array_equal(lag.GetOutputPort("y").Eval(context), [1, -2])
    np.testing.assert_allclose(lag.GetOutputPort("lead").Eval(context), [1.5, -0.5])
    timing = lag.GetUniquePeriodicDiscreteUpdateAttribute()
    assert (timing.period_sec(), timing.offset_sec()) == (0.01, 0.005)
    assert not lag.HasDirectFeedthrough(0, 0) and lag.HasDirectFeedthrough(0, 1)
    assert lag.params == LagParams() and lag.block.state.update.kernel is lag_update


def test_converts_to_autodiff_and_symbolic(scalar_conversion):
    _, grads = scalar_conversion(Lag(LagParams(b=0.4)), [np.array([0.5, 0.7])])
    np.testing.assert_allclose(grads[1], 0.4 * np.eye(2))
    sym = Lag().ToSymbolic()
    context = sym.CreateDefaultContext()
    u = [Variable("u0"), Variable("u1")]
    sym.GetInputPort("u").FixValue(context, [Expression(v) for v in u])
    x = sym.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    assert Evaluate(x, {u[0]: 3.0, u[1]: 4.0}).reshape(-1) == pytest.approx([1.2, -1.4])


def test_declaration_errors_are_named():
    with pytest.raises(ValueError, match="lag_update reads .*'v'"):
        Block(inputs=(InputPort("u", 2),), outputs=(),
              state=DiscreteState(np.zeros(2), 0.01, KernelCall(lag_update, ("v", STATE))))
    with pytest.raises(ValueError, match="exactly one of call and slice_of"):
        OutputPort("y", 2)
    with pytest.raises(ValueError, match="does not hold 2"):
        OutputPort("y", 2, slice_of=(STATE, 0, 3))


@block_system("Scaled_")
def Scaled_(params: LagParams = LagParams(), n: int = 2) -> Block:
    return Block(inputs=(InputPort("u", n),),
                 outputs=(OutputPort("y", n, call=KernelCall(lead_output, ("u", "u"),
                                                             (params.b,))),))


def test_a_block_of_several_arguments_keeps_them_through_conversion():
    scaled = Scaled_[None](LagParams(b=0.5), n=3)
    assert scaled.arguments == {"params": LagParams(b=0.5), "n": 3}
    assert scaled.params == LagParams(b=0.5)
    converted = scaled.ToAutoDiffXd()
    assert converted.arguments == scaled.arguments and converted.get_input_port(0).size() == 3
    with pytest.raises(TypeError, match=r"Scaled\(params.*unexpected keyword argument 'm'"):
        Scaled_[None](m=3)
