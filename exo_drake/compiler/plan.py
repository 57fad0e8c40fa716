"""Which leaves of a flattened diagram are fused, and why each other one is not.

The compiled group is built around its *members*: the discrete blocks on the block contract
(``exo_drake.block``) that update at one period and offset (the caller's, or the one most such
blocks share). Stateless nodes (contract blocks without state and the primitives of
``exo_drake.compiler.primitives``) join it, until nothing changes, when

  - every input comes from the group (downstream of it: a deadzone after a controller, a
    demultiplexer of a fused output), or
  - the group reads one of their outputs and nothing outside the group but a logger does
    (upstream of it: the error signals a controller reads).

Any other stateless node stays a Drake system: it reads a signal from outside and feeds a
system outside (the demultiplexer of the plant state that the observer reads too, an adder of
a disturbance before the plant), where fusing it would turn a C++ output read at every
integration stage into a Python one. So do sources (``Sine``, constants): the compiled system
reads them as inputs.

Every leaf gets a ``ReportEntry``: ``fused``; ``kept`` (continuous systems, which Drake
integrates; loggers, rewired to the compiled outputs; sources and stateless nodes outside the
group; the ``SceneGraph``), each with the reason; or ``not compilable`` (discrete systems off the contract or at
another period, unsupported systems, blocks with an unconnected input), which the caller may
accept (they stay Drake systems, results unchanged) or refuse (``strict``).
"""

from __future__ import annotations

import collections
import dataclasses

from pydrake.geometry import SceneGraph
from pydrake.systems.primitives import VectorLogSink

from exo_drake.block import Block, DiscreteState
from exo_drake.compiler.graph import DiagramInput, FlatDiagram
from exo_drake.compiler.primitives import SUPPORTED, describe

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
    """Every leaf of the original diagram with its ``ReportEntry``; the group's period."""

    entries: tuple
    period_s: float | None
    offset_s: float | None

    def with_disposition(self, disposition: str) -> list:
        return [e for e in self.entries if e.disposition == disposition]

    @property
    def not_compilable(self) -> list:
        return self.with_disposition(NOT_COMPILABLE)

    def __str__(self) -> str:
        lines = [f"compiled group: period {self.period_s} s, offset {self.offset_s} s"]
        lines += [f"  {e.disposition:>14}  {e.system} ({e.type}): {e.reason}"
                  for e in self.entries]
        return "\n".join(lines)


class NotCompilable(ValueError):
    """``strict`` compilation met systems it cannot fuse; the message names each one."""


def contract_block(system) -> Block | None:
    """The declaration of a system made by ``exo_drake.block.block_system``, else None."""
    block = getattr(system, "block", None)
    return block if isinstance(block, Block) else None


def _unconnected(flat: FlatDiagram, system) -> list:
    return [system.get_input_port(i).get_name() for i in range(system.num_input_ports())
            if (system, i) not in flat.sources]


@dataclasses.dataclass
class Plan:
    """The fused leaves in the diagram's order, with the report."""

    fused: list
    report: CompileReport


def _choose_period(discrete: list, period_s: float | None):
    timings = [(b.state.period_s, b.state.offset_s) for _, b in discrete]
    if period_s is not None:
        offsets = [o for p, o in timings if p == period_s]
        return period_s, (offsets[0] if offsets else 0.0)
    if not timings:
        return None, None
    counts = collections.Counter(timings)
    return min(counts, key=lambda t: (-counts[t], t))


def plan(flat: FlatDiagram, period_s: float | None = None) -> Plan:
    """The compiled group of ``flat`` and the report (module docstring); ``period_s`` picks
    the group's period when several are present."""
    blocks = {s: contract_block(s) for s in flat.leaves}
    discrete = [(s, b) for s, b in blocks.items() 
                if b is not None and isinstance(b.state, DiscreteState)]
    period, offset = _choose_period(discrete, period_s)
    fused = {s for s, b in discrete if (b.state.period_s, b.state.offset_s) == (period, offset)
             and not _unconnected(flat, s)}
    stateless = [s for s in flat.leaves if s.num_input_ports() and not _unconnected(flat, s)
                 and ((blocks[s] is not None and blocks[s].state is None)
                      or (blocks[s] is None and describe(s) is not None))]
    changed = True
    while changed:
        changed = False
        for s in stateless:
            if s in fused:
                continue
            sources = [flat.sources[(s, i)] for i in range(s.num_input_ports())]
            downstream = all(not isinstance(src, DiagramInput) and src[0] in fused
                             for src in sources)
            consumers = {dst[0] for dst in flat.consumers(s)}
            upstream = (any(c in fused for c in consumers) and not flat.exported_outputs_of(s)
                        and all(c in fused or isinstance(c, VectorLogSink) for c in consumers))
            if downstream or upstream:
                fused.add(s)
                changed = True
    entries = tuple(_entry(flat, s, blocks[s], s in fused, (period, offset))
                    for s in flat.leaves)
    return Plan([s for s in flat.leaves if s in fused], CompileReport(entries, period, offset))


def _entry(flat: FlatDiagram, system, block, fused: bool, timing) -> ReportEntry:
    name, kind = system.GetSystemPathname(), type(system).__name__

    def entry(disposition, reason):
        return ReportEntry(name, kind, disposition, reason)

    if fused:
        return entry(FUSED, "discrete block of the group" if block is not None and block.state
                     else "stateless, between fused blocks")
    if system.num_continuous_states():
        return entry(KEPT, "continuous state, integrated by Drake (a closed-form plant inside "
                           "the compiled step is phase 2)")
    missing = _unconnected(flat, system)
    if block is not None and missing:
        return entry(NOT_COMPILABLE, f"input ports {missing} are not connected (a value fixed "
                                     f"in a context cannot be compiled)")
    if block is not None and block.state is not None:  # discrete: continuous is kept above
        return entry(NOT_COMPILABLE, f"discrete at period {block.state.period_s} s offset "
                                     f"{block.state.offset_s} s; the compiled group runs at "
                                     f"period {timing[0]} s offset {timing[1]} s")
    if isinstance(system, VectorLogSink):
        return entry(KEPT, "logger, rewired to the compiled outputs")
    if isinstance(system, SceneGraph):
        return entry(KEPT, "geometry, wired as before")
    if system.num_input_ports() == 0 and not _has_state(system):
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
