import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from exo_drake.compiler.built import simulate_compiled
from exo_drake.control.variable_impedance import CONTROLLERS
from exo_drake.experiments.lower_limb import (
    LOG_PERIOD_S,
    SAFE_INTERACTION_TORQUE_NM,
    LowerLimbScenario,
    build_lower_limb,
    initial_context,
    metrics,
)
from exo_drake.human.gait import gait_trajectory
from exo_drake.human.motor_control import HumanParams, add_human_motor_control
from exo_drake.robot.plants import (
    add_coupled_plant,
    add_plant,
    human_leg_params,
    inverse_dynamics,
    lower_limb_exo_params,
    mass_matrix,
)
from exo_drake.robot.straps import StrapParams, add_straps
from exo_drake.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent


def run(s, kind):
    """One run of the loop, compiled (as the scripts and studies run it)."""
    built = build_lower_limb(s, kind)
    built, result, _ = simulate_compiled(built, s.duration_s, context=initial_context(built, s),
                                         block_s=LOG_PERIOD_S)
    return built, result, metrics(built, result)


def test_coupled_plant_and_straps_against_closed_form():
    exo, human = lower_limb_exo_params(), human_leg_params()
    builder = DiagramBuilder()
    plant, _, exo_i, human_i = add_coupled_plant(builder, exo, human)
    straps = StrapParams(stiffness_Nm_per_rad=17.0, damping_Nms_per_rad=0.5)
    strap, reaction = add_straps(builder, plant.get_state_output_port(exo_i),
                                 plant.get_state_output_port(human_i), straps)
    builder.ExportOutput(strap, "strap")
    builder.ExportOutput(reaction, "reaction")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
        plant.SetPositions(pc, q)
        plant.SetVelocities(pc, v)
        M = plant.CalcMassMatrix(pc)
        np.testing.assert_allclose(M[:2, :2], mass_matrix(exo, q[:2]), atol=1e-9)
        np.testing.assert_allclose(M[2:, 2:], mass_matrix(human, q[2:]), atol=1e-9)
        np.testing.assert_allclose(M[:2, 2:], 0.0, atol=1e-12)   # coupled only by the straps
        # bias: C v + G of each chain equals its closed form (inverse dynamics at v' = 0)
        bias = plant.CalcBiasTerm(pc) - plant.CalcGravityGeneralizedForces(pc)
        np.testing.assert_allclose(bias[:2], inverse_dynamics(exo, q[:2], v[:2], np.zeros(2)),
                                   atol=1e-9)
        np.testing.assert_allclose(bias[2:], inverse_dynamics(human, q[2:], v[2:],
                                                              np.zeros(2)), atol=1e-9)
        expected = 17.0 * (q[2:] - q[:2]) + 0.5 * (v[2:] - v[:2])
        np.testing.assert_allclose(diagram.GetOutputPort("strap").Eval(ctx), expected)
        np.testing.assert_allclose(diagram.GetOutputPort("reaction").Eval(ctx), -expected)


def human_alone(strength, delay=0.02):
    """The human leg with no exoskeleton attached, walking one cycle of its intent."""
    builder = DiagramBuilder()
    leg = human_leg_params()
    plant, _ = add_plant(builder, leg, with_scene_graph=False)
    intent = gait_trajectory("Free", 3.5, 1)
    motor = add_human_motor_control(builder, leg, HumanParams(strength=strength,
                                                              neural_delay_s=delay),
                                    intent, plant.get_state_output_port())
    builder.Connect(motor["torque"], plant.get_actuation_input_port())
    logs = [LogVectorOutput(p, builder, 0.005) for p in (
        plant.get_state_output_port(), motor["intent"].get_output_port(), motor["torque"])]
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pc, intent.value(0.0).ravel())
    plant.SetVelocities(pc, intent.derivative(1).value(0.0).ravel())
    result = simulate(diagram, 3.5, context=ctx)
    q, i, tau = (log.FindLog(result.context).data() for log in logs)
    return np.rad2deg(np.abs(q[:2] - i[:2]).max(axis=1)), tau


def test_healthy_human_alone_walks_its_gait_and_a_limp_one_has_no_torque():
    err, tau = human_alone(1.0)
    assert np.all(err < 1.0)
    assert np.all(np.sqrt(np.mean(tau ** 2, axis=1)) > 1.0)
    err, tau = human_alone(0.0)
    assert np.all(tau == 0.0)
    assert np.max(err) > 20.0                     # a limp leg just hangs


def test_motor_control_converts_to_autodiff_and_symbolic():
    builder = DiagramBuilder()
    leg = human_leg_params()
    plant, _ = add_plant(builder, leg, with_scene_graph=False)
    motor = add_human_motor_control(builder, leg, HumanParams(), gait_trajectory("Free", 3.5, 1),
                                    plant.get_state_output_port())
    builder.Connect(motor["torque"], plant.get_actuation_input_port())
    diagram = builder.Build()
    assert diagram.ToAutoDiffXd() is not None and diagram.ToSymbolic() is not None


