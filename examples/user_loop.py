"""A loop a user wires and studies: the two-link arm tracking a sine with the library's adaptive
neural controller plus the user's own discrete PD (on the block contract), through the
deadzone, the velocity estimated by the high-gain observer.

This is a user's module, not part of the package: it defines the loop's scenario dataclass
(``UserLoopScenario``), its builder (``build_user_loop``), its metrics (RMS and max tracking
error per joint) and ``LOOP``, the ``exo_drake.studies.loops.Loop`` a study runs:

    exo-drake monte-carlo --loop examples/user_loop.py:LOOP \\
        --config examples/user_loop_study.yaml --runs 20 --out results/user_loop_study

(or ``--loop user_loop:LOOP`` with ``examples/`` on ``PYTHONPATH``). The study varies any
numeric field of ``UserLoopScenario`` by its dotted name: ``controller.gamma``,
``deadzone.b_left[0]``, ``pd.kp[1]``, ``duration_s``. Each run compiles the diagram
(``exo_drake.compiler``): the whole loop, plant included, becomes one compiled update that
advances one logging period (``LOOP.block_s``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Demultiplexer, Gain, LogVectorOutput, Sine

from exo_drake.block import STATE, Block, DiscreteState, InputPort, KernelCall, OutputPort
from exo_drake.block import block_system
from exo_drake.control.adaptive import AdaptiveControllerParams, AdaptiveNeuralController
from exo_drake.faults import Fault, SignalFault
from exo_drake.kernels import kernel
from exo_drake.params import check_choice, check_positive, check_range, check_size
from exo_drake.robot.actuators import Deadzone, DeadzoneParams
from exo_drake.robot.observers import HighGainObserver
from exo_drake.robot.plants import add_plant, model_path, upper_limb_params
from exo_drake.robot.two_link import GRAVITY
from exo_drake.simulation import Built, find_logs, only_what_was_computed
from exo_drake.studies.loops import Loop


@dataclasses.dataclass(frozen=True)
class PDParams:
    """A user's discrete PD: tau = -kp e - kd e', sampled and held every ``period_s``."""

    kp: list[float] = dataclasses.field(default_factory=lambda: [4.0, 3.0])
    kd: list[float] = dataclasses.field(default_factory=lambda: [0.4, 0.3])
    period_s: float = 1e-3

    def __post_init__(self):
        check_size("kd", self.kd, len(self.kp))
        check_range("kp", self.kp, 0.0)
        check_range("kd", self.kd, 0.0)
        check_positive("period_s", self.period_s)


@kernel
def pd_update_kernel(e, e_dot, x, kp, kd):
    """The next held torque -kp e - kd e' (N m); ``x`` (the held torque) is not read."""
    return -kp * e - kd * e_dot + 0.0 * x


@block_system("DiscretePD_")
def DiscretePD_(params: PDParams = PDParams()) -> Block:
    """Inputs ``error``, ``error_rate`` (rad, rad/s); output ``torque`` (N m), held."""
    n = len(params.kp)
    update = KernelCall(pd_update_kernel, ("error", "error_rate", STATE),
                        (np.asarray(params.kp, float), np.asarray(params.kd, float)))
    return Block(inputs=(InputPort("error", n), InputPort("error_rate", n)),
                 state=DiscreteState(np.zeros(n), params.period_s, update),
                 outputs=(OutputPort("torque", n, slice_of=(STATE, 0, n)),))


DiscretePD = DiscretePD_[None]


@dataclasses.dataclass(frozen=True)
class UserLoopScenario:
    """Everything the user's loop reads; a study varies any numeric field by its dotted name."""

    duration_s: float = 1.0
    amplitude_rad: list[float] = dataclasses.field(default_factory=lambda: [0.4, 0.3])
    frequency_rad_s: list[float] = dataclasses.field(default_factory=lambda: [2.0, 3.0])
    phase_rad: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.5])
    filter_gain: float = 5.0
    """The filtered-error gain LAMBDA (1/s): q_r' = q_d' - LAMBDA (q - q_d)."""
    controller: AdaptiveControllerParams = AdaptiveControllerParams()
    deadzone: DeadzoneParams = DeadzoneParams()
    pd: PDParams = PDParams()
    log_period_s: float = 0.01
    plant: str = "closed_form"
    """``closed_form``: ``add_plant``'s arm, which the compiler integrates inside the compiled
    update; ``urdf``: the same arm's URDF through Drake's ``Parser``, a ``MultibodyPlant``
    without a registered closed form: it stays a Drake system and only the discrete chain
    around it is compiled."""

    def __post_init__(self):
        check_choice("plant", self.plant, {"closed_form", "urdf"})
        check_positive("duration_s", self.duration_s)
        check_range("duration_s", self.duration_s, high=600.0)
        for name in ("amplitude_rad", "frequency_rad_s", "phase_rad"):
            check_size(name, getattr(self, name), 2)
        check_positive("frequency_rad_s", self.frequency_rad_s)
        check_positive("filter_gain", self.filter_gain)
        check_positive("log_period_s", self.log_period_s)
        if self.controller.n != 2 or len(self.deadzone.b_left) != 2 or len(self.pd.kp) != 2:
            raise ValueError("controller, deadzone and pd must have 2 joints each")


def _difference(builder, name, plus, minus):
    """plus - minus as a user wires it: a Gain of -1 and an Adder."""
    negate = builder.AddNamedSystem(f"{name}_negate", Gain(-1.0, 2))
    builder.Connect(minus, negate.get_input_port())
    total = builder.AddNamedSystem(name, Adder(2, 2))
    builder.Connect(plus, total.get_input_port(0))
    builder.Connect(negate.get_output_port(), total.get_input_port(1))
    return total.get_output_port()


