import dataclasses
from pathlib import Path

import numpy as np
import pytest

from exo_drake.experiments.upper_limb import build_upper_limb, eq19_scenario, metrics
from exo_drake.human.muscle import hill_muscle, load_muscle_set
from exo_drake.human.osim_import import fit_geometry, import_osim, write_muscle_set
from exo_drake.models import MODELS_DIR
from exo_drake.simulation import simulate

pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")
ARM26 = Path(__file__).parent / "data" / "arm26.osim"
SHIPPED = MODELS_DIR / "arm26_muscles.yaml"
MUSCLES = {"BIClong": "BIClong", "TRIlong": "TRIlong", "BRA": "BRA", "TRImed": "TRImed"}
COORDINATES = {"BIClong": "r_shoulder_elev", "TRIlong": "r_shoulder_elev",
               "BRA": "r_elbow_flex", "TRImed": "r_elbow_flex"}
RANGES = {"r_shoulder_elev": (-0.6, 0.6), "r_elbow_flex": (0.4, 1.6)}
"""The set shipped as models/arm26_muscles.yaml: fitted over the active loop's working range."""


def test_fit_geometry_against_the_closed_form():
    """l = b0 + b1 theta + c theta^2 on a symmetric grid: the least-squares line keeps the slope
    b1 (theta^2 is even), moves b0 by c mean(theta^2); eq (8)'s constant moment arm then misses
    -dl/dtheta = -(b1 + 2 c theta) by 2 |c| max|theta| at the ends."""
    theta = np.linspace(-1.0, 1.0, 41)
    b0, b1, c = 0.30, -0.03, 0.004
    length = b0 + b1 * theta + c * theta ** 2
    fit = fit_geometry(theta, length, -(b1 + 2 * c * theta))
    assert fit["b1"] == pytest.approx(b1, abs=1e-15)
    assert fit["b0"] == pytest.approx(b0 + c * np.mean(theta ** 2), abs=1e-15)
    assert fit["moment_arm_max_m"] == pytest.approx(2 * c, rel=1e-12)
    assert fit["moment_arm_max_percent"] == pytest.approx(
        100 * 2 * c / np.mean(np.abs(b1 + 2 * c * theta)), rel=1e-12)
    assert fit["length_max_m"] == pytest.approx(c * (1 - np.mean(theta ** 2)), rel=1e-12)
    exact = fit_geometry(theta, b0 + b1 * theta, np.full_like(theta, -b1))
    assert exact["length_max_m"] < 1e-15 and exact["moment_arm_max_m"] < 1e-15
    with pytest.raises(ValueError, match="three or more samples"):
        fit_geometry([0.0, 1.0], [0.3, 0.2], [0.1, 0.1])


def test_shipped_arm26_set_loads_and_runs_the_loop():
    """Without OpenSim: the imported set as shipped is a valid muscle set of the loop."""
    muscles = load_muscle_set(SHIPPED)
    assert muscles.names == list(MUSCLES) and muscles.joint == [0, 0, 1, 1]
    assert muscles.role == ["agonist", "antagonist", "agonist", "antagonist"]
    s = eq19_scenario(duration_s=0.3)
    s = dataclasses.replace(s, human=dataclasses.replace(s.human, muscles=muscles))
    built = build_upper_limb(s)
    result = simulate(built.diagram, s.duration_s)
    m = metrics(built, result, s)
    assert m["status"] == "ok" and m["bounded"]


@pytest.fixture(scope="module")
def opensim():
    module = pytest.importorskip("opensim", reason="the OpenSim import needs opensim "
                                                   "(pip install exo-drake[opensim])")
    module.Logger.removeFileSink()            # no opensim.log beside the model
    return module


@pytest.fixture(scope="module")
def imported(opensim, tmp_path_factory):
    muscle_set, report = import_osim(ARM26, MUSCLES, COORDINATES, ranges_rad=RANGES)
    path = write_muscle_set(tmp_path_factory.mktemp("osim") / "arm26.yaml", muscle_set, report,
                            "arm26.osim")
    return muscle_set, report, load_muscle_set(path)


