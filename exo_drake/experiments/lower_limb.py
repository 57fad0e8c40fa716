"""Zhang et al. 2022 Sections 4-5 as one closed loop per controller, with a human who acts.

    human intent (normative gait) -> human motor control -> human leg --straps-- exoskeleton
    desired gait -> controller (one of four) -> safety supervisor (Section 5) -> exoskeleton motors
    exoskeleton joint sensors -> interaction torque estimate (sensor minus model) -> controller

The human (``human_model="active"``, default) is a leg of its own (thigh and shank, Winter at
70 kg) in the same continuous MultibodyPlant as the exoskeleton, hinged about the same axes and
coupled to it only through the straps of eqs (6)-(8) (``exo_drake.robot.straps``). It moves by its
own motor control (``exo_drake.human.motor_control``): it intends the normative gait, knows its
own leg's dynamics, feeds back its sensed error after a neural delay, and has only ``strength``
of a healthy person's torque. The exoskeleton's controllers read the desired gait (the training
trajectory, the same normative gait), the measured joint state and the interaction torque as the
robot measures it (``exo_drake.robot.interaction_sensor``); their model is the exoskeleton plus
the estimated leg, as in eq (3), with the scenario's model error (``model_mass_scale``,
default 0.8: 20 % light). The plant has unmodelled viscous joint friction ``friction_Nms`` and a
bounded disturbance on the exoskeleton's joints, identical for all controllers.

Variants: ``human_model="kinematic"`` is the loop before the human acted (the leg's mass rides on
the exoskeleton links and theta_h = theta_d, the controllers reading the true coupling torque);
``"none"`` is the exoskeleton walking the gait alone, unloaded (Figs 14-15's red line).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    Sine,
)
from pydrake.trajectories import PiecewisePolynomial

from exo_drake.piecewise import trajectory_source
from exo_drake.control.variable_impedance import (
    CONTROLLERS,
    GAIN_NAMES,
    LegController,
    LegControllerParams,
)
from exo_drake.faults import SEMG_FAULTS, SENSOR_FAULTS, Fault, SignalFault
from exo_drake.human.gait import SPEEDS, gait_source, gait_trajectory
from exo_drake.human.motor_control import HumanParams, add_human_motor_control
from exo_drake.params import (
    check_choice,
    check_fits_in_memory,
    check_integer,
    check_positive,
    check_range,
    check_size,
)
from exo_drake.robot.interaction_sensor import InteractionSensorParams, InteractionTorqueEstimator
from exo_drake.robot.plants import (
    add_coupled_plant,
    add_ghost,
    add_plant,
    human_leg_params,
    lower_limb_exo_params,
    lower_limb_params,
)
from exo_drake.robot.safety import SafetyParams, SafetySupervisor, motor_current, stop_events
from exo_drake.robot.straps import StrapParams, add_straps
from exo_drake.simulation import DEFAULT_MAX_WALL_S, Built, find_logs, only_what_was_computed
from exo_drake.stats import high_frequency_rms

HUMAN_MODELS = ("active", "kinematic", "none")
SAFE_INTERACTION_TORQUE_NM = 30.0
"""The strap torque a stop must not push the human past (argued: about the peak hip torque of
normal swing, well under the 200 N m the device may apply, Section 5.2)."""
CHATTER_CUTOFF_HZ, CHATTER_EDGE_S = 5.0, 0.25
"""Chatter: torque above 5 Hz (a 3.5 s cycle's 15th harmonic: 4.3 Hz), the run's ends left out."""


LOG_PERIOD_S = 0.005
"""The loggers' period (s): a compiled run's group advances one of it per update."""

BYTES_PER_SIMULATED_S = 1e6
"""Memory a simulated second of this loop takes, its build and logs together (bytes; about
0.5 MB measured for the build, doubled for the logs and headroom): ``cycles`` is checked against
the machine's memory with it before anything is allocated."""


@dataclasses.dataclass(frozen=True)
class LowerLimbScenario:
    """The Section 4 comparison's shared conditions."""

    cycles: int = 2
    cycle_s: float = 3.5
    speed: str = "Free"
    human_model: str = "active"
    human: HumanParams = HumanParams()
    straps: StrapParams = StrapParams()
    sensor: InteractionSensorParams = InteractionSensorParams()
    model_mass_scale: list[float] = dataclasses.field(default_factory=lambda: [0.8, 0.8])
    model_inertia_scale: list[float] = dataclasses.field(default_factory=lambda: [0.8, 0.8])
    plant_mass_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    friction_Nms: list[float] = dataclasses.field(default_factory=lambda: [1.0, 0.5])
    disturbance_amplitude_Nm: float = 1.0
    disturbance_frequency_rad_s: float = 3.0
    estop_at_s: float = -1.0
    """Time at which the emergency switch is pressed; negative: never."""
    controller: LegControllerParams = LegControllerParams()
    safety: SafetyParams = SafetyParams()
    max_wall_s: float = DEFAULT_MAX_WALL_S
    """Wall-time budget of each simulation (s); past it a run stops with status ``stalled``."""

    def __post_init__(self):
        check_integer("cycles", self.cycles, 1)
        check_positive("max_wall_s", self.max_wall_s)
        check_positive("cycle_s", self.cycle_s)
        check_fits_in_memory("cycles", self.cycles, BYTES_PER_SIMULATED_S * self.cycle_s,
                             "cycle")
        check_choice("speed", self.speed, set(SPEEDS))
        check_choice("human_model", self.human_model, set(HUMAN_MODELS))
        for f in ("model_mass_scale", "model_inertia_scale", "plant_mass_scale",
                  "friction_Nms"):
            check_size(f, getattr(self, f), 2)
        check_positive("model_mass_scale", self.model_mass_scale)
        check_positive("model_inertia_scale", self.model_inertia_scale)
        check_positive("plant_mass_scale", self.plant_mass_scale)
        check_range("friction_Nms", self.friction_Nms, 0.0)
        check_range("disturbance_amplitude_Nm", self.disturbance_amplitude_Nm, 0.0)
        check_range("disturbance_frequency_rad_s", self.disturbance_frequency_rad_s, 0.0)
        check_range("estop_at_s", self.estop_at_s)

    @property
    def duration_s(self) -> float:
        return self.cycles * self.cycle_s

    @property
    def k_imp(self) -> float:
        return self.straps.stiffness_Nm_per_rad


def build_lower_limb(s: LowerLimbScenario, kind: str, *, meshcat=None,
                     log_period_s: float = LOG_PERIOD_S, fault: Fault = Fault(),
                     desired_posture=None, with_safety: bool = True) -> Built:
    """The closed loop with controller ``kind`` (one of ``CONTROLLERS``), one system per block:
    the diagram to inspect and linearise, and the one ``exo_drake.compiler`` compiles into one
    fast system for a run (``exo_drake.compiler.built.compile_built``).

    ``fault``: a joint-sensor or actuator fault (``exo_drake.faults``). ``desired_posture``: the
    gait and the human's intent held at this posture instead of walking. ``with_safety=False``
    leaves the supervisor out (it is double only; for linearisation). ``meshcat``: draw the
    loop live there (the plant is then wired to a ``SceneGraph``, which keeps it out of a
    compiled group; a recording of any run is drawn from its logs instead,
    ``exo_drake.robot.replay``).
    """
    check_choice("kind", kind, set(CONTROLLERS))
    if fault.kind in SEMG_FAULTS:
        raise ValueError(f"fault kind={fault.kind!r}: the lower-limb scenario has no sEMG")
    builder = DiagramBuilder()
    drawn = meshcat is not None
    n = 2
    systems = {}
    if desired_posture is None:
        gait = builder.AddSystem(gait_source(s.speed, s.cycle_s, s.cycles))
    else:
        gait = builder.AddNamedSystem("desired_gait", ConstantVectorSource(
            _held_posture(desired_posture)))
    intent = _intent(s, desired_posture)

    # plant: the exoskeleton with the human leg strapped to it, or the combined chain
    human_torque = strap = None
    if s.human_model == "kinematic":
        plant, scene_graph = add_plant(builder, lower_limb_params().scaled(
            s.plant_mass_scale, s.plant_mass_scale), with_scene_graph=drawn)
        exo_state = plant.get_state_output_port()
        exo_actuation = plant.get_actuation_input_port()
        human_state = None
    else:
        human = human_leg_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
        exo = lower_limb_exo_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
        if s.human_model == "active":
            plant, scene_graph, exo_i, human_i = add_coupled_plant(builder, exo, human,
                                                                   with_scene_graph=drawn)
            human_state = plant.get_state_output_port(human_i)
            exo_state = plant.get_state_output_port(exo_i)
            exo_actuation = plant.get_actuation_input_port(exo_i)
            strap, reaction = add_straps(builder, exo_state, human_state, s.straps)
            motor = add_human_motor_control(builder, human, s.human, intent, human_state)
            systems["intent"] = motor["intent"]
            human_torque = motor["torque"]
            human_total = builder.AddNamedSystem("human_joint_torque", Adder(2, n))
            builder.Connect(human_torque, human_total.get_input_port(0))
            builder.Connect(reaction, human_total.get_input_port(1))
            builder.Connect(human_total.get_output_port(), plant.get_actuation_input_port(human_i))
        else:
            plant, scene_graph = add_plant(builder, exo, with_scene_graph=drawn)
            exo_state = plant.get_state_output_port()
            exo_actuation = plant.get_actuation_input_port()
            human_state = None
    state_split = builder.AddNamedSystem("exo_state_split", Demultiplexer([n, n]))
    builder.Connect(exo_state, state_split.get_input_port())

    measured = exo_state
    if fault.kind in SENSOR_FAULTS:
        sensor = builder.AddNamedSystem("joint_sensor_fault", SignalFault(2 * n, fault,
                                                                           s.duration_s))
        builder.Connect(measured, sensor.get_input_port())
        measured = sensor.get_output_port()
    model = lower_limb_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    params = dataclasses.replace(s.controller, kind=kind, k_imp=s.k_imp)
    safety = estop = None
    # the robot estimates the interaction torque (sensor minus model) unless it reads the
    # straps (a load cell, or the kinematic human's coupling read directly)
    estimated = _estimated(s)
    sensor_model = lower_limb_exo_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    ctrl = builder.AddNamedSystem("controller", LegController(params, model))
    builder.Connect(measured, ctrl.GetInputPort("joint_state"))
    applied = ctrl.GetOutputPort("torque_command")
    builder.Connect(gait.get_output_port(), ctrl.GetInputPort("desired_state"))
    if with_safety:
        safety = builder.AddNamedSystem("safety", SafetySupervisor(s.safety))
        estop = builder.AddNamedSystem("estop_switch", _estop_source(s))
        builder.Connect(applied, safety.GetInputPort("torque_command"))
        builder.Connect(measured, safety.GetInputPort("joint_state"))
        builder.Connect(estop.get_output_port(), safety.GetInputPort("estop"))
        applied = safety.GetOutputPort("safe_torque")
    safe_torque = applied
    if fault.kind == "actuator_loss":
        actuator = builder.AddNamedSystem("actuator_fault", SignalFault(n, fault, s.duration_s))
        builder.Connect(applied, actuator.get_input_port())
        applied = actuator.get_output_port()

    if s.human_model == "kinematic":
        # eqs (7)-(8) with theta_h = theta_d, read directly by the controller
        coupling_in = builder.AddNamedSystem("coupling_inputs", Multiplexer([6, 4]))
        builder.Connect(gait.get_output_port(), coupling_in.get_input_port(0))
        builder.Connect(exo_state, coupling_in.get_input_port(1))
        k = s.k_imp * np.eye(n)
        z = np.zeros((n, n))
        coupling = builder.AddNamedSystem("human_machine_coupling", MatrixGain(
            np.hstack([k, z, z, -k, z])))
        builder.Connect(coupling_in.get_output_port(), coupling.get_input_port())
        strap = measured_interaction = coupling.get_output_port()
    elif not estimated:
        measured_interaction = strap
        if s.sensor.noise_Nm > 0:
            raise ValueError("sensor.noise_Nm > 0 is modelled for sensor.source='estimate' only")
    else:
        estimator = builder.AddNamedSystem("interaction_sensor", InteractionTorqueEstimator(
            sensor_model, s.sensor, s.duration_s))
        builder.Connect(measured, estimator.GetInputPort("joint_state"))
        builder.Connect(applied, estimator.GetInputPort("motor_torque"))
        measured_interaction = estimator.GetOutputPort("interaction_torque")
        systems["interaction_sensor"] = estimator
    builder.Connect(measured_interaction, ctrl.GetInputPort("interaction_torque"))

    friction = builder.AddNamedSystem("joint_friction", MatrixGain(-np.diag(s.friction_Nms)))
    builder.Connect(state_split.get_output_port(1), friction.get_input_port())
    disturbance = builder.AddNamedSystem("disturbance", Sine(
        [s.disturbance_amplitude_Nm] * n, [s.disturbance_frequency_rad_s] * n, [0.0, 1.0], True))
    inputs = [applied, friction.get_output_port(), disturbance.get_output_port(0)]
    if strap is not None:
        inputs.append(strap)
    total = builder.AddNamedSystem("exo_joint_torque", Adder(len(inputs), n))
    for i, port in enumerate(inputs):
        builder.Connect(port, total.get_input_port(i))
    builder.Connect(total.get_output_port(), exo_actuation)

    systems.update({"plant": plant, "scene_graph": scene_graph, "controller": ctrl,
                    "safety": safety, "safety_params": s.safety, "estop": estop, "gait": gait})
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
        systems["visualizer"] = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
        source = systems.get("intent", gait)
        split = builder.AddNamedSystem("ghost_positions", Demultiplexer([n, 2 * n]))
        builder.Connect(source.get_output_port(), split.get_input_port())
        systems["ghost"] = add_ghost(builder, scene_graph, human_leg_params(),
                                     split.get_output_port(0))
    if strap is None:      # unloaded: nothing strapped, the true interaction torque is zero
        strap = builder.AddNamedSystem("no_straps", ConstantVectorSource(np.zeros(n))
                                       ).get_output_port()
    log = {
        "state": exo_state, "desired": gait.get_output_port(), "interaction_torque": strap,
        "measured_interaction_torque": measured_interaction, "exo_torque": applied,
        "gains": ctrl.GetOutputPort("gains"),
    }
    if human_state is not None:
        log.update({"human_state": human_state, "human_torque": human_torque,
                    "intent": systems["intent"].get_output_port()})
    if safety is not None:
        log["safe_torque"] = safe_torque
    loggers = {k: LogVectorOutput(port, builder, log_period_s) for k, port in log.items()}
    diagram = builder.Build()
    diagram.set_name(f"lower_limb_{kind}")
    return Built(diagram, systems, loggers)


def _held_posture(posture) -> np.ndarray:
    """The desired state [theta_d, 0, 0] of the gait held at ``posture``."""
    return np.concatenate([np.asarray(posture, float), np.zeros(4)])


def _intent(s: LowerLimbScenario, desired_posture):
    """The human's intent: the gait (scaled by ``intent_scale``), or held at the posture."""
    if desired_posture is None:
        return gait_trajectory(s.speed, s.cycle_s, s.cycles, s.human.intent_scale)
    posture = np.asarray(desired_posture, float)
    return PiecewisePolynomial.CubicShapePreserving(
        [0.0, s.duration_s / 2, s.duration_s], np.column_stack([posture] * 3), True)


def _estop_trajectory(s: LowerLimbScenario):
    """The emergency switch as a trajectory: a step to 1 at ``estop_at_s``, or None (never)."""
    if s.estop_at_s < 0:
        return None
    t = max(s.estop_at_s, 1e-6)
    return PiecewisePolynomial.ZeroOrderHold([0.0, t, t + s.duration_s + 1.0],
                                             np.array([[0.0, 1.0, 1.0]]))


def _estop_source(s: LowerLimbScenario):
    """The emergency switch: 0, or a step to 1 at ``estop_at_s``."""
    step = _estop_trajectory(s)
    return ConstantVectorSource([0.0]) if step is None else trajectory_source(step)


def _estimated(s: LowerLimbScenario) -> bool:
    """Whether the robot estimates the interaction torque (sensor minus model) rather than read
    the straps (a load cell) or the kinematic human's coupling directly."""
    return s.human_model == "none" or (s.human_model == "active"
                                       and s.sensor.source == "estimate")


def set_posture(built: Built, context, q, v=(0.0, 0.0)):
    """Puts the exoskeleton (and the human leg, if any) at joint angles q, velocities v."""
    plant = built.systems["plant"]
    pc = plant.GetMyMutableContextFromRoot(context)
    k = plant.num_positions() // 2
    plant.SetPositions(pc, np.tile(np.asarray(q, float), k))
    plant.SetVelocities(pc, np.tile(np.asarray(v, float), k))
    if "interaction_sensor" in built.systems:
        sensor = built.systems["interaction_sensor"]
        sensor.set_previous_velocity(sensor.GetMyMutableContextFromRoot(context), v)


def initial_context(built: Built, s: LowerLimbScenario):
    """A context with the leg on the gait at t = 0: theta = theta_d(0), theta' = theta_d'(0).

    The human leg starts on its intent; with ``intent_scale`` = 1 that is the same pose.
    """
    ctx = built.diagram.CreateDefaultContext()
    gait = built.systems["gait"]
    d = gait.get_output_port().Eval(gait.GetMyContextFromRoot(ctx))
    set_posture(built, ctx, d[:2], d[2:4])
    if "intent" in built.systems:
        src = built.systems["intent"]
        i = src.get_output_port().Eval(src.GetMyContextFromRoot(ctx))
        plant = built.systems["plant"]
        pc = plant.GetMyMutableContextFromRoot(ctx)
        q, v = plant.GetPositions(pc), plant.GetVelocities(pc)
        q[2:], v[2:] = i[:2], i[2:4]
        plant.SetPositions(pc, q)
        plant.SetVelocities(pc, v)
    return ctx


def _rms(x, axis=0):
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=axis))


