"""The compiled system: one Drake ``LeafSystem`` (float only) running a generated program.

Discrete state: group 0 is X, the members' states one after the other; then Y, the state
outputs one after the other, which ``DeclareStateOutputPort`` serves from C++ as one port
(``STATE_OUTPUTS``, split into the outputs in the compiled diagram). One periodic update per rate
(period, offset) of the members reads X and the inputs the members' updates read, calls the
generated ``update`` once for the members of that rate and stores X_next and every Y. Drake
calls the updates of the rates due at one instant with the same context, each writing into the
same next state, so every member reads the state and inputs of that instant. The outputs that
depend on inputs or the time are Python callbacks of the generated ``output_<k>`` functions,
with exactly the inputs they read (and X, the time) as prerequisites, so Drake sees the same
feedthrough as in the original diagram.

A default context holds each block's initial state and the Y of it. Set a member's state with
``set_member_state``, which recomputes Y (setting X alone would leave Y stale).

A group that integrates (``Program.integrates``) holds the continuous members' states at the
end of X. Its update at T advances X to T' = T + ``block_s`` (as Drake computes its own next
event; a whole number of one rate's period, the fastest by default) through the events Drake's
simulator would meet between: from each event time, the next one of every rate as Drake
computes it (``next_sample``, ``LeafSystem``'s ``GetNextSampleTime``), the earliest of them (or
T') next, with the rates whose next sample is exactly that time due there (floating point
times compared exactly, as Drake does). The generated ``update`` takes the discrete updates due
at each event and Drake's error-controlled RK3 between them, the sources it reads evaluated at
each event by Drake (each through a context of its own: a source reads only the time). So X
then holds what Drake's modular diagram holds at T' before the updates there, where the
loggers read it (Drake publishes before it updates). A second group holds T', the integrator's
ideal next step and the rates due at T' (NaN before the first update: X is the initial
state). Every output of X and the time is a state output, computed by the update at T' from
the new X (and by ``set_member_state`` at the time X holds), so a logger's publish at T' reads
it from C++; only outputs reading a kept source are computed when read. The states are not
known between updates, so the group refuses, with the fix named, a step that starts at any
other time (a per-step check: the simulator stopped there for another system's event, a
logger whose period is not a multiple of ``block_s``, which may have read the outputs; a run
that merely ends between updates is not refused, and its final context is up to ``block_s``
ahead), and a read of an output computed when read at another time. So is an integration whose
step Drake's error control would shrink below its minimum.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from exo_drake.compiler.program import Program
from exo_drake.kernels import kernel
from exo_drake.simulation import initial_step_target

FIX = "use the uncompiled diagram"
"""In the errors of a group that integrates."""

STATE_OUTPUTS = "state_outputs"
"""The group's one output port of Y, every state output one after the other (in the order of
``Program.state_outputs``): the compiled diagram splits it with a ``Demultiplexer``, so an
update stores Y with one write instead of one per output."""


class CompiledGroup(LeafSystem):
    """The fused group of a diagram (module docstring); ``program`` describes it and
    ``module`` is its generated code (``exo_drake.compiler.codegen``)."""

    def __init__(self, program: Program, module, step: tuple, block_s: float | None = None):
        """``step``: (max step, accuracy) of the simulation the integration must equal;
        ``block_s``: the time a group that integrates advances per update (module
        docstring; another group updates at each of its rates)."""
        LeafSystem.__init__(self)
        self.program, self.module = program, module
        self._max_step, self._accuracy = step
        self._block = block_s if block_s and program.integrates else program.period_s
        if not any(abs(self._block / p - round(self._block / p)) <= 1e-9
                   and round(self._block / p) >= 1 for p, _ in program.rates):
            raise ValueError(f"block_s={block_s!r} must be a whole number of one of the "
                             f"group's periods {[p for p, _ in program.rates]} s")
        self._constants = program.constants
        self._step = module.update
        self._inputs = [self.DeclareVectorInputPort(name, size)
                        for name, size, _ in program.inputs]
        self._x = self.DeclareDiscreteState(program.x0)
        if program.integrates:         # [T', ideal step, due at T' per rate]
            self._clock = self.DeclareDiscreteState(np.full(2 + len(program.rates), np.nan))
        self._nx, self._y = len(program.x0), None
        if program.state_outputs:       # Y, one group: split by a Demultiplexer (assemble)
            self._y = self.DeclareDiscreteState(self._outputs_of(0.0, program.x0))
            self.DeclareStateOutputPort(STATE_OUTPUTS, self._y)
        for k, out in enumerate(program.read_outputs):
            self._declare_read_output(out, getattr(module, f"output_{k}"))
        self._update_ports = [self._inputs[m] for m in program.update_inputs()]
        if program.integrates:        # a copy of each source it reads, with a context of its own
            copies = [(src[0].Clone(), src[1]) for _, _, src in (program.inputs[m]
                                                                 for m in program.update_inputs())]
            self._sources = [(copy, copy.get_output_port(k), copy.CreateDefaultContext())
                             for copy, k in copies]
            self._periods = np.array([p for p, _ in program.rates])
            self._offsets = np.array([o for _, o in program.rates])
            self.DeclarePeriodicDiscreteUpdateEvent(self._block, 0.0, self._integrate)
            self.DeclarePerStepDiscreteUpdateEvent(self._check_step)
            return
        for r, (period, offset) in enumerate(program.rates):
            due = np.arange(len(program.rates)) == r
            self.DeclarePeriodicDiscreteUpdateEvent(
                period, offset, lambda context, state, due=due: self._update(context, state, due))

    def _outputs_of(self, t: float, x) -> np.ndarray:
        """Y of X (at time t, in a group that integrates); NaN where an output cannot be
        computed (a division by zero at a default state, or at a state partly set by
        ``set_member_state``: set the other members' states too)."""
        try:
            if self.program.integrates:
                return self.module.state_outputs(t, x, self._constants)
            return self.module.state_outputs(x, self._constants)
        except ArithmeticError:
            return np.full(sum(out.size for out in self.program.state_outputs), np.nan)

    def _declare_read_output(self, out, function):
        ports = [self._inputs[m] for m in out.inputs]
        constants, x = self._constants, self._x

        def calc(context, output):
            if self.program.integrates:
                self._check_time(context, f"output {out.name!r} read")
            output.SetFromVector(function(
                context.get_time(), context.get_discrete_state(x).CopyToVector(),
                tuple(port.Eval(context) for port in ports), constants))
        tickets = {port.ticket() for port in ports}
        if out.reads_state:
            tickets.add(self.discrete_state_ticket(x))
        if out.reads_time:
            tickets.add(self.time_ticket())
        if self.program.integrates:
            tickets |= {self.discrete_state_ticket(self._clock), self.time_ticket()}
        self.DeclareVectorOutputPort(out.name, out.size, calc,
                                     prerequisites_of_calc=tickets or {self.nothing_ticket()})

    def _update(self, context, discrete_state, due):
        """The updates of the rates ``due`` (one, Drake calling one per rate due)."""
        out = self._step(context.get_time(), context.get_discrete_state(self._x).CopyToVector(),
                         discrete_state.get_vector(self._x).CopyToVector(),
                         tuple(port.Eval(context) for port in self._update_ports),
                         self._constants, due)
        nx = self._nx
        discrete_state.set_value(self._x, out[:nx])
        if self._y is not None:
            discrete_state.set_value(self._y, out[nx:])

    def _integrate(self, context, discrete_state):
        t = context.get_time()
        clock = context.get_discrete_state(self._clock).CopyToVector()
        if math.isnan(clock[0]):     # the first update: the rates whose first sample is t
            before = np.nextafter(t, -np.inf)
            due = np.array([next_sample(p, o, before) == t for p, o in self.program.rates])
            ideal = initial_step_target(self._max_step, self._accuracy)
        else:
            due, ideal = clock[2:] > 0.5, clock[1]
        times, dues, due_next = event_times(t, next_sample(self._block, 0.0, t), self._periods,
                                            self._offsets, due)
        inputs = []
        for _, port, source_context in self._sources:
            values = []
            for t_i in times[:-1]:
                source_context.SetTime(t_i)
                values.append(port.Eval(source_context))
            inputs.append(np.array(values))
        x, ideal, ok, y = self._step(times, dues,
                                     context.get_discrete_state(self._x).CopyToVector(),
                                     tuple(inputs), self._constants, ideal, self._max_step,
                                     self._accuracy)
        if not ok:
            raise RuntimeError(
                f"{self.get_name()}: between t={times[0]:.6f} s and {times[-1]:.6f} s the "
                f"error-controlled RK3 step (accuracy {self._accuracy:g}) fell below its "
                f"minimum (a NaN or a stiff state); {FIX}")
        discrete_state.set_value(self._x, x)
        discrete_state.set_value(self._clock, np.concatenate(([times[-1], ideal], due_next)))
        if self._y is not None:
            discrete_state.set_value(self._y, y)

    def _check_step(self, context, discrete_state):
        """Refuses a step from a time where X is not known (module docstring): the simulator
        stopped there for another system's event, which may have read the outputs."""
        self._check_time(context, "the simulator stopped for another system's event (which "
                                  "may have read its outputs)")

    def _check_time(self, context, what: str):
        """Refuses ``what`` (a read of an output, a step) at a time where X is not known
        (module docstring)."""
        t, valid = context.get_time(), context.get_discrete_state(self._clock).GetAtIndex(0)
        if not math.isnan(valid) and abs(t - valid) > 1e-9 * self.program.period_s:
            raise RuntimeError(
                f"{self.get_name()}: {what} at t={t:.9f} s, but the continuous "
                f"states it holds are those of t={valid:.9f} s (the group integrates between "
                f"its updates, every {self._block} s from 0): read it then (a logger's period "
                f"a multiple of that), or {FIX}")

    def _valid_time(self, context) -> float:
        """The time of the states X holds (module docstring)."""
        if not self.program.integrates:
            return context.get_time()
        valid = context.get_discrete_state(self._clock).GetAtIndex(0)
        return context.get_time() if math.isnan(valid) else valid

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
        if self._y is not None:
            context.SetDiscreteState(self._y, self._outputs_of(self._valid_time(context), x))


@kernel
def next_sample(period, offset, t):
    """The first sample time after t of a periodic event, as Drake computes it
    (``GetNextSampleTime`` of ``leaf_system.cc``)."""
    if t < offset:
        return offset
    k = math.ceil((t - offset) / period)
    after = offset + k * period
    return after if after > t else offset + (k + 1) * period


@kernel
def event_times(t, end, periods, offsets, due):
    """(the event times from t to the group's next update ``end``, the rates due at each but
    the last, the rates due at ``end``) as Drake's simulator meets them (module docstring):
    ``due`` the rates due at t."""
    n = 2
    for r in range(periods.shape[0]):
        n += int(math.ceil((end - t) / periods[r])) + 1
    times = np.empty(n)
    dues = np.zeros((n, periods.shape[0]), dtype=np.bool_)
    nexts = np.empty(periods.shape[0])
    times[0], dues[0] = t, due
    i = 0
    while True:
        for r in range(periods.shape[0]):
            nexts[r] = next_sample(periods[r], offsets[r], times[i])
        first = nexts.min()
        if first >= end:
            times[i + 1] = end
            return times[:i + 2].copy(), dues[:i + 1].copy(), nexts == end
        i += 1
        times[i] = first
        dues[i] = nexts == first
