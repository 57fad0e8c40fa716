"""Drake's stateless primitives the compiler fuses, as the code that computes each output.

Each supported primitive becomes a ``Primitive``: per output, a template of Python (numba)
source in its inputs ``{u0}``, ``{u1}``, ... and constants ``{c0}``, ``{c1}``, ... with the
constants read from the system. These templates are the only place where the compiler writes a
primitive's equation (Drake's C++ is the other):

  Gain                 y = k * u          (k read by evaluating the gain at u = 1)
  MatrixGain, and a LinearSystem without state
                       y = D u            (``scalar.matvec``; Drake sums with Eigen, so the
                                           last bit may differ for more than one input)
  Adder                y = u0 + u1 + ...  (left to right, as Drake)
  Multiplexer          y = [u0, u1, ...]
  Demultiplexer        y_k = u[offset_k : offset_k + size_k]
  PassThrough (vector) y = u
  Saturation (constant limits)
                       y = min(max(u, low), high)  (limits read at u = -inf, +inf)

A ``LinearSystem`` with state becomes a contract block (``linear_system_block``): continuous
(x' = A x + B u, y = C x + D u), its derivative the kernel ``linear_derivative``, so the
compiler integrates it as it integrates any block with a ``ContinuousState``; discrete
(``time_period`` > 0: x[n+1] = A x + B u at its period, offset 0, as Drake declares it), the
same kernel as its update. Its output is ``linear_output`` (``linear_state_output`` when D =
0, as Drake then declares no feedthrough) on its matrices, each held as its nonzeros
(``sparse``).

Drake's ``DiscreteTimeDelay`` (vector form) becomes one too (``discrete_delay_block``), with
Drake's state layout (``discrete_time_delay.cc``): a buffer of (delay steps + 1) values of the
input, oldest first; each update drops the oldest and appends the input
(``delay_update``), and the output is the oldest (a slice of the state: read from state only).
Its parameters are read from the system: the period of its one periodic update, the input's
size, and the state's size (n (steps + 1)).

A source that reads only the time (``Sine``, ``ConstantVectorSource``, any that converts to
symbolic) is, for a group that integrates, its own symbolic form: Drake evaluates its outputs at
a symbolic time t (``ToSymbolic``) and ``time_source`` writes those expressions as code in
``{t}``, their numbers as constants, so no formula is written here. In a group that does not
integrate, and for sources without a symbolic form (trajectories), sources stay Drake systems
that the compiled system reads as inputs.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Variable
from pydrake.systems.framework import PortDataType

from exo_drake.block import (
    STATE,
    Block,
    ClosedForm,
    ContinuousState,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
)
from exo_drake.kernels import kernel
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
    DiscreteTimeDelay,
    Gain,
    LinearSystem,
    Multiplexer,
    PassThrough,
    Saturation,
)

SUPPORTED = ("Gain", "MatrixGain", "LinearSystem without state", "Adder", "Multiplexer",
             "Demultiplexer", "PassThrough", "Saturation with constant limits")
"""The stateless primitives ``describe`` knows, for messages."""


@dataclasses.dataclass(frozen=True)
class Primitive:
    """One stateless Drake primitive: ``outputs`` holds (size, source template) per output port
    (module docstring); ``constants`` the values named ``{c0}``, ``{c1}``, ..."""

    outputs: tuple
    constants: tuple = ()


def sparse(M) -> tuple:
    """A matrix as (row starts, column indices, values) of its nonzero entries, row by row
    (compressed rows): a filter bank's block-diagonal A (the sEMG chain's 44 x 44 holds 180
    nonzeros) costs its nonzeros, not its size. The products below sum a row's nonzeros in
    column order, as the dense loop of ``scalar.matvec`` does: the same floats, without the
    zeros' terms (which add nothing)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    rows, cols = np.nonzero(M)
    starts = np.searchsorted(rows, np.arange(M.shape[0] + 1)).astype(np.int64)
    return starts, cols.astype(np.int64), M[rows, cols]


