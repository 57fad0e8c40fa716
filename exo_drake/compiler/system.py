"""The compiled system: one Drake ``LeafSystem`` (float only) running a generated program.

Discrete state: group 0 is X, the members' states one after the other; then one group per state
output (Y), which ``DeclareStateOutputPort`` serves from C++. One periodic update at the
group's period and offset reads X and the inputs the members' updates read, calls the generated
``update`` once and stores X_next and every Y. The outputs that depend on inputs are Python
callbacks of the generated ``output_<k>`` functions, with exactly the inputs they read (and X)
as prerequisites, so Drake sees the same feedthrough as in the original diagram.

A default context holds each block's initial state and the Y of it. Set a member's state with
``set_member_state``, which recomputes Y (setting X alone would leave Y stale).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from exo_drake.compiler.program import Program


class CompiledGroup(LeafSystem):
    """The fused group of a diagram (module docstring); ``program`` describes it and
    ``module`` is its generated code (``exo_drake.compiler.codegen``)."""

    def __init__(self, program: Program, module):
        LeafSystem.__init__(self)
        self.program, self.module = program, module
        self._constants = program.constants
        self._step = module.update
        self._inputs = [self.DeclareVectorInputPort(name, size)
                        for name, size, _ in program.inputs]
        self._x = self.DeclareDiscreteState(program.x0)
        y0 = module.state_outputs(program.x0, self._constants)
        self._nx, self._y, start = len(program.x0), [], 0
        for out in program.state_outputs:
            group = self.DeclareDiscreteState(y0[start:start + out.size])
            self.DeclareStateOutputPort(out.name, group)
            self._y.append((group, start, start + out.size))
            start += out.size
        for k, out in enumerate(program.read_outputs):
            self._declare_read_output(out, getattr(module, f"output_{k}"))
        self._update_ports = [self._inputs[m] for m in program.update_inputs()]
        self.DeclarePeriodicDiscreteUpdateEvent(program.period_s, program.offset_s,
                                                self._update)

    def _declare_read_output(self, out, function):
        ports = [self._inputs[m] for m in out.inputs]
        constants, x = self._constants, self._x

        def calc(context, output):
            output.SetFromVector(function(
                context.get_discrete_state(x).CopyToVector(),
                tuple(port.Eval(context) for port in ports), constants))
        tickets = {port.ticket() for port in ports}
        if out.reads_state:
            tickets.add(self.discrete_state_ticket(x))
        self.DeclareVectorOutputPort(out.name, out.size, calc, prerequisites_of_calc=tickets)

    def _update(self, context, discrete_state):
        out = self._step(context.get_discrete_state(self._x).CopyToVector(),
                         tuple(port.Eval(context) for port in self._update_ports),
                         self._constants)
        nx = self._nx
        discrete_state.set_value(self._x, out[:nx])
        for group, lo, hi in self._y:
            discrete_state.set_value(group, out[nx + lo:nx + hi])

    def set_member_state(self, context, name: str, value):
        """Sets the state of the member system ``name`` (its name in the original diagram) in
        this system's ``context``, and the state outputs with it."""
        nodes = [n for n in self.program.nodes if n.system.get_name() == name and n.state]
        if not nodes:
            raise KeyError(f"{name!r} is not a member with state of this compiled group")
        x = context.get_discrete_state(self._x).CopyToVector()
        lo, hi = nodes[0].state
        x[lo:hi] = np.asarray(value, dtype=float)
        context.SetDiscreteState(self._x, x)
        y = self.module.state_outputs(x, self._constants)
        for group, lo, hi in self._y:
            context.SetDiscreteState(group, y[lo:hi])
