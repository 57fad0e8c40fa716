"""Paper 1's Section V experiment as one closed loop (Li et al. 2017, Figs. 1 and 6).

synthetic sEMG (4 muscles) -> processing -> activation -> Hill muscles (fed by the plant's joint
angles) -> joint impedance (K_l, C_l, tau_joint) -> reference impedance model with
q_d = 0.5 sin t -> adaptive NN controller with the high-gain observer (no velocity measurement)
-> deadzone -> upper-limb exoskeleton plant, with a bounded disturbance f_dis.

The disturbance of eq (19) (M q'' + C q' + G + f_dis = D(tau)) is not given in Section V; the
default is f_dis = amplitude * [sin(2 t), cos(2 t)] with amplitude 0.5 N m (bounded, Assumption 1,
below the robust gain f_bar = 2).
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
    Multiplexer,
    Sine,
)

from exo_drake.robot.actuators import Deadzone, DeadzoneParams
from exo_drake.control.adaptive import AdaptiveControllerParams, AdaptiveNeuralController
from exo_drake.faults import SENSOR_FAULTS, Fault, SignalFault, apply_semg_fault
from exo_drake.human.arm_chain import HumanArmParams, add_human_arm, synthetic_recording
from exo_drake.robot.observers import HighGainObserver, HighGainObserverParams
from exo_drake.params import check_positive, check_range
from exo_drake.robot.plants import TwoLinkParams, add_plant, upper_limb_params
from exo_drake.control.reference_model import ReferenceImpedanceModel, ReferenceModelParams
from exo_drake.simulation import Built


RELAXED_HUMAN_STIFFNESS = (8.0, 10.0)
"""N m/rad, shoulder and elbow: about the relaxed level the sEMG chain gives (the muscle-chain
demo measures 7.2 and 10.4); the constant human used for linearisation (``human_source``)."""


@dataclasses.dataclass(frozen=True)
class UpperLimbScenario:
    """Every parameter of the Section V experiment; defaults are the paper's values."""

    duration_s: float = 20.0
    desired_amplitude_rad: float = 0.5
    desired_frequency_rad_s: float = 1.0
    disturbance_amplitude_Nm: float = 0.5
    disturbance_frequency_rad_s: float = 2.0
    mass_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    inertia_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    rotor_inertia_scale: float = 1.0
    use_deadzone: bool = True
    human: HumanArmParams = HumanArmParams()
    deadzone: DeadzoneParams = DeadzoneParams(operating_range_Nm=(-10.0, 10.0))
    observer: HighGainObserverParams = HighGainObserverParams()
    reference: ReferenceModelParams = ReferenceModelParams()
    controller: AdaptiveControllerParams = AdaptiveControllerParams()

    def __post_init__(self):
        check_positive("duration_s", self.duration_s)
        check_range("desired_amplitude_rad", self.desired_amplitude_rad, 0.0, 1.0)
        check_positive("desired_frequency_rad_s", self.desired_frequency_rad_s)
        check_range("disturbance_amplitude_Nm", self.disturbance_amplitude_Nm, 0.0)
        check_positive("mass_scale", self.mass_scale)
        check_positive("inertia_scale", self.inertia_scale)
        check_range("rotor_inertia_scale", self.rotor_inertia_scale, 0.0)

    def plant_params(self) -> TwoLinkParams:
        p = upper_limb_params().scaled(self.mass_scale, self.inertia_scale)
        return dataclasses.replace(p, rotor_inertia=tuple(
            np.multiply(p.rotor_inertia, self.rotor_inertia_scale).tolist()))


