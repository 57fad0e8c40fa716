"""One compiler from a built Drake diagram of library blocks to one fast system (issue 24).

    diagram --flatten--> leaves + connections   (graph: nested diagrams dissolved)
            --plan-----> fused group + report   (plan: members, stateless nodes, reasons)
            --program--> nodes, signals, ports  (program: dependencies, state outputs)
            --codegen--> update / outputs source, numba-compiled, cached on disk
            --assemble-> new diagram: CompiledGroup + clones of every kept system

``compile_diagram(diagram)`` returns a ``CompiledDiagram``: the new diagram, the report naming
what was fused, kept and not compilable (with why), the compiled group, and the systems of the
new diagram by their original path names (``system``: the loggers to read, the plant). Its
results equal the original's: the members update at the same instants reading the same values,
each through its own kernel, and every system left out is the same Drake system. Nothing that
cannot be compiled is changed; with ``strict=True`` it is refused instead (``NotCompilable``).
A system that must stay but cannot be copied (``Clone()``) into the new diagram is refused
either way, with its name.
``docs/compiler.md`` describes what is supported.

Continuous members (a plant with a registered closed form, a continuous ``LinearSystem``, a
contract block with a ``ContinuousState``) are integrated inside the compiled step with Drake's
error-controlled RK3 (``exo_drake.rk3``) when the group is the whole loop but its loggers and
sources (``plan``): the compiled diagram then has no continuous state, and Drake steps it from
event to event.
"""

from __future__ import annotations

import dataclasses

from pydrake.systems.framework import Diagram

from exo_drake.simulation import DEFAULT_ACCURACY, DEFAULT_MAX_STEP_S

from exo_drake.compiler.assemble import assemble
from exo_drake.compiler.codegen import generate, load
from exo_drake.compiler.graph import flatten
from exo_drake.compiler.plan import CompileReport, NotCompilable, ReportEntry, plan
from exo_drake.compiler.program import build_program
from exo_drake.compiler.system import CompiledGroup

__all__ = ["CompileReport", "CompiledDiagram", "CompiledGroup", "NotCompilable", "ReportEntry",
           "compile_diagram"]


@dataclasses.dataclass
class CompiledDiagram:
    """The result of ``compile_diagram``; ``group`` is None when nothing was fused (then
    ``diagram`` is the original)."""

    diagram: Diagram
    report: CompileReport
    group: CompiledGroup | None
    systems: dict
    source: str = ""
    """The generated code."""

    def system(self, name: str):
        """The system of the compiled diagram that holds the original system with path name
        (or name) ``name``: its copy, or the compiled group for a fused one."""
        if name in self.systems:
            return self.systems[name]
        found = [s for path, s in self.systems.items() if path.rsplit("::", 1)[-1] == name]
        if len(found) != 1:
            raise KeyError(f"{name!r} names {len(found)} systems of the original diagram")
        return found[0]


def compile_diagram(diagram: Diagram, *, strict: bool = False, period_s: float | None = None,
                    max_step_s: float = DEFAULT_MAX_STEP_S, accuracy: float = DEFAULT_ACCURACY,
                    block_s: float | None = None) -> CompiledDiagram:
    """Compiles a built float ``diagram`` (module docstring). ``strict``: raise
    ``NotCompilable`` naming every system that cannot be fused instead of keeping it;
    ``period_s``: fuse only the discrete members at that period (by default every period, one
    multirate group); ``max_step_s``, ``accuracy``: those of the simulation (``simulate``'s)
    that integrated continuous members must equal; ``block_s``: how far a group that
    integrates advances per update, a whole number of one of its periods (the loggers' period:
    then outputs may be read only at its multiples; by default its fastest period; a group that
    does not integrate ignores it)."""
    if not isinstance(diagram, Diagram):
        raise TypeError(f"compile_diagram takes a built float Diagram, got {type(diagram)}")
    flat = flatten(diagram)
    step = (max_step_s, accuracy)
    chosen = plan(flat, period_s)
    if chosen.report.integrates:
        program = build_program(flat, chosen)
        read = [program.inputs[m][0] for m in program.derivative_inputs()]
        if read:
            chosen = plan(flat, period_s, refused=f"the derivatives read {read} from "
                                                        f"outside it, between its events")
    report = chosen.report
    if strict and report.not_compilable:
        raise NotCompilable("cannot compile: " + "; ".join(
            f"{e.system} ({e.type}): {e.reason}" for e in report.not_compilable))
    if not chosen.fused or report.period_s is None:
        return CompiledDiagram(diagram, report, None, {leaf.GetSystemPathname(): leaf
                                                       for leaf in flat.leaves})
    program = build_program(flat, chosen)
    source, called = generate(program)
    group = CompiledGroup(program, load(source, called), step, block_s)
    compiled, systems = assemble(flat, program, group)
    return CompiledDiagram(compiled, report, group, systems, source)
