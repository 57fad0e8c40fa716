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

A continuous ``LinearSystem`` (x' = A x + B u, y = C x + D u) becomes a contract block
(``linear_system_block``) whose derivative and output are the kernels ``linear_derivative``
and ``linear_output`` (``linear_state_output`` when D = 0, as Drake then declares no
feedthrough; ``scalar.matvec``) on its matrices, so the compiler integrates it as it
integrates any block with a ``ContinuousState``.

Sources (``Sine``, ``ConstantVectorSource``, trajectories) are not fused: they stay Drake
systems and the compiled system reads them as inputs, so their formulas are not written again
(pydrake does not expose a ``Sine``'s parameters).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import PortDataType

from exo_drake.block import (
    STATE,
    Block,
    ClosedForm,
    ContinuousState,
    InputPort,
    KernelCall,
    OutputPort,
)
from exo_drake.kernels import kernel
from exo_drake.scalar import matvec
from pydrake.systems.primitives import (
    Adder,
    Demultiplexer,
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


@kernel
def linear_derivative(u, x, A, B):
    """x' = A x + B u of a continuous ``LinearSystem``."""
    return matvec(A, x) + matvec(B, u)


@kernel
def linear_output(u, x, C, D):
    """y = C x + D u of a ``LinearSystem``."""
    return matvec(C, x) + matvec(D, u)


@kernel
def linear_state_output(x, C):
    """y = C x of a ``LinearSystem`` without feedthrough (D = 0: y reads no input)."""
    return matvec(C, x)


def linear_system_block(system) -> ClosedForm | None:
    """A continuous ``LinearSystem`` with state as a contract block (module docstring), or
    None for any other system."""
    if not (isinstance(system, LinearSystem) and system.num_continuous_states()
            and system.time_period() == 0.0):
        return None
    A, B, C, D = (np.array(m, dtype=float) for m in (system.A(), system.B(), system.C(),
                                                     system.D()))
    initial = system.CreateDefaultContext().get_continuous_state_vector().CopyToVector()
    output = (KernelCall(linear_output, ("u", STATE), (C, D)) if np.any(D)
              else KernelCall(linear_state_output, (STATE,), (C,)))
    block = Block(inputs=(InputPort("u", B.shape[1]),),
                  state=ContinuousState(initial, KernelCall(linear_derivative, ("u", STATE),
                                                            (A, B))),
                  outputs=(OutputPort("y", C.shape[0], call=output),))
    return ClosedForm(block, (0,), {0: 0})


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
