"""A built Drake diagram flattened to its leaf systems and the connections between them.

Nested diagrams disappear: a connection into a sub-diagram's input port goes to every leaf input
that port is exported from, and a connection from a sub-diagram's output port comes from the leaf
output it exports. What remains is a list of leaves in the diagram's order (depth first, in the
order systems were added) and, for every connected leaf input, its source: a leaf output or an
input port of the top diagram.
"""

from __future__ import annotations

import dataclasses

from pydrake.systems.framework import Diagram, InputPortIndex, OutputPortIndex

@dataclasses.dataclass(frozen=True)
class DiagramInput:
    """A signal that enters through the top diagram's input port ``name``."""

    name: str


@dataclasses.dataclass
class FlatDiagram:
    """Leaves and connections of a diagram with its sub-diagrams dissolved (module docstring).

    ``sources``: {(leaf, input index): (leaf, output index) or DiagramInput};
    ``exported_inputs``: {name: [(leaf, input index), ...]};
    ``exported_outputs``: {name: (leaf, output index)}.
    """

    name: str
    leaves: list
    sources: dict
    exported_inputs: dict
    exported_outputs: dict

    def consumers(self, leaf) -> list:
        """Every leaf input (leaf, index) that reads an output of ``leaf``."""
        return [dst for dst, src in self.sources.items()
                if not isinstance(src, DiagramInput) and src[0] is leaf]

    def exported_outputs_of(self, leaf) -> list:
        """[(name, output index)] of ``leaf``'s outputs the top diagram exports."""
        return [(name, src[1]) for name, src in self.exported_outputs.items() if src[0] is leaf]


def _leaf_output(system, index: int) -> tuple:
    """(leaf, output index) that the output port ``index`` of ``system`` comes from."""
    while isinstance(system, Diagram):
        system, index = system.get_output_port_locator(OutputPortIndex(index))
        index = int(index)
    return system, index


def _leaf_inputs(system, index: int) -> list:
    """[(leaf, input index)] that the input port ``index`` of ``system`` goes to."""
    if not isinstance(system, Diagram):
        return [(system, index)]
    found = []
    for sub, sub_index in system.GetInputPortLocators(InputPortIndex(index)):
        found.extend(_leaf_inputs(sub, int(sub_index)))
    return found


def flatten(diagram: Diagram) -> FlatDiagram:
    """``diagram`` as a ``FlatDiagram`` (module docstring)."""
    leaves, sources = [], {}

    def walk(d: Diagram):
        for (dst, dst_index), (src, src_index) in d.connection_map().items():
            source = _leaf_output(src, int(src_index))
            for leaf_input in _leaf_inputs(dst, int(dst_index)):
                sources[leaf_input] = source
        for system in d.GetSystems():
            if isinstance(system, Diagram):
                walk(system)
            else:
                leaves.append(system)

    walk(diagram)
    exported_inputs = {}
    for i in range(diagram.num_input_ports()):
        name = diagram.get_input_port(i).get_name()
        exported_inputs[name] = _leaf_inputs(diagram, i)
        for leaf_input in exported_inputs[name]:
            sources[leaf_input] = DiagramInput(name)
    exported_outputs = {diagram.get_output_port(i).get_name(): _leaf_output(diagram, i)
                        for i in range(diagram.num_output_ports())}
    return FlatDiagram(diagram.get_name(), leaves, sources, exported_inputs, exported_outputs)
