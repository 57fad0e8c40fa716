"""The two exoskeleton-limb plants: 2-DOF planar arms in a vertical plane, as MultibodyPlants.

Both are two revolute joints about -y (x forward, z up), angles measured from the downward
vertical, positive = flexion (the link swings forward, toward +x); joint 2 is relative to link 1.
Two ways to put the human in: ``add_coupled_plant`` makes the exoskeleton and the human limb two
chains of one plant, joined only by straps or cuffs (``exo_drake.robot.straps``), the human
moving by its own torques; ``add_plant`` with ``upper_limb_params``/``lower_limb_params`` makes
each link the human segment and the exoskeleton link as one rigid body (the human as added mass;
also the controllers' model of the coupled system). The motors' rotor inertia, reflected through
the gear (rotor_inertia x gear_ratio^2), adds to each exoskeleton joint's inertia.

Continuous plant (time_step = 0): Drake linearises a continuous MultibodyPlant (AutoDiff) and
converts it to symbolic form; a discrete plant cannot be handed to ``Linearize`` in a loop with
the 1 kHz controllers. The integrator stops at every controller sample anyway.

The chains' dynamics in closed form (M, C, G, the corrections to Zhang et al. 2022 eq (3)) are
``exo_drake.robot.two_link``'s, imported here. Both plants register their closed form with
``exo_drake.block.register_closed_form``, so ``exo_drake.compiler`` can integrate them inside a
compiled loop: ``add_plant``'s chain (``two_link_state_derivative_kernel``) and
``add_coupled_plant``'s two chains (``coupled_two_link_state_derivative_kernel``), each chain's
actuation clamped to its URDF effort limits as the continuous MultibodyPlant clamps it. A plant
wired to a ``SceneGraph`` has ports its closed form does not serve (``geometry_query``,
``geometry_pose``, ``deformable_body_configuration``: geometry, not vectors): build it with
``with_scene_graph=False`` to have it fused (``add_coupled_geometry`` draws it from its state).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant

from exo_drake.human.anthropometry import (
    WINTER_FOREARM_HAND,
    WINTER_LEG_FOOT,
    WINTER_THIGH,
    WINTER_UPPER_ARM,
    Segment,
    segment_properties,
)
from exo_drake.block import (STATE, Block, ClosedForm, ContinuousState, InputPort, KernelCall,
                             OutputPort, register_closed_form)
from exo_drake.models import MODELS_DIR
from exo_drake.params import check_choice, check_positive, check_range, check_size
from exo_drake.robot.two_link import (  # noqa: F401 (the closed form, imported from here too)
    GRAVITY,
    coriolis_vector,
    coupled_instance_states_kernel,
    coupled_two_link_state_derivative_kernel,
    gravity_torque,
    inverse_dynamics,
    mass_matrix,
    two_link_acceleration_kernel,
    two_link_coefficients,
    two_link_inverse_dynamics_kernel,
    two_link_state_derivative_kernel,
)


@dataclasses.dataclass(frozen=True)
class TwoLinkParams:
    """Mass properties of a 2-link limb plant (human + exoskeleton per link, motor inertia)."""

    name: str
    joint_names: tuple[str, str]
    length: tuple[float, float]
    mass: tuple[float, float]
    com: tuple[float, float]
    inertia: tuple[float, float]
    """About the centre of mass, for rotation in the plane (kg m^2)."""
    rotor_inertia: tuple[float, float]
    gear_ratio: tuple[float, float]
    joint_limits: tuple[tuple[float, float], tuple[float, float]]
    effort_limit: tuple[float, float]

    def __post_init__(self):
        for f in ("joint_names", "length", "mass", "com", "inertia", "rotor_inertia",
                  "gear_ratio", "effort_limit", "joint_limits"):
            check_size(f, getattr(self, f), 4 if f == "joint_limits" else 2)
        for f in ("length", "mass", "com", "inertia", "gear_ratio", "effort_limit"):
            check_positive(f, getattr(self, f))
        check_range("rotor_inertia", self.rotor_inertia, 0.0)
        for j, (lo, hi) in enumerate(self.joint_limits):
            if not lo < hi:
                raise ValueError(f"joint_limits[{j}]=({lo}, {hi}) must be (low, high) with "
                                 f"low < high (infinite bounds allowed: the joint is free)")

    @property
    def reflected_inertia(self) -> np.ndarray:
        return np.asarray(self.rotor_inertia) * np.asarray(self.gear_ratio) ** 2

    def scaled(self, mass_scale=(1.0, 1.0), inertia_scale=(1.0, 1.0)) -> TwoLinkParams:
        """A copy with masses and inertias scaled (model error, Monte Carlo draws)."""
        return dataclasses.replace(
            self, mass=tuple(np.multiply(self.mass, mass_scale).tolist()),
            inertia=tuple(np.multiply(self.inertia, inertia_scale).tolist()))


def _combine(human: Segment, body_mass, length, exo_mass):
    """Human segment plus a uniform exoskeleton rod of the same length: (m, c, I about com)."""
    m_h, c_h, i_h = segment_properties(human, body_mass, length)
    c_e, i_e = length / 2, exo_mass * length ** 2 / 12
    m = m_h + exo_mass
    c = (m_h * c_h + exo_mass * c_e) / m
    i = i_h + m_h * (c_h - c) ** 2 + i_e + exo_mass * (c_e - c) ** 2
    return m, c, i


UPPER_LIMB_BODY = (55.0, 0.186 * 1.70, 0.146 * 1.70)
"""Li et al. Section II-E: 55 kg, 170 cm; Winter's length fractions (upper arm 0.186 H, forearm
0.146 H)."""
UPPER_LIMB_EXO_MASS = (1.0, 0.8)
UPPER_LIMB_SEGMENTS = (WINTER_UPPER_ARM, WINTER_FOREARM_HAND)
UPPER_LIMB_RANGE = ((-1.5, 2.5), (0.0, 2.4))


def _rods(name, joint_names, lengths, masses, **motors) -> TwoLinkParams:
    """An exoskeleton of uniform rods (centre of mass mid-link, I = m L^2 / 12) and motors."""
    return TwoLinkParams(name=name, joint_names=joint_names, length=tuple(lengths),
                         mass=tuple(masses), com=tuple(L / 2 for L in lengths),
                         inertia=tuple(m * L ** 2 / 12 for m, L in zip(masses, lengths)),
                         **motors)


def _with_human(exo: TwoLinkParams, segments, body_mass: float) -> TwoLinkParams:
    """``exo`` with the human segments rigidly strapped to its links (one body per link)."""
    m, c, i = zip(*(_combine(seg, body_mass, L, m_exo)
                    for seg, L, m_exo in zip(segments, exo.length, exo.mass)))
    return dataclasses.replace(exo, mass=m, com=c, inertia=i)


def _human(name, joint_names, segments, body, limits) -> TwoLinkParams:
    """A human limb alone: no rotor (reflected inertia 0), wide placeholder effort limits (the
    motor control saturates), the exoskeleton's range as joint limits (not enforced)."""
    body_mass, lengths = body[0], body[1:]
    m, c, i = zip(*(segment_properties(seg, body_mass, L) for seg, L in zip(segments, lengths)))
    return TwoLinkParams(name=name, joint_names=joint_names, length=tuple(lengths), mass=m,
                         com=c, inertia=i, rotor_inertia=(0.0, 0.0), gear_ratio=(1.0, 1.0),
                         joint_limits=limits, effort_limit=(500.0, 500.0))


