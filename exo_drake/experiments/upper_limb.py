"""Paper 1's Section V experiment as one closed loop (Li et al. 2017, Figs. 1 and 6).

synthetic sEMG (4 muscles; or the user's recording, ``UpperLimbScenario.emg``) -> processing ->
activation -> Hill muscles (fed by the plant's joint angles) -> joint impedance (K_l, C_l,
tau_joint) -> reference impedance model with q_d = 0.5 sin t -> adaptive NN controller with the
high-gain observer (no velocity measurement) -> deadzone -> upper-limb exoskeleton plant, with a
bounded disturbance f_dis.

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
    MatrixGain,
    Multiplexer,
    Sine,
)
from pydrake.trajectories import PiecewisePolynomial

from exo_drake.piecewise import trajectory_source
from exo_drake.robot.actuators import Deadzone
from exo_drake.control.adaptive import AdaptiveNeuralController
from exo_drake.faults import SENSOR_FAULTS, Fault, SignalFault, apply_semg_fault
from exo_drake.human.arm_chain import add_impedance_estimate, add_semg_envelope
from exo_drake.experiments.session_semg import open_loop_semg, session_semg
from exo_drake.human.emg_files import EmgRecording
from exo_drake.human.muscle import HillMuscles
from exo_drake.experiments.stiffness_calibration import CalibrationScenario, run_calibration
from exo_drake.human.stiffness_transfer import (
    EndpointStiffnessEstimator,
    EndpointTruth,
    JointStiffnessFromEndpoint,
)
from exo_drake.human.semg import MuscleActivation, SemgProcessing, cocontraction_profile
from exo_drake.human.semg_source import ExcitationSemg
from exo_drake.robot.observers import HighGainObserver
from exo_drake.human.motor_control import add_human_motor_control
from exo_drake.human.muscle_control import (
    ActivationDynamics,
    MuscleExcitation,
    TrueJointStiffness,
    joint_torque_matrix,
)
from exo_drake.robot.plants import (
    TwoLinkParams,
    add_coupled_plant,
    add_ghost,
    add_plant,
    human_arm_params,
)
from exo_drake.robot.straps import add_straps
from exo_drake.control.reference_model import ReferenceImpedanceModel
from exo_drake.simulation import Built
from exo_drake.experiments.upper_limb_metrics import TORQUE_PER_AMP_NM, metrics  # noqa: F401
from exo_drake.experiments.upper_limb_scenario import (  # noqa: F401 (the loop's names)
    BYTES_PER_SIMULATED_S,
    LOG_PERIOD_S,
    RELAXED_HUMAN_STIFFNESS,
    UpperLimbScenario,
    eq19_scenario,
)


def build_upper_limb(s: UpperLimbScenario = UpperLimbScenario(), *, meshcat=None,
                     log_period_s: float = LOG_PERIOD_S, human_source=None, desired_posture=None,
                     fault: Fault = Fault(), recording: EmgRecording | None = None) -> Built:
    """Builds the closed loop, one system per block; returns the diagram, named systems and
    loggers. It is the diagram to inspect, convert and linearise, and the one
    ``exo_drake.compiler`` compiles into one fast system for a run
    (``exo_drake.compiler.built.compile_built``; the scripts and studies do).

    ``meshcat``: a ``pydrake.geometry.Meshcat`` to draw the arm on live (the plant is then wired
    to a ``SceneGraph``, which keeps it out of a compiled group; a recording of any run is drawn
    from its logs instead, ``exo_drake.robot.replay``). ``human_source``: ``"constant"``
    replaces the sEMG chain by constant stiffness ``RELAXED_HUMAN_STIFFNESS``, viscosity
    nu sqrt(K) (eq 12) and zero torque (the relaxed level; for linearisation, where the sampled
    sEMG chain is not wanted); default: the full chain. ``desired_posture``: hold q_d at this
    posture instead of 0.5 sin t. ``fault``: an injected fault (``exo_drake.faults``).
    ``recording``: raw sEMG in memory (an ``EmgRecording``, e.g. of an array) in place of the
    scenario's ``emg.file`` (``session_semg``).
    """
    builder = DiagramBuilder()
    n = 2
    drawn = meshcat is not None
    active = s.human_model == "active" and human_source != "constant"
    desired_state = _add_desired(builder, s, desired_posture)
    extra_logs = {}
    if active:
        act = _add_active_human(builder, s, fault, drawn, recording)
        plant, scene_graph, exo_state = act["plant"], act["scene_graph"], act["exo_state"]
        exo_actuation = act["exo_actuation"]
        extra_logs = act["logs"]
    else:
        plant, scene_graph = add_plant(builder, s.plant_params(), with_scene_graph=drawn)
        exo_state, exo_actuation = plant.get_state_output_port(), plant.get_actuation_input_port()
    state_split = builder.AddNamedSystem("state_split", Demultiplexer([n, n]))
    builder.Connect(exo_state, state_split.get_input_port())
    q_true = state_split.get_output_port(0)
    q_port = q_true
    systems = {"plant": plant, "scene_graph": scene_graph}
    if fault.kind in SENSOR_FAULTS:
        sensor = builder.AddNamedSystem("joint_sensor_fault", SignalFault(n, fault, s.duration_s))
        builder.Connect(q_true, sensor.get_input_port())
        q_port = sensor.get_output_port()
        systems["sensor_fault"] = sensor
    if active:
        systems.update(act["systems"])
        for port in act["joint_angle_inputs"]:
            builder.Connect(q_true, port)
        envelope, impedance, transferred = act["envelope"], act["impedance"], act["transferred"]
    elif human_source != "constant":
        raw, mvc = open_loop_semg(s, recording)
        source, processing = add_semg_envelope(builder, s.human, s.duration_s,
                                               raw=apply_semg_fault(raw, s.human.fs, fault),
                                               mvc=mvc)
        systems.update(semg_source=source, semg_processing=processing)
        envelope, impedance, transferred = processing.get_output_port(), s.human.impedance, None
    if human_source == "constant":
        k_l = np.asarray(RELAXED_HUMAN_STIFFNESS)
        k = builder.AddNamedSystem("human_stiffness", ConstantVectorSource(k_l))
        c = builder.AddNamedSystem("human_viscosity", ConstantVectorSource(
            np.asarray(s.human.impedance.nu) * np.sqrt(k_l)))
        t = builder.AddNamedSystem("human_torque", ConstantVectorSource([0.0, 0.0]))
        human_ports = (k.get_output_port(), c.get_output_port(), t.get_output_port())
    else:
        est = add_impedance_estimate(builder, envelope, s.human.activation, s.human.muscles,
                                     impedance)
        builder.Connect(q_true, est["muscles"].GetInputPort("joint_angle"))
        systems.update(est)
        estimate = {"activation": est["activation"].get_output_port()} | {
            name: est["joint_impedance"].GetOutputPort(port) for name, port in (
                ("joint_torque", "joint_torque"), ("sti", "sti"),
                ("eq11_stiffness", "stiffness"), ("eq11_viscosity", "viscosity"))}
        human_ports = (*(transferred or (estimate["eq11_stiffness"],
                                         estimate["eq11_viscosity"])), estimate["joint_torque"])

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
    applied = ctrl.GetOutputPort("torque_command")
    if s.use_deadzone:
        dz = builder.AddNamedSystem("deadzone", Deadzone(s.deadzone))
        builder.Connect(applied, dz.get_input_port())
        applied = dz.get_output_port()
        systems["deadzone"] = dz
    systems["reference_model"] = ref

    disturbance = builder.AddNamedSystem("disturbance", Sine(
        [-s.disturbance_amplitude_Nm] * n, [s.disturbance_frequency_rad_s] * n,
        [0.0, np.pi / 2], True))
    cuff_on_exo = act["cuff_on_exo"] if active else None
    total = builder.AddNamedSystem("applied_plus_disturbance", Adder(
        2 if cuff_on_exo is None else 3, n))
    if cuff_on_exo is not None:
        builder.Connect(cuff_on_exo, total.get_input_port(2))
    if fault.kind == "actuator_loss":
        actuator = builder.AddNamedSystem("actuator_fault", SignalFault(n, fault, s.duration_s))
        builder.Connect(applied, actuator.get_input_port())
        applied = actuator.get_output_port()
    builder.Connect(applied, total.get_input_port(0))
    builder.Connect(disturbance.get_output_port(0), total.get_input_port(1))
    builder.Connect(total.get_output_port(), exo_actuation)

    if meshcat is not None:
        _add_visualizer(builder, scene_graph, meshcat, systems, active, desired_state)

    systems.update(observer=observer, controller=ctrl, desired=desired_state)
    if active:
        extra_logs |= {"estimated_activation": estimate["activation"], "sti": estimate["sti"],
                       "eq11_stiffness": estimate["eq11_stiffness"]}
    loggers = {k: LogVectorOutput(port, builder, log_period_s) for k, port in extra_logs.items()}
    loggers |= {
        "state": LogVectorOutput(exo_state, builder, log_period_s),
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


def _add_desired(builder, s: UpperLimbScenario, desired_posture):
    """The robot's desired state [q_d, q_d', q_d''] (6): the offset plus A sin(w t), or the held
    ``desired_posture``; returns the system."""
    n = 2
    if desired_posture is not None:
        return builder.AddNamedSystem("desired_state", ConstantVectorSource(
            np.concatenate([np.asarray(desired_posture, float), np.zeros(2 * n)])))
    desired = builder.AddNamedSystem("desired_trajectory", Sine(
        s.desired_amplitude_rad, s.desired_frequency_rad_s, 0.0, n))
    desired_state = builder.AddNamedSystem("desired_state", Multiplexer([n, n, n]))
    position = desired.get_output_port(0)
    if np.any(np.asarray(s.desired_offset_rad) != 0.0):
        offset = builder.AddNamedSystem("desired_offset", ConstantVectorSource(
            np.asarray(s.desired_offset_rad, float)))
        shifted = builder.AddNamedSystem("desired_position", Adder(2, n))
        builder.Connect(position, shifted.get_input_port(0))
        builder.Connect(offset.get_output_port(), shifted.get_input_port(1))
        position = shifted.get_output_port()
    builder.Connect(position, desired_state.get_input_port(0))
    for i in (1, 2):
        builder.Connect(desired.get_output_port(i), desired_state.get_input_port(i))
    return desired_state


def _add_visualizer(builder, scene_graph, meshcat, systems, active, desired_state):
    """Meshcat at 30 Hz and, with the active human, the desired pose as a translucent ghost."""
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
    systems["visualizer"] = MeshcatVisualizer.AddToBuilder(
        builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
    if active:
        split = builder.AddNamedSystem("ghost_positions", Demultiplexer([2, 4]))
        builder.Connect(desired_state.get_output_port(), split.get_input_port())
        systems["ghost"] = add_ghost(builder, scene_graph, human_arm_params(),
                                     split.get_output_port(0))


def _add_truth(builder, muscles, arm: TwoLinkParams, activation, human_state, cuff) -> dict:
    """The human's true joint and endpoint stiffness and its handle force, logged beside the
    estimates; returns the systems, the q_h port and the truth logs."""
    human_split = builder.AddNamedSystem("human_state_split", Demultiplexer([2, 2]))
    builder.Connect(human_state, human_split.get_input_port())
    q_h = human_split.get_output_port(0)
    truth = builder.AddNamedSystem("true_joint_stiffness", TrueJointStiffness(muscles))
    builder.Connect(activation, truth.GetInputPort("activation"))
    builder.Connect(q_h, truth.GetInputPort("joint_angle"))
    endpoint_truth = builder.AddNamedSystem("endpoint_truth", EndpointTruth(arm.length))
    builder.Connect(cuff, endpoint_truth.GetInputPort("joint_torque"))
    builder.Connect(truth.get_output_port(), endpoint_truth.GetInputPort("joint_stiffness"))
    builder.Connect(q_h, endpoint_truth.GetInputPort("joint_angle"))
    return {"truth": truth, "q_h": q_h, "logs": {
        "true_stiffness": truth.get_output_port(),
        "handle_force": endpoint_truth.GetOutputPort("handle_force"),
        "true_endpoint_stiffness": endpoint_truth.GetOutputPort("endpoint_stiffness")}}


def desired_trajectory(s: UpperLimbScenario) -> PiecewisePolynomial:
    """q_d(t) = offset + A sin(w t) on [0, duration] as a spline (the human's intent)."""
    t = np.linspace(0.0, s.duration_s, int(np.ceil(s.duration_s / 0.005)) + 1)
    q = np.asarray(s.desired_offset_rad, float)[:, None] + s.desired_amplitude_rad * np.sin(
        s.desired_frequency_rad_s * t)[None, :]
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(t, q)


_CALIBRATIONS: dict = {}


def _calibration(c: CalibrationScenario) -> dict:
    """``run_calibration`` once per distinct protocol in a process (Monte Carlo reuses it)."""
    key = repr(c)
    if key not in _CALIBRATIONS:
        _CALIBRATIONS[key] = run_calibration(c)
    return _CALIBRATIONS[key]


def cocontraction_command(s: UpperLimbScenario) -> PiecewisePolynomial:
    """The human's co-contraction command c(t) (``cocontraction_profile`` of the scenario's tight
    phases), sampled every 10 ms and linearly interpolated."""
    t = np.arange(0.0, s.duration_s + 0.01, 0.01)
    profile = cocontraction_profile(t, s.human.tight_s, s.human.relaxed_level,
                                    s.human.tight_level, n_channels=1)
    return PiecewisePolynomial.FirstOrderHold(t, profile.T)


def robot_estimation(s: UpperLimbScenario) -> dict:
    """What the robot's side of the active-human loop is made from: ``calibration`` (the
    least-squares session, when eq (18) or the identified eq (11) needs it, else None),
    ``impedance`` (eqs (9)-(12), alpha and beta of eq (11) identified from the session when
    ``eq11_coefficients="identified"``) and, with ``stiffness_source="eq18"``,
    ``endpoint_estimator``: the arguments of eq (16)'s ``EndpointStiffnessEstimator`` (else None).
    """
    muscles = s.human.muscles
    cal = (_calibration(s.calibration) if "eq18" == s.stiffness_source
           or s.eq11_coefficients == "identified" else None)
    impedance = s.human.impedance
    if s.eq11_coefficients == "identified":
        fit = [cal["eq11_fit"][f"joint_{j}"] for j in range(2)]
        impedance = dataclasses.replace(
            impedance, alpha_per_rad=[max(f["alpha_per_rad"], 0.0) for f in fit],
            beta_Nm_per_rad=[max(f["beta_Nm_per_rad"], 0.1) for f in fit])
    estimator = None
    if s.stiffness_source == "eq18":
        roles = list(muscles.role)
        ago = tuple(i for i, r in enumerate(roles) if r == "agonist")
        anta = tuple(i for i, r in enumerate(roles) if r == "antagonist")
        floor = np.maximum(cal["endpoint_stiffness"]["eq15_offset_r_f_N_per_m"], 1.0)
        estimator = (cal["report"].model, ago, anta, tuple(floor), 1.0 / s.human.fs,
                     len(muscles.names))
    return {"calibration": cal, "impedance": impedance, "endpoint_estimator": estimator}


def _add_active_human(builder, s: UpperLimbScenario, fault: Fault, draw: bool,
                      recording=None) -> dict:
    """The muscle-driven human arm cuffed to the exoskeleton, and the robot's sEMG chain reading
    the human's own excitations (module docstring), or the recording (``session_semg``);
    ``draw``: a scene graph to visualise. Returns ports, systems and logs."""
    arm, muscles = human_arm_params(), s.human.muscles
    estimation = robot_estimation(s)
    cal, impedance = estimation["calibration"], estimation["impedance"]
    systems = {"calibration": cal} if cal is not None else {}
    co = builder.AddNamedSystem("cocontraction_command", trajectory_source(
        cocontraction_command(s)))
    semg = session_semg(s, recording)
    world = _add_modular_arm(builder, s, fault, estimation, semg, draw)
    exo_state, human_state = world["exo_state"], world["human_state"]
    motor = add_human_motor_control(builder, arm, s.motor, desired_trajectory(s), human_state)
    builder.Connect(motor["torque"], world["torque_demand"])
    builder.Connect(co.get_output_port(), world["cocontraction"])
    truth = _add_truth(builder, muscles, arm, world["activation"], human_state, world["cuff"])
    for port in world["human_joint_angle_inputs"]:
        builder.Connect(truth["q_h"], port)
    transferred = None
    logs = {"human_state": human_state, "cuff_torque": world["cuff"]} | truth["logs"] | {
        "excitation": world["excitation"], "human_activation": world["activation"],
        "human_muscle_torque": world["muscle_joint_torque"]}
    joint_angle_inputs = []
    if s.stiffness_source == "eq18":
        logs["estimated_endpoint_stiffness"] = world["endpoint_stiffness"]
        transferred = world.get("transferred")
        if transferred is None:
            to_joint = builder.AddNamedSystem("joint_stiffness_eq18", JointStiffnessFromEndpoint(
                arm.length, s.human.impedance.nu))
            builder.Connect(world["endpoint_stiffness"],
                            to_joint.GetInputPort("endpoint_stiffness"))
            systems["joint_stiffness_eq18"] = to_joint
            transferred = (to_joint.GetOutputPort("stiffness"),
                           to_joint.GetOutputPort("viscosity"))
            joint_angle_inputs.append(to_joint.GetInputPort("joint_angle"))
    return {
        "envelope": world["envelope"], "impedance": impedance, "transferred": transferred,
        "joint_angle_inputs": joint_angle_inputs,
        "plant": world["plant"], "scene_graph": world["scene_graph"], "exo_state": exo_state,
        "exo_actuation": world["exo_actuation"], "cuff_on_exo": world["cuff_on_exo"],
        "systems": systems | world["systems"] | {"human_intent": motor["intent"],
                                                 "true_joint_stiffness": truth["truth"]},
        "logs": logs,
    }


def _add_modular_arm(builder, s: UpperLimbScenario, fault: Fault, estimation: dict,
                     semg: tuple, draw: bool) -> dict:
    """The two arms of one ``MultibodyPlant``, the cuffs, the human's muscle chain and the
    robot's sEMG chain, one system per block; ``semg``: ``session_semg``'s (source, mvc);
    ``draw``: the plant wired to a scene graph."""
    exo, arm = s.plant_params(exo_only=True), human_arm_params()
    plant, scene_graph, exo_i, human_i = add_coupled_plant(builder, exo, arm,
                                                           with_scene_graph=draw)
    exo_state, human_state = plant.get_state_output_port(exo_i), plant.get_state_output_port(
        human_i)
    cuff, reaction = add_straps(builder, exo_state, human_state, s.cuffs)
    muscles, shape = s.human.muscles, s.human.activation.shape_factor
    excite = builder.AddNamedSystem("muscle_excitation", MuscleExcitation(muscles, shape))
    dyn = builder.AddNamedSystem("activation_dynamics", ActivationDynamics(
        len(muscles.names), s.activation_dynamics))
    builder.Connect(excite.get_output_port(), dyn.get_input_port())
    true_act = builder.AddNamedSystem("human_activation", MuscleActivation(s.human.activation))
    builder.Connect(dyn.get_output_port(), true_act.get_input_port())
    human_muscles = builder.AddNamedSystem("human_muscles", HillMuscles(muscles))
    builder.Connect(true_act.get_output_port(), human_muscles.GetInputPort("activation"))
    to_joints = builder.AddNamedSystem("muscle_joint_torque", MatrixGain(
        joint_torque_matrix(muscles)))
    builder.Connect(human_muscles.GetOutputPort("muscle_force"), to_joints.get_input_port())
    human_total = builder.AddNamedSystem("human_joint_torque", Adder(2, 2))
    builder.Connect(to_joints.get_output_port(), human_total.get_input_port(0))
    builder.Connect(reaction, human_total.get_input_port(1))
    builder.Connect(human_total.get_output_port(), plant.get_actuation_input_port(human_i))
    # the robot's side: sEMG of the human's excitations -> envelope -> eq (16)
    source, mvc = semg
    semg = builder.AddNamedSystem("semg_source", ExcitationSemg(
        len(muscles.names), s.human.fs, s.duration_s, s.human.seed, source, fault))
    builder.Connect(excite.get_output_port(), semg.get_input_port())
    processing = builder.AddSystem(SemgProcessing(s.human.fs, len(muscles.names), mvc,
                                                  s.human.filters))
    builder.Connect(semg.get_output_port(), processing.get_input_port())
    systems = {"semg_source": semg, "semg_processing": processing}
    ports = {}
    if estimation["endpoint_estimator"] is not None:
        endpoint = builder.AddNamedSystem("endpoint_stiffness", EndpointStiffnessEstimator(
            *estimation["endpoint_estimator"]))
        builder.Connect(processing.get_output_port(), endpoint.get_input_port())
        systems["endpoint_stiffness"] = endpoint
        ports["endpoint_stiffness"] = endpoint.get_output_port()
    return ports | {
        "plant": plant, "scene_graph": scene_graph, "exo_state": exo_state,
        "human_state": human_state, "exo_actuation": plant.get_actuation_input_port(exo_i),
        "cuff": cuff, "cuff_on_exo": cuff, "torque_demand": excite.GetInputPort("torque_demand"),
        "cocontraction": excite.GetInputPort("cocontraction"),
        "human_joint_angle_inputs": [excite.GetInputPort("joint_angle"),
                                     human_muscles.GetInputPort("joint_angle")],
        "activation": true_act.get_output_port(), "excitation": excite.get_output_port(),
        "muscle_joint_torque": to_joints.get_output_port(),
        "envelope": processing.get_output_port(), "systems": systems}


def initial_context(built: Built, s: UpperLimbScenario):
    """A context with the arm (and the human's, if any) at rest at q_d(0) = the offset, and the
    high-gain observer at its steady state there (pi1 = q, pi2 = 0). With no offset this is the
    default context (everything at zero)."""
    ctx = built.diagram.CreateDefaultContext()
    plant = built.systems["plant"]
    q0 = np.asarray(s.desired_offset_rad, float)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(ctx),
                       np.tile(q0, plant.num_positions() // 2))
    observer = built.systems["observer"].GetSubsystemByName("high_gain_observer_dynamics")
    observer.GetMyMutableContextFromRoot(ctx).SetContinuousState(np.concatenate([q0, 0 * q0]))
    return ctx
