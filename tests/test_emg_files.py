import re

import numpy as np
import pytest

from exo_drake.human.arm_chain import HumanArmParams, synthetic_recording
from exo_drake.human.emg_files import (
    min_duration_s,
    parse_channel_map,
    read_emg,
    write_emg_csv,
)
from exo_drake.human.semg import MUSCLES, semg_envelope

PARAMS = HumanArmParams()
DURATION_S = 1.5


@pytest.fixture(scope="module")
def recording():
    raw, _, mvc = synthetic_recording(PARAMS, DURATION_S)
    return raw, mvc


def test_csv_round_trip_and_envelope(tmp_path, recording):
    raw, mvc = recording
    path = write_emg_csv(tmp_path / "session.csv", raw, PARAMS.fs, MUSCLES)
    rec = read_emg(path)
    assert rec.fs == PARAMS.fs
    assert rec.channels == MUSCLES and rec.columns == tuple(f"{m}_mV" for m in MUSCLES)
    np.testing.assert_array_equal(rec.raw, raw)
    np.testing.assert_array_equal(semg_envelope(rec.raw, rec.fs, mvc, PARAMS.filters),
                                  semg_envelope(raw, PARAMS.fs, mvc, PARAMS.filters))


def test_channel_map_units_and_rate_argument(tmp_path, recording):
    raw, _ = recording
    n = raw.shape[0]
    # microvolt columns named by electrode, a unit row, no time column: fs from the argument
    lines = ["biceps,triceps,junk", "uV,uV,mV"] + [
        f"{a:.17g},{b:.17g},0" for a, b in zip(raw[:, 0] * 1e3, raw[:, 1] * 1e3)]
    path = tmp_path / "electrodes.csv"
    path.write_text("\n".join(lines))
    rec = read_emg(path, channels=parse_channel_map("TRIM=triceps, BILH=biceps"),
                   fs=PARAMS.fs)
    assert rec.channels == ("TRIM", "BILH") and rec.columns == ("triceps", "biceps")
    np.testing.assert_allclose(rec.raw, raw[:, [1, 0]], rtol=1e-12, atol=1e-15)
    # volts by the units= argument, semicolons, time in milliseconds
    lines = ["time_ms;BILH"] + [f"{1e3 * k / PARAMS.fs:.17g};{v * 1e-3:.17g}"
                                for k, v in enumerate(raw[:, 0])]
    path.write_text("\n".join(lines))
    rec = read_emg(path, units="V")
    assert rec.fs == PARAMS.fs and rec.raw.shape == (n, 1)
    np.testing.assert_allclose(rec.raw[:, 0], raw[:, 0], rtol=1e-12, atol=1e-15)


def test_parse_channel_map():
    assert parse_channel_map("BILH=biceps,TRIM=triceps") == {"BILH": "biceps",
                                                            "TRIM": "triceps"}
    for text, message in (("BILH", "must be MUSCLE=COLUMN"), ("BILH=a,BILH=b", "mapped twice"),
                          ("BILH=,TRIM=b", "must be MUSCLE=COLUMN")):
        with pytest.raises(ValueError, match=message):
            parse_channel_map(text)


def _good_rows(n=2048, fs=1024.0):
    rng = np.random.default_rng(1)
    return [f"{k / fs:.17g},{v:.17g},{w:.17g}"
            for k, (v, w) in enumerate(rng.standard_normal((n, 2)))]