def _plus_scaled(builder, name, a, b, gain):
    """a + gain b."""
    scaled = builder.AddNamedSystem(f"{name}_gain", Gain(gain, 2))
    builder.Connect(b, scaled.get_input_port())
    total = builder.AddNamedSystem(name, Adder(2, 2))
    builder.Connect(a, total.get_input_port(0))
    builder.Connect(scaled.get_output_port(), total.get_input_port(1))
    return total.get_output_port()


def _faulty(builder, port, fault: Fault, kinds, s: UserLoopScenario):
    """``port`` through a ``SignalFault`` when ``fault`` is one of ``kinds``, else as it is."""
    if fault.kind not in kinds:
        return port
    block = builder.AddNamedSystem(f"fault_{fault.kind}", SignalFault(2, fault, s.duration_s))
    builder.Connect(port, block.get_input_port())
    return block.get_output_port()


def _parsed_plant(builder):
    """The arm's URDF through Drake's ``Parser``, under the library's gravity."""
    plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
    Parser(plant).AddModels(str(model_path(upper_limb_params())))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])
    plant.Finalize()
    return plant


def build_user_loop(s: UserLoopScenario = UserLoopScenario(), fault: Fault = Fault()) -> Built:
    """The loop of ``s`` with ``fault`` injected: a joint-angle sensor fault on the measured
    angles, an actuator fault on the applied torque (``exo_drake.faults``)."""
    builder = DiagramBuilder()
    plant = (add_plant(builder, upper_limb_params(), with_scene_graph=False)[0]
             if s.plant == "closed_form" else _parsed_plant(builder))
    state = builder.AddNamedSystem("state_split", Demultiplexer([2, 2]))
    builder.Connect(plant.get_state_output_port(), state.get_input_port())
    q = _faulty(builder, state.get_output_port(0), fault, ("sensor_noise", "sensor_freeze"), s)
    observer = builder.AddNamedSystem("observer", HighGainObserver())
    builder.Connect(q, observer.get_input_port())
    v_hat = observer.get_output_port()
    desired = builder.AddNamedSystem("desired", Sine(s.amplitude_rad, s.frequency_rad_s,
                                                     s.phase_rad, 2))
    qd, qd_dot, qd_ddot = (desired.get_output_port(k) for k in range(3))
    z1 = _difference(builder, "z1", q, qd)
    e_dot = _difference(builder, "e_dot", v_hat, qd_dot)
    qr_dot = _plus_scaled(builder, "qr_dot", qd_dot, z1, -s.filter_gain)
    qr_ddot = _plus_scaled(builder, "qr_ddot", qd_ddot, e_dot, -s.filter_gain)
    ctrl = builder.AddNamedSystem("controller", AdaptiveNeuralController(s.controller))
    for name, port in (("joint_angle", q), ("velocity_estimate", v_hat), ("qr_dot", qr_dot),
                       ("qr_ddot", qr_ddot), ("z1", z1)):
        builder.Connect(port, ctrl.GetInputPort(name))
    pd = builder.AddNamedSystem("user_pd", DiscretePD(s.pd))
    builder.Connect(z1, pd.GetInputPort("error"))
    builder.Connect(e_dot, pd.GetInputPort("error_rate"))
    command = builder.AddNamedSystem("command", Adder(2, 2))
    builder.Connect(ctrl.GetOutputPort("torque_command"), command.get_input_port(0))
    builder.Connect(pd.GetOutputPort("torque"), command.get_input_port(1))
    deadzone = builder.AddNamedSystem("deadzone", Deadzone(s.deadzone))
    builder.Connect(command.get_output_port(), deadzone.get_input_port())
    applied = _faulty(builder, deadzone.get_output_port(), fault, ("actuator_loss",), s)
    builder.Connect(applied, plant.get_actuation_input_port())
    loggers = {}
    for name, port in (("q", state.get_output_port(0)), ("desired", qd),
                       ("applied_torque", applied)):
        loggers[name] = LogVectorOutput(port, builder, s.log_period_s)
        loggers[name].set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name("user_loop")
    return Built(diagram, {"plant": plant, "controller": ctrl, "user_pd": pd}, loggers)


def initial_context(built: Built, s: UserLoopScenario):
    """The arm at rest at zero, everything else at its default."""
    return built.diagram.CreateDefaultContext()


def metrics(built: Built, result, s: UserLoopScenario) -> dict:
    """RMS and max tracking error per joint (rad), max |applied torque| (N m); of a run that
    stopped early, only the maxima (``simulation.only_what_was_computed``)."""
    logs = find_logs(built, result.context)
    out = {"status": result.status, "message": result.message,
           "wall_time_s": result.wall_time_s, "realtime_factor": result.realtime_factor}
    if logs["q"].num_samples() < 2:
        return only_what_was_computed(out, result)
    e = (logs["q"].data() - logs["desired"].data()).T
    return only_what_was_computed(out | {
        "rms_error_rad": np.sqrt(np.mean(e ** 2, axis=0)),
        "max_error_rad": np.max(np.abs(e), axis=0),
        "max_abs_torque_Nm": np.max(np.abs(logs["applied_torque"].data()), axis=1),
    }, result)


def logging_period(s: UserLoopScenario) -> float:
    """How far the compiled loop advances per update: the loggers' period."""
    return s.log_period_s


LOOP = Loop(name="user_loop", scenario=UserLoopScenario, build=build_user_loop,
            initial_context=initial_context, metrics=metrics, block_s=logging_period,
            key_metrics=(("rms_error_rad", "RMS tracking error (rad)"),
                         ("max_error_rad", "max tracking error (rad)")),
            joints=("shoulder", "elbow"), fault_channels={"joint": 2})
