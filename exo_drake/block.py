"""The block contract: a kernel-backed block declares its ports, state and kernels once.

A block is a ``Block`` value built from its frozen params dataclass by one *declare* function:

  - ``inputs``: ``InputPort(name, size)``, vector-valued;
  - ``state`` (or None for a stateless block): ``DiscreteState(initial, period_s, update,
    offset_s)``, where ``update`` is a ``KernelCall`` that returns the whole next state vector,
    or ``ContinuousState(initial, derivative)``;
  - ``outputs``: ``OutputPort(name, size, call=KernelCall(...))`` computed by a kernel, or
    ``OutputPort(name, size, slice_of=(source, start, stop))``, entries of the state
    (``source`` = ``STATE``) or of an output declared before it.

A ``KernelCall(kernel, reads, constants)`` means ``kernel(*[value of r for r in reads],
*constants)``: each read names an input port of the block, ``STATE`` (the state vector,
before the update) or ``TIME`` (the time, one entry); ``constants`` are the numbers from the
params, fixed for the block's life.
An output that reads only ``STATE`` (through its call or its slices) is a *state output*: a
pure function of the state, which a compiler may compute when a discrete state changes.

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
                     outputs=(OutputPort("y", n, slice_of=(STATE, 0, n)),))

    FirstOrderLag = FirstOrderLag_[None]

A Drake system that is not made this way may still have a closed form: ``ClosedForm`` maps
it to a ``Block`` (which of its ports are the block's), and ``register_closed_form(matches,
make)`` tells the compiler so (``exo_drake.robot.plants`` registers the two-link limbs of
``add_plant``: the core does not know them). ``closed_form(system)`` is the registered
``ClosedForm`` of a system, or None.
"""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

STATE = "state"
"""A read of ``KernelCall``: the block's state vector (discrete or continuous)."""

TIME = "time"
"""A read of ``KernelCall``: the time (s), as a vector of one entry; in an update, the time of
the sample (before the update)."""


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
    """A vector output port: ``call`` computes it, or it is ``slice_of`` = (source, start,
    stop), entries [start, stop) of ``STATE`` or of the block's output named ``source``
    (declared before this one)."""

    name: str
    size: int
    call: KernelCall | None = None
    slice_of: tuple | None = None

    def __post_init__(self):
        if (self.call is None) == (self.slice_of is None):
            raise ValueError(f"output {self.name!r} needs exactly one of call and slice_of")
        if self.slice_of is not None and self.slice_of[2] - self.slice_of[1] != self.size:
            raise ValueError(f"output {self.name!r}: slice_of {self.slice_of} does not hold "
                             f"{self.size} entries")


@dataclasses.dataclass(frozen=True)
class DiscreteState:
    """A discrete state vector updated every ``period_s`` (s) from ``offset_s`` by ``update``
    (which returns the whole next vector); ``initial`` is its default value."""

    initial: np.ndarray
    period_s: float
    update: KernelCall
    offset_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class ContinuousState:
    """A continuous state vector (no second-order structure) whose time derivative is
    ``derivative``; ``initial`` is its default value."""

    initial: np.ndarray
    derivative: KernelCall


@dataclasses.dataclass(frozen=True)
class Block:
    """A block's declaration (module docstring)."""

    inputs: tuple
    outputs: tuple
    state: DiscreteState | ContinuousState | None = None

    def __post_init__(self):
        names = [p.name for p in self.inputs]
        calls = [o.call for o in self.outputs if o.call is not None]
        if self.state is not None:
            calls.append(self.state_call)
        for call in calls:
            unknown = [r for r in call.reads if r not in (STATE, TIME) and r not in names]
            if unknown or (self.state is None and STATE in call.reads):
                raise ValueError(f"{call.kernel.__name__} reads {unknown or [STATE]}, which the "
                                 f"block does not have (inputs {names})")
        for k, out in enumerate(self.outputs):
            source = out.slice_of[0] if out.slice_of is not None else STATE
            if source != STATE and source not in [o.name for o in self.outputs[:k]]:
                raise ValueError(f"output {out.name!r} is a slice of {source!r}, which is not an "
                                 f"output declared before it")

    @property
    def state_call(self) -> KernelCall:
        """The update (discrete state) or the derivative (continuous state)."""
        if isinstance(self.state, DiscreteState):
            return self.state.update
        return self.state.derivative

    def input_index(self, name: str) -> int:
        return [p.name for p in self.inputs].index(name)

    def output_index(self, name: str) -> int:
        return [o.name for o in self.outputs].index(name)


@dataclasses.dataclass(frozen=True)
class ClosedForm:
    """A Drake system as a contract ``block``: ``inputs`` holds the system's input port index
    of each block input, ``outputs`` {system output port index: block output index} (several
    ports may serve one output). Any other port of the system must stay unconnected."""

    block: Block
    inputs: tuple
    outputs: dict


_CLOSED_FORMS: list = []


def register_closed_form(matches, make) -> None:
    """Registers ``make(system) -> ClosedForm`` for the systems where ``matches(system)``."""
    _CLOSED_FORMS.append((matches, make))


