import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_drake.simulation import simulate
from exo_drake.experiments.upper_limb import UpperLimbScenario, build_upper_limb, metrics

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")


def run(duration=6.0, **kw):
    s = UpperLimbScenario(duration_s=duration)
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


@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian chromium not installed")
def test_recording_html_renders_the_arm(tmp_path):
    import matplotlib.image as mpimg

    out = tmp_path / "run"
    subprocess.run([sys.executable, str(ROOT / "diagrams/upper_limb.py"), "--out", str(out),
                    "--duration", "1.0"], check=True, capture_output=True, timeout=300)
    html = out / "recording.html"
    assert html.stat().st_size > 10_000
    shot = tmp_path / "shot.png"
    subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                    "--no-first-run", "--disable-background-networking",
                    "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={tmp_path / 'profile'}", "--window-size=800,600",
                    "--virtual-time-budget=8000", f"--screenshot={shot}", html.as_uri()],
                   check=True, capture_output=True, timeout=120)
    img = mpimg.imread(shot)[..., :3]
    # The limb is drawn in skin tone (0.93, 0.75, 0.62) on a grey background.
    skin = (img[..., 0] > img[..., 2] + 0.12) & (img[..., 0] > 0.5)
    assert skin.sum() > 500, f"only {skin.sum()} limb-coloured pixels"
    for name in ("metrics.json", "tracking.png", "errors.png", "torques.png", "stiffness.png",
                 "z2_estimate.png", "diagram.svg"):
        assert (out / name).stat().st_size > 0, name