@pytest.mark.parametrize("kind", ["impedance", "fvi", "rbf_fvi"])
def test_impedance_family_walks_with_the_active_human(kind):
    _, _, m = run(LowerLimbScenario(cycles=1), kind)
    assert m["status"] == "ok" and m["safety_stops"] == 0
    assert np.all(np.asarray(m["max_error_deg"]) < 15.0)
    assert np.all(np.asarray(m["rms_human_torque_Nm"]) > 0.5)
    # the robot's interaction estimate tracks the true strap torque to within ~1.5 N m RMS
    assert np.all(np.asarray(m["interaction_estimate_rms_error_Nm"]) < 1.5)


@pytest.mark.parametrize("form", ["filtered", "raw"])
def test_torque_feedback_on_the_estimate_is_stopped_by_the_current_rule(form):
    """Table II's Kd = 3 s on 'sensor minus model', differentiated raw at 1 kHz or through
    Simulink's filter (N = 100 rad/s), diverges (module docstring of
    exo_drake.robot.interaction_sensor); Section 5's current rule stops it."""
    s = LowerLimbScenario(cycles=1)
    s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, tf_derivative=form))
    _, result, m = run(s, "torque_feedback")
    assert result.status == "ok"
    assert {e["cause"] for e in m["safety_events"]} == {"current threshold"}
    assert m["safety_events"][0]["time_s"] < 0.01


def test_rbf_fvi_knee_chatter_is_the_learning_momentum():
    """The knee torque's chatter (RMS above 5 Hz) of RBF-FVI with Section 4.1's eta = 30,
    alpha = 0.8 is the networks' heavy-ball oscillation: many times FVI's, and several times its
    own with the momentum off (one cycle; docs/results.md)."""
    s = LowerLimbScenario(cycles=1)
    chatter = {}
    for name, kind, momentum in (("rbf", "rbf_fvi", 0.8), ("fvi", "fvi", 0.8),
                                 ("no_momentum", "rbf_fvi", 0.0)):
        c = dataclasses.replace(s.controller, momentum=momentum)
        chatter[name] = run(dataclasses.replace(s, controller=c), kind)[2]["chatter_rms_Nm"][1]
    assert chatter["rbf"] > 20 * chatter["fvi"]              # measured 0.50 against 0.010
    assert chatter["rbf"] > 4 * chatter["no_momentum"]       # and against 0.076


def test_assistance_as_needed_exo_torque_falls_as_strength_rises():
    rms = []
    for strength in (0.25, 0.5, 1.0):
        s = LowerLimbScenario(cycles=1, human=HumanParams(strength=strength))
        _, _, m = run(s, "rbf_fvi")
        assert m["status"] == "ok"
        rms.append(np.asarray(m["rms_exo_torque_Nm"]))
    assert rms[0][0] > rms[1][0] > rms[2][0]      # hip: the joint that carries the leg


def test_estop_leaves_the_joints_passive_and_the_human_safe():
    s = LowerLimbScenario(cycles=1, estop_at_s=1.0)
    built, result, m = run(s, "rbf_fvi")
    assert {e["cause"] for e in m["safety_events"]} == {"emergency stop"}
    logs = {k: v.FindLog(result.context) for k, v in built.loggers.items()}
    t = logs["exo_torque"].sample_times()
    np.testing.assert_array_equal(logs["exo_torque"].data()[:, t > 1.002], 0.0)   # power cut
    x = built.state_of("plant", result.context)
    assert np.all(np.isfinite(x)) and np.all(np.abs(x[:4]) < 2.0)
    assert np.max(m["max_abs_interaction_torque_Nm"]) < SAFE_INTERACTION_TORQUE_NM


def test_range_stop_holds_the_exoskeleton_in_range():
    from exo_drake.robot.safety import SafetyParams
    # a hip range of [-20, 30] deg: normal gait (36.7 deg of flexion) passes its upper edge
    s = LowerLimbScenario(cycles=1, safety=SafetyParams(
        upper_rad=[float(np.deg2rad(30.0)), 0.0]))
    built, result, m = run(s, "rbf_fvi")
    assert m["safety_events"][0]["cause"] == "joint range"
    logs = {k: v.FindLog(result.context) for k, v in built.loggers.items()}
    t, q = logs["state"].sample_times(), logs["state"].data()
    after = t > m["safety_events"][0]["time_s"] + 0.3
    hip = np.rad2deg(q[0, after])
    assert np.ptp(hip) < 3.0 and hip.max() < 37.0     # stopped near 32 deg (limit + margin), held
    assert np.all(np.isfinite(q))
    assert np.max(m["max_abs_interaction_torque_Nm"]) < SAFE_INTERACTION_TORQUE_NM


