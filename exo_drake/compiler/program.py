"""What the compiled system computes: its nodes, signals, ports and their dependencies.

A ``Program`` is the fused group of a plan as data the code generator and the Drake system read:

  - ``nodes``: the fused leaves in the diagram's order, each with its block declaration (a
    contract block, or a system's ``ClosedForm``) or its ``Primitive``, the constants of each
    of its kernel calls, its slice of the compiled state X (the members' discrete states,
    one after the other, then the continuous members' states when the group integrates) and,
    for a discrete member, its rate: the index of its (period, offset) in ``rates``;
  - ``inputs``: one input port per distinct signal the group reads from outside (a leaf output
    or an input of the top diagram), named ``"<system>.<port>"`` or by the diagram input;
  - ``outputs``: one output port per fused signal read outside the group (by a kept system or
    an export), named ``"<system>.<port>"`` after the original. An output that depends only on
    X is a *state output*: the update computes it from the new X and keeps it as discrete
    state (Y), so Drake serves it with no Python. In a group that integrates X holds the
    states of one instant (the next update's), so an output of X and the time is a state
    output too, computed at that instant. Any other output is computed when read, from the
    inputs it depends on, X and the time (a block reading ``TIME``).

A signal is ``("out", node, port)``, ``("in", input index)``, ``STATE`` or ``TIME``;
``depends`` gives the inputs, whether X is read and whether the time is, through every
stateless node between.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.block import STATE, TIME, ContinuousState
from exo_drake.compiler.graph import DiagramInput, FlatDiagram
from exo_drake.compiler.plan import Plan
from exo_drake.compiler.primitives import describe, time_source


@dataclasses.dataclass
class Node:
    """One fused leaf: ``block`` (contract) or ``primitive``; ``calls`` its kernel calls, in
    the order of its outputs with a kernel, then its update; ``state`` its (start, stop) in X."""

    system: object
    index: int
    """Its position in ``Program.nodes``."""
    block: object = None
    primitive: object = None
    calls: tuple = ()
    state: tuple | None = None
    sources: tuple = ()
    """The signal each input of the block (or of the primitive) reads."""
    continuous: bool = False
    rate: int | None = None
    """The index of a discrete member's (period, offset) in ``Program.rates``."""

    @property
    def constants(self) -> tuple:
        """The node's constants as the generated code indexes them: one tuple per call."""
        if self.primitive is not None:
            return (self.primitive.constants,)
        return tuple(call.constants for call in self.calls)

    def output_reads(self, k: int) -> list:
        """The signals output ``k`` is computed from (``STATE`` for X, ``TIME``)."""
        if self.primitive is not None:
            return list(self.sources)
        out = self.block.outputs[k]
        if out.call is not None:
            return [self.read(r) for r in out.call.reads]
        if out.slice_of[0] == STATE:
            return [STATE]
        return [("out", self.index, self.block.output_index(out.slice_of[0]))]

    def read(self, name: str):
        if name in (STATE, TIME):
            return name
        return self.sources[self.block.input_index(name)]


@dataclasses.dataclass(frozen=True)
class Output:
    """An output port of the compiled system: ``signal`` it serves, the ``inputs`` (indices)
    it depends on, whether it reads X and the time; ``of_state``: neither inputs nor the time
    (a state output of a group that does not integrate)."""

    name: str
    size: int
    signal: tuple
    inputs: tuple
    reads_state: bool
    reads_time: bool = False

    @property
    def of_state(self) -> bool:
        return not self.inputs and not self.reads_time


