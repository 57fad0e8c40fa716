"""Zhang et al. 2022 Section 4 as one closed loop per controller, on the same plant and gait.

desired human gait (Schwartz 2008, 3.5 s cycle) -> controller (one of four) -> safety supervisor
(Section 5) -> lower-limb exoskeleton + leg plant, with the human-machine coupling
tau_int = K_imp (theta_h - theta), K_imp = 17 N m/rad (eqs (6)-(8)), acting on the exoskeleton and
measured by the joint torque sensors.

The human leads: theta_h is the normative gait, and the human's muscles act on the coupled limb
only through the straps (the leg's mass rides on the exoskeleton links, a rehabilitation setting).
Model uncertainty, the paper's premise: every controller's model of the limb has masses and
inertias scaled by ``model_mass_scale`` (default 0.8: 20 % light), and the plant has unmodelled
viscous joint friction ``friction_Nms`` and a bounded disturbance, identical for all controllers.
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

from exo_drake.faults import SEMG_FAULTS, SENSOR_FAULTS, Fault, SignalFault
from exo_drake.human.gait import SPEEDS, gait_source
from exo_drake.params import check_choice, check_positive, check_range
from exo_drake.robot.plants import add_plant, lower_limb_params
from exo_drake.robot.safety import SafetyParams, SafetySupervisor
from exo_drake.simulation import Built
from exo_drake.control.variable_impedance import CONTROLLERS, LegController, LegControllerParams


@dataclasses.dataclass(frozen=True)
class LowerLimbScenario:
    """The Section 4 comparison's shared conditions."""

    cycles: int = 2
    cycle_s: float = 3.5
    speed: str = "Free"
    k_imp: float = 17.0
    model_mass_scale: list[float] = dataclasses.field(default_factory=lambda: [0.8, 0.8])
    model_inertia_scale: list[float] = dataclasses.field(default_factory=lambda: [0.8, 0.8])
    plant_mass_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    friction_Nms: list[float] = dataclasses.field(default_factory=lambda: [1.0, 0.5])
    disturbance_amplitude_Nm: float = 1.0
    disturbance_frequency_rad_s: float = 3.0
    controller: LegControllerParams = LegControllerParams()
    safety: SafetyParams = SafetyParams()

    def __post_init__(self):
        check_range("cycles", self.cycles, 1)
        check_positive("cycle_s", self.cycle_s)
        check_choice("speed", self.speed, set(SPEEDS))
        check_positive("k_imp", self.k_imp)
        check_positive("model_mass_scale", self.model_mass_scale)
        check_positive("model_inertia_scale", self.model_inertia_scale)
        check_positive("plant_mass_scale", self.plant_mass_scale)
        check_range("friction_Nms", self.friction_Nms, 0.0)
        check_range("disturbance_amplitude_Nm", self.disturbance_amplitude_Nm, 0.0)

    @property
    def duration_s(self) -> float:
        return self.cycles * self.cycle_s


