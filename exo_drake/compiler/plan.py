"""Which leaves of a flattened diagram are fused, and why each other one is not.

The compiled group is built around its *members*: the discrete blocks on the block contract
(``exo_drake.block``, and Drake's ``DiscreteTimeDelay`` and discrete ``LinearSystem`` through
their translations in ``exo_drake.compiler.primitives``), at every period and offset they
update at (its *rates*; or only at the caller's ``period_s``). Continuous members (contract
blocks with a ``ContinuousState``, a continuous ``LinearSystem``, a plant with a registered
``ClosedForm``) join when the group can be the whole loop (``integrates``): every leaf but the
loggers, the sources and the stateless systems that feed only loggers (the truth observers:
Drake evaluates them when the loggers publish, from the group's outputs) is a member or
fused. Then nothing outside reads the continuous states between the
group's events, and the group integrates them there itself, with Drake's error-controlled
RK3 step by step. Otherwise they stay Drake systems, and the report says why. Stateless nodes
(contract blocks without state and the primitives of ``exo_drake.compiler.primitives``) join
it, until nothing changes, when

  - every input comes from the group (downstream of it: a deadzone after a controller, a
    demultiplexer of a fused output), or
  - the group reads one of their outputs and nothing outside the group but a logger does
    (upstream of it: the error signals a controller reads).

Any other stateless node stays a Drake system: it reads a signal from outside and feeds a
system outside (the demultiplexer of the plant state that the observer reads too, an adder of
a disturbance before the plant), where fusing it would turn a C++ output read at every
integration stage into a Python one. So do sources (``Sine``, constants): the compiled system
reads them as inputs, but for a group that integrates, which evaluates those that read only
the time inside (``primitives.time_source``) when only the group and loggers read them.

Every leaf gets a ``ReportEntry``: ``fused``; ``kept`` (continuous systems Drake integrates;
loggers, rewired to the compiled outputs; sources and stateless nodes outside the group; the
``SceneGraph``; stateless systems feeding only loggers in a group that integrates), each with
the reason; or ``not compilable`` (discrete systems off the contract or at a period other
than ``period_s``, unsupported systems, blocks with an unconnected input), which the caller
may accept (they stay Drake systems, results unchanged) or refuse (``strict``).
"""

from __future__ import annotations

import dataclasses

from pydrake.geometry import SceneGraph
from pydrake.systems.primitives import VectorLogSink

from exo_drake.block import Block, ClosedForm, ContinuousState, DiscreteState, closed_form
from exo_drake.compiler.graph import DiagramInput, FlatDiagram
from exo_drake.compiler.primitives import (
    SUPPORTED,
    describe,
    discrete_delay_block,
    linear_system_block,
    time_source,
)

FUSED, KEPT, NOT_COMPILABLE = "fused", "kept", "not compilable"


@dataclasses.dataclass(frozen=True)
class ReportEntry:
    """What the compiler did with one leaf system, and why."""

    system: str
    """The system's path name in the original diagram."""
    type: str
    disposition: str
    """``fused``, ``kept`` or ``not compilable``."""
    reason: str


@dataclasses.dataclass(frozen=True)
class CompileReport:
    """Every leaf of the original diagram with its ``ReportEntry``; the group's (fastest)
    period and its offset, and every (period, offset) its members update at."""

    entries: tuple
    period_s: float | None
    offset_s: float | None
    integrates: bool = False
    """Whether the group integrates continuous members (module docstring)."""
    rates: tuple = ()

    def with_disposition(self, disposition: str) -> list:
        return [e for e in self.entries if e.disposition == disposition]

    @property
    def not_compilable(self) -> list:
        return self.with_disposition(NOT_COMPILABLE)

    def __str__(self) -> str:
        lines = [f"compiled group: (period, offset) {list(self.rates)} s"
                 + (", continuous states integrated inside" if self.integrates else "")]
        lines += [f"  {e.disposition:>14}  {e.system} ({e.type}): {e.reason}"
                  for e in self.entries]
        return "\n".join(lines)


class NotCompilable(ValueError):
    """``strict`` compilation met systems it cannot fuse; the message names each one."""


def contract_block(system) -> Block | None:
    """The declaration of a system made by ``exo_drake.block.block_system``, else None."""
    block = getattr(system, "block", None)
    return block if isinstance(block, Block) else None