def test_kinematic_human_variant_still_runs():
    _, _, m = run(LowerLimbScenario(cycles=1, human_model="kinematic"), "impedance")
    assert m["status"] == "ok" and np.all(np.asarray(m["max_error_deg"]) < 5.0)


@pytest.mark.parametrize("make, name", [
    (lambda: HumanParams(strength=1.5), "strength"),
    (lambda: HumanParams(strength=float("nan")), "strength"),
    (lambda: HumanParams(neural_delay_s=-0.01), "neural_delay_s"),
    (lambda: HumanParams(neural_delay_s=0.0125), "neural_delay_s"),
    (lambda: HumanParams(intent_scale=[1.0]), "intent_scale"),
    (lambda: StrapParams(damping_Nms_per_rad=-1.0), "damping_Nms_per_rad"),
    (lambda: StrapParams(stiffness_Nm_per_rad=float("nan")), "stiffness_Nm_per_rad"),
    (lambda: LowerLimbScenario(human_model="puppet"), "human_model"),
    (lambda: LowerLimbScenario(friction_Nms=[1.0]), "friction_Nms"),
])
def test_bad_values_name_the_field(make, name):
    with pytest.raises(ValueError, match=name) as err:
        make()
    assert "\n" not in str(err.value)


GAIN_COLUMNS = [f"{j}_{q}" for q in ("impedance_stiffness_Nm_per_rad",
                                     "impedance_damping_Nms_per_rad", "impedance_inertia_kgm2",
                                     "compensation_torque_Nm") for j in ("hip", "knee")]


def test_time_series_carry_the_controllers_impedance():
    """The logged gains (GAIN_NAMES by joint, row-major) become per-joint columns with units:
    stiffness, damping, inertia and the compensation torque, under OpenSim labels too."""
    from exo_drake.cli.lower_limb import columns
    from exo_drake.control.variable_impedance import GAIN_NAMES

    class Log:
        def __init__(self, rows):
            self._rows = np.asarray(rows, float)

        def data(self):
            return self._rows

    n = 3
    gains = np.arange(2 * len(GAIN_NAMES) * n, dtype=float).reshape(2 * len(GAIN_NAMES), n)
    logs = {k: Log(np.zeros((4 if k == "state" else 2, n))) for k in (
        "state", "desired", "exo_torque", "interaction_torque", "measured_interaction_torque")}
    logs["gains"] = Log(gains)
    by_name = {c.name: c for c in columns(logs)}
    assert set(GAIN_COLUMNS) <= set(by_name)
    row = {g: i for i, g in enumerate(GAIN_NAMES)}          # gains[2 * gain + joint]
    for gain, name in (("K", "impedance_stiffness_Nm_per_rad"),
                       ("B", "impedance_damping_Nms_per_rad"), ("M", "impedance_inertia_kgm2"),
                       ("f", "compensation_torque_Nm")):
        for j, joint in enumerate(("hip", "knee")):
            np.testing.assert_array_equal(by_name[f"{joint}_{name}"].values,
                                          gains[2 * row[gain] + j])
    assert by_name["knee_impedance_stiffness_Nm_per_rad"].sto == "knee_angle_r_stiffness"
    assert by_name["hip_impedance_damping_Nms_per_rad"].sto == "hip_flexion_r_damping"


