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


def test_rules_kernel_compiled_equals_plain_python_and_ranks_the_causes():
    """The compiled rules against their plain-Python source on random samples (non-finite
    signals, open and closing windows, latched states), and the cause ranking at hand-picked
    points: non-finite before inconsistency before range before current before e-stop."""
    from exo_drake.robot.safety import supervise_kernel, supervise_limits

    limits = supervise_limits(SafetyParams(consistency_window_s=0.01))
    rng = np.random.default_rng(3)
    for _ in range(300):
        latch = np.where(rng.random(8) < 0.2, rng.integers(0, 6, 8).astype(float), 0.0)
        window = np.concatenate([rng.normal(size=6), rng.random(1), rng.integers(0, 2, 1)])
        x = rng.normal(scale=0.8, size=4)
        tau = rng.normal(scale=150.0, size=2)
        x[rng.random(4) < 0.05] = np.nan
        estop = float(rng.choice([0.0, 1.0, np.inf]))
        args = (latch, window, float(rng.random()), tau, x, estop, limits)
        np.testing.assert_array_equal(supervise_kernel(*args), supervise_kernel.generic(*args))
    ok = np.array([0.1, -0.5, 0.0, 0.0])

    def causes(tau, x, estop, window=np.zeros(8)):
        return supervise_kernel(np.zeros(8), window, 0.0, np.asarray(tau, float),
                                np.asarray(x, float), estop, limits)[4:6]
    np.testing.assert_array_equal(causes([10, 10], ok, 0.0), [0, 0])
    np.testing.assert_array_equal(causes([np.nan, 300], [2.0, -0.5, 0, 0], 1.0), [5, 2])
    np.testing.assert_array_equal(causes([300, 10], [2.0, -0.5, 0, 0], 1.0), [1, 3])
    np.testing.assert_array_equal(causes([10, 10], ok, np.nan), [5, 5])
    # a window opened at t = -0.01 at these angles; the angles then moved 0.5 rad at v = 0
    window = np.array([-0.4, -0.5, 0.0, 0.0, 0.0, 0.0, -0.01, 1.0])
    np.testing.assert_array_equal(causes([300, 10], ok, 1.0, window), [4, 3])