def upper_limb_params() -> TwoLinkParams:
    """Paper 1's arm with the exoskeleton cuffed to it, as one rigid chain per link.

    Subject 55 kg, 170 cm (Section II-E); robot links assumed. Segment lengths from Winter's
    length fractions (upper arm 0.186 H, forearm 0.146 H); the exoskeleton links are assumed
    aluminium rods of 1.0 kg and 0.8 kg (the paper gives no masses). Motors: Maxon EC45 flat
    (Section III-A), rotor inertia 181 g cm^2 (datasheet, 70 W version) through an assumed 100:1
    gear, i.e. 0.181 kg m^2 reflected per joint. Section V's desired inertia M_r = diag(0.47,
    0.50) kg m^2 is of the same order as these joint inertias. This is the plant of the loop with
    the human as added mass (eq 19 as printed) and the model of the active-human loop.
    """
    return _with_human(upper_limb_exo_params(), UPPER_LIMB_SEGMENTS, UPPER_LIMB_BODY[0])


def upper_limb_exo_params() -> TwoLinkParams:
    """The arm exoskeleton alone (the rods and motors of ``upper_limb_params``)."""
    return _rods("upper_limb_exo", ("shoulder", "elbow"), UPPER_LIMB_BODY[1:],
                 UPPER_LIMB_EXO_MASS, rotor_inertia=(1.81e-5, 1.81e-5),
                 gear_ratio=(100.0, 100.0), joint_limits=UPPER_LIMB_RANGE,
                 effort_limit=(40.0, 40.0))


