"""Every parameter of Li et al. 2017's Section V experiment (``UpperLimbScenario``; defaults
are the paper's values) and eq (19) as printed (``eq19_scenario``); the loop is
``exo_drake.experiments.upper_limb``."""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.control.adaptive import AdaptiveControllerParams
from exo_drake.control.reference_model import ReferenceModelParams
from exo_drake.experiments.stiffness_calibration import CalibrationScenario
from exo_drake.human.arm_chain import HumanArmParams
from exo_drake.human.emg_files import EmgFileParams
from exo_drake.human.motor_control import HumanParams
from exo_drake.human.muscle_control import ActivationDynamicsParams
from exo_drake.params import (
    check_choice,
    check_finite,
    check_fits_in_memory,
    check_positive,
    check_range,
    check_size,
)
from exo_drake.robot.actuators import DeadzoneParams
from exo_drake.robot.observers import HighGainObserverParams
from exo_drake.robot.plants import TwoLinkParams, upper_limb_exo_params, upper_limb_params
from exo_drake.robot.straps import StrapParams
from exo_drake.simulation import DEFAULT_MAX_WALL_S

RELAXED_HUMAN_STIFFNESS = (8.0, 10.0)
"""N m/rad, shoulder and elbow: about the relaxed level the sEMG chain gives (the muscle-chain
demo measures 7.2 and 10.4); the constant human used for linearisation (``human_source``)."""


LOG_PERIOD_S = 0.01
"""The loggers' period (s): a compiled run's group advances one of it per update."""

BYTES_PER_SIMULATED_S = 2e6
"""Memory a simulated second of this loop takes, its build and logs together (bytes; about 1 MB
measured for the build, doubled for the logs and headroom): ``duration_s`` is checked against
the machine's memory with it before anything is allocated."""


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
    human_model: str = "active"
    """``eq19``: the human as added mass on the exoskeleton's links, its sEMG open loop (eq 19 as
    printed); ``active``: a muscle-driven human arm cuffed to the exoskeleton (module docstring)."""
    desired_offset_rad: list[float] = dataclasses.field(default_factory=lambda: [0.0, 1.0])
    """Added to q_d = A sin(w t): the posture the task oscillates about (``active``: the elbow at
    1 rad keeps 0.5 sin t inside the elbow's range [0, 2.4] rad)."""
    human: HumanArmParams = HumanArmParams()
    emg: EmgFileParams = EmgFileParams()
    """The user's own raw sEMG in place of the synthetic recording (``with_recording``;
    ``exo_drake.human.emg_files``), at the rate ``human.fs``. With ``eq19`` it is the loop's sEMG
    (open loop: the human is added mass). With ``active`` it replaces the sEMG the robot reads
    (``ExcitationSemg``'s source): the simulated human still acts (intent, co-contraction
    ``human.tight_s``, muscles, cuffs), while the robot's impedance estimate comes from the
    recording. Empty ``emg.file``: the synthetic recording."""
    motor: HumanParams = HumanParams(strength=1.0, peak_torque_Nm=[50.0, 50.0])
    """The arm's motor control (intent, delay, feedback); a healthy subject by default."""
    cuffs: StrapParams = StrapParams()
    """Upper-arm and forearm cuffs as joint-space spring-dampers (``exo_drake.robot.straps``);
    the papers give no cuff values for the arm: Zhang et al.'s K_imp = 17 N m/rad is used."""
    activation_dynamics: ActivationDynamicsParams = ActivationDynamicsParams()
    stiffness_source: str = "eq18"
    """What reaches the reference model (active human only): ``eq11``, K_l = alpha STI + beta
    per joint; ``eq18``, the paper's control-law stiffness K_J = J^T K_P J, K_P from the
    incremental estimator (16) with eq (13)'s coefficients calibrated by ``calibration``."""
    calibration: CalibrationScenario = CalibrationScenario()
    eq11_coefficients: str = "identified"
    """alpha_l, beta_l of eq (11) (active human only): ``illustrative`` (``human.impedance``) or
    ``identified`` from the calibration trials against the simulated human's true stiffness."""
    deadzone: DeadzoneParams = DeadzoneParams(operating_range_Nm=(-10.0, 10.0))
    observer: HighGainObserverParams = HighGainObserverParams()
    reference: ReferenceModelParams = ReferenceModelParams()
    controller: AdaptiveControllerParams = AdaptiveControllerParams()
    max_wall_s: float = DEFAULT_MAX_WALL_S
    """Wall-time budget of the simulation (s); past it the run stops with status ``stalled``."""

    def __post_init__(self):
        check_positive("duration_s", self.duration_s)
        check_fits_in_memory("duration_s", self.duration_s, BYTES_PER_SIMULATED_S, "s")
        check_positive("max_wall_s", self.max_wall_s)
        if self.controller.n != 2:
            raise ValueError(f"controller.K2={self.controller.K2!r} (and its other per-joint "
                             f"lists) must have 2 entries: shoulder, elbow")
        check_size("observer.lambda_bar", self.observer.lambda_bar, 2)
        check_range("desired_amplitude_rad", self.desired_amplitude_rad, 0.0, 1.0)
        check_positive("desired_frequency_rad_s", self.desired_frequency_rad_s)
        check_range("disturbance_amplitude_Nm", self.disturbance_amplitude_Nm, 0.0)
        check_positive("mass_scale", self.mass_scale)
        check_positive("inertia_scale", self.inertia_scale)
        check_range("rotor_inertia_scale", self.rotor_inertia_scale, 0.0)
        check_choice("human_model", self.human_model, {"eq19", "active"})
        check_choice("stiffness_source", self.stiffness_source, {"eq11", "eq18"})
        check_choice("eq11_coefficients", self.eq11_coefficients, {"illustrative", "identified"})
        lo, hi = self.human.tight_s
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f"human.tight_s={tuple(self.human.tight_s)!r} must be (start, end) "
                             f"with 0 <= start < end (s)")
        if self.eq11_coefficients == "identified" and self.human_model != "active":
            raise ValueError("eq11_coefficients='identified' needs human_model='active'")
        if self.stiffness_source == "eq18" and self.human_model != "active":
            raise ValueError("stiffness_source='eq18' needs human_model='active' (its sEMG "
                             "calibration runs on the simulated human)")
        check_size("desired_offset_rad", self.desired_offset_rad, 2)
        check_finite("desired_offset_rad", self.desired_offset_rad)
        check_size("mass_scale", self.mass_scale, 2)
        check_size("inertia_scale", self.inertia_scale, 2)

    def plant_params(self, exo_only: bool = False) -> TwoLinkParams:
        """The exoskeleton (with the human's mass unless ``exo_only``), scaled by the draw."""
        p = (upper_limb_exo_params() if exo_only else upper_limb_params()).scaled(
            self.mass_scale, self.inertia_scale)
        return dataclasses.replace(p, rotor_inertia=tuple(
            np.multiply(p.rotor_inertia, self.rotor_inertia_scale).tolist()))


def eq19_scenario(**overrides) -> UpperLimbScenario:
    """The loop before the human acted: eq (19) as printed (the human as added mass, open-loop
    sEMG, K_l of eq (11) with the illustrative alpha, beta, q_d = 0.5 sin t about the hanging
    posture); ``diagrams/variants/upper_limb_eq19.yaml``."""
    return UpperLimbScenario(**({"human_model": "eq19", "desired_offset_rad": [0.0, 0.0],
                                 "stiffness_source": "eq11",
                                 "eq11_coefficients": "illustrative"} | overrides))