@kernel
def sparse_row(M, i, x):
    """Row i of the ``sparse`` matrix M times x."""
    starts, cols, values = M
    total = 0.0
    for k in range(starts[i], starts[i + 1]):
        total += values[k] * x[cols[k]]
    return total


@kernel
def linear_derivative(u, x, A, B):
    """A x + B u of a ``LinearSystem`` (A, B ``sparse``): x' of a continuous one, x[n+1] of a
    discrete one."""
    out = np.empty(A[0].shape[0] - 1)
    for i in range(out.shape[0]):
        out[i] = sparse_row(A, i, x) + sparse_row(B, i, u)
    return out


@kernel
def linear_output(u, x, C, D):
    """y = C x + D u of a ``LinearSystem`` (C, D ``sparse``)."""
    return linear_derivative(u, x, C, D)


@kernel
def linear_state_output(x, C):
    """y = C x of a ``LinearSystem`` without feedthrough (D = 0: y reads no input; C
    ``sparse``)."""
    out = np.empty(C[0].shape[0] - 1)
    for i in range(out.shape[0]):
        out[i] = sparse_row(C, i, x)
    return out


def _timing(system) -> tuple:
    """(period, offset) of the one periodic discrete update of ``system``."""
    timing = system.GetUniquePeriodicDiscreteUpdateAttribute()
    return float(timing.period_sec()), float(timing.offset_sec())


def linear_system_block(system) -> ClosedForm | None:
    """A ``LinearSystem`` with state as a contract block, continuous or discrete (module
    docstring), or None for any other system."""
    if not (isinstance(system, LinearSystem) and system.num_states()):
        return None
    A, B, C, D = (np.array(m, dtype=float) for m in (system.A(), system.B(), system.C(),
                                                     system.D()))
    context = system.CreateDefaultContext()
    next_x = KernelCall(linear_derivative, ("u", STATE), (sparse(A), sparse(B)))
    if system.time_period() == 0.0:
        initial = context.get_continuous_state_vector().CopyToVector()
        state = ContinuousState(initial, next_x)
    else:
        initial = context.get_discrete_state_vector().CopyToVector()
        period, offset = _timing(system)
        state = DiscreteState(initial, period, next_x, offset)
    output = (KernelCall(linear_output, ("u", STATE), (sparse(C), sparse(D))) if np.any(D)
              else KernelCall(linear_state_output, (STATE,), (sparse(C),)))
    block = Block(inputs=(InputPort("u", B.shape[1]),), state=state,
                  outputs=(OutputPort("y", C.shape[0], call=output),))
    return ClosedForm(block, (0,), {0: 0})


@kernel
def delay_update(u, x):
    """Drake's ``DiscreteTimeDelay`` update: the buffer x (oldest value first) without its
    oldest value, then the input u."""
    return np.concatenate((x[u.shape[0]:], u))


def discrete_delay_block(system) -> ClosedForm | None:
    """A vector ``DiscreteTimeDelay`` as a contract block (module docstring), or None for any
    other system."""
    if not isinstance(system, DiscreteTimeDelay) \
            or system.get_input_port().get_data_type() != PortDataType.kVectorValued:
        return None
    n = system.get_input_port().size()
    initial = system.CreateDefaultContext().get_discrete_state_vector().CopyToVector()
    period, offset = _timing(system)
    block = Block(inputs=(InputPort("u", n),),
                  state=DiscreteState(initial, period, KernelCall(delay_update, ("u", STATE)),
                                      offset),
                  outputs=(OutputPort("delayed_u", n, slice_of=(STATE, 0, n)),))
    return ClosedForm(block, (0,), {0: 0})


_FUNCTIONS = {ExpressionKind.Sin: "np.sin", ExpressionKind.Cos: "np.cos",
              ExpressionKind.Tan: "np.tan", ExpressionKind.Exp: "np.exp",
              ExpressionKind.Log: "np.log", ExpressionKind.Sqrt: "np.sqrt",
              ExpressionKind.Abs: "np.abs"}


