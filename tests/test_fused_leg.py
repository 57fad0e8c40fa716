import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from exo_drake.control.fused_leg import FusedLegController, add_fused_leg_controller
from exo_drake.control.variable_impedance import CONTROLLERS, LegControlLaw, LegControllerParams
from exo_drake.experiments.fused_leg_loop import FusedLegLoop
from exo_drake.experiments.lower_limb import (
    LowerLimbScenario,
    build_lower_limb,
    initial_context,
    metrics,
)
from exo_drake.faults import Fault
from exo_drake.human.motor_control import HumanParams
from exo_drake.robot.interaction_sensor import InteractionSensorParams
from exo_drake.robot.plants import lower_limb_params
from exo_drake.robot.safety import SafetyParams
from exo_drake.simulation import DEFAULT_ACCURACY, DEFAULT_MAX_STEP_S, simulate

AGREEMENT_RAD = 1e-9
RELATIVE = 1e-8
"""Every other log within RELATIVE of its largest magnitude (plus 1e-9): the whole loop's
closed-form dynamics differ from Drake's articulated-body algorithm in round-off, which the
controllers' gains amplify in the torques (torque feedback on the estimate, the RBF learning)."""


def runs(s, kind, fault=Fault(), form=FusedLegLoop):
    """The modular and the fast loop of ``s`` with ``kind``: (every shared log's largest
    difference, over the log's largest magnitude, the two metrics). The fast loop must be of
    ``form``."""
    logs, results = [], []
    for fast in (False, True):
        built = build_lower_limb(s, kind, fault=fault, fast=fast, log_period_s=2e-3)
        if fast:
            assert type(built.systems["controller"]) is form
        result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
        results.append(metrics(built, result))
        logs.append({k: log.FindLog(result.context).data() for k, log in built.loggers.items()})
    assert logs[0].keys() == logs[1].keys()
    return {k: (float(np.max(np.abs(logs[0][k] - logs[1][k]))),
                float(np.max(np.abs(logs[0][k])))) for k in logs[0]}, results


def short(**kw) -> LowerLimbScenario:
    return dataclasses.replace(LowerLimbScenario(cycle_s=0.8, cycles=1), **kw)


def assert_same(diff, results):
    modular, fast = results
    assert modular["status"] == fast["status"] == "ok"
    for angles in ("state", "human_state"):
        assert diff.get(angles, (0.0,))[0] < AGREEMENT_RAD, diff
    for name, (largest, scale) in diff.items():
        assert largest <= 1e-9 + RELATIVE * scale, (name, diff)
    assert [(e["joint"], e["cause"]) for e in modular["safety_events"]] == [
        (e["joint"], e["cause"]) for e in fast["safety_events"]]
    assert [e["time_s"] for e in modular["safety_events"]] == pytest.approx(
        [e["time_s"] for e in fast["safety_events"]], abs=1e-12)
    np.testing.assert_allclose(fast["max_motor_current_A"], modular["max_motor_current_A"],
                               rtol=RELATIVE, atol=1e-9)


def error_control_shrinks(s, kind) -> int:
    """How many steps the modular diagram's error control rejected over the run."""
    built = build_lower_limb(s, kind)
    simulator = Simulator(built.diagram, initial_context(built, s))
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3",
                                         max_step_size=DEFAULT_MAX_STEP_S,
                                         accuracy=DEFAULT_ACCURACY, use_error_control=True),
                         simulator)
    simulator.AdvanceTo(s.duration_s)
    return simulator.get_integrator().get_num_step_shrinkages_from_error_control()


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_fast_equals_modular_for_every_controller(kind):
    assert_same(*runs(short(human_model="kinematic"), kind))


@pytest.mark.parametrize("human_model, form", [("kinematic", "raw"), ("active", "filtered"),
                                               ("active", "raw")])
def test_fast_equals_modular_for_both_torque_feedback_derivatives(human_model, form):
    """The filtered derivative (the default, in the kinematic case above) and the raw difference,
    also on the sensor-minus-model estimate of the active human, where both run into the
    current rule (the same stops at the same instants)."""
    s = short(human_model=human_model)
    s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, tf_derivative=form))
    diff, results = runs(s, "torque_feedback")
    assert_same(diff, results)
    if human_model == "active":
        assert results[0]["safety_events"]


STOPS = {   # each drives the supervisor into a different branch mid-run
    "range_hold": {"safety": SafetyParams(upper_rad=[0.3, 0.0], margin_rad=0.0)},
    "current_hold": {"safety": SafetyParams(current_limit_A=0.2)},
    "estop": {"estop_at_s": 0.3},
    "estop_after_hold": {"estop_at_s": 0.6, "safety": SafetyParams(current_limit_A=0.2)},
    "consistency_on": {"safety": SafetyParams(consistency_window_s=0.05)},
}


@pytest.mark.parametrize("case", STOPS)
def test_fast_equals_modular_through_every_stop(case):
    diff, results = runs(short(**STOPS[case]), "impedance")
    assert_same(diff, results)
    if case != "consistency_on":
        assert results[0]["safety_events"], "the case must stop the exoskeleton"


FAULTS = {
    "sensor_noise": Fault("sensor_noise", channel=0, onset_s=0.2, magnitude=0.01, bias=0.02),
    "sensor_freeze": Fault("sensor_freeze", channel=1, onset_s=0.2),
    "actuator_loss": Fault("actuator_loss", channel=0, onset_s=0.2, magnitude=0.5),
}


