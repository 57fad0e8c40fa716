"""Paper 1's Fig. 1 chain (sEMG -> impedance) under a prescribed joint motion, as one diagram."""

from __future__ import annotations

import dataclasses

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine

from exo_drake.human.arm_chain import HumanArmParams, add_human_arm
from exo_drake.simulation import Built


def build_muscle_chain(params: HumanArmParams = HumanArmParams(), duration_s: float = 18.0,
                       amplitude_rad: float = 0.5, frequency_rad_s: float = 1.0) -> Built:
    """Paper 1's Fig. 1 chain under a prescribed joint motion q = amplitude sin(frequency t).

    Logs the raw sEMG, envelopes, activations, muscle forces, net joint torque, STI, stiffness and
    viscosity (the analogues of the paper's Figs. 1, 7 and 8). The sEMG processing runs online in
    the diagram here (``semg_mode="online"``), whatever ``params`` says: this is its showcase.
    """
    params = dataclasses.replace(params, semg_mode="online")
    builder = DiagramBuilder()
    s = add_human_arm(builder, params, duration_s)
    motion = builder.AddNamedSystem("joint_motion", Sine(amplitude_rad, frequency_rad_s, 0.0, 2))
    builder.Connect(motion.get_output_port(0), s["muscles"].GetInputPort("joint_angle"))
    s["joint_motion"] = motion
    period = 1.0 / params.fs
    loggers = {
        "raw_semg": LogVectorOutput(s["semg_source"].get_output_port(), builder, period),
        "envelope": LogVectorOutput(s["semg_processing"].get_output_port(), builder, period),
        "activation": LogVectorOutput(s["activation"].get_output_port(), builder, period),
        "muscle_force": LogVectorOutput(s["muscles"].GetOutputPort("muscle_force"), builder,
                                        period),
        "joint_angle": LogVectorOutput(motion.get_output_port(0), builder, period),
    }
    for name in ("joint_torque", "sti", "stiffness", "viscosity"):
        loggers[name] = LogVectorOutput(s["joint_impedance"].GetOutputPort(name), builder, period)
    diagram = builder.Build()
    diagram.set_name("muscle_chain")
    return Built(diagram, s, loggers)