def test_safe_torque_kernel_at_hand_computed_latch_states():
    """Free: the command (a non-finite entry cut to zero); held: the brake
    1000 (q_latched - q) - 30 v clipped to 200 N m; after an emergency stop: zero."""
    from exo_drake.robot.safety import brake_gain, safe_torque_kernel

    p = SafetyParams()
    brake, limit = brake_gain(p), p.torque_limit_Nm
    x = np.array([0.45, 0.3, 0.2, -7.0])
    free = np.zeros(8)
    held = np.array([1.0, 1.0, 0.2, 0.2, 1.0, 0.0, 0.5, 0.1])    # range stop at [0.5, 0.1]
    estop = held.copy()
    estop[4:6] = 3.0
    tau = np.array([12.0, -3.0])
    np.testing.assert_array_equal(safe_torque_kernel(free, tau, x, brake, limit), tau)
    np.testing.assert_array_equal(safe_torque_kernel(free, np.array([np.nan, 2.0]), x, brake,
                                                     limit), [0.0, 2.0])
    np.testing.assert_allclose(safe_torque_kernel(held, tau, x, brake, limit), [44.0, 10.0],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(safe_torque_kernel(held, tau, np.array([0.0, 0.3, 0.0, 0.0]),
                                                  brake, limit), [200.0, -200.0])
    # a non-finite angle poisons the whole brake product (0 x NaN): power cut on both joints
    np.testing.assert_array_equal(safe_torque_kernel(held, tau, np.array([np.nan, 0.3, 0, 0]),
                                                     brake, limit), [0.0, 0.0])
    np.testing.assert_array_equal(safe_torque_kernel(estop, tau, x, brake, limit), [0.0, 0.0])


def test_the_block_latches_at_the_sample_time_and_brakes_from_its_state():
    """One update at t = 0.051 s with the knee past its range (hand-computed): every joint
    latches at that time with the angles then, cause 1 on the knee; then the outputs from that
    state: the brake 1000 (q_latched - q) - 30 v, its current |tau| / 50, latched."""
    sup = SafetySupervisor()
    context = sup.CreateDefaultContext()
    context.SetTime(0.051)
    x = np.array([0.2, np.deg2rad(3.0), 1.0, 2.0])
    for name, value in (("torque_command", [10.0, -20.0]), ("joint_state", x),
                        ("estop", [0.0])):
        sup.GetInputPort(name).FixValue(context, value)
    np.testing.assert_array_equal(sup.GetOutputPort("safe_torque").Eval(context), [10, -20])
    state = sup.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_array_equal(state[:8], [1, 1, 0.051, 0.051, 0, 1, x[0], x[1]])
    np.testing.assert_array_equal(state[8:], np.zeros(8))         # the window rule is off
    context.SetDiscreteState(state)
    sup.GetInputPort("joint_state").FixValue(context, [0.25, 0.0, -0.5, 1.0])
    brake = [1000.0 * (0.2 - 0.25) + 30.0 * 0.5, 1000.0 * (x[1] - 0.0) - 30.0 * 1.0]
    np.testing.assert_allclose(sup.GetOutputPort("safe_torque").Eval(context), brake,
                               rtol=1e-14)
    np.testing.assert_allclose(sup.GetOutputPort("motor_current").Eval(context),
                               np.abs(brake) / 50.0, rtol=1e-14)
    np.testing.assert_array_equal(sup.GetOutputPort("latched").Eval(context), [1.0, 1.0])
    assert sup.events(context) == [{"time_s": 0.051, "joint": 1, "cause": "joint range"}]


def test_the_supervisor_refuses_scalar_conversion_by_name():
    for convert in (SafetySupervisor().ToAutoDiffXd, SafetySupervisor().ToSymbolic):
        with pytest.raises(ValueError, match="supervisor_update_kernel: .*double only"):
            convert()


def test_the_supervisor_compiles_and_equals_the_modular_diagram():
    """Sine sources drive the knee out of its range at 0.132 s: the compiler fuses the
    supervisor and its three logged outputs equal the modular diagram's through the stop."""
    from pydrake.systems.primitives import LogVectorOutput, Sine

    from exo_drake.compiler import compile_diagram
    from exo_drake.simulation import simulate

    builder = DiagramBuilder()
    sup = builder.AddNamedSystem("safety", SafetySupervisor())
    sources = {"torque_command": Sine([60.0, 40.0], [20.0, 30.0], [0.0, 1.0], 2),
               "joint_state": Sine([0.5, 0.3, 1.0, 1.0], np.full(4, 10.0),
                                   [0.0, -1.2, 1.57, 0.37], 4),
               "estop": ConstantVectorSource([0.0])}
    for name, source in sources.items():
        builder.Connect(builder.AddNamedSystem(name, source).get_output_port(0),
                        sup.GetInputPort(name))
    logs = [LogVectorOutput(sup.GetOutputPort(p), builder, 1e-3)
            for p in ("safe_torque", "motor_current", "latched")]
    diagram = builder.Build()
    modular = simulate(diagram, 0.3)
    assert sup.events(modular.context) == [{"time_s": 0.132, "joint": 1,
                                            "cause": "joint range"}]
    compiled = compile_diagram(diagram)
    entry, = [e for e in compiled.report.entries if e.system.endswith("safety")]
    assert entry.disposition == "fused"
    fast = simulate(compiled.diagram, 0.3)
    for log in logs:
        np.testing.assert_allclose(compiled.system(log.get_name()).FindLog(fast.context).data(),
                                   log.FindLog(modular.context).data(), rtol=0, atol=1e-12)
