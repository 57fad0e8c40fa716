"""Straps (cuffs) between an exoskeleton and the human limb it carries, as joint-space springs.

Zhang et al. 2022 eqs (6)-(8): tau_int = K_imp (theta_h - theta), K_imp = 17 N m/rad, the torque
the human limb exerts on the exoskeleton at each joint through the straps; the exoskeleton
pushes back on the limb with -tau_int. Both chains hinge about the same axes
(``exo_drake.robot.plants.add_coupled_plant``), so the strap is read per joint, in joint
coordinates, exactly as the paper writes it, with a damping term added:

    tau_strap = K (q_h - q_e) + D (v_h - v_e)            (N m; K in N m/rad, D in N m s/rad)

Damping: the paper gives none. Soft tissue under a strap is a Kelvin-Voigt element; the default
D = 0.5 N m s/rad is argued, not measured: K_imp = 17 N m/rad against the shank's ~0.35 kg m^2
about the knee (Winter, 70 kg) has a critical damping 2 sqrt(17 x 0.35) = 4.9 N m s/rad, and
0.5 is a damping ratio of ~0.1, the light end of the ratios used for soft tissue in wobbling-mass
models of the leg. Built from Drake's C++ primitives (Multiplexer, MatrixGain): no per-step Python,
and it converts to AutoDiff and symbolic form for free.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.primitives import Gain, MatrixGain, Multiplexer

from exo_drake.params import check_positive, check_range


@dataclasses.dataclass(frozen=True)
class StrapParams:
    """Strap stiffness and damping, the same at every joint (eqs (7)-(8) use one K_imp)."""

    stiffness_Nm_per_rad: float = 17.0
    """K_imp, Zhang et al. 2022 eqs (7)-(8)."""
    damping_Nms_per_rad: float = 0.5
    """Argued in the module docstring."""

    def __post_init__(self):
        check_positive("stiffness_Nm_per_rad", self.stiffness_Nm_per_rad)
        check_range("damping_Nms_per_rad", self.damping_Nms_per_rad, 0.0)


def strap_gain(p: StrapParams) -> np.ndarray:
    """The 2 x 8 matrix mapping [q_e, v_e, q_h, v_h] to tau_strap (module docstring)."""
    K, D = p.stiffness_Nm_per_rad * np.eye(2), p.damping_Nms_per_rad * np.eye(2)
    return np.hstack([-K, -D, K, D])


def add_straps(builder, exo_state, human_state, p: StrapParams = StrapParams()):
    """Adds the straps; returns (tau_strap port: the torque on the exoskeleton's joints, and its
    reaction on the human's joints, -tau_strap)."""
    states = builder.AddNamedSystem("strap_states", Multiplexer([4, 4]))
    builder.Connect(exo_state, states.get_input_port(0))
    builder.Connect(human_state, states.get_input_port(1))
    strap = builder.AddNamedSystem("straps", MatrixGain(strap_gain(p)))
    builder.Connect(states.get_output_port(), strap.get_input_port())
    reaction = builder.AddNamedSystem("strap_reaction", Gain(-1.0, 2))
    builder.Connect(strap.get_output_port(), reaction.get_input_port())
    return strap.get_output_port(), reaction.get_output_port()