GOOD_HEADER = "time_s,BILH_mV,TRIM_mV"
BAD_FILES = {
    "empty": ("", {}, "empty file"),
    "header only": (GOOD_HEADER, {}, "no samples under the header"),
    "missing channel": ("\n".join([GOOD_HEADER, *_good_rows()]),
                        {"channels": {"BILH": "biceps"}},
                        "no column 'biceps' .for BILH.; the file has time_s, BILH_mV, TRIM_mV"),
    "non-uniform": ("\n".join([GOOD_HEADER, *_good_rows()[:1000],
                               *_good_rows(n=2048, fs=1000.0)[1001:]]), {},
                    "column 'time_s' is not uniformly sampled: the step at data row 1001"),
    "time goes back": ("\n".join([GOOD_HEADER, *_good_rows()[:5], _good_rows()[2],
                                  *_good_rows()[6:]]), {},
                       "column 'time_s' does not increase at data row 6"),
    "rate too low": ("\n".join([GOOD_HEADER, *_good_rows(n=1024, fs=512.0)]), {},
                     "sampling rate 512 Hz is below twice the filters' upper band edge"),
    "fs disagrees": ("\n".join([GOOD_HEADER, *_good_rows()]), {"fs": 2048.0},
                     "fs=2048.0 Hz disagrees with the file's 1024 Hz"),
    "no rate": ("\n".join(["BILH_mV", *[r.split(",")[1] for r in _good_rows()]]), {},
                "no time column .* and no fs= given"),
    "nan": ("\n".join([GOOD_HEADER, *_good_rows()[:99], "0.0966796875,nan,1.0",
                       *_good_rows()[100:]]), {},
            "column 'BILH_mV' is nan at data row 100"),
    "inf": ("\n".join([GOOD_HEADER, *_good_rows()[:6], "0.005859375,1.0,-inf",
                       *_good_rows()[7:]]), {},
            "column 'TRIM_mV' is -inf at data row 7"),
    "not a number": ("\n".join([GOOD_HEADER, *_good_rows()[:3], "0.0029296875,1.0,abc",
                                *_good_rows()[4:]]), {},
                     "column 'TRIM_mV' data row 4: 'abc' is not a number"),
    "too short": ("\n".join([GOOD_HEADER, *_good_rows(n=200)]), {},
                  "lasts 0.195 s, shorter than the 0.75 s the filters need"),
    "unit unknown": ("\n".join(["time_s,BILH,TRIM", *_good_rows()]), {},
                     "column 'BILH' has no unit: name it BILH_mV"),
    "wrong unit": ("\n".join(["time_s,BILH,TRIM", "s,mV,kV", *_good_rows()]), {},
                   "column 'TRIM' has unit 'kV'"),
    "ragged row": ("\n".join([GOOD_HEADER, *_good_rows()[:9], "0.1,1.0",
                              *_good_rows()[10:]]), {},
                   "data row 10 has 2 values for 3 columns"),
    "no header": ("\n".join(_good_rows()), {}, "the first row .* must name the columns"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_are_one_line_errors(tmp_path, case):
    text, kwargs, message = BAD_FILES[case]
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        read_emg(path, **kwargs)
    line = str(err.value)
    assert "\n" not in line and line.startswith(str(path)), line
    assert re.search(message, line), line


def test_good_table_reads(tmp_path):
    """The table's base file is fine: the errors above come from what each case changed."""
    path = tmp_path / "good.csv"
    path.write_text("\n".join([GOOD_HEADER, *_good_rows()]))
    rec = read_emg(path)
    assert rec.raw.shape == (2048, 2) and rec.fs == 1024.0
    assert rec.duration_s > min_duration_s()


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="no such EMG file"):
        read_emg(tmp_path / "missing.csv")
    path = tmp_path / "good.csv"
    path.write_text("\n".join([GOOD_HEADER, *_good_rows()]))
    with pytest.raises(ValueError, match="units='kV' is not one of mV, uV, V"):
        read_emg(path, units="kV")


def _write_c3d(path, raw, fs):
    """``raw`` (mV) as the analog channels EMG1..EMG4 of a C3D file, in mV, uV, mV and V, with
    no marker; returns the number of samples written (whole point frames at fs / 8)."""
    ezc3d = pytest.importorskip("ezc3d", reason="C3D files need the optional extra "
                                                "exo-drake[c3d] (ezc3d)")
    n = raw.shape[0] - raw.shape[0] % 8          # whole point frames at 1024 / 8 = 128 Hz
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [fs / 8]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = []
    c3d["data"]["points"] = np.zeros((4, 0, n // 8))
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = [fs]
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = ["EMG1", "EMG2", "EMG3", "EMG4"]
    c3d["parameters"]["ANALOG"]["UNITS"]["value"] = ["mV", "uV", "mV", "V"]
    scale = np.array([1.0, 1e3, 1.0, 1e-3])
    c3d["data"]["analogs"] = (raw[:n] * scale).T[None]
    c3d.write(str(path))
    return n


def test_c3d_analog_channels(tmp_path, recording):
    raw, mvc = recording
    path = tmp_path / "session.c3d"
    n = _write_c3d(path, raw, PARAMS.fs)
    rec = read_emg(path, channels={m: f"EMG{i + 1}" for i, m in enumerate(MUSCLES)})
    assert rec.fs == PARAMS.fs and rec.channels == MUSCLES
    np.testing.assert_allclose(rec.raw, raw[:n], rtol=1e-6, atol=1e-6)   # float32 on disk
    env = semg_envelope(rec.raw, rec.fs, mvc, PARAMS.filters)
    np.testing.assert_allclose(env, semg_envelope(raw[:n], PARAMS.fs, mvc, PARAMS.filters),
                               atol=1e-5)
    with pytest.raises(ValueError, match="no column 'biceps' .for BILH.; the file has EMG1"):
        read_emg(path, channels={"BILH": "biceps"})


def test_upper_limb_plays_a_c3d_file(tmp_path):
    """exo-drake upper-limb --emg FILE.c3d: the test recording as C3D analog channels (in mixed
    units), mapped by --emg-channels, plays into the loop, and the run ends ok."""
    import json

    from exo_drake.cli import main
    from exo_drake.experiments.upper_limb import UpperLimbScenario

    human = UpperLimbScenario().human
    raw, _, _ = synthetic_recording(human, 1.0)
    path = tmp_path / "session.c3d"
    _write_c3d(path, raw, human.fs)
    out = tmp_path / "run"
    assert main(["upper-limb", "--out", str(out), "--duration", "0.3", "--no-html", "--emg",
                 str(path), "--emg-channels", "BILH=EMG1,TRIM=EMG2,PMJC=EMG3,DELS=EMG4"]) == 0
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
    assert str(path.resolve()) in (out / "scenario.yaml").read_text()