def test_script_writes_the_comparison(tmp_path, warm_loops):
    from exo_drake.params import load_yaml
    warm_loops("lower_limb", forms=("compiled",))
    out = tmp_path / "ll"
    subprocess.run([sys.executable, str(ROOT / "diagrams/lower_limb.py"), "--out", str(out),
                    "--cycles", "1", "--no-html"], check=True, capture_output=True, timeout=600)
    data = json.loads((out / "metrics.json").read_text())
    for kind in CONTROLLERS:
        for key in ("max_error_deg", "max_error_to_intent_deg", "rms_human_torque_Nm",
                    "rms_exo_torque_Nm", "mean_abs_interaction_torque_Nm"):
            assert len(data[kind][key]) == 2
        assert set(data[kind]["gain_ranges"]) == {"K", "B", "M", "Kp", "Ki", "Kd", "f"}
        assert "safety_stops" in data[kind]
    assert {"unloaded", "overrange", "estop"} <= set(data["section5"])
    table = (out / "comparison.md").read_text()
    assert "7.8" in table and "RBF-FVI" in table and "Ordering at the knee" in table
    for name in ("tracking_hip.png", "tracking_knee.png", "errors.png", "torques.png",
                 "currents.png", "gains.png", "diagram.svg"):
        assert (out / name).stat().st_size > 0
    for run in (*CONTROLLERS, "unloaded", "overrange", "estop"):
        header = (out / f"timeseries_{run}.csv").read_text().splitlines()[0]
        assert header.startswith("time_s,hip_angle_rad,knee_angle_rad"), run
        for name in GAIN_COLUMNS:
            assert f",{name}" in header, (run, name)
        sto = (out / f"timeseries_{run}.sto").read_text()
        assert "knee_angle_r\t" in sto and "hip_flexion_r_stiffness\t" in sto, run
    with (out / "timeseries_rbf_fvi.csv").open() as f:
        rows = list(csv.DictReader(f))
    k_hip = [float(r["hip_impedance_stiffness_Nm_per_rad"]) for r in rows]
    assert data["rbf_fvi"]["gain_ranges"]["K"][0] == pytest.approx([min(k_hip), max(k_hip)])
    assert load_yaml(LowerLimbScenario, filename=out / "scenario.yaml").cycles == 1
    bad = subprocess.run([sys.executable, str(ROOT / "diagrams/lower_limb.py"), "--out",
                          str(out), "--cycles", "0", "--overwrite"], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "--cycles" in bad.stderr
    assert (out / "metrics.json").exists()        # the bad rerun removed nothing


def test_interaction_estimator_converts_and_equals_its_equation():
    from exo_drake.robot.interaction_sensor import InteractionTorqueEstimator
    model = lower_limb_exo_params()
    est = InteractionTorqueEstimator(model, duration_s=1.0)
    assert est.ToAutoDiffXd() is not None and est.ToSymbolic() is not None
    ctx = est.CreateDefaultContext()
    q, v, v_prev, tau = [0.3, -0.5], [1.0, -2.0], [0.9, -1.8], [5.0, 2.0]
    est.set_previous_velocity(ctx, v_prev)
    est.GetInputPort("joint_state").FixValue(ctx, q + v)
    est.GetInputPort("motor_torque").FixValue(ctx, tau)
    vdot = (np.array(v) - v_prev) / 1e-3
    np.testing.assert_allclose(est.GetOutputPort("interaction_torque").Eval(ctx),
                               inverse_dynamics(model, q, v, vdot) - tau)


def test_scenario_round_trips_through_yaml():
    from exo_drake.params import load_yaml
    s = load_yaml(LowerLimbScenario, filename=ROOT / "diagrams/lower_limb.yaml")
    assert s == LowerLimbScenario()
    v = load_yaml(LowerLimbScenario, filename=ROOT / "diagrams/variants/lower_limb_overrange.yaml")
    assert v.human.intent_scale == [1.6, 1.0] and dataclasses.replace(
        v, human=s.human) == s


def test_tuning_scores_the_grid_on_the_nominal_case_not_the_evaluation_case():
    from exo_drake.experiments.lower_limb_tuning import GRIDS, nominal_case, tune
    s = LowerLimbScenario()
    n = nominal_case(s)
    assert n.speed != s.speed and n.human.strength == 1.0 and n.model_mass_scale == [1.0, 1.0]
    result = tune(s, kinds=("impedance",), progress=lambda *_: None)["impedance"]
    assert set(result["scores"]) == set(GRIDS["impedance"][1])
    assert result["scores"][result["value"]] == min(result["scores"].values())


def test_a_tuning_whose_run_stalls_reports_no_gains():
    """A stalled run scores the wall-time budget, not the gains: the tuning stops with an error
    (exit 2 in the script) instead of printing "tuned" gains from runs that never finished."""
    from exo_drake.experiments.lower_limb_tuning import TuningStalled, tune
    s = dataclasses.replace(LowerLimbScenario(), max_wall_s=1e-6)
    with pytest.raises(TuningStalled, match="stalled.*no gains are tuned.*--max-wall-s"):
        tune(s, kinds=("impedance",), progress=lambda *_: None)


def test_an_interrupted_tuning_keeps_its_scores_marked_partial(tmp_path, warm_loops):
    """SIGINT after the first score: exit 130, tuning.json holds the scores so far with
    complete: false and no tuned value for the unfinished grid (it kept nothing before)."""
    import os
    import signal
    warm_loops("lower_limb", forms=("compiled",))     # compiling would take the signal
    out = tmp_path / "tune"
    proc = subprocess.Popen([sys.executable, "-m", "exo_drake", "tune-lower-limb", "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for line in proc.stdout:                   # the first grid point is scored
        if line.strip().endswith("deg"):
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "marked complete: false" in err.strip().splitlines()[-1]
    data = json.loads((out / "tuning.json").read_text())
    assert data["complete"] is False and data["provenance"]["command"][1] == "tune-lower-limb"
    first = data["torque_feedback"]
    assert first["scores"] and first["value"] is None