def build_lower_limb(s: LowerLimbScenario, kind: str, *, meshcat=None,
                     log_period_s: float = 0.005, fault: Fault = Fault(),
                     desired_posture=None, with_safety: bool = True) -> Built:
    """The closed loop with controller ``kind`` (one of ``CONTROLLERS``).

    ``fault``: a joint-sensor or actuator fault (``exo_drake.faults``). ``desired_posture``: hold
    the human at this posture instead of walking. ``with_safety=False`` leaves the supervisor out
    (it is double only; for linearisation).
    """
    check_choice("kind", kind, set(CONTROLLERS))
    if fault.kind in SEMG_FAULTS:
        raise ValueError(f"fault kind={fault.kind!r}: the lower-limb scenario has no sEMG")
    builder = DiagramBuilder()
    plant_params = lower_limb_params().scaled(s.plant_mass_scale, s.plant_mass_scale)
    plant, scene_graph = add_plant(builder, plant_params)
    model = lower_limb_params().scaled(s.model_mass_scale, s.model_inertia_scale)
    n = 2
    state_split = builder.AddNamedSystem("state_split", Demultiplexer([n, n]))
    builder.Connect(plant.get_state_output_port(), state_split.get_input_port())

    if desired_posture is None:
        gait = builder.AddSystem(gait_source(s.speed, s.cycle_s, s.cycles))
    else:
        gait = builder.AddNamedSystem("desired_gait", ConstantVectorSource(
            np.concatenate([np.asarray(desired_posture, float), np.zeros(2 * n)])))
    gait_split = builder.AddNamedSystem("gait_split", Demultiplexer([n, 2 * n]))
    builder.Connect(gait.get_output_port(), gait_split.get_input_port())

    # eqs (7)-(8): tau_int = K_imp (theta_h - theta)
    coupling_in = builder.AddNamedSystem("coupling_inputs", Multiplexer([n, n]))
    builder.Connect(gait_split.get_output_port(0), coupling_in.get_input_port(0))
    builder.Connect(state_split.get_output_port(0), coupling_in.get_input_port(1))
    eye = np.eye(n)
    coupling = builder.AddNamedSystem("human_machine_coupling", MatrixGain(
        np.hstack([s.k_imp * eye, -s.k_imp * eye])))
    builder.Connect(coupling_in.get_output_port(), coupling.get_input_port())

    measured = plant.get_state_output_port()
    if fault.kind in SENSOR_FAULTS:
        sensor = builder.AddNamedSystem("joint_sensor_fault", SignalFault(2 * n, fault,
                                                                           s.duration_s))
        builder.Connect(measured, sensor.get_input_port())
        measured = sensor.get_output_port()
    params = dataclasses.replace(s.controller, kind=kind, k_imp=s.k_imp)
    ctrl = builder.AddNamedSystem("controller", LegController(params, model))
    builder.Connect(measured, ctrl.GetInputPort("joint_state"))
    builder.Connect(gait.get_output_port(), ctrl.GetInputPort("desired_state"))
    builder.Connect(coupling.get_output_port(), ctrl.GetInputPort("interaction_torque"))

    applied = ctrl.GetOutputPort("torque_command")
    safety = estop = None
    if with_safety:
        safety = builder.AddNamedSystem("safety", SafetySupervisor(s.safety))
        estop = builder.AddNamedSystem("estop_switch", ConstantVectorSource([0.0]))
        builder.Connect(applied, safety.GetInputPort("torque_command"))
        builder.Connect(measured, safety.GetInputPort("joint_state"))
        builder.Connect(estop.get_output_port(), safety.GetInputPort("estop"))
        applied = safety.GetOutputPort("safe_torque")
    if fault.kind == "actuator_loss":
        actuator = builder.AddNamedSystem("actuator_fault", SignalFault(n, fault, s.duration_s))
        builder.Connect(applied, actuator.get_input_port())
        applied = actuator.get_output_port()

    friction = builder.AddNamedSystem("joint_friction", MatrixGain(-np.diag(s.friction_Nms)))
    builder.Connect(state_split.get_output_port(1), friction.get_input_port())
    disturbance = builder.AddNamedSystem("disturbance", Sine(
        [s.disturbance_amplitude_Nm] * n, [s.disturbance_frequency_rad_s] * n, [0.0, 1.0], True))
    total = builder.AddNamedSystem("joint_torque_sum", Adder(4, n))
    builder.Connect(applied, total.get_input_port(0))
    builder.Connect(coupling.get_output_port(), total.get_input_port(1))
    builder.Connect(friction.get_output_port(), total.get_input_port(2))
    builder.Connect(disturbance.get_output_port(0), total.get_input_port(3))
    builder.Connect(total.get_output_port(), plant.get_actuation_input_port())

    systems = {"plant": plant, "scene_graph": scene_graph, "controller": ctrl, "safety": safety,
               "estop": estop, "gait": gait, "coupling": coupling}
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
        systems["visualizer"] = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(), builder, log_period_s),
        "desired": LogVectorOutput(gait.get_output_port(), builder, log_period_s),
        "interaction_torque": LogVectorOutput(coupling.get_output_port(), builder, log_period_s),
        "exo_torque": LogVectorOutput(applied, builder, log_period_s),
    }
    diagram = builder.Build()
    diagram.set_name(f"lower_limb_{kind}")
    return Built(diagram, systems, loggers)


def initial_context(built: Built, s: LowerLimbScenario):
    """A context with the leg on the gait at t = 0: theta = theta_d(0), theta' = theta_d'(0)."""
    ctx = built.diagram.CreateDefaultContext()
    d = built.systems["gait"].get_output_port().Eval(built.systems["gait"].GetMyContextFromRoot(
        ctx))
    plant = built.systems["plant"]
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pc, d[:2])
    plant.SetVelocities(pc, d[2:4])
    return ctx


def metrics(built: Built, result) -> dict:
    """Section 4's figures of merit for one controller's run (angles in degrees)."""
    logs = {k: v.FindLog(result.context) for k, v in built.loggers.items()}
    e = np.rad2deg(logs["state"].data()[:2] - logs["desired"].data()[:2]).T
    tau_int = logs["interaction_torque"].data().T
    safety = built.systems["safety"]
    events = safety.events(result.context) if safety is not None else []
    return {
        "status": result.status,
        "message": result.message,
        "max_error_deg": np.max(np.abs(e), axis=0),
        "rms_error_deg": np.sqrt(np.mean(e ** 2, axis=0)),
        "mean_abs_interaction_torque_Nm": np.mean(np.abs(tau_int), axis=0),
        "max_abs_exo_torque_Nm": np.max(np.abs(logs["exo_torque"].data()), axis=1),
        "safety_stops": len(events),
        "safety_events": events,
        "wall_time_s": result.wall_time_s,
        "realtime_factor": result.realtime_factor,
    }