def closed_form(system) -> ClosedForm | None:
    """The ``ClosedForm`` of the first registration that matches ``system``, else None."""
    for matches, make in _CLOSED_FORMS:
        if matches(system):
            return make(system)
    return None


class _Derivatives:
    """Drake's derivative callback, for blocks that may have continuous state."""

    def DoCalcTimeDerivatives(self, context, derivatives):  # noqa: N802 (Drake's name)
        if self._derivative is not None:
            derivatives.get_mutable_vector().SetFromVector(self._derivative(context))


def block_system(name: str, *, views=None, check=None, continuous: bool = False):
    """Decorator: the ``TemplateSystem`` (named ``name``) of a declare function
    ``declare(params, ...) -> Block`` whose parameters all have defaults (module docstring):
    the system is constructed with the same arguments, keeps them as ``arguments`` ({name:
    value}, what a scalar conversion copies) and the first as ``params``. ``views``: a mixin
    class of methods the system adds (reading ``self.params`` and ``self.block``);
    ``check(params, ...)``: called with the same arguments when a user constructs the block
    (not when Drake converts it), e.g. to warn about its parameters; ``continuous``: the block
    may declare a ``ContinuousState`` (Drake then calls the system's derivative callback at every
    integration stage, so only such blocks have one)."""
    def decorate(declare):
        signature = inspect.signature(declare)

        @TemplateSystem.define(name)
        def template(T):
            bases = (views,) if views is not None else ()
            bases += (_Derivatives,) if continuous else ()

            class Impl(*bases, LeafSystem_[T]):
                def _construct(self, *args, converter=None, **kwargs):
                    try:
                        bound = signature.bind(*args, **kwargs)
                    except TypeError as err:
                        raise TypeError(f"{name[:-1]}{signature}: {err}") from None
                    bound.apply_defaults()
                    if check is not None:
                        check(*bound.args, **bound.kwargs)
                    Impl._init(self, dict(bound.arguments), converter)

                def _construct_copy(self, other, converter=None):
                    Impl._init(self, other.arguments, converter)

                def _init(self, arguments, converter):
                    LeafSystem_[T].__init__(self, converter)
                    self.arguments = arguments
                    self.params = next(iter(arguments.values()), None)
                    self.block = declare(**arguments)
                    if isinstance(self.block.state, ContinuousState) and not continuous:
                        raise ValueError(f"{name} declares continuous state: make it with "
                                         f"block_system({name!r}, continuous=True)")
                    _declare(self, self.block, T)

            Impl.__doc__, Impl.__module__ = declare.__doc__, declare.__module__
            return Impl
        return template
    return decorate


def _sliced_calc(value, lo: int, hi: int):
    """An output port's calc writing entries [lo, hi) of ``value(context)``."""
    def calc(context, output):
        output.SetFromVector(value(context)[lo:hi])
    return calc


def _declare(system, block: Block, T):
    """Declares ``block``'s ports, state and update on the ``LeafSystem_[T]`` ``system``."""
    ports = {p.name: system.DeclareVectorInputPort(p.name, p.size) for p in block.inputs}
    discrete = isinstance(block.state, DiscreteState)
    if discrete:
        index = system.DeclareDiscreteState(np.asarray(block.state.initial, dtype=float))
        state_value = lambda c: c.get_discrete_state(index).CopyToVector()  # noqa: E731
        state_ticket = system.discrete_state_ticket(index)
    elif block.state is not None:
        system.DeclareContinuousState(BasicVector_[T](np.asarray(block.state.initial, float)))
        state_value = lambda c: c.get_continuous_state_vector().CopyToVector()  # noqa: E731
        state_ticket = system.xc_ticket()

    def bind(call: KernelCall):
        fn, reads, constants = call.kernel.for_scalar(T), call.reads, call.constants
        def value(c, r):
            if r == STATE:
                return state_value(c)
            return np.array([c.get_time()]) if r == TIME else ports[r].Eval(c)
        return lambda c: fn(*[value(c, r) for r in reads], *constants)

    if discrete:
        step = bind(block.state.update)
        system.DeclarePeriodicDiscreteUpdateEvent(
            block.state.period_s, block.state.offset_s,
            lambda context, next_state: next_state.set_value(index, step(context)))
    system._derivative = bind(block.state.derivative) if (
        block.state is not None and not discrete) else None
    declared = {}
    for out in block.outputs:
        if out.call is not None:
            value = bind(out.call)
            tickets = {state_ticket if r == STATE else system.time_ticket() if r == TIME
                       else ports[r].ticket() for r in out.call.reads}
        elif out.slice_of[0] == STATE:
            value, tickets = state_value, {state_ticket}
        else:
            source = declared[out.slice_of[0]]
            value, tickets = source.Eval, {source.cache_entry().ticket()}
        lo, hi = (0, out.size) if out.slice_of is None else out.slice_of[1:]
        calc = _sliced_calc(value, lo, hi)
        declared[out.name] = system.DeclareVectorOutputPort(
            out.name, out.size, calc, prerequisites_of_calc=tickets or {system.nothing_ticket()})
