"""Zhang et al.'s controller, Section 5's supervisor and the interaction sensor as one discrete
update: the lower-limb fast path where the whole loop is not one system (a joint-sensor or
actuator fault, meshcat; ``exo_drake.experiments.fused_leg_loop`` otherwise).

At every 1 kHz sample the modular loop (``exo_drake.experiments.lower_limb``) updates the
controller (``LegController``), the safety supervisor (``SafetySupervisor``) and, where the
robot estimates the interaction torque, the estimator (``InteractionTorqueEstimator``) as
separate systems reading one context; between samples the supervisor's safe torque is a Python
output the plant reads at every integrator stage, because a holding brake reads the joints'
state. Here one update does all of it with the same functions (``LegControlLaw.step``,
``supervise_kernel``, ``torque_parts_kernel``, ``interaction_estimate``) and stores what the safe
torque is made of as state: the passed command, the latched angles and which of the two the
joints receive. Drake's own (C++) systems then assemble the safe torque at every stage
(``add_fused_leg_controller``): a ``PortSwitch`` passes either the passed command (free, or zero
after an emergency stop) or the holding brake ``clip(brake_gain [q_latched, q, v], -limit,
limit)``, with no Python call between samples.

Equal to the modular loop to round-off (``tests/test_fused_leg.py``), with one documented
difference: the modular supervisor replaces a non-finite brake torque by zero, which here passes
as it is; it can only arise when the measured joint state itself is non-finite while the brake
holds (no fault of ``exo_drake.faults`` does that). Double only (as the supervisor); the modular
diagram stays the one to inspect and linearise.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import InputPortIndex, LeafSystem
from pydrake.systems.primitives import MatrixGain, Multiplexer, PortSwitch, Saturation

from exo_drake.control.variable_impedance import GAIN_NAMES, LegControlLaw, LegControllerParams
from exo_drake.robot.interaction_sensor import (
    InteractionSensorParams,
    interaction_estimate,
    sensor_noise,
)
from exo_drake.robot.plants import TwoLinkParams
from exo_drake.robot.safety import (
    SafetyParams,
    brake_gain,
    stop_events,
    supervise_kernel,
    supervise_limits,
    torque_parts_kernel,
)


class FusedLegController(LeafSystem):
    """``LegController`` and ``SafetySupervisor`` in one update at ``params.period_s``.

    Inputs: ``joint_state`` (4, measured), ``desired_state`` (6), ``interaction_torque`` (2, N m),
    ``estop`` (1). Outputs, served from state: ``passed_torque`` (2, N m), ``latched_angle``
    (2, rad) and ``torque_selector`` (the ``PortSwitch`` input that receives the joints' torque:
    ``selector_ports`` = (that of the passed torque, that of the brake)); and ``gains`` (14) as
    ``LegController``. ``events(root_context)`` lists the stops as ``SafetySupervisor.events``
    does. The rest of the state is one group, read and written once per sample: [the
    controller's torque command (2), its law's state, the latch (8), the consistency window (8),
    the previous velocity (2, with a sensor)].

    ``sensor`` = (the robot's model, ``InteractionSensorParams``, run duration): the interaction
    torque estimator (``InteractionTorqueEstimator``) joins the update too. The
    ``interaction_torque`` input is then replaced by ``motor_torque`` (2, N m: the torque the
    joint sensors read), and an ``interaction_torque`` output gives the estimate, computed as the
    estimator computes it.
    """

    def __init__(self, params: LegControllerParams, model: TwoLinkParams,
                 safety: SafetyParams, selector_ports: tuple[InputPortIndex, InputPortIndex],
                 sensor: tuple[TwoLinkParams, InteractionSensorParams, float] | None = None):
        super().__init__()
        periods = {"safety.period_s": safety.period_s}
        if sensor is not None:
            periods["sensor.period_s"] = sensor[1].period_s
        for name, period in periods.items():
            if period != params.period_s:
                raise ValueError(f"the fast path updates the controller, the supervisor and the "
                                 f"interaction sensor together: {name}={period} must equal the "
                                 f"controller's period_s={params.period_s}")
        n = len(safety.lower_rad)
        if n != 2:
            raise ValueError(f"safety.lower_rad={safety.lower_rad!r}: the leg has 2 joints")
        self.params, self.model, self.safety = params, model, safety
        self.law = LegControlLaw(params, model)
        self._ports = selector_ports
        self._limits = supervise_limits(safety)
        self._x = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._d = self.DeclareVectorInputPort("desired_state", 6)
        self._stop = self.DeclareVectorInputPort("estop", 1)
        law = self.law.initial_state()
        self._law_end = n + law.size      # memory: [command, law, latch, window, v_prev]
        self._rules_end = self._law_end + 4 * n + 3 * n + 2
        self._memory = self.DeclareDiscreteState(np.concatenate(
            [np.zeros(n), law, np.zeros(self._rules_end - self._law_end),
             np.zeros(n if sensor is not None else 0)]))
        self._sensor = sensor
        if sensor is None:
            self._f = self.DeclareVectorInputPort("interaction_torque", n)
        else:
            self._noise = sensor_noise(sensor[1], sensor[2])
            self._tau = self.DeclareVectorInputPort("motor_torque", n)
            self.DeclareVectorOutputPort(
                "interaction_torque", n, lambda c, o: o.SetFromVector(self._estimate(c)),
                prerequisites_of_calc={self._x.ticket(), self._tau.ticket(),
                                       self.discrete_state_ticket(self._memory)})
        self._passed = self.DeclareDiscreteState(n)
        self._angle = self.DeclareDiscreteState(n)
        self._selector = self.DeclareAbstractState(AbstractValue.Make(selector_ports[0]))
        self.DeclarePeriodicUnrestrictedUpdateEvent(params.period_s, 0.0, self._update)
        for name, group in (("passed_torque", self._passed), ("latched_angle", self._angle),
                            ("torque_selector", self._selector)):
            self.DeclareStateOutputPort(name, group)
        self.DeclareVectorOutputPort(
            "gains", 2 * len(GAIN_NAMES), lambda c, o: o.SetFromVector(self.law.gains(
                c.get_discrete_state(self._memory).get_value()[n:self._law_end]).ravel()),
            prerequisites_of_calc={self.discrete_state_ticket(self._memory)})

    def _update(self, context, state):
        n, end = 2, self._law_end
        memory = context.get_discrete_state(self._memory).get_value()
        x = self._x.Eval(context)
        # the supervisor checks the command held before this sample, as in the modular loop
        rules = supervise_kernel(memory[end:end + 4 * n], memory[end + 4 * n:self._rules_end],
                                 context.get_time(), memory[:n], x,
                                 self._stop.Eval(context)[0], self._limits)
        latch = rules[:4 * n]
        if self._sensor is None:
            tau_int, v_prev = self._f.Eval(context), memory[:0]
        else:
            tau_int, v_prev = self._estimate(context), x[n:]
        tau, law_next = self.law.step(memory[n:end], x[:n], x[n:], self._d.Eval(context),
                                      tau_int)
        passed, limit = torque_parts_kernel(latch, tau, self.safety.torque_limit_Nm)
        new = state.get_mutable_discrete_state()
        new.set_value(self._memory, np.concatenate([tau, law_next, rules, v_prev]))
        new.set_value(self._passed, passed)
        new.set_value(self._angle, latch[3 * n:])
        state.get_mutable_abstract_state(self._selector).set_value(
            self._ports[1] if limit[0] > 0 else self._ports[0])

    def _estimate(self, context):
        model, params, _ = self._sensor
        return interaction_estimate(
            model, params.period_s, self._noise, context.get_time(), self._x.Eval(context),
            context.get_discrete_state(self._memory).get_value()[self._rules_end:],
            self._tau.Eval(context))

    def set_previous_velocity(self, context, v):
        """Sets the velocity the sensor's first sample differences against (the initial one)."""
        memory = context.get_discrete_state(self._memory).get_value().copy()
        memory[self._rules_end:] = v
        context.SetDiscreteState(self._memory, memory)

    def events(self, root_context) -> list[dict]:
        """The latched stops recorded in the diagram's root context: time, joint, cause."""
        memory = self.GetMyContextFromRoot(root_context).get_discrete_state(
            self._memory).get_value()
        return stop_events(memory[self._law_end:self._law_end + 8])


def add_fused_leg_controller(builder, params: LegControllerParams, model: TwoLinkParams,
                             safety: SafetyParams, joint_state, sensor=None):
    """Adds a ``FusedLegController`` (``sensor``: as there) and the systems that assemble its safe
    torque (module docstring) from the measured ``joint_state`` port. Returns (the controller,
    the safe-torque port)."""
    n = 2
    switch = builder.AddNamedSystem("safe_torque", PortSwitch(n))
    passed, braked = switch.DeclareInputPort("passed"), switch.DeclareInputPort("brake")
    ctrl = builder.AddNamedSystem("controller", FusedLegController(
        params, model, safety, (passed.get_index(), braked.get_index()), sensor))
    builder.Connect(joint_state, ctrl.GetInputPort("joint_state"))
    builder.Connect(ctrl.GetOutputPort("torque_selector"), switch.get_port_selector_input_port())
    builder.Connect(ctrl.GetOutputPort("passed_torque"), passed)
    brake_in = builder.AddNamedSystem("brake_inputs", Multiplexer([n, 2 * n]))
    builder.Connect(ctrl.GetOutputPort("latched_angle"), brake_in.get_input_port(0))
    builder.Connect(joint_state, brake_in.get_input_port(1))
    brake = builder.AddNamedSystem("brake", MatrixGain(brake_gain(safety)))
    builder.Connect(brake_in.get_output_port(), brake.get_input_port())
    limit = np.full(n, safety.torque_limit_Nm)
    clip = builder.AddNamedSystem("brake_limit", Saturation(-limit, limit))
    builder.Connect(brake.get_output_port(), clip.get_input_port())
    builder.Connect(clip.get_output_port(), braked)
    return ctrl, switch.get_output_port()