@pytest.mark.parametrize("fault", FAULTS)
def test_fast_equals_modular_under_every_fault(fault):
    """A fault switching inside a step: the controller-level fused form."""
    s = short(safety=SafetyParams(consistency_window_s=0.05))   # the freeze latches cause 4
    assert_same(*runs(s, "rbf_fvi", FAULTS[fault], form=FusedLegController))


@pytest.mark.parametrize("human_model, source, noise", [
    ("none", "estimate", 0.0), ("active", "strap", 0.0), ("active", "estimate", 0.5)])
def test_fast_equals_modular_for_every_human_and_sensor(human_model, source, noise):
    s = short(human_model=human_model)
    s = dataclasses.replace(s, sensor=dataclasses.replace(s.sensor, source=source,
                                                          noise_Nm=noise))
    assert_same(*runs(s, "fvi"))


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_the_whole_loop_takes_the_steps_drakes_error_control_takes(kind):
    """The short active-human gait is fast enough that the modular diagram's error control
    rejects steps; the whole loop takes the same smaller steps and stays equal."""
    s = short()
    assert error_control_shrinks(s, kind) > 0
    assert_same(*runs(s, kind))


@pytest.mark.parametrize("change", ["no_delay", "posture", "weak"])
def test_fast_equals_modular_for_the_human_and_gait_variants(change):
    s = {"no_delay": short(human=HumanParams(neural_delay_s=0.0)),
         "posture": short(), "weak": short(human=HumanParams(strength=0.1))}[change]
    posture = {"desired_posture": [0.3, -0.4]} if change == "posture" else {}
    logs = []
    for fast in (False, True):
        built = build_lower_limb(s, "impedance", fast=fast, log_period_s=5e-3, **posture)
        result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
        assert result.ok
        logs.append({k: log.FindLog(result.context).data() for k, log in built.loggers.items()})
    for name in ("state", "human_state"):
        assert np.max(np.abs(logs[0][name] - logs[1][name])) < AGREEMENT_RAD


def test_the_assembled_safe_torque_is_the_brake_while_holding():
    """Hand-computed: after a range stop latched at q = 0.5, 0.1 the joints receive
    clip(1000 (q_latched - q) - 30 v, -200, 200), whatever the command."""
    builder = DiagramBuilder()
    x_src = builder.AddSystem(ConstantVectorSource([0.5, 0.1, 0.0, 0.0]))
    params = LegControllerParams(kind="impedance")
    ctrl, safe = add_fused_leg_controller(
        builder, params, lower_limb_params(), SafetyParams(), x_src.get_output_port())
    for name, value in (("desired_state", np.zeros(6)), ("interaction_torque", np.zeros(2)),
                        ("estop", [0.0])):
        src = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        builder.Connect(src.get_output_port(), ctrl.GetInputPort(name))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(5e-4)    # the sample at t = 0: knee 0.1 rad > 0 + 2 deg, a range stop
    root = simulator.get_mutable_context()
    assert [(e["joint"], e["cause"]) for e in ctrl.events(root)] == [(1, "joint range")]
    x_src.get_mutable_source_value(x_src.GetMyMutableContextFromRoot(root)).SetFromVector(
        [0.45, 0.3, 0.2, -7.0])
    expected = np.clip(1000.0 * (np.array([0.5, 0.1]) - [0.45, 0.3]) - 30.0 * np.array(
        [0.2, -7.0]), -200.0, 200.0)      # [44, 10]
    np.testing.assert_allclose(safe.Eval(safe.get_system().GetMyContextFromRoot(root)),
                               expected, rtol=0, atol=1e-12)


def test_the_fast_path_refuses_what_it_cannot_fuse():
    s = short()
    with pytest.raises(ValueError, match="with_safety=False"):
        build_lower_limb(s, "impedance", fast=True, with_safety=False)
    with pytest.raises(ValueError, match="safety.period_s=0.002"):
        FusedLegController(LegControllerParams(), lower_limb_params(),
                           SafetyParams(period_s=2e-3), (None, None))
    with pytest.raises(ValueError, match="sensor.period_s=0.002"):
        FusedLegController(LegControllerParams(), lower_limb_params(), SafetyParams(),
                           (None, None), (lower_limb_params(),
                                          InteractionSensorParams(period_s=2e-3), 1.0))
    law = LegControlLaw(LegControllerParams(), lower_limb_params())
    with pytest.raises(ValueError, match="safety.period_s=0.002"):
        FusedLegLoop("kinematic", lower_limb_params(), None, law, SafetyParams(period_s=2e-3),
                     None, s.straps, None, None, [0.0, 0.0], ([0.0] * 2,) * 3, None, 2e-3, 1.0)
    with pytest.raises(ValueError, match="the active human needs"):
        FusedLegLoop("active", lower_limb_params(), None, law, SafetyParams(), None, s.straps,
                     None, None, [0.0, 0.0], ([0.0] * 2,) * 3, None, 2e-3, 1.0)
    # the fused forms the builder picks: the whole loop, or the controller alone where a
    # signal switches inside a step or meshcat draws the modular plant
    assert type(build_lower_limb(s, "fvi", fast=True).systems["controller"]) is FusedLegLoop
    for fault in FAULTS.values():
        assert type(build_lower_limb(s, "fvi", fast=True, fault=fault).systems[
            "controller"]) is FusedLegController
