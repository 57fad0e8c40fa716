import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_drake.experiments.stiffness_calibration import CalibrationScenario, run_calibration

ROOT = Path(__file__).resolve().parent.parent


def test_simulated_protocol_fits_and_tracks_the_true_endpoint_stiffness():
    r = run_calibration()
    assert r["protocol"]["trials"] == 48 and r["good"]
    # trials with a saturated muscle are counted and left out of the fit
    assert r["fitted_trials"] == r["n_trials"] == 48 - r["saturated_trials"]
    assert bool(r["saturated_trials"]) == bool(r["warnings"])
    assert np.all(np.asarray(r["r_squared"]) > 0.9)
    # eq (15) follows the simulated human's true endpoint stiffness across the trials
    assert np.all(np.asarray(r["endpoint_stiffness"]["correlation"]) > 0.7)
    # the handle force is what the muscles deliver: measured equals target where none saturates
    k = r["endpoint_stiffness"]["per_trial"]
    err = np.abs(np.asarray(k["measured_N"]) - np.asarray(k["target_N"])).max(axis=1)
    assert np.median(err) < 1.0


def test_a_protocol_beyond_the_subjects_strength_is_an_error_not_a_good_fit():
    """Forces of 1e6 N saturate every trial: no fit, an error naming the forces (it reported
    good with R^2 1.000)."""
    with pytest.raises(ValueError, match=r"forces_N=.*48 of 48 trials saturate"):
        run_calibration(CalibrationScenario(forces_N=[1e6]*4))


def test_a_degenerate_protocol_is_flagged():
    r = run_calibration(CalibrationScenario(directions=["+x"]))
    assert not r["good"] and r["problems"]


@pytest.mark.parametrize("kw, name", [({"directions": ["+y"]}, "directions"),
                                      ({"cocontraction": (0.3, 0.1)}, "cocontraction"),
                                      ({"posture_rad": [0.5]}, "posture_rad"),
                                      ({"trial_s": 0.0}, "trial_s")])
def test_bad_values(kw, name):
    with pytest.raises(ValueError, match=name):
        CalibrationScenario(**kw)


def test_script_writes_calibration_json(tmp_path):
    from exo_drake.params import load_yaml
    subprocess.run([sys.executable, str(ROOT / "diagrams/stiffness_calibration.py"), "--out",
                    str(tmp_path)], check=True, capture_output=True, timeout=120)
    data = json.loads((tmp_path / "calibration.json").read_text())
    for key in ("coefficients", "r_squared", "rms_residual_N", "condition_number", "n_trials",
                "endpoint_stiffness"):
        assert key in data
    assert (tmp_path / "endpoint_stiffness.png").stat().st_size > 0
    assert data["provenance"]["seeds"] == {"seed": 0, "human.seed": 0}
    trials = (tmp_path / "trials.csv").read_text().splitlines()
    assert len(trials) == 1 + data["n_trials"] and "true_Kxx_N_per_m" in trials[0]
    assert load_yaml(CalibrationScenario, filename=tmp_path / "scenario.yaml") == \
        CalibrationScenario()


def test_shipped_yaml_is_the_default():
    from exo_drake.params import load_yaml
    loaded = load_yaml(CalibrationScenario, filename=ROOT / "diagrams/stiffness_calibration.yaml")
    assert loaded == CalibrationScenario()
