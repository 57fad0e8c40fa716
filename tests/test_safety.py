import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from exo_drake.robot.safety import SafetyParams, SafetySupervisor


def rig(tau, state, estop=0.0):
    builder = DiagramBuilder()
    sup = builder.AddSystem(SafetySupervisor())
    srcs = [builder.AddSystem(ConstantVectorSource(np.asarray(v, float)))
            for v in (tau, state, [estop])]
    for src, name in zip(srcs, ("torque_command", "joint_state", "estop")):
        builder.Connect(src.get_output_port(), sup.GetInputPort(name))
    diagram = builder.Build()
    return diagram, sup, srcs




def test_passes_commands_inside_limits():
    diagram, sup, _ = rig([50.0, -30.0], [0.2, -0.5, 1.0, 2.0])
    sim = Simulator(diagram)
    sim.AdvanceTo(0.0105)
    ctx = sup.GetMyContextFromRoot(sim.get_context())
    np.testing.assert_allclose(sup.GetOutputPort("safe_torque").Eval(ctx), [50.0, -30.0])
    np.testing.assert_allclose(sup.GetOutputPort("motor_current").Eval(ctx), [1.0, 0.6])
    assert sup.events(sim.get_context()) == []


@pytest.mark.parametrize("tau, state, estop, cause, joints", [
    ([10.0, 10.0], [np.deg2rad(45.0), -0.5, 1.0, 2.0], 0.0, "joint range", [0]),
    ([10.0, 10.0], [0.2, np.deg2rad(3.0), 1.0, 2.0], 0.0, "joint range", [1]),
    ([250.0, 10.0], [0.2, -0.5, 1.0, 2.0], 0.0, "current threshold", [0]),
    ([10.0, 10.0], [0.2, -0.5, 1.0, 2.0], 1.0, "emergency stop", [0, 1]),
])
def test_stops_within_one_period_and_logs(tau, state, estop, cause, joints):
    diagram, sup, srcs = rig([10.0, 10.0], [0.2, -0.5, 1.0, 2.0])
    sim = Simulator(diagram)
    sim.AdvanceTo(0.0505)
    root = sim.get_context()
    for src, value in zip(srcs, (tau, state, [estop])):
        src.get_mutable_source_value(src.GetMyContextFromRoot(root)).SetFromVector(value)
    sim.AdvanceTo(0.0515)     # the first sample after the breach is at t = 0.051
    ctx = sup.GetMyContextFromRoot(root)
    safe = sup.GetOutputPort("safe_torque").Eval(ctx)
    for j in range(2):   # every joint stops: the e-stop cuts power, other stops hold
        q_hold = np.asarray(state)[j]
        hold = 1000.0 * (q_hold - state[j]) - 30.0 * state[2 + j]
        assert safe[j] == pytest.approx(0.0 if cause == "emergency stop" else hold)
    events = sup.events(root)
    assert [e["joint"] for e in events] == joints
    assert all(e["cause"] == cause and e["time_s"] == pytest.approx(0.051) for e in events)
    # Latched: removing the cause does not release the joint.
    for src, value in zip(srcs, ([10.0, 10.0], [0.2, -0.5, 1.0, 2.0], [0.0])):
        src.get_mutable_source_value(src.GetMyContextFromRoot(root)).SetFromVector(value)
    sim.AdvanceTo(0.06)
    np.testing.assert_array_equal(sup.GetOutputPort("latched").Eval(ctx), [1.0, 1.0])


@pytest.mark.parametrize("tau, state, estop", [
    ([np.nan, 10.0], [0.2, -0.5, 1.0, 2.0], 0.0),
    ([10.0, 10.0], [0.2, np.nan, 1.0, 2.0], 0.0),
    ([10.0, 10.0], [0.2, -0.5, np.inf, 2.0], 0.0),
    ([10.0, 10.0], [0.2, -0.5, 1.0, 2.0], np.nan),
])
def test_non_finite_signals_stop_and_never_reach_the_plant(tau, state, estop):
    diagram, sup, srcs = rig(tau, state, estop)
    sim = Simulator(diagram)
    sim.AdvanceTo(0.0015)
    ctx = sup.GetMyContextFromRoot(sim.get_context())
    assert "non-finite signal" in {e["cause"] for e in sup.events(sim.get_context())}
    assert np.all(np.isfinite(sup.GetOutputPort("safe_torque").Eval(ctx)))


def test_limits_must_be_finite():
    with pytest.raises(ValueError, match="lower_rad"):
        SafetyParams(lower_rad=[np.nan, -1.0])


def test_bad_parameters():
    with pytest.raises(ValueError, match="lower_rad"):
        SafetyParams(lower_rad=[0.5, 0.0], upper_rad=[0.1, 0.2])
    with pytest.raises(ValueError, match="current_limit_A"):
        SafetyParams(current_limit_A=0.0)


def test_consistency_rule_catches_a_frozen_angle_sensor_and_spares_a_healthy_one():
    import dataclasses

    from exo_drake.faults import Fault
    from exo_drake.experiments.lower_limb import (
        LowerLimbScenario,
        build_lower_limb,
        initial_context,
    )
    from exo_drake.simulation import simulate

    s = LowerLimbScenario(cycles=1)
    s = dataclasses.replace(s, safety=dataclasses.replace(s.safety, consistency_window_s=0.05))
    healthy = build_lower_limb(s, "impedance")
    result = simulate(healthy.diagram, s.duration_s, context=initial_context(healthy, s))
    assert healthy.systems["safety"].events(result.context) == []
    frozen = build_lower_limb(s, "impedance", fault=Fault(kind="sensor_freeze", channel=1,
                                                          onset_s=1.0))
    result = simulate(frozen.diagram, s.duration_s, context=initial_context(frozen, s))
    events = frozen.systems["safety"].events(result.context)
    knee = [e for e in events if e["joint"] == 1]
    assert knee and knee[0]["cause"] == "sensor inconsistency"
    # A frozen reading of a still joint is consistent: mid-stance the knee barely moves, so the
    # rule trips once the knee flexes into swing (before its 2.5 s peak), not at the onset.
    assert 1.0 < knee[0]["time_s"] < 2.2
    with pytest.raises(ValueError, match="consistency_window_s"):
        SafetyParams(consistency_window_s=-1.0)
