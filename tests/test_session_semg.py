import dataclasses

import numpy as np
import pytest

from exo_drake.compiler.built import simulate_compiled
from exo_drake.experiments.session_semg import session_semg, with_recording
from exo_drake.experiments.upper_limb import (
    LOG_PERIOD_S,
    UpperLimbScenario,
    build_upper_limb,
    eq19_scenario,
    initial_context,
)
from exo_drake.human.arm_chain import HumanArmParams, synthetic_recording
from exo_drake.human.emg_files import EmgRecording, write_emg_csv
from exo_drake.faults import Fault
from exo_drake.human.semg import MUSCLES, estimate_mvc, semg_envelope, synthetic_semg
from exo_drake.params import load_yaml
from exo_drake.simulation import simulate

pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")
DURATION_S = 0.3
ELECTRODES = {"BILH": "biceps", "TRIM": "triceps", "PMJC": "pec", "DELS": "delt"}


@pytest.fixture(scope="module")
def user_recording(tmp_path_factory):
    """A "user's" recording: the synthetic sEMG of another seed (so it differs from the loop's
    own synthetic one), under electrode names, as a CSV and as the same array."""
    p = HumanArmParams(seed=7)
    raw, _, _ = synthetic_recording(p, DURATION_S + 0.5)
    path = write_emg_csv(tmp_path_factory.mktemp("emg") / "user.csv", raw, p.fs,
                         list(ELECTRODES.values()))
    return path, EmgRecording(raw=raw, fs=p.fs, channels=MUSCLES, source="array")


def joint_angles(s, compiled=False, **kw):
    """The exoskeleton's logged angles of a run of the modular diagram, or of it compiled."""
    built = build_upper_limb(s, **kw)
    context = initial_context(built, s)
    if compiled:
        built, result, why = simulate_compiled(built, s.duration_s, context=context,
                                               block_s=LOG_PERIOD_S)
        assert not why, why
    else:
        result = simulate(built.diagram, s.duration_s, context=context)
    assert result.status == "ok", result.message
    return built.loggers["state"].FindLog(result.context).data()[:2]


@pytest.mark.parametrize("scenario", [eq19_scenario, UpperLimbScenario], ids=["eq19", "active"])
def test_loop_plays_the_csv_as_the_array_in_every_form(user_recording, scenario):
    path, array = user_recording
    base = scenario(duration_s=DURATION_S)
    s = with_recording(base, path, ELECTRODES)
    assert s.emg.file == str(path) and s.human.fs == array.fs
    q_file = joint_angles(s)
    np.testing.assert_array_equal(q_file, joint_angles(base, recording=array))
    np.testing.assert_allclose(joint_angles(s, compiled=True), q_file, rtol=0, atol=1e-9)
    # the recording is what the loop read: the synthetic session gives other angles
    assert np.max(np.abs(joint_angles(base) - q_file)) > 1e-4


def test_session_semg_is_the_recording_and_its_peak_mvc(user_recording):
    path, array = user_recording
    s = with_recording(UpperLimbScenario(duration_s=DURATION_S), path, ELECTRODES)
    source, mvc = session_semg(s)
    np.testing.assert_array_equal(source.raw, array.raw)
    np.testing.assert_array_equal(mvc, semg_envelope(array.raw, array.fs).max(axis=0))
    carrier, additive = source.components(5, 4, array.fs, seed=0)
    assert not carrier.any()
    np.testing.assert_array_equal(additive, array.raw[:5])
    s = with_recording(UpperLimbScenario(duration_s=DURATION_S), path, ELECTRODES,
                       mvc_mV=[1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(session_semg(s)[1], [1.0, 2.0, 3.0, 4.0])
    trial = synthetic_semg(np.ones((2048, 4)), array.fs, seed=3)    # 2 s of full activation
    mvc_file = write_emg_csv(path.with_name("mvc.csv"), trial, array.fs,
                             list(ELECTRODES.values()))
    s = with_recording(UpperLimbScenario(duration_s=DURATION_S), path, ELECTRODES,
                       mvc_file=mvc_file)
    np.testing.assert_array_equal(session_semg(s)[1], estimate_mvc(trial, array.fs))
    with pytest.raises(ValueError, match="user.csv: the MVC trial lasts 0.802 s; it must be"):
        with_recording(UpperLimbScenario(duration_s=DURATION_S), path, ELECTRODES,
                       mvc_file=path)


def test_an_electrode_fault_acts_on_the_recording_alike_in_both_forms(user_recording):
    path, _ = user_recording
    s = with_recording(UpperLimbScenario(duration_s=DURATION_S), path, ELECTRODES)
    fault = Fault(kind="electrode_dropout", channel=0, onset_s=0.1)
    q = joint_angles(s, fault=fault)
    np.testing.assert_allclose(joint_angles(s, fault=fault, compiled=True), q, rtol=0, atol=1e-9)
    assert np.max(np.abs(joint_angles(s) - q)) > 1e-5


def test_scenario_yaml_names_the_recording(user_recording):
    path, _ = user_recording
    s = load_yaml(UpperLimbScenario, data=f"""
duration_s: {DURATION_S}
emg:
  file: {path}
  channels: {{BILH: biceps, TRIM: triceps, PMJC: pec, DELS: delt}}
""")
    assert s.emg.channels == ELECTRODES
    np.testing.assert_array_equal(session_semg(s)[0].raw, user_recording[1].raw)


def test_bad_recordings_are_one_line_errors(user_recording):
    path, array = user_recording
    s = UpperLimbScenario(duration_s=DURATION_S)
    cases = [
        (lambda: with_recording(dataclasses.replace(s, duration_s=5.0), path, ELECTRODES),
         "the recording lasts 0.802 s, shorter than duration_s=5 s"),
        (lambda: with_recording(s, path, {"BILH": "biceps"}),
         "no channel for muscle TRIM"),
        (lambda: with_recording(s, path), "no column 'BILH'"),
        (lambda: session_semg(dataclasses.replace(s, human=dataclasses.replace(
            s.human, fs=2048.0)), array),
         "array: recorded at 1024 Hz but human.fs=2048 Hz"),
        (lambda: session_semg(with_recording(s, path, ELECTRODES), array),
         "give one recording"),
        (lambda: with_recording(s, path, ELECTRODES, mvc_mV=[1.0]),
         "must have one value per channel"),
    ]
    for make, message in cases:
        with pytest.raises(ValueError, match=message) as err:
            make()
        assert "\n" not in str(err.value)