def _opensim_samples(opensim, osim_muscle, coordinate, theta):
    """OpenSim's own length and moment arm of a muscle at ``theta``, from a fresh model, and its
    (F_max, optimal fibre length, tendon slack length, pennation) (read while the model lives:
    a muscle outlives its model's Python object only as a dangling pointer)."""
    model = opensim.Model(str(ARM26))
    state = model.initSystem()
    muscle = model.getMuscles().get(osim_muscle)
    coord = model.getCoordinateSet().get(coordinate)
    length, arm = [], []
    for q in theta:
        coord.setValue(state, float(q), False)
        model.realizePosition(state)
        length.append(muscle.getLength(state))
        arm.append(muscle.computeMomentArm(state, coord))
    copied = [muscle.getMaxIsometricForce(), muscle.getOptimalFiberLength(),
              muscle.getTendonSlackLength(), muscle.getPennationAngleAtOptimalFiberLength()]
    return np.array(length), np.array(arm), copied


def test_imported_set_reproduces_opensims_moment_arms_within_the_report(opensim, imported):
    _, report, muscles = imported
    for i, name in enumerate(muscles.names):
        lo, hi = RANGES[COORDINATES[name]]
        theta = np.linspace(lo, hi, 41)[:-1] + (hi - lo) / 80     # between the fitted samples
        length, arm, copied = _opensim_samples(opensim, MUSCLES[name], COORDINATES[name], theta)
        q = np.zeros((theta.size, 2))
        q[:, muscles.joint[i]] = theta
        chain_arm = np.array([hill_muscle(np.full(4, 0.5), qk, muscles)["moment_arm"][i]
                              for qk in q])
        r = report[name]
        # eq (8)'s moment arm against OpenSim's (-r_osim), within the reported worst error
        assert np.max(np.abs(chain_arm + arm)) <= r["moment_arm_max_m"] + 2e-4, name
        assert np.sqrt(np.mean((chain_arm + arm) ** 2)) <= 1.05 * r["moment_arm_rms_m"], name
        assert np.max(np.abs(muscles.b0[i] + chain_arm * theta - length)) <= (
            r["length_max_m"] + 2e-4), name
        # and the reported errors are small enough to be a model of this arm
        assert r["length_max_percent"] < 2.0 and r["moment_arm_max_percent"] < 45.0, name
        assert [muscles.max_isometric_force_N[i], muscles.optimal_fiber_length_m[i],
                muscles.tendon_slack_length_m[i], muscles.pennation_at_optimal_rad[i]] == copied


def test_shipped_set_is_what_the_import_gives(imported):
    muscle_set, _, _ = imported
    shipped = load_muscle_set(SHIPPED)
    for key, value in muscle_set.items():
        got = getattr(shipped, key)
        if key in ("names", "role"):
            assert list(got) == value, key
        else:
            np.testing.assert_allclose(np.asarray(got, float), np.asarray(value, float),
                                       rtol=1e-12, err_msg=key)


def test_bad_import_arguments(opensim, tmp_path):
    with pytest.raises(ValueError, match="no muscle 'BIC' .for BILH.; the model has TRIlong"):
        import_osim(ARM26, {"BILH": "BIC"}, {"BILH": "r_elbow_flex"})
    with pytest.raises(ValueError, match="no coordinate 'elbow'; the model has r_shoulder_elev"):
        import_osim(ARM26, {"BILH": "BIClong"}, {"BILH": "elbow"})
    with pytest.raises(ValueError, match=r"ranges_rad\['r_elbow_flex'\]=\(-1.0, 1.0\) must be"):
        import_osim(ARM26, {"BILH": "BIClong"}, {"BILH": "r_elbow_flex"},
                    ranges_rad={"r_elbow_flex": (-1.0, 1.0)})
    with pytest.raises(ValueError, match="no such OpenSim model"):
        import_osim(tmp_path / "none.osim", MUSCLES, COORDINATES)
