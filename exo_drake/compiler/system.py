"""The compiled system: one Drake ``LeafSystem`` (float only) running a generated program.

Discrete state: group 0 is X, the members' states one after the other; then one group per state
output (Y), which ``DeclareStateOutputPort`` serves from C++. One periodic update at the
group's period and offset reads X and the inputs the members' updates read, calls the generated
``update`` once and stores X_next and every Y. The outputs that depend on inputs are Python
callbacks of the generated ``output_<k>`` functions, with exactly the inputs they read (and X)
as prerequisites, so Drake sees the same feedthrough as in the original diagram.

A default context holds each block's initial state and the Y of it. Set a member's state with
``set_member_state``, which recomputes Y (setting X alone would leave Y stale).

A group that integrates (``Program.integrates``) holds the continuous members' states at the
end of X. Its update at t advances X over ``block_s`` (a whole number of periods; one period
by default): in each period t_i -> t_i+1, the discrete updates at t_i and one RK3 step of the
continuous states to t_i+1, the sources it reads evaluated at t_i by Drake (each through a
context of its own: a source reads only the time). So X then holds what Drake's modular
diagram holds at t + block_s before the updates there, where the loggers read it (Drake
publishes before it updates). A second group holds that time (NaN before the first update: X
is the initial state); every output is computed when read, and a read at any other time is
refused with the fix named (the states are not known between). So is a step whose error
estimate Drake's error control would reject (``rk3_adjust``): Drake would take smaller steps.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from exo_drake.compiler.program import Program
from exo_drake.rk3 import rk3_adjust

FIX = "use the uncompiled diagram"
"""In the errors of a group that integrates."""


class CompiledGroup(LeafSystem):
    """The fused group of a diagram (module docstring); ``program`` describes it and
    ``module`` is its generated code (``exo_drake.compiler.codegen``)."""

    def __init__(self, program: Program, module, step: tuple, block_s: float | None = None):
        """``step``: (max step, accuracy) of the simulation the integration must equal;
        ``block_s``: the time a group that integrates advances per update (module
        docstring; another group updates every period)."""
        LeafSystem.__init__(self)
        self.program, self.module = program, module
        self._max_step, self._accuracy = step
        ticks = (block_s if block_s and program.integrates else program.period_s) \
            / program.period_s
        if abs(ticks - round(ticks)) > 1e-9 or round(ticks) < 1:
            raise ValueError(f"block_s={block_s!r} must be a whole number of the group's "
                             f"period {program.period_s} s")
        self._ticks = int(round(ticks))
        self._constants = program.constants
        self._step = module.update
        self._inputs = [self.DeclareVectorInputPort(name, size)
                        for name, size, _ in program.inputs]
        self._x = self.DeclareDiscreteState(program.x0)
        if program.integrates:
            self._valid = self.DeclareDiscreteState(np.full(1, np.nan))
        y0 = (np.zeros(0) if program.integrates
              else module.state_outputs(program.x0, self._constants))
        self._nx, self._y, start = len(program.x0), [], 0
        for out in program.state_outputs:
            group = self.DeclareDiscreteState(y0[start:start + out.size])
            self.DeclareStateOutputPort(out.name, group)
            self._y.append((group, start, start + out.size))
            start += out.size
        for k, out in enumerate(program.read_outputs):
            self._declare_read_output(out, getattr(module, f"output_{k}"))
        self._update_ports = [self._inputs[m] for m in program.update_inputs()]
        if program.integrates:        # a copy of each source it reads, with a context of its own
            copies = [(src[0].Clone(), src[1]) for _, _, src in (program.inputs[m]
                                                                 for m in program.update_inputs())]
            self._sources = [(copy, copy.get_output_port(k), copy.CreateDefaultContext())
                             for copy, k in copies]
        self.DeclarePeriodicDiscreteUpdateEvent(
            self._ticks * program.period_s, program.offset_s,
            self._integrate if program.integrates else self._update)

    def _declare_read_output(self, out, function):
        ports = [self._inputs[m] for m in out.inputs]
        constants, x = self._constants, self._x

        def calc(context, output):
            if self.program.integrates:
                self._check_time(context, out.name)
            output.SetFromVector(function(
                context.get_time(), context.get_discrete_state(x).CopyToVector(),
                tuple(port.Eval(context) for port in ports), constants))
        tickets = {port.ticket() for port in ports}
        if out.reads_state:
            tickets.add(self.discrete_state_ticket(x))
        if self.program.integrates:
            tickets |= {self.discrete_state_ticket(self._valid), self.time_ticket()}
        self.DeclareVectorOutputPort(out.name, out.size, calc, prerequisites_of_calc=tickets)

    def _update(self, context, discrete_state):
        out = self._step(context.get_discrete_state(self._x).CopyToVector(),
                         tuple(port.Eval(context) for port in self._update_ports),
                         self._constants)
        nx = self._nx
        discrete_state.set_value(self._x, out[:nx])
        for group, lo, hi in self._y:
            discrete_state.set_value(group, out[nx + lo:nx + hi])

    def _next_event(self, t: float) -> float:
        """The group's next event after t, as Drake computes it."""
        period, offset = self.program.period_s, self.program.offset_s
        k = math.ceil((t - offset) / period)
        after = offset + k * period
        return after if after > t else offset + (k + 1) * period

    def _integrate(self, context, discrete_state):
        times = [context.get_time()]
        for _ in range(self._ticks):
            times.append(self._next_event(times[-1]))
        t = np.array(times)
        inputs = []
        for _, port, source_context in self._sources:
            values = []
            for t_i in times[:-1]:
                source_context.SetTime(t_i)
                values.append(port.Eval(source_context))
            inputs.append(np.array(values))
        x, error = self._step(t[:-1], np.diff(t),
                              context.get_discrete_state(self._x).CopyToVector(),
                              tuple(inputs), self._constants)
        accepted, _ = rk3_adjust(error, self.program.period_s, self._accuracy, self._max_step)
        if not accepted:
            raise RuntimeError(
                f"{self.get_name()}: an RK3 step between t={times[0]:.6f} s and "
                f"{times[-1]:.6f} s has an error estimate of {error:.3g}, above the accuracy "
                f"{self._accuracy:g}: Drake's simulator would take smaller steps than the "
                f"compiled group's one per period; {FIX} (or a looser accuracy, given to both "
                f"compile_diagram and simulate)")
        discrete_state.set_value(self._x, x)
        discrete_state.set_value(self._valid, np.full(1, times[-1]))

    def _check_time(self, context, name: str):
        """Refuses a read of output ``name`` at a time where X is not known (module
        docstring)."""
        t, valid = context.get_time(), context.get_discrete_state(self._valid).GetAtIndex(0)
        if not math.isnan(valid) and abs(t - valid) > 1e-9 * self.program.period_s:
            raise RuntimeError(
                f"{self.get_name()}: output {name!r} read at t={t:.9f} s, but the continuous "
                f"states it holds are those of t={valid:.9f} s (the group integrates between "
                f"its updates, every {self._ticks * self.program.period_s} s from 0): read it "
                f"then (a logger's period a multiple of that), or {FIX}")

    def set_member_state(self, context, name: str, value):
        """Sets the state of the member system ``name`` (its name in the original diagram:
        a continuous member's too, e.g. the plant's [q, v]) in this system's ``context``, and
        the state outputs with it."""
        nodes = [n for n in self.program.nodes if n.system.get_name() == name and n.state]
        if not nodes:
            raise KeyError(f"{name!r} is not a member with state of this compiled group")
        x = context.get_discrete_state(self._x).CopyToVector()
        lo, hi = nodes[0].state
        x[lo:hi] = np.asarray(value, dtype=float)
        context.SetDiscreteState(self._x, x)
        if self.program.integrates:                 # no state outputs: computed when read
            return
        y = self.module.state_outputs(x, self._constants)
        for group, lo, hi in self._y:
            context.SetDiscreteState(group, y[lo:hi])