def human_arm_params() -> TwoLinkParams:
    """The subject's upper arm and forearm-and-hand alone (Winter at 55 kg, 170 cm)."""
    return _human("human_arm", ("human_shoulder", "human_elbow"), UPPER_LIMB_SEGMENTS,
                  UPPER_LIMB_BODY, UPPER_LIMB_RANGE)


LOWER_LIMB_BODY = (70.0, 0.38, 0.40)
"""Zhang et al. Section 4.1: 70 kg subject, thigh 0.38 m, calf 0.40 m."""
LOWER_LIMB_EXO_MASS = (2.0, 1.5)
LOWER_LIMB_SEGMENTS = (WINTER_THIGH, WINTER_LEG_FOOT)
LOWER_LIMB_RANGE = ((-0.8, 1.2), (-1.6, 0.1))


def lower_limb_params() -> TwoLinkParams:
    """Paper 2's leg with the exoskeleton strapped to it, as one rigid chain per link (eq 3).

    170 cm, 70 kg, thigh 0.38 m, calf 0.40 m (Section 4.1). Thigh and leg-and-foot from Winter's
    table at 70 kg; exoskeleton thigh and calf links assumed 2.0 kg and 1.5 kg rods; motors with
    ball screws (eq 5) modelled as a rotor of 1e-4 kg m^2 through an effective 50:1 reduction
    (0.25 kg m^2 reflected; assumed, the paper gives none). This is the controllers' model of the
    coupled system (exoskeleton plus estimated leg) and the plant of the kinematic-human variant.
    The URDF limits are wide mechanical stops; the hardware's range of motion (Section 5.1) is
    enforced by ``exo_drake.robot.safety``.
    """
    return _with_human(lower_limb_exo_params(), LOWER_LIMB_SEGMENTS, LOWER_LIMB_BODY[0])


def lower_limb_exo_params() -> TwoLinkParams:
    """The exoskeleton alone (the rods and motors of ``lower_limb_params``, without the leg)."""
    return _rods("lower_limb_exo", ("hip", "knee"), LOWER_LIMB_BODY[1:], LOWER_LIMB_EXO_MASS,
                 rotor_inertia=(1e-4, 1e-4), gear_ratio=(50.0, 50.0),
                 joint_limits=LOWER_LIMB_RANGE, effort_limit=(200.0, 200.0))


def human_leg_params() -> TwoLinkParams:
    """The subject's thigh and leg-and-foot alone (Winter at 70 kg, Section 4.1's lengths)."""
    return _human("human_leg", ("human_hip", "human_knee"), LOWER_LIMB_SEGMENTS,
                  LOWER_LIMB_BODY, LOWER_LIMB_RANGE)


URDF_STYLES = ("combined", "exo", "human", "ghost")
"""Visuals: exoskeleton and human on one link (``combined``), exoskeleton rods and motors only
(``exo``), the human limb only (``human``), a translucent human limb (``ghost``)."""