def build_upper_limb(s: UpperLimbScenario = UpperLimbScenario(), *, meshcat=None,
                     log_period_s: float = 0.01, human_source=None, desired_posture=None,
                     fault: Fault = Fault()) -> Built:
    """Builds the closed loop; returns the diagram, named systems and loggers.

    ``meshcat``: a ``pydrake.geometry.Meshcat`` to visualise the arm on. ``human_source``:
    ``"constant"`` replaces the sEMG chain by constant stiffness ``RELAXED_HUMAN_STIFFNESS``,
    viscosity nu sqrt(K) (eq 12) and zero torque (the relaxed level; for linearisation, where
    the sampled sEMG chain is not wanted); default: the full chain. ``desired_posture``: hold
    q_d at this posture instead of 0.5 sin t. ``fault``: an injected fault (``exo_drake.faults``).
    """
    builder = DiagramBuilder()
    plant, scene_graph = add_plant(builder, s.plant_params())
    n = 2
    state_split = builder.AddNamedSystem("state_split", Demultiplexer([n, n]))
    builder.Connect(plant.get_state_output_port(), state_split.get_input_port())
    q_true = state_split.get_output_port(0)
    q_port = q_true
    systems = {"plant": plant, "scene_graph": scene_graph}
    if fault.kind in SENSOR_FAULTS:
        sensor = builder.AddNamedSystem("joint_sensor_fault", SignalFault(n, fault, s.duration_s))
        builder.Connect(q_true, sensor.get_input_port())
        q_port = sensor.get_output_port()
        systems["sensor_fault"] = sensor
    if human_source == "constant":
        k_l = np.asarray(RELAXED_HUMAN_STIFFNESS)
        k = builder.AddNamedSystem("human_stiffness", ConstantVectorSource(k_l))
        c = builder.AddNamedSystem("human_viscosity", ConstantVectorSource(
            np.asarray(s.human.impedance.nu) * np.sqrt(k_l)))
        t = builder.AddNamedSystem("human_torque", ConstantVectorSource([0.0, 0.0]))
        human_ports = (k.get_output_port(), c.get_output_port(), t.get_output_port())
    else:
        raw, _, mvc = synthetic_recording(s.human, s.duration_s)
        human = add_human_arm(builder, s.human, s.duration_s,
                              raw=apply_semg_fault(raw, s.human.fs, fault), mvc=mvc)
        builder.Connect(q_true, human["muscles"].GetInputPort("joint_angle"))
        imp = human["joint_impedance"]
        human_ports = (imp.GetOutputPort("stiffness"), imp.GetOutputPort("viscosity"),
                       imp.GetOutputPort("joint_torque"))
        systems.update(human)

    if desired_posture is None:
        desired = builder.AddNamedSystem("desired_trajectory", Sine(
            s.desired_amplitude_rad, s.desired_frequency_rad_s, 0.0, n))
        desired_state = builder.AddNamedSystem("desired_state", Multiplexer([n, n, n]))
        for i in range(3):
            builder.Connect(desired.get_output_port(i), desired_state.get_input_port(i))
    else:
        desired_state = builder.AddNamedSystem("desired_state", ConstantVectorSource(
            np.concatenate([np.asarray(desired_posture, float), np.zeros(2 * n)])))

    observer = builder.AddSystem(HighGainObserver(s.observer))
    builder.Connect(q_port, observer.get_input_port())
    ref = builder.AddNamedSystem("reference_model", ReferenceImpedanceModel(s.reference))
    builder.Connect(q_port, ref.GetInputPort("joint_angle"))
    builder.Connect(observer.get_output_port(), ref.GetInputPort("velocity_estimate"))
    builder.Connect(desired_state.get_output_port(), ref.GetInputPort("desired_state"))
    for port, name in zip(human_ports, ("stiffness", "viscosity", "joint_torque")):
        builder.Connect(port, ref.GetInputPort(name))

    ctrl = builder.AddNamedSystem("controller", AdaptiveNeuralController(s.controller))
    builder.Connect(q_port, ctrl.GetInputPort("joint_angle"))
    builder.Connect(observer.get_output_port(), ctrl.GetInputPort("velocity_estimate"))
    for name in ("qr_dot", "qr_ddot", "z1"):
        builder.Connect(ref.GetOutputPort(name), ctrl.GetInputPort(name))

    disturbance = builder.AddNamedSystem("disturbance", Sine(
        [-s.disturbance_amplitude_Nm] * n, [s.disturbance_frequency_rad_s] * n,
        [0.0, np.pi / 2], True))
    total = builder.AddNamedSystem("applied_plus_disturbance", Adder(2, n))
    if s.use_deadzone:
        dz = builder.AddNamedSystem("deadzone", Deadzone(s.deadzone))
        builder.Connect(ctrl.GetOutputPort("torque_command"), dz.get_input_port())
        applied = dz.get_output_port()
        systems["deadzone"] = dz
    else:
        applied = ctrl.GetOutputPort("torque_command")
    if fault.kind == "actuator_loss":
        actuator = builder.AddNamedSystem("actuator_fault", SignalFault(n, fault, s.duration_s))
        builder.Connect(applied, actuator.get_input_port())
        applied = actuator.get_output_port()
    builder.Connect(applied, total.get_input_port(0))
    builder.Connect(disturbance.get_output_port(0), total.get_input_port(1))
    builder.Connect(total.get_output_port(), plant.get_actuation_input_port())

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
        systems["visualizer"] = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))

    systems.update(observer=observer, reference_model=ref, controller=ctrl,
                   desired=desired_state)
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(), builder, log_period_s),
        "desired": LogVectorOutput(desired_state.get_output_port(), builder, log_period_s),
        "velocity_estimate": LogVectorOutput(observer.get_output_port(), builder, log_period_s),
        "torque_command": LogVectorOutput(ctrl.GetOutputPort("torque_command"), builder,
                                          log_period_s),
        "applied_torque": LogVectorOutput(applied, builder, log_period_s),
        "z2_estimate": LogVectorOutput(ref.GetOutputPort("z2_estimate"), builder, log_period_s),
        "lambda": LogVectorOutput(ref.GetOutputPort("lambda"), builder, log_period_s),
        "weight_norms": LogVectorOutput(ctrl.GetOutputPort("weight_norms"), builder,
                                        log_period_s),
        "stiffness": LogVectorOutput(human_ports[0], builder, log_period_s),
        "joint_torque": LogVectorOutput(human_ports[2], builder, log_period_s),
    }
    diagram = builder.Build()
    diagram.set_name("upper_limb_section_v")
    return Built(diagram, systems, loggers)


