"""The block contract: a kernel-backed block declares its ports, state and kernels once.

A block is a ``Block`` value built from its frozen params dataclass by one *declare* function:

  - ``inputs``: ``InputPort(name, size)``, vector-valued;
  - ``state`` (or None for a stateless block): ``DiscreteState(initial, period_s, offset_s,
    update)``, where ``update`` is a ``KernelCall`` that returns the whole next state vector;
  - ``outputs``: ``OutputPort(name, size, call=KernelCall(...))`` computed by a kernel, or
    ``OutputPort(name, size, state_slice=(start, stop))`` served from the discrete state.

A ``KernelCall(kernel, reads, constants)`` means ``kernel(*[value of r for r in reads],
*constants)``: each read names an input port of the block or ``STATE`` (the discrete state
vector, before the update); ``constants`` are the numbers from the params, fixed for the block's
life. An output whose reads are only ``STATE`` (or a state slice) is a *state output*: a pure
function of the discrete state, which a compiler may compute when the state changes.

``block_system(name)`` turns a declare function into a Drake ``LeafSystem`` template (through
``TemplateSystem.define``, so ``ToAutoDiffXd`` and ``ToSymbolic`` work: each kernel runs compiled
for float and as plain Python for Drake's other scalars, ``exo_drake.kernels``). Its outputs
declare as prerequisites exactly what their kernel reads, so Drake sees the true feedthrough.
The system keeps ``params`` and ``block`` (the declaration), which is all
``exo_drake.compiler`` needs to fuse it. A user's block is written the same way:

    @kernel
    def lag_update(u, x, a):                 # x_next = a x + (1 - a) u
        return a * x + (1.0 - a) * u

    @block_system("FirstOrderLag_")
    def FirstOrderLag_(params: LagParams = LagParams()) -> Block:
        n = params.n
        return Block(inputs=(InputPort("u", n),),
                     state=DiscreteState(np.zeros(n), params.period_s,
                                         update=KernelCall(lag_update, ("u", STATE), (params.a,))),
                     outputs=(OutputPort("y", n, state_slice=(0, n)),))

    FirstOrderLag = FirstOrderLag_[None]
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

STATE = "state"
"""A read of ``KernelCall``: the block's discrete state vector."""


@dataclasses.dataclass(frozen=True)
class KernelCall:
    """``kernel(*reads, *constants)``: ``reads`` are input port names or ``STATE``."""

    kernel: object
    reads: tuple
    constants: tuple = ()


@dataclasses.dataclass(frozen=True)
class InputPort:
    """A vector input port of ``size`` entries."""

    name: str
    size: int


@dataclasses.dataclass(frozen=True)
class OutputPort:
    """A vector output port: ``call`` computes it, or it is ``state[start:stop]``."""

    name: str
    size: int
    call: KernelCall | None = None
    state_slice: tuple[int, int] | None = None

    def __post_init__(self):
        if (self.call is None) == (self.state_slice is None):
            raise ValueError(f"output {self.name!r} needs exactly one of call and state_slice")
        if self.state_slice is not None and self.state_slice[1] - self.state_slice[0] != self.size:
            raise ValueError(f"output {self.name!r}: state_slice {self.state_slice} does not "
                             f"hold {self.size} entries")

    @property
    def reads(self) -> tuple:
        """What the output is computed from (input port names and ``STATE``)."""
        return (STATE,) if self.call is None else self.call.reads

    @property
    def state_output(self) -> bool:
        """True when the output is a pure function of the discrete state."""
        return all(r == STATE for r in self.reads)


@dataclasses.dataclass(frozen=True)
class DiscreteState:
    """A discrete state vector updated every ``period_s`` (s) from ``offset_s`` by ``update``
    (which returns the whole next vector); ``initial`` is its default value."""

    initial: np.ndarray
    period_s: float
    update: KernelCall
    offset_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class Block:
    """A block's declaration (module docstring)."""

    inputs: tuple
    outputs: tuple
    state: DiscreteState | None = None

    def __post_init__(self):
        names = [p.name for p in self.inputs]
        calls = [o.call for o in self.outputs if o.call is not None]
        if self.state is not None:
            calls.append(self.state.update)
        for call in calls:
            unknown = [r for r in call.reads if r != STATE and r not in names]
            if unknown or (self.state is None and STATE in call.reads):
                raise ValueError(f"{call.kernel.__name__} reads {unknown or [STATE]}, which the "
                                 f"block does not have (inputs {names})")

    def input_index(self, name: str) -> int:
        return [p.name for p in self.inputs].index(name)


def block_system(name: str, *, views=None, check=None):
    """Decorator: the ``TemplateSystem`` (named ``name``) of a declare function
    ``declare(params) -> Block`` whose first parameter has the default params (module
    docstring). ``views``: a mixin class of methods the system adds (reading ``self.params``
    and ``self.block``); ``check(params)``: called when a user constructs the block (not when
    Drake converts it), e.g. to warn about its parameters."""
    def decorate(declare):
        default = next(iter(inspect.signature(declare).parameters.values())).default

        @TemplateSystem.define(name)
        def template(T):
            class Impl(*(() if views is None else (views,)), LeafSystem_[T]):
                def _construct(self, params=default, converter=None):
                    if check is not None:
                        check(params)
                    Impl._init(self, params, converter)

                def _construct_copy(self, other, converter=None):
                    Impl._init(self, other.params, converter)

                def _init(self, params, converter):
                    LeafSystem_[T].__init__(self, converter)
                    self.params, self.block = params, declare(params)
                    _declare(self, self.block, T)

            Impl.__doc__, Impl.__module__ = declare.__doc__, declare.__module__
            return Impl
        return template
    return decorate


def _declare(system, block: Block, T):
    """Declares ``block``'s ports, state and update on the ``LeafSystem_[T]`` ``system``."""
    ports = {p.name: system.DeclareVectorInputPort(p.name, p.size) for p in block.inputs}
    state = None
    if block.state is not None:
        state = system.DeclareDiscreteState(np.asarray(block.state.initial, dtype=float))

    def value(context, read):
        if read == STATE:
            return context.get_discrete_state(state).CopyToVector()
        return ports[read].Eval(context)

    def bind(call: KernelCall):
        fn, reads, constants = call.kernel.for_scalar(T), call.reads, call.constants
        return lambda context: fn(*[value(context, r) for r in reads], *constants)

    def tickets(reads):
        return {system.discrete_state_ticket(state) if r == STATE else ports[r].ticket()
                for r in reads} or {system.nothing_ticket()}

    if block.state is not None:
        step = bind(block.state.update)
        system.DeclarePeriodicDiscreteUpdateEvent(
            block.state.period_s, block.state.offset_s,
            lambda context, next_state: next_state.set_value(state, step(context)))
    for out in block.outputs:
        if out.call is None:
            lo, hi = out.state_slice
            calc = (lambda lo, hi: lambda context, output: output.SetFromVector(
                context.get_discrete_state(state).CopyToVector()[lo:hi]))(lo, hi)
        else:
            calc = (lambda f: lambda context, output: output.SetFromVector(f(context)))(
                bind(out.call))
        system.DeclareVectorOutputPort(out.name, out.size, calc,
                                       prerequisites_of_calc=tickets(out.reads))