def two_link_urdf(p: TwoLinkParams, style: str = "combined") -> str:
    """URDF text of the plant, with visual geometry in one of ``URDF_STYLES``."""
    check_choice("style", style, set(URDF_STYLES))
    links, joints = [], []
    parent = "world"
    radius = (0.045, 0.038) if p.name.startswith("upper") else (0.07, 0.05)
    skin = "0.93 0.75 0.62 0.85" if style != "ghost" else "0.35 0.75 1.0 0.25"
    exo, human = style in ("combined", "exo"), style in ("combined", "human", "ghost")
    # beside a separate human limb the rods sit on the camera's side (-y) so both show
    side = 1.0 if style == "combined" else -1.0
    for k in range(2):
        L, link = p.length[k], f"link{k + 1}"
        links.append(f"""
  <link name="{link}">
    <inertial>
      <origin xyz="0 0 {-p.com[k]:.12g}"/>
      <mass value="{p.mass[k]:.12g}"/>
      <inertia ixx="{p.inertia[k]:.12g}" iyy="{p.inertia[k]:.12g}" izz="{p.inertia[k] * 0.05:.12g}"
               ixy="0" ixz="0" iyz="0"/>
    </inertial>""")
        if exo:
            links[-1] += f"""
    <visual name="{link}_exo">
      <origin xyz="0 {0.07 * side:.12g} {-L / 2:.12g}"/>
      <geometry><box size="0.03 0.015 {L:.12g}"/></geometry>
      <material name="exo_grey"><color rgba="0.55 0.58 0.62 1"/></material>
    </visual>
    <visual name="{link}_motor">
      <origin xyz="0 {0.09 * side:.12g} 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
      <material name="motor_blue"><color rgba="0.15 0.3 0.7 1"/></material>
    </visual>"""
        if human:
            links[-1] += f"""
    <visual name="{link}_human">
      <origin xyz="0 0 {-L / 2:.12g}"/>
      <geometry><capsule radius="{radius[k]}" length="{L - 2 * radius[k]:.12g}"/></geometry>
      <material name="skin_{style}"><color rgba="{skin}"/></material>
    </visual>"""
        links[-1] += """
  </link>"""
        origin = "0 0 0" if k == 0 else f"0 0 {-p.length[0]:.12g}"
        lo, hi = p.joint_limits[k]
        joints.append(f"""
  <joint name="{p.joint_names[k]}" type="revolute">
    <parent link="{parent}"/>
    <child link="{link}"/>
    <origin xyz="{origin}"/>
    <axis xyz="0 -1 0"/>
    <limit lower="{lo}" upper="{hi}" effort="{p.effort_limit[k]}" velocity="20"/>
  </joint>
  <transmission name="{p.joint_names[k]}_transmission" type="SimpleTransmission">
    <actuator name="{p.joint_names[k]}_motor">
      <drake:rotor_inertia value="{p.rotor_inertia[k]}"/>
      <drake:gear_ratio value="{p.gear_ratio[k]}"/>
    </actuator>
    <joint name="{p.joint_names[k]}"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>""")
        parent = link
    return (f'<?xml version="1.0"?>\n<!-- Generated by exo_drake.robot.plants.two_link_urdf from '
            f'{p.name} parameters; sources in exo_drake/plants.py. -->\n'
            f'<robot name="{p.name}" xmlns:drake="http://drake.mit.edu">'
            + "".join(links) + "".join(joints) + "\n</robot>\n")


def model_path(p: TwoLinkParams) -> Path:
    return MODELS_DIR / f"{p.name}.urdf"


def write_models() -> list[Path]:
    """Regenerates the URDF files in ``models/`` from the parameter functions."""
    paths = []
    for p in (upper_limb_params(), lower_limb_params()):
        model_path(p).write_text(two_link_urdf(p))
        paths.append(model_path(p))
    return paths


def add_plant(builder, p: TwoLinkParams, *, with_scene_graph: bool = True):
    """Adds the limb plant (continuous) to ``builder`` from its URDF; returns (plant, scene_graph).

    The URDF is parsed from ``models/`` when its parameters are the defaults, else generated from
    ``p`` (a scaled or drawn variant); joint limits are not enforced as constraints (the safety
    supervisor handles them, Section 5).
    """
    if with_scene_graph:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    else:
        plant, scene_graph = builder.AddSystem(MultibodyPlant(0.0)), None
    parser = Parser(plant)
    path = model_path(p)
    defaults = {upper_limb_params().name: upper_limb_params(),
                lower_limb_params().name: lower_limb_params()}
    if path.exists() and defaults.get(p.name) == p:
        parser.AddModels(str(path))
    else:
        parser.AddModelsFromString(two_link_urdf(p), "urdf")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])
    plant.Finalize()
    plant.set_name(p.name)
    plant._two_link_params = p         # its closed form, for exo_drake.compiler
    return plant, scene_graph