TORQUE_PER_AMP_NM = 3.69
"""Joint torque per motor ampere: EC45 flat torque constant 36.9 mN m/A (datasheet, 70 W, 24 V)
through the assumed 100:1 gear of ``exo_drake.robot.plants.upper_limb_params``."""


def _mean(rows):
    """Column means, or None for an empty selection (a run shorter than the phase)."""
    return rows.mean(axis=0) if len(rows) else None


def metrics(built: Built, result, s: UpperLimbScenario) -> dict:
    """The experiment's figures of merit from a finished (or stopped) run."""
    logs = {k: v.FindLog(result.context) for k, v in built.loggers.items()}
    t = logs["state"].sample_times()
    e = (logs["state"].data()[:2] - logs["desired"].data()[:2]).T
    tau = logs["torque_command"].data().T
    k = logs["stiffness"].data().T
    last = t >= t[-1] - 5.0
    tight = (t >= s.human.tight_s[0]) & (t <= s.human.tight_s[1])
    settled = t > 1.0
    finite = bool(np.all(np.isfinite(e)) and np.all(np.isfinite(tau)))
    return {
        "status": result.status,
        "message": result.message,
        "duration_s": float(result.final_time_s),
        "rms_error_rad": np.sqrt(np.mean(e ** 2, axis=0)),
        "max_error_rad": np.max(np.abs(e), axis=0),
        "rms_error_last5s_rad": np.sqrt(np.mean(e[last] ** 2, axis=0)),
        "max_abs_torque_Nm": np.max(np.abs(tau), axis=0),
        "bounded": bool(result.ok and finite and np.max(np.abs(e)) < 1.5),
        "stiffness_mean_tight_Nm_per_rad": _mean(k[tight]),
        "stiffness_mean_relaxed_Nm_per_rad": _mean(k[~tight & settled]),
        "wall_time_s": result.wall_time_s,
        "realtime_factor": result.realtime_factor,
    }
