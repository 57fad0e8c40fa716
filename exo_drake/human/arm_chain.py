"""The human side of paper 1 as one diagram: sEMG -> envelope -> activation -> muscles -> impedance.

Li et al. 2017 Fig. 1: processed sEMG u_i -> activations a_i (1) -> muscle-tendon forces (2)-(8),
fed by the joint angles -> net torque, STI, stiffness and viscosity of each joint (9)-(12).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from exo_drake.human.impedance import (
    JointImpedance,
    JointImpedanceParams,
)
from exo_drake.human.muscle import HillMuscles, MuscleSetParams
from exo_drake.params import check_choice, check_integer, check_positive, check_range, check_size
from exo_drake.human.semg import (
    ActivationParams,
    MuscleActivation,
    SemgFilterParams,
    SemgProcessing,
    SyntheticSemgParams,
    cocontraction_profile,
    estimate_mvc,
    semg_envelope,
    semg_playback_source,
    synthetic_semg,
)


@dataclasses.dataclass(frozen=True)
class HumanArmParams:
    """Everything on the human side: recording, processing, activation, muscles, impedance.

    ``tight_s``, ``relaxed_level``, ``tight_level``: the co-contraction profile of Section II-E.
    ``mvc_error``: relative error of the MVC normaliser per channel (0 = exact calibration).
    ``semg_mode``: ``"online"`` runs the processing chain in the diagram (``SemgProcessing``, at
    ``fs``); ``"precomputed"`` (default) processes the recording with ``semg_envelope`` first and
    plays the envelope back. The sEMG chain is open loop (nothing in the loop feeds it) and the
    offline function equals the online chain sample for sample (tests), so the loop sees the same
    signal; precomputing removes the ``fs``-rate events from the simulation (2x faster).
    """

    fs: float = 1024.0
    seed: int = 0
    tight_s: tuple[float, float] = (5.0, 13.0)
    relaxed_level: float = 0.08
    tight_level: float = 0.5
    mvc_error: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    semg_mode: str = "precomputed"
    synthetic: SyntheticSemgParams = SyntheticSemgParams()
    filters: SemgFilterParams = SemgFilterParams()
    activation: ActivationParams = ActivationParams()
    muscles: MuscleSetParams = MuscleSetParams()
    impedance: JointImpedanceParams = JointImpedanceParams()

    def __post_init__(self):
        check_positive("fs", self.fs)
        check_range("relaxed_level", self.relaxed_level, 0.0, 1.0)
        check_range("tight_level", self.tight_level, 0.0, 1.0)
        check_size("mvc_error", self.mvc_error, len(self.muscles.names))
        check_range("mvc_error", self.mvc_error, -0.9, 10.0)
        check_size("tight_s", self.tight_s, 2)
        check_integer("seed", self.seed, 0)
        check_choice("semg_mode", self.semg_mode, {"online", "precomputed"})


def synthetic_recording(params: HumanArmParams, duration_s: float):
    """Raw sEMG of the session and the MVC normaliser from a separate synthetic MVC trial.

    Returns (raw (n, 4) mV, activation profile (n, 4), mvc (4,)). Seeded by ``params.seed``.
    """
    check_positive("duration_s", duration_s)
    n = int(np.ceil(duration_s * params.fs)) + 1
    t = np.arange(n) / params.fs
    profile = cocontraction_profile(t, params.tight_s, params.relaxed_level, params.tight_level)
    raw = synthetic_semg(profile, params.fs, params.seed, params.synthetic)
    return raw, profile, synthetic_mvc(params)


def synthetic_mvc(params: HumanArmParams) -> np.ndarray:
    """The MVC normaliser from a separate synthetic MVC trial (full activation, 4 s), with the
    scenario's calibration error ``mvc_error`` applied."""
    mvc_trial = synthetic_semg(np.ones((int(4 * params.fs), 4)), params.fs, params.seed + 1,
                               params.synthetic)
    mvc = estimate_mvc(mvc_trial, params.fs, params.filters)
    return mvc * (1.0 + np.asarray(params.mvc_error))


def add_semg_envelope(builder: DiagramBuilder, params: HumanArmParams, duration_s: float,
                      raw=None, mvc=None):
    """Adds the recording's playback and its processing (online or precomputed, ``semg_mode``);
    returns (source, processing): ``processing``'s output is the envelope u (n_channels).
    ``raw``/``mvc`` replace the synthetic recording (a user's own data)."""
    if raw is None:
        raw, _, mvc_synth = synthetic_recording(params, duration_s)
        mvc = mvc_synth if mvc is None else mvc
    source = builder.AddSystem(semg_playback_source(raw, params.fs))
    if params.semg_mode == "online":
        processing = builder.AddSystem(SemgProcessing(params.fs, 4, mvc, params.filters))
        builder.Connect(source.get_output_port(), processing.get_input_port())
    else:
        processing = builder.AddSystem(semg_playback_source(
            semg_envelope(raw, params.fs, mvc, params.filters), params.fs))
        processing.set_name("semg_envelope_playback")
    return source, processing


def add_human_arm(builder: DiagramBuilder, params: HumanArmParams, duration_s: float,
                  raw=None, mvc=None):
    """Adds the chain to ``builder``; returns a dict of the added systems.

    The muscles' ``joint_angle`` input is left for the caller to connect. ``raw``/``mvc`` replace
    the synthetic recording (a user's own data).
    """
    source, processing = add_semg_envelope(builder, params, duration_s, raw, mvc)
    return {"semg_source": source, "semg_processing": processing} | add_impedance_estimate(
        builder, processing.get_output_port(), params.activation, params.muscles,
        params.impedance)


def add_impedance_estimate(builder: DiagramBuilder, envelope, activation: ActivationParams,
                           muscles: MuscleSetParams, impedance: JointImpedanceParams) -> dict:
    """Eq (1), the Hill muscles and eqs (9)-(12) fed by the ``envelope`` output port; returns
    the systems ``activation``, ``muscles`` (its ``joint_angle`` input left to the caller) and
    ``joint_impedance``."""
    act = builder.AddNamedSystem("activation", MuscleActivation(activation))
    hill = builder.AddNamedSystem("muscles", HillMuscles(muscles))
    imp = builder.AddNamedSystem("joint_impedance", JointImpedance(muscles, impedance))
    builder.Connect(envelope, act.get_input_port())
    builder.Connect(act.get_output_port(), hill.GetInputPort("activation"))
    builder.Connect(hill.GetOutputPort("muscle_torque"), imp.get_input_port())
    return {"activation": act, "muscles": hill, "joint_impedance": imp}



