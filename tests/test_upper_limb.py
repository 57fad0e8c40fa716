import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_drake.simulation import simulate
from exo_drake.experiments.upper_limb import (
    UpperLimbScenario,
    build_upper_limb,
    eq19_scenario,
    metrics,
)

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")


def run(duration=6.0, **kw):
    """The printed loop (eq 19), whose deadzone and learning-gain effects these tests pin down."""
    s = eq19_scenario(duration_s=duration)
    for key, value in kw.items():
        part, field = key.split("__") if "__" in key else (None, key)
        s = (dataclasses.replace(s, **{field: value}) if part is None else dataclasses.replace(
            s, **{part: dataclasses.replace(getattr(s, part), **{field: value})}))
    built = build_upper_limb(s)
    result = simulate(built.diagram, s.duration_s)
    return metrics(built, result, s)


@pytest.fixture(scope="module")
def default_run():
    return run()


def test_short_closed_loop_tracks_and_stays_bounded(default_run):
    m = default_run
    assert m["status"] == "ok" and m["bounded"]
    assert np.all(np.asarray(m["rms_error_rad"]) < 0.15)
    assert np.all(np.asarray(m["max_abs_torque_Nm"]) < 20.0)


def test_removing_the_plant_deadzone_reduces_the_error(default_run):
    without = run(use_deadzone=False)
    assert without["rms_error_rad"][0] < 0.95 * default_run["rms_error_rad"][0]


def test_learning_network_reduces_the_error():
    # At Section V's Gamma = 0.001 the network barely learns in seconds (closing note);
    # with a learning gain of 2 it must pull the shoulder error down against the same loop
    # without the network.
    learning = run(controller__gamma=[2.0, 2.0])
    frozen = run(controller__gamma=[2.0, 2.0], controller__use_nn=False)
    assert learning["rms_error_rad"][0] < 0.95 * frozen["rms_error_rad"][0]


