"""The compiled diagram: the compiled group and copies of every system left out of it.

A system belongs to one diagram, so each kept leaf (plant, observer, sources, loggers, systems
named not compilable) is added as its ``Clone()``, under its original name (its path name when
two leaves share a name). Connections between kept leaves are copied; a connection from a fused
leaf becomes one from the group's output port of that signal; a fused leaf's input from outside
becomes the group's input port of that signal. The group's state outputs leave it as one port
(``system.STATE_OUTPUTS``), split into the outputs by a ``Demultiplexer`` (Drake's C++). The
top diagram's exported ports are exported again under their names.
"""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from exo_drake.compiler.graph import DiagramInput, FlatDiagram
from exo_drake.compiler.plan import NotCompilable
from exo_drake.compiler.program import Program
from exo_drake.compiler.system import STATE_OUTPUTS, CompiledGroup


def _clone(system):
    try:
        return system.Clone()
    except Exception as err:  # Drake raises RuntimeError or TypeError by system kind
        raise NotCompilable(f"{system.GetSystemPathname()} ({type(system).__name__}) stays a Drake "
                         f"system but cannot be copied into the compiled diagram: {err}") from err


def assemble(flat: FlatDiagram, program: Program, group: CompiledGroup):
    """(the compiled diagram, {original leaf path name: system in it}) (module docstring)."""
    fused = {node.system for node in program.nodes}
    builder = DiagramBuilder()
    builder.AddNamedSystem(f"{flat.name or 'diagram'}_compiled_group", group)
    kept, used = {}, {group.get_name()}
    for leaf in flat.leaves:
        if leaf in fused:
            continue
        name = leaf.get_name()
        name = name if name not in used else leaf.GetSystemPathname()
        used.add(name)
        kept[leaf] = builder.AddNamedSystem(name, _clone(leaf))

    split = None
    if program.state_outputs:
        split = builder.AddNamedSystem(f"{group.get_name()}_state_outputs", Demultiplexer(
            [out.size for out in program.state_outputs]))
        builder.Connect(group.GetOutputPort(STATE_OUTPUTS), split.get_input_port())
    served = {out.name: k for k, out in enumerate(program.state_outputs)}

    def source_port(src):
        leaf, index = src
        if leaf not in fused:
            return kept[leaf].get_output_port(index)
        name = program.port_of[(leaf, index)]
        return split.get_output_port(served[name]) if name in served \
            else group.GetOutputPort(name)

    for (dst, index), src in flat.sources.items():
        if dst in kept and not isinstance(src, DiagramInput):
            builder.Connect(source_port(src), kept[dst].get_input_port(index))
    for m, (_, _, src) in enumerate(program.inputs):
        if not isinstance(src, DiagramInput):
            builder.Connect(source_port(src), group.get_input_port(m))
    for name, targets in flat.exported_inputs.items():
        ports = [kept[leaf].get_input_port(index) for leaf, index in targets if leaf in kept]
        ports += [group.get_input_port(m) for m, (_, _, src) in enumerate(program.inputs)
                  if src == DiagramInput(name)]
        if ports:
            builder.ExportInput(ports[0], name)
        for port in ports[1:]:
            builder.ConnectInput(name, port)
    for name, src in flat.exported_outputs.items():
        builder.ExportOutput(source_port(src), name)
    diagram = builder.Build()
    diagram.set_name(flat.name)
    systems = {leaf.GetSystemPathname(): clone for leaf, clone in kept.items()}
    systems |= {leaf.GetSystemPathname(): group for leaf in fused}
    return diagram, systems