def metrics(built: Built, result) -> dict:
    """Sections 4-5's figures of merit for one controller's run (angles in degrees).

    ``max_error_deg``: exoskeleton against human (the paper's measure; the desired gait for the
    kinematic human, the exoskeleton's own gait when unloaded). ``max_error_to_intent_deg``: the
    human leg against its own intent (active human; else the exoskeleton against the gait).
    Torques are RMS over the run; the interaction torque is the true strap torque, its estimate's
    error is reported beside it; ``gain_ranges`` gives [min, max] of each controller gain and of
    the compensation torque per joint; ``chatter_rms_Nm`` the exoskeleton torque's above 5 Hz.
    """
    logs = find_logs(built, result.context)
    events = (stop_events(built.state_of("safety", result.context),
                          len(built.systems["safety_params"].lower_rad))
              if built.systems["safety"] is not None else [])
    bookkeeping = {"status": result.status, "message": result.message,
                   "safety_stops": len(events), "safety_events": events,
                   "wall_time_s": result.wall_time_s, "realtime_factor": result.realtime_factor}
    if logs["state"].num_samples() < 2:
        return only_what_was_computed(bookkeeping, result)
    exo_q = logs["state"].data()[:2]
    human_q = logs["human_state"].data()[:2] if "human_state" in logs else logs["desired"].data()[
        :2]
    intent_q = logs["intent"].data()[:2] if "intent" in logs else logs["desired"].data()[:2]
    e = np.rad2deg(exo_q - human_q).T
    e_intent = np.rad2deg((human_q if "human_state" in logs else exo_q) - intent_q).T
    tau_int = logs["interaction_torque"].data().T
    tau_meas = logs["measured_interaction_torque"].data().T
    gains = logs["gains"].data().reshape(len(GAIN_NAMES), 2, -1)
    out = bookkeeping | {
        "max_error_deg": np.max(np.abs(e), axis=0),
        "rms_error_deg": _rms(e),
        "max_error_to_intent_deg": np.max(np.abs(e_intent), axis=0),
        "rms_exo_torque_Nm": _rms(logs["exo_torque"].data(), axis=1),
        "max_abs_exo_torque_Nm": np.max(np.abs(logs["exo_torque"].data()), axis=1),
        "rms_human_torque_Nm": (_rms(logs["human_torque"].data(), axis=1) if "human_torque"
                                in logs else [0.0, 0.0]),
        "mean_abs_interaction_torque_Nm": np.mean(np.abs(tau_int), axis=0),
        "max_abs_interaction_torque_Nm": np.max(np.abs(tau_int), axis=0),
        "interaction_estimate_rms_error_Nm": _rms(tau_meas - tau_int),
        "chatter_rms_Nm": high_frequency_rms(logs["exo_torque"].data(), 1.0 / np.mean(np.diff(
            logs["exo_torque"].sample_times())), CHATTER_CUTOFF_HZ, CHATTER_EDGE_S),
        "gain_ranges": {name: [[float(gains[i, j].min()), float(gains[i, j].max())]
                               for j in range(2)] for i, name in enumerate(GAIN_NAMES)},
    }
    if "safe_torque" in logs:
        out["max_motor_current_A"] = np.max(motor_current(
            built.systems["safety_params"], logs["safe_torque"].data()), axis=1)
    return only_what_was_computed(out, result)