def test_bad_config_is_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  K2: [2.5, 2.5]\n  gamaa: [1, 1]\n")
    proc = subprocess.run([sys.executable, str(ROOT / "diagrams/upper_limb.py"), "--out",
                           str(tmp_path / "o"), "--config", str(bad), "--no-html"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "gamaa" in proc.stderr
    proc = subprocess.run([sys.executable, str(ROOT / "diagrams/upper_limb.py"), "--out",
                           str(tmp_path / "o"), "--duration", "-1", "--no-html"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--duration" in proc.stderr


def test_default_yaml_scenario_is_the_default():
    from exo_drake.params import load_yaml
    loaded = load_yaml(UpperLimbScenario, filename=ROOT / "diagrams/upper_limb.yaml")
    assert loaded == UpperLimbScenario()
    eq19 = load_yaml(UpperLimbScenario, filename=ROOT / "diagrams/variants/upper_limb_eq19.yaml")
    assert eq19 == eq19_scenario()


def screenshot(html, tmp_path, attempts=3, wait_s=90.0):
    """A headless-chromium screenshot of ``html``; returns the PNG's path.

    Headless chromium now and then never leaves its virtual-time budget (seen once in CI: killed
    after 120 s, while the same page takes 3 s here), or writes the PNG and then does not exit.
    So the PNG's appearance is what counts: chromium is killed once it is written, and an attempt
    that writes nothing within ``wait_s`` is killed and retried with a fresh profile. Whether the
    page draws the arm is still the caller's assertion.
    """
    import os
    import signal
    import time
    for attempt in range(attempts):
        shot = tmp_path / f"shot{attempt}.png"
        log = (tmp_path / f"chromium{attempt}.log").open("wb")
        proc = subprocess.Popen(
            ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={tmp_path / f'profile{attempt}'}",
             "--window-size=800,600", "--virtual-time-budget=8000", f"--screenshot={shot}",
             html.as_uri()], stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + wait_s
        size = -1
        while time.monotonic() < deadline and proc.poll() is None:
            written = shot.stat().st_size if shot.exists() else 0
            if written and written == size:  # the PNG has stopped growing
                break
            size = written
            time.sleep(0.5)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        log.close()
        if shot.exists() and shot.stat().st_size > 0:
            return shot
    tail = (tmp_path / f"chromium{attempts - 1}.log").read_text(errors="replace")[-2000:]
    raise AssertionError(f"chromium wrote no screenshot in {attempts} attempts of {wait_s} s; "
                         f"last log:\n{tail}")


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian chromium not installed")
def test_recording_html_renders_the_arm(tmp_path, warm_loops):
    import matplotlib.image as mpimg
    warm_loops("upper_limb", forms=("compiled",))

    out = tmp_path / "run"
    subprocess.run([sys.executable, str(ROOT / "diagrams/upper_limb.py"), "--out", str(out),
                    "--duration", "1.0"], check=True, capture_output=True, timeout=300)
    html = out / "recording.html"
    assert html.stat().st_size > 10_000
    img = mpimg.imread(screenshot(html, tmp_path))[..., :3]
    # The limb is drawn in skin tone (0.93, 0.75, 0.62) on a grey background.
    skin = (img[..., 0] > img[..., 2] + 0.12) & (img[..., 0] > 0.5)
    assert skin.sum() > 500, f"only {skin.sum()} limb-coloured pixels"
    for name in ("metrics.json", "tracking.png", "errors.png", "torques.png", "stiffness.png",
                 "z2_estimate.png", "diagram.svg"):
        assert (out / name).stat().st_size > 0, name


def test_active_human_arm_loop_runs_and_logs_truth_beside_estimate():
    import dataclasses

    from exo_drake.experiments.upper_limb import initial_context
    from exo_drake.params import load_yaml
    s = load_yaml(UpperLimbScenario, filename=ROOT / "diagrams/variants/upper_limb_active.yaml")
    s = dataclasses.replace(s, duration_s=3.0)
    built = build_upper_limb(s)
    result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
    m = metrics(built, result, s)
    assert m["status"] == "ok" and m["bounded"]
    assert np.all(np.asarray(m["rms_error_rad"]) < 0.1)
    for key in ("rms_interaction_torque_Nm", "true_stiffness_mean_relaxed_Nm_per_rad",
                "stiffness_estimate_correlation", "stiffness_estimate_rms_error_Nm_per_rad"):
        assert len(m[key]) == 2
    assert 0.0 < m["human_effort"] < 4.0
    # the human's arm stays inside its elbow range: the offset keeps q_d in [0.5, 1.5] rad
    q_h = built.loggers["human_state"].FindLog(result.context).data()[1]
    assert q_h.min() > 0.0 and q_h.max() < 2.4


def test_coupled_arm_plant_against_closed_form():
    from pydrake.systems.framework import DiagramBuilder

    from exo_drake.robot.plants import (
        add_coupled_plant,
        human_arm_params,
        mass_matrix,
        upper_limb_exo_params,
        upper_limb_params,
    )
    exo, arm = upper_limb_exo_params(), human_arm_params()
    builder = DiagramBuilder()
    plant, *_ = add_coupled_plant(builder, exo, arm)
    diagram = builder.Build()
    pc = plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext())
    q = np.array([0.4, 1.1, 0.3, 0.9])
    plant.SetPositions(pc, q)
    M = plant.CalcMassMatrix(pc)
    np.testing.assert_allclose(M[:2, :2], mass_matrix(exo, q[:2]), atol=1e-9)
    np.testing.assert_allclose(M[2:, 2:], mass_matrix(arm, q[2:]), atol=1e-9)
    # exoskeleton plus human, rigidly together, is the combined chain of eq (19)
    same = np.array([0.4, 1.1])
    plant.SetPositions(pc, np.tile(same, 2))
    M = plant.CalcMassMatrix(pc)
    np.testing.assert_allclose(M[:2, :2] + M[2:, 2:], mass_matrix(upper_limb_params(), same),
                               atol=1e-9)


def test_excitation_semg_is_the_modulated_carrier_and_applies_electrode_faults():
    from exo_drake.faults import Fault
    from exo_drake.human.semg import semg_components
    from exo_drake.human.semg_source import ExcitationSemg
    fs = 1024.0
    src = ExcitationSemg(2, fs, 1.0, seed=3)
    ctx = src.CreateDefaultContext()
    src.get_input_port().FixValue(ctx, [0.5, 0.2])
    carrier, additive = semg_components(int(np.ceil(fs)) + 2, 2, fs, 3)
    ctx.SetTime(10 / fs)
    state = src.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    np.testing.assert_allclose(state, [0.5, 0.2] * carrier[10] + additive[10])
    dropped = ExcitationSemg(2, fs, 1.0, seed=3, fault=Fault(kind="electrode_dropout",
                                                             channel=1, onset_s=0.0))
    ctx = dropped.CreateDefaultContext()
    dropped.get_input_port().FixValue(ctx, [0.5, 1.0])
    ctx.SetTime(10 / fs)
    state = dropped.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    assert abs(state[1]) < 0.05          # electrode noise only


@pytest.mark.parametrize("kw, name", [({"human_model": "puppet"}, "human_model"),
                                      ({"desired_offset_rad": [0.0]}, "desired_offset_rad"),
                                      ({"desired_offset_rad": [0.0, float("nan")]},
                                       "desired_offset_rad"),
                                      ({"mass_scale": [3.0]}, "mass_scale")])
def test_bad_scenario_values_name_the_field(kw, name):
    with pytest.raises(ValueError, match=name):
        UpperLimbScenario(**kw)


def test_eq18_stiffness_source_runs_the_calibrated_estimator_in_the_loop():
    from exo_drake.experiments.upper_limb import initial_context
    s = UpperLimbScenario(human_model="active", desired_offset_rad=[0.0, 1.0],
                          stiffness_source="eq18", duration_s=2.0)
    built = build_upper_limb(s)
    assert built.systems["calibration"]["good"]
    result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
    m = metrics(built, result, s)
    assert m["status"] == "ok" and m["bounded"]
    # a 2 s run has no "last 5 s": null with a warning, and the window named
    assert m["rms_error_last5s_rad"] is None and m["rms_error_last5s_window_s"] == [-3.0, 2.0]
    assert any("shorter than the 5 s window" in w for w in m["warnings"])
    assert np.all(np.asarray(m["stiffness_mean_relaxed_Nm_per_rad"]) > 0)
    # truth beside the estimate at the endpoint, and the handle force sensor
    assert len(m["endpoint_stiffness_correlation"]) == 2
    assert np.all(np.asarray(m["true_endpoint_stiffness_mean_N_per_m"]) > 0)
    assert np.all(np.isfinite(m["rms_handle_force_N"]))
    with pytest.raises(ValueError, match="stiffness_source"):
        eq19_scenario(stiffness_source="eq18")