def member_form(system) -> ClosedForm | None:
    """``system`` as a contract block: its own declaration, a continuous ``LinearSystem``'s
    translation, or a registered closed form; else None."""
    block = contract_block(system)
    if block is not None:
        return ClosedForm(block, tuple(range(len(block.inputs))),
                          {k: k for k in range(len(block.outputs))})
    return linear_system_block(system) or discrete_delay_block(system) or closed_form(system)


def _unconnected(flat: FlatDiagram, system, form: ClosedForm | None = None) -> list:
    ports = form.inputs if form is not None else range(system.num_input_ports())
    return [system.get_input_port(i).get_name() for i in ports if (system, i) not in flat.sources]


def _off_form(flat: FlatDiagram, system, form: ClosedForm) -> list:
    """The ports of ``system`` that are connected or exported but not in its closed form."""
    inputs = {i for (s, i) in flat.sources if s is system} - set(form.inputs)
    outputs = ({dst_src[1] for dst_src in (flat.sources[d] for d in flat.consumers(system))}
               | {k for _, k in flat.exported_outputs_of(system)}) - set(form.outputs)
    return ([system.get_input_port(i).get_name() for i in sorted(inputs)]
            + [system.get_output_port(k).get_name() for k in sorted(outputs)])


@dataclasses.dataclass
class Plan:
    """The fused leaves in the diagram's order, each with its ``ClosedForm`` (None for a
    primitive), with the report."""

    fused: list
    forms: dict
    report: CompileReport


def _choose_rates(discrete: list, period_s: float | None) -> tuple:
    """The (period, offset) pairs of the group, fastest first: every one of the discrete
    forms, or those at ``period_s`` (the first offset found at it, else 0)."""
    timings = sorted({(b.state.period_s, b.state.offset_s) for _, b in discrete})
    if period_s is not None:
        offsets = [o for p, o in timings if p == period_s]
        return ((period_s, offsets[0] if offsets else 0.0),)
    return tuple(timings)


def _grow(flat: FlatDiagram, members: set, stateless: list) -> set:
    """``members`` and the stateless nodes that join them (module docstring)."""
    fused = set(members)
    changed = True
    while changed:
        changed = False
        for s in stateless:
            if s in fused:
                continue
            sources = [flat.sources[(s, i)] for i in range(s.num_input_ports())]
            downstream = bool(sources) and all(not isinstance(src, DiagramInput)
                                               and src[0] in fused for src in sources)
            consumers = {dst[0] for dst in flat.consumers(s)}
            upstream = (any(c in fused for c in consumers) and not flat.exported_outputs_of(s)
                        and all(c in fused or isinstance(c, VectorLogSink) for c in consumers))
            if downstream or upstream:
                fused.add(s)
                changed = True
    return fused


def _source(system) -> bool:
    return system.num_input_ports() == 0 and not system.num_continuous_states() \
        and not _has_state(system)


def _log_only(flat: FlatDiagram, whole: set) -> set:
    """The stateless leaves outside ``whole`` (not loggers, sources or members) whose outputs
    reach only loggers, through one another, and are not exported."""
    found = {s for s in flat.leaves if s not in whole and not isinstance(s, VectorLogSink)
             and not _source(s) and not s.num_continuous_states() and not _has_state(s)
             and not flat.exported_outputs_of(s)}
    changed = True
    while changed:
        changed = False
        for s in list(found):
            if any(c not in found and not isinstance(c, VectorLogSink)
                   for c, _ in flat.consumers(s)):
                found.discard(s)
                changed = True
    return found


def _whole_loop_blockers(flat, whole, rates) -> list:
    """Why the group ``whole`` cannot integrate its continuous members (module docstring)."""
    if not rates:
        return ["no discrete member gives the group its events"]
    log_only = _log_only(flat, whole)
    outside = [s.get_name() for s in flat.leaves if s not in whole and s not in log_only
               and not isinstance(s, VectorLogSink) and not _source(s)]
    blockers = [f"{', '.join(outside)} stay outside the group"] if outside else []
    if flat.exported_inputs:
        blockers.append(f"the diagram's input ports {list(flat.exported_inputs)} are not "
                        f"known between the group's events")
    return blockers