def add_coupled_plant(builder, exo: TwoLinkParams, human: TwoLinkParams, *,
                      with_scene_graph: bool = True):
    """The exoskeleton and the human limb as two model instances of one continuous plant.

    Both chains hinge at the same point about the same axes (the exoskeleton's joints are aligned
    with the human's, as Zhang et al. Section 2.2 assume); nothing joins them inside the plant:
    the straps or cuffs are added by the caller (``exo_drake.robot.straps``). Each instance has its
    own state output [q, v] and actuation input (the exoskeleton's motors; the human's joint
    torques); the plant's state is x = [q_e, q_h, v_e, v_h]. Returns (plant, scene_graph,
    exo_instance, human_instance); without ``with_scene_graph`` the scene graph is None (and
    the plant has its registered closed form's ports only, so ``exo_drake.compiler`` can fuse
    it; ``add_coupled_geometry`` draws the chains from their positions instead).
    """
    if with_scene_graph:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    else:
        plant, scene_graph = builder.AddSystem(MultibodyPlant(0.0)), None
    parser = Parser(plant)
    exo_instance = parser.AddModelsFromString(two_link_urdf(exo, "exo"), "urdf")[0]
    human_instance = parser.AddModelsFromString(two_link_urdf(human, "human"), "urdf")[0]
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])
    plant.Finalize()
    plant.set_name(f"{exo.name}_and_{human.name}")
    plant._coupled_two_link_params = (exo, human)     # its closed form, for exo_drake.compiler
    return plant, scene_graph, exo_instance, human_instance


def add_ghost(builder, scene_graph, p: TwoLinkParams, positions):
    """A translucent copy of limb ``p`` posed by the output port ``positions`` (2 joint angles).

    Visual only (a geometry source of ``scene_graph`` with no dynamics): the intended pose beside
    the simulated one in a recording. Returns the ghost's (unsimulated) plant, to keep it alive.
    """
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    ghost = MultibodyPlant(0.0)
    ghost.RegisterAsSourceForSceneGraph(scene_graph)
    Parser(ghost).AddModelsFromString(two_link_urdf(
        dataclasses.replace(p, name=f"{p.name}_ghost"), "ghost"), "urdf")
    ghost.Finalize()
    to_pose = builder.AddNamedSystem(f"{p.name}_ghost_pose", MultibodyPositionToGeometryPose(ghost))
    builder.Connect(positions, to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(ghost.get_source_id()))
    return ghost




def _is_add_plant_limb(system) -> bool:
    """A plant of ``add_plant`` with the gravity it set (the one thing a finalized plant may
    still change that ``two_link_state_derivative_kernel`` assumes; its URDF has no joint
    damping, and none can be added after ``Finalize``)."""
    return (isinstance(system, MultibodyPlant) and hasattr(system, "_two_link_params")
            and np.array_equal(system.gravity_field().gravity_vector(), [0.0, 0.0, -GRAVITY]))


def _two_link_closed_form(plant) -> ClosedForm:
    """The plant of ``add_plant`` as a contract block: input ``actuation``, output ``state``
    [q, v] (its ``state`` port and its model instance's), its default state, the closed form
    with the plant's own effort limits."""
    p = plant._two_link_params
    limit = np.array([plant.get_joint_actuator(index).effort_limit()
                      for index in plant.GetJointActuatorIndices()])
    initial = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    derivative = KernelCall(two_link_state_derivative_kernel, ("actuation", STATE),
                            (limit, *two_link_coefficients(p)))
    block = Block(inputs=(InputPort("actuation", 2),),
                  state=ContinuousState(initial, derivative),
                  outputs=(OutputPort("state", 4, slice_of=(STATE, 0, 4)),))
    instance = plant.GetModelInstanceByName(p.name)
    outputs = {int(plant.get_state_output_port().get_index()): 0,
               int(plant.get_state_output_port(instance).get_index()): 0}
    return ClosedForm(block, (int(plant.get_actuation_input_port().get_index()),), outputs)


register_closed_form(_is_add_plant_limb, _two_link_closed_form)




