"""A built loop compiled: the ``Built`` handles (named systems, loggers) on the compiled diagram.

A loop's builder returns the modular diagram with the systems and loggers its scripts read
(``exo_drake.simulation.Built``); its initial conditions are set on that diagram's context
(the plant's posture, the observer's state). ``compile_built`` compiles the diagram and maps
those handles: every logger to its copy, every kept system to its copy, a fused system to the
compiled group. ``CompiledBuilt.context_from`` turns a context of the modular diagram into one
of the compiled diagram holding the same time and states (each member's in the group's X, each
kept system's in its copy), and ``state_of`` reads a system's state back by its name, fused or
not, so a script sets up and reads a run in the modular diagram's terms. ``simulate_compiled``
does all of it for one run, and simulates the modular diagram where the compiled one stops
because it cannot follow Drake (``compiler.system.FIX``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import Diagram, System

from exo_drake.compiler import CompiledDiagram, compile_diagram
from exo_drake.compiler.graph import flatten
from exo_drake.compiler.system import FIX
from exo_drake.simulation import Built, SlicedLogger, full_state, set_full_state, simulate


@dataclasses.dataclass
class CompiledBuilt(Built):
    """``Built`` of a compiled diagram (module docstring); ``original`` is the modular one."""

    compiled: CompiledDiagram = None
    original: Built = None

    def _member(self, system):
        """The compiled group's node of the original ``system`` with state, or None."""
        if self.compiled.group is None:
            return None
        return next((n for n in self.compiled.group.program.nodes
                     if n.system is system and n.state), None)

    def context_from(self, context):
        """A context of the compiled diagram with the time and states of ``context``, a
        context of the original diagram (module docstring)."""
        out = self.diagram.CreateDefaultContext()
        out.SetTime(context.get_time())
        group = self.compiled.group
        for leaf in flatten(self.original.diagram).leaves:
            state = full_state(leaf.GetMyContextFromRoot(context))
            if not state.size:
                continue
            node = self._member(leaf)
            if node is not None:
                group.set_member_state(group.GetMyMutableContextFromRoot(out),
                                       leaf.get_name(), state)
            else:
                copy = self.compiled.system(leaf.GetSystemPathname())
                set_full_state(copy.GetMyMutableContextFromRoot(out), state)
        return out

    def state_of(self, name: str, context) -> np.ndarray:
        """The state of the original ``systems[name]`` in a root ``context`` of the compiled
        diagram: its slice of the group's X when it was fused."""
        original = self.original.systems[name]
        node = self._member(original)
        if node is None:
            return super().state_of(name, context)
        x = self.compiled.group.GetMyContextFromRoot(context).get_discrete_state(0)
        lo, hi = node.state
        return x.CopyToVector()[lo:hi]


def _mapped(compiled: CompiledDiagram, handle):
    """The compiled diagram's counterpart of one of ``Built``'s handles: a logger or a system
    by its path name, a ``SlicedLogger`` of the mapped logger; anything else (parameters, a
    sub-diagram) as it is."""
    if isinstance(handle, SlicedLogger):
        return SlicedLogger(_mapped(compiled, handle.logger), handle.rows.start,
                            handle.rows.stop)
    if isinstance(handle, System) and not isinstance(handle, Diagram):
        return compiled.system(handle.GetSystemPathname())
    return handle


def compile_built(built: Built, **options) -> CompiledBuilt:
    """``built`` with its diagram compiled (``compile_diagram(built.diagram, **options)``) and
    its handles mapped (module docstring)."""
    compiled = compile_diagram(built.diagram, **options)
    return CompiledBuilt(
        diagram=compiled.diagram,
        systems={k: _mapped(compiled, v) for k, v in built.systems.items()},
        loggers={k: _mapped(compiled, v) for k, v in built.loggers.items()},
        compiled=compiled, original=built)


def simulate_compiled(built: Built, duration_s: float, *, context=None,
                      block_s: float | None = None, **options):
    """Simulates ``built`` compiled for ``duration_s`` from ``context`` (a context of its
    modular diagram; default: the default context) with ``simulate``'s ``options``, or the
    modular diagram where the compiled run stops with ``FIX`` in its message. Returns (the
    ``Built`` that ran, the ``RunResult``, why the modular diagram ran: that message, or "")."""
    context = built.diagram.CreateDefaultContext() if context is None else context
    step = {k: options[k] for k in ("max_step_s", "accuracy") if k in options}
    fast = compile_built(built, block_s=block_s, **step)
    result = simulate(fast.diagram, duration_s, context=fast.context_from(context), **options)
    if result.status == "error" and FIX in result.message:
        return built, simulate(built.diagram, duration_s, context=context, **options), \
            result.message
    return fast, result, ""