def plan(flat: FlatDiagram, period_s: float | None, refused: str | None = None) -> Plan:
    """The compiled group of ``flat`` and the report (module docstring); ``period_s`` keeps
    only the members at that period; ``refused``: a reason not to integrate."""
    forms = {s: member_form(s) for s in flat.leaves}
    discrete = [(s, f.block) for s, f in forms.items()
                if f is not None and isinstance(f.block.state, DiscreteState)]
    rates = _choose_rates(discrete, period_s)
    members = {s for s, b in discrete if (b.state.period_s, b.state.offset_s) in rates
               and not _unconnected(flat, s, forms[s])}
    continuous = {s for s, f in forms.items() if f is not None
                  and isinstance(f.block.state, ContinuousState)
                  and not _unconnected(flat, s, f) and not _off_form(flat, s, f)}
    stateless = [s for s in flat.leaves if s.num_input_ports() and not _unconnected(flat, s)
                 and ((forms[s] is not None and forms[s].block.state is None)
                      or (forms[s] is None and describe(s) is not None))]
    fused = set()
    if continuous:     # the whole loop, with the sources of the time only inside
        timed = [s for s in flat.leaves if _source(s) and (
            (forms[s] is not None and forms[s].block.state is None)   # a closed form
            or time_source(s) is not None)]
        fused = _grow(flat, members | continuous, stateless + timed)
    blockers = [refused] if refused else (
        _whole_loop_blockers(flat, fused, rates) if continuous else [])
    integrates = bool(continuous) and not blockers
    log_only = _log_only(flat, fused) if integrates else set()
    if not integrates:
        fused = _grow(flat, members, stateless)
    entries = tuple(_entry(flat, s, forms[s], s in fused, rates, blockers, s in log_only)
                    for s in flat.leaves)
    chosen = [s for s in flat.leaves if s in fused]
    timing = rates[0] if rates else (None, None)
    return Plan(chosen, {s: forms[s] for s in chosen},
                CompileReport(entries, *timing, integrates=integrates, rates=rates))


def _entry(flat: FlatDiagram, system, form, fused: bool, rates, blockers,
           log_only: bool) -> ReportEntry:
    name, kind = system.GetSystemPathname(), type(system).__name__
    block = form.block if form is not None else None

    def entry(disposition, reason):
        return ReportEntry(name, kind, disposition, reason)

    if fused and isinstance(block.state if block else None, ContinuousState):
        return entry(FUSED, "continuous state, integrated inside the compiled step (Drake's "
                            "error-controlled RK3, between the group's events)")
    if fused and not system.num_input_ports():
        return entry(FUSED, "source of the time only, " + (
            "its registered closed form" if block is not None else "its symbolic form")
            + " evaluated inside the compiled step")
    if log_only:
        return entry(KEPT, "stateless, feeds only loggers: Drake evaluates it from the compiled "
                           "group's outputs when they publish")
    if fused:
        return entry(FUSED, "discrete block of the group" if block is not None and block.state
                     else "stateless, between fused blocks")
    if system.num_continuous_states():
        if form is None:
            why = "no closed form is registered for it (exo_drake.block.register_closed_form)"
        elif _off_form(flat, system, form):
            why = f"ports {_off_form(flat, system, form)} are wired but not in its closed form"
        else:
            why = "the group integrates only as the whole loop: " + "; ".join(blockers)
        return entry(KEPT, f"continuous state, integrated by Drake ({why})")
    missing = _unconnected(flat, system, form)
    if block is not None and missing:
        return entry(NOT_COMPILABLE, f"input ports {missing} are not connected (a value fixed "
                                     f"in a context cannot be compiled)")
    if block is not None and block.state is not None:  # discrete: continuous is kept above
        return entry(NOT_COMPILABLE, f"discrete at period {block.state.period_s} s offset "
                                     f"{block.state.offset_s} s; the compiled group runs at "
                                     f"(period, offset) {list(rates)} s (period_s=)")
    if isinstance(system, VectorLogSink):
        return entry(KEPT, "logger, rewired to the compiled outputs")
    if isinstance(system, SceneGraph):
        return entry(KEPT, "geometry, wired as before")
    if _source(system):
        return entry(KEPT, "source, read by the compiled system as an input")
    if block is not None or describe(system) is not None:
        return entry(KEPT, "stateless, reads a signal from outside the compiled group and feeds "
                           "a system outside it")
    if _has_state(system):
        return entry(NOT_COMPILABLE, "discrete or abstract state of a system that is not on the "
                                     "block contract (exo_drake.block)")
    return entry(NOT_COMPILABLE, "not on the block contract (exo_drake.block) and not a "
                                 f"supported primitive ({', '.join(SUPPORTED)})")


def _has_state(system) -> bool:
    context = system.CreateDefaultContext()
    return context.num_discrete_state_groups() > 0 or context.num_abstract_states() > 0