@dataclasses.dataclass
class Program:
    """The compiled group as data (module docstring)."""

    name: str
    rates: tuple
    """The (period, offset) of each rate of the discrete members, fastest first."""
    nodes: list
    inputs: list
    """(port name, size, source): source a (leaf, output index) or ``DiagramInput``."""
    outputs: list
    x0: np.ndarray
    port_of: dict
    """{(original leaf, output index): output port name}."""
    integrates: bool = False
    nd: int = 0
    """The size of X's discrete part: the continuous states are X[nd:]."""

    @property
    def period_s(self) -> float:
        """The fastest period."""
        return self.rates[0][0]

    @property
    def constants(self) -> tuple:
        return tuple(node.constants for node in self.nodes)

    @property
    def state_outputs(self) -> list:
        """The outputs kept as discrete state (Y): those of X alone; in a group that
        integrates, those of X and the time (computed at the instant X holds)."""
        if self.integrates:
            return [o for o in self.outputs if not o.inputs]
        return [o for o in self.outputs if o.of_state]

    @property
    def read_outputs(self) -> list:
        """The outputs computed when read."""
        kept = {id(o) for o in self.state_outputs}
        return [o for o in self.outputs if id(o) not in kept]

    def rate_slices(self, rate: int) -> list:
        """The (start, stop) in X of each discrete member at ``rate``."""
        return [n.state for n in self.nodes if n.rate == rate]

    def _inputs_of(self, continuous: bool) -> tuple:
        found = set()
        for node in self.nodes:
            if node.state is not None and node.continuous == continuous:
                for r in node.block.state_call.reads:
                    found |= self.depends(node.read(r))[0]
        return tuple(sorted(found))

    def update_inputs(self) -> tuple:
        """The inputs the discrete updates read (indices, sorted)."""
        return self._inputs_of(False)

    def derivative_inputs(self) -> tuple:
        """The inputs the continuous members' derivatives read (indices, sorted)."""
        return self._inputs_of(True)

    def output_size(self, signal) -> int:
        if signal[0] == "in":
            return self.inputs[signal[1]][1]
        node = self.nodes[signal[1]]
        if node.primitive is not None:
            return node.primitive.outputs[signal[2]][0]
        return node.block.outputs[signal[2]].size

    def depends(self, signal) -> tuple:
        """(frozenset of input indices, reads X, reads the time) of a signal, ``STATE`` or
        ``TIME``."""
        if signal in (STATE, TIME):
            return frozenset(), signal == STATE, signal == TIME
        if signal[0] == "in":
            return frozenset((signal[1],)), False, False
        inputs, state, time = frozenset(), False, False
        node = self.nodes[signal[1]]
        if node.primitive is not None and "{t}" in node.primitive.outputs[signal[2]][1]:
            time = True
        for read in node.output_reads(signal[2]):
            more, reads_state, reads_time = self.depends(read)
            inputs, state, time = inputs | more, state or reads_state, time or reads_time
        return inputs, state, time


def _port_name(system, index: int, taken: set) -> str:
    """``"<system>.<port>"``, with the system's path name when another port took that name."""
    port = system.get_output_port(index).get_name()
    name = f"{system.get_name()}.{port}"
    if name in taken:
        name = f"{system.GetSystemPathname()}.{port}"
    taken.add(name)
    return name


def build_program(flat: FlatDiagram, plan: Plan) -> Program:
    """The ``Program`` of ``plan``'s group in ``flat`` (module docstring)."""
    index = {s: i for i, s in enumerate(plan.fused)}
    inputs, input_index, nodes = [], {}, []
    taken = set(flat.exported_inputs)
    for system in plan.fused:
        form = plan.forms[system]
        node = Node(system, len(nodes), block=form.block if form else None,
                    primitive=None if form else describe(system) or time_source(system))
        if form is not None:
            calls = [o.call for o in form.block.outputs if o.call is not None]
            if form.block.state is not None:
                calls.append(form.block.state_call)
                node.continuous = isinstance(form.block.state, ContinuousState)
            node.calls = tuple(calls)
        sources = []
        for i in (form.inputs if form else range(system.num_input_ports())):
            src = flat.sources[(system, i)]
            if not isinstance(src, DiagramInput) and src[0] in index:
                sources.append(("out", index[src[0]], _block_output(plan, *src)))
                continue
            if src not in input_index:
                input_index[src] = len(inputs)
                name = src.name if isinstance(src, DiagramInput) else _port_name(*src, taken)
                inputs.append((name, system.get_input_port(i).size(), src))
            sources.append(("in", input_index[src]))
        node.sources = tuple(sources)
        nodes.append(node)
    x0, start = [], 0
    stateful = [n for n in nodes if n.block is not None and n.block.state is not None]
    for node in sorted(stateful, key=lambda n: n.continuous):   # X = [discrete, continuous]
        size = len(node.block.state.initial)
        node.state, start = (start, start + size), start + size
        x0.append(np.asarray(node.block.state.initial, dtype=float))
    nd = sum(n.state[1] - n.state[0] for n in stateful if not n.continuous)
    rates = plan.report.rates
    for node in stateful:
        if not node.continuous:
            state = node.block.state
            node.rate = rates.index((state.period_s, state.offset_s))
    program = Program(flat.name, rates, nodes, inputs, [],
                      np.concatenate(x0) if x0 else np.zeros(0), {},
                      plan.report.integrates, nd)
    outputs_taken = set()
    for i, system in enumerate(plan.fused):
        outside = {src[1] for (dst, _), src in flat.sources.items()
                   if not isinstance(src, DiagramInput) and src[0] is system
                   and dst not in index}
        exported = {k for _, k in flat.exported_outputs_of(system)}
        served = {}
        for k in sorted(outside | exported):
            signal = ("out", i, _block_output(plan, system, k))
            if signal not in served:
                deps, reads_state, reads_time = program.depends(signal)
                served[signal] = _port_name(system, k, outputs_taken)
                program.outputs.append(Output(served[signal], program.output_size(signal),
                                              signal, tuple(sorted(deps)), reads_state,
                                              reads_time))
            program.port_of[(system, k)] = served[signal]
    return program


def _block_output(plan: Plan, system, k: int) -> int:
    """The block output (or primitive output) that the system's output port k serves."""
    form = plan.forms[system]
    return form.outputs[k] if form is not None else k