def _coupled_layout(plant) -> tuple | None:
    """(exo instance, human instance) of a plant of ``add_coupled_plant`` whose state is
    [q_e, q_h, v_e, v_h] with each chain's actuators on its joints in order (what
    ``coupled_two_link_state_derivative_kernel`` assumes), else None."""
    instances = tuple(plant.GetModelInstanceByName(p.name)
                      for p in plant._coupled_two_link_params)
    for chain, (instance, p) in enumerate(zip(instances, plant._coupled_two_link_params)):
        for k, name in enumerate(p.joint_names):
            joint = plant.GetJointByName(name, instance)
            if (joint.position_start(), joint.velocity_start()) != (2 * chain + k, 2 * chain + k):
                return None
        actuated = [plant.get_joint_actuator(a).joint().name()
                    for a in plant.GetJointActuatorIndices(instance)]
        if actuated != list(p.joint_names):
            return None
    return instances


def _is_coupled_plant(system) -> bool:
    """A plant of ``add_coupled_plant`` with the gravity it set and the state layout of its
    closed form (``_is_add_plant_limb`` says why gravity)."""
    return (isinstance(system, MultibodyPlant) and hasattr(system, "_coupled_two_link_params")
            and np.array_equal(system.gravity_field().gravity_vector(), [0.0, 0.0, -GRAVITY])
            and _coupled_layout(system) is not None)


def _coupled_closed_form(plant) -> ClosedForm:
    """The plant of ``add_coupled_plant`` as a contract block: inputs ``exo_actuation`` and
    ``human_actuation`` (its model instances' actuation ports), outputs ``state`` x =
    [q_e, q_h, v_e, v_h] (its ``state`` port), ``exo_state`` and ``human_state`` [q, v] (its
    instances' state ports), its default state, the closed form with the plant's own effort
    limits."""
    instances = _coupled_layout(plant)
    limits = [np.array([plant.get_joint_actuator(a).effort_limit()
                        for a in plant.GetJointActuatorIndices(i)]) for i in instances]
    coefficients = [np.array(two_link_coefficients(p)) for p in plant._coupled_two_link_params]
    derivative = KernelCall(coupled_two_link_state_derivative_kernel,
                            ("exo_actuation", "human_actuation", STATE),
                            (*limits, *coefficients))
    initial = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    block = Block(inputs=(InputPort("exo_actuation", 2), InputPort("human_actuation", 2)),
                  state=ContinuousState(initial, derivative),
                  outputs=(OutputPort("state", 8, slice_of=(STATE, 0, 8)),
                           OutputPort("instance_states", 8, call=KernelCall(
                               coupled_instance_states_kernel, (STATE,))),
                           OutputPort("exo_state", 4, slice_of=("instance_states", 0, 4)),
                           OutputPort("human_state", 4, slice_of=("instance_states", 4, 8))))
    index = lambda port: int(port.get_index())  # noqa: E731
    outputs = {index(plant.get_state_output_port()): 0,
               index(plant.get_state_output_port(instances[0])): 2,
               index(plant.get_state_output_port(instances[1])): 3}
    return ClosedForm(block, tuple(index(plant.get_actuation_input_port(i)) for i in instances),
                      outputs)


register_closed_form(_is_coupled_plant, _coupled_closed_form)


def add_coupled_geometry(builder, scene_graph, exo: TwoLinkParams, human: TwoLinkParams,
                         positions):
    """The exoskeleton and the human limb of ``add_coupled_plant`` as geometry only, posed by the
    output port ``positions`` ([q_exo, q_human], 4 joint angles): for a loop that simulates the
    two chains in closed form and still draws them. Returns the (unsimulated) plant, to keep it
    alive."""
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    parser = Parser(plant)
    parser.AddModelsFromString(two_link_urdf(exo, "exo"), "urdf")
    parser.AddModelsFromString(two_link_urdf(human, "human"), "urdf")
    plant.Finalize()
    to_pose = builder.AddNamedSystem("coupled_geometry_pose",
                                     MultibodyPositionToGeometryPose(plant))
    builder.Connect(positions, to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    return plant


if __name__ == "__main__":
    for path in write_models():
        print(f"wrote {path}")