def _code(e, time: Variable, constants: list) -> str | None:
    """Python source of the symbolic expression ``e`` of ``time`` (``{t}``), its numbers
    appended to ``constants`` as ``{cN}``; None for what it does not know."""
    if not isinstance(e, Expression) or e.get_kind() == ExpressionKind.Constant:
        constants.append(float(e.Evaluate() if isinstance(e, Expression) else e))
        return "{c%d}" % (len(constants) - 1)
    kind, (_, args) = e.get_kind(), e.Unapply()
    if kind == ExpressionKind.Var:
        return "{t}" if args[0].EqualTo(time) else None
    parts = [_code(a, time, constants) for a in args]
    if None in parts:
        return None
    if kind in (ExpressionKind.Add, ExpressionKind.Mul):
        return "(" + (" + " if kind == ExpressionKind.Add else " * ").join(parts) + ")"
    if kind == ExpressionKind.Pow:
        return f"({parts[0]} ** {parts[1]})"
    if kind in _FUNCTIONS:
        return f"{_FUNCTIONS[kind]}({parts[0]})"
    return None


def time_source(system) -> Primitive | None:
    """A source that reads only the time as a ``Primitive`` of ``{t}`` (module docstring), or
    None (a source with inputs or state, or without a symbolic form this knows)."""
    if system.num_input_ports() or system.num_continuous_states() \
            or system.CreateDefaultContext().num_total_states():
        return None
    outputs, constants = [], []
    try:
        symbolic = system.ToSymbolic()
        context, time = symbolic.CreateDefaultContext(), Variable("t")
        context.SetTime(Expression(time))
        for k in range(symbolic.num_output_ports()):
            port = symbolic.get_output_port(k)
            if port.get_data_type() != PortDataType.kVectorValued:
                return None
            entries = [_code(e, time, constants) for e in port.Eval(context)]
            if None in entries:
                return None
            outputs.append((port.size(), f"np.array([{', '.join(entries)}])"))
    except RuntimeError:       # no symbolic form (a trajectory source refuses a symbolic time)
        return None
    return Primitive(tuple(outputs), tuple(constants))


def _probe(system, value: float) -> np.ndarray:
    """The output of the single-input ``system`` at the input filled with ``value``."""
    context = system.CreateDefaultContext()
    port = system.get_input_port(0)
    port.FixValue(context, np.full(port.size(), value))
    return system.get_output_port(0).Eval(context).copy()


def _inputs(count: int) -> list:
    return ["{u%d}" % i for i in range(count)]


def describe(system) -> Primitive | None:
    """The ``Primitive`` of ``system``, or None when it is not a supported one."""
    ports = [system.get_input_port(i) for i in range(system.num_input_ports())]
    if any(port.get_data_type() != PortDataType.kVectorValued for port in ports):
        return None
    size = system.get_output_port(0).size() if system.num_output_ports() else 0
    if isinstance(system, Gain):
        return Primitive(((size, "{c0} * {u0}"),), (_probe(system, 1.0),))
    if isinstance(system, LinearSystem) and system.num_states() == 0:
        return Primitive(((size, "matvec({c0}, {u0})"),), (np.array(system.D(), dtype=float),))
    if isinstance(system, Adder):
        return Primitive(((size, " + ".join(_inputs(system.num_input_ports()))),))
    if isinstance(system, Multiplexer):
        joined = ", ".join(_inputs(system.num_input_ports()))
        return Primitive(((size, f"np.concatenate(({joined},))"),))
    if isinstance(system, Demultiplexer):
        outputs, start = [], 0
        for k in range(system.num_output_ports()):
            n = system.get_output_port(k).size()
            outputs.append((n, f"{{u0}}[{start}:{start + n}]"))
            start += n
        return Primitive(tuple(outputs))
    if isinstance(system, PassThrough) and system.num_input_ports() == 1:
        return Primitive(((size, "{u0}"),))
    if isinstance(system, Saturation) and system.num_input_ports() == 1:
        return Primitive(((size, "np.minimum(np.maximum({u0}, {c0}), {c1})"),),
                         (_probe(system, -np.inf), _probe(system, np.inf)))
    return None
