"""The exo-drake command: dispatch, help, one-line errors, and what a run writes."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from exo_drake.cli import COMMANDS, main
from exo_drake.cli_support import run_main
from exo_drake.params import load_yaml
from exo_drake.timeseries import read_sto

TIMINGS = {"provenance", "wall_time_s", "realtime_factor"}


def _run(*argv):
    return run_main(lambda _: main([str(a) for a in argv]))


def test_python_m_exo_drake_lists_every_command_and_the_shipped_configs():
    proc = subprocess.run([sys.executable, "-m", "exo_drake", "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in COMMANDS:
        assert f"  {name} " in proc.stdout, name
    assert "upper_limb_eq19" in proc.stdout and "lower_limb_overrange" in proc.stdout


def test_unknown_command_is_one_line(capsys):
    assert _run("upper_limbs", "--out", "x") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: command='upper_limbs'")
    assert "upper-limb" in err


def test_subcommand_help_names_its_shipped_configs(capsys):
    with pytest.raises(SystemExit) as done:
        main(["upper-limb", "--help"])
    text = capsys.readouterr().out
    assert done.value.code == 0 and text.startswith("usage: exo-drake upper-limb")
    assert "upper_limb_eq19" in text and "interaction" in text and "lower_limb" not in text


def test_bench_outside_a_clone_is_one_line(monkeypatch, capsys, tmp_path):
    from exo_drake.cli import bench
    monkeypatch.setattr(bench, "RUN_PY", tmp_path / "benchmarks" / "run.py")
    assert _run("bench", "--out", tmp_path / "b") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "needs a clone" in err
    assert not (tmp_path / "b").exists()


def test_scenario_yaml_reruns_the_same_metrics_and_time_series(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert _run("upper-limb", "--out", a, "--duration", "0.3", "--config", "eq19",
                "--no-html") == 0
    from exo_drake.experiments.upper_limb import UpperLimbScenario
    s = load_yaml(UpperLimbScenario, filename=a / "scenario.yaml")
    assert s.duration_s == 0.3 and s.human_model == "eq19"
    assert _run("upper-limb", "--out", b, "--config", a / "scenario.yaml", "--no-html") == 0
    first, again = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert {k: v for k, v in first.items() if k not in TIMINGS} == \
        {k: v for k, v in again.items() if k not in TIMINGS}
    assert (a / "timeseries.csv").read_text() == (b / "timeseries.csv").read_text()
    p = first["provenance"]
    assert p["command"] == ["exo-drake", "upper-limb", "--out", str(a), "--duration", "0.3",
                            "--config", "eq19", "--no-html"]
    assert p["seeds"]["human.seed"] == 0 and p["versions"]["drake"] and p["wall_time_s"] > 0
    with (a / "timeseries.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 31 and float(rows[-1]["time_s"]) == pytest.approx(0.3)
    for name in ("shoulder_angle_rad", "elbow_velocity_rad_s", "shoulder_applied_torque_Nm",
                 "elbow_stiffness_Nm_per_rad"):
        assert name in rows[0], name
    header, labels, data = read_sto(a / "timeseries.sto")
    assert header["nRows"] == "31" and header["inDegrees"] == "yes"
    assert labels[:3] == ["time", "r_shoulder_elev", "r_elbow_flex"]
    assert data[-1, 1] == pytest.approx(float(rows[-1]["shoulder_angle_rad"]) * 57.29578, 1e-6)


def test_muscle_chain_logs_every_muscle_and_says_how_to_rerun(tmp_path):
    cfg = tmp_path / "arm.yaml"
    cfg.write_text("tight_s: [0.1, 0.2]\n")
    out = tmp_path / "o"
    assert _run("muscle-chain", "--out", out, "--duration", "0.3", "--config", cfg) == 0
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    for name in ("time_s", "shoulder_angle_rad", "elbow_viscosity_Nms_per_rad",
                 "BILH_raw_semg_mV", "DELS_activation", "TRIM_force_N"):
        assert name in header, name
    assert "--duration 0.3 reruns it" in (out / "scenario.yaml").read_text()
    assert "DELS_activation" in read_sto(out / "timeseries.sto")[1]


@pytest.mark.slow
def test_a_study_exports_one_row_per_run(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text("parameters:\n  duration_s: !Deterministic {value: 0.3}\n")
    out = tmp_path / "study"
    assert _run("monte-carlo", "--scenario", "upper_limb", "--runs", "2", "--out", out,
                "--config", spec, "--scenario-config", "eq19", "--no-progress") == 0
    with (out / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["run_index"] for r in rows] == ["0", "1"]
    assert {float(r["param.duration_s"]) for r in rows} == {0.3}
    assert all(float(r["metric.rms_error_rad.0"]) > 0 for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["provenance"]["seeds"] == {"study": 0}


def test_results_page_is_made_from_the_runs_and_names_what_is_missing(tmp_path):
    """Every number on the page comes from a run's file; a missing run is named, not filled."""
    from exo_drake.cli.results import page
    from exo_drake.experiments.stiffness_calibration import run_calibration
    from exo_drake.simulation import write_json

    result = run_calibration()
    result.pop("report")
    write_json(tmp_path / "stiffness_calibration" / "calibration.json", result)
    text = page(tmp_path)
    assert f"{result['protocol']['trials']} ({result['fitted_trials']} / " in text
    assert f"{result['r_squared'][0]:.3g}" in text
    assert f"No run: `{tmp_path / 'upper_limb'}` is missing." in text
    assert "## lower_limb" in text and "No run." in text


def test_a_used_out_folder_is_refused_replaced_on_overwrite_and_locked_while_in_use(tmp_path):
    """Never a mix of two runs in one --out: a folder holding a run is refused, --overwrite
    removes that run's files (and only a run's: a foreign file is refused), and a folder another
    process is writing into is an error while it runs."""
    import subprocess
    import sys
    import time

    import pytest

    from exo_drake.cli import common

    out = tmp_path / "run"
    common.claim_out(out)
    (out / "metrics.json").write_text("{}")
    (out / "tracking.png").write_bytes(b"png")
    with pytest.raises(ValueError, match=r"already holds 2 files .*--overwrite"):
        common.claim_out(out)
    common.claim_out(out, overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == [common.LOCK_NAME]
    (out / "my_notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds files no exo-drake run writes .my_notes.txt"):
        common.claim_out(out, overwrite=True)
    assert (out / "my_notes.txt").read_text() == "mine"

    busy = tmp_path / "busy"
    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys, time; from exo_drake.cli.common import claim_out; "
                               f"claim_out({str(busy)!r}); print('held', flush=True); "
                               "time.sleep(30)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match="in use by another exo-drake run"):
            common.claim_out(busy)
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.1)
    common.claim_out(busy)               # free again once the other run has ended


def test_upper_limb_plays_a_users_emg_csv_and_records_it_in_the_scenario(tmp_path):
    """exo-drake upper-limb --emg FILE.csv: the test recording written as CSV, with columns named
    otherwise and mapped by --emg-channels, plays into the loop; scenario.yaml names the file."""
    import json

    from exo_drake.cli import main
    from exo_drake.experiments.upper_limb import UpperLimbScenario
    from exo_drake.human.arm_chain import synthetic_recording
    from exo_drake.human.emg_files import write_emg_csv

    human = UpperLimbScenario().human
    raw, _, _ = synthetic_recording(human, 1.0)
    csv = write_emg_csv(tmp_path / "session.csv", raw, human.fs, ["bic", "tri", "pec", "delt"])
    out = tmp_path / "run"
    assert main(["upper-limb", "--out", str(out), "--duration", "0.3", "--no-html", "--emg",
                 str(csv), "--emg-channels", "BILH=bic,TRIM=tri,PMJC=pec,DELS=delt"]) == 0
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
    scenario = (out / "scenario.yaml").read_text()
    assert str(csv.resolve()) in scenario and "BILH: bic" in scenario


def test_import_osim_command_writes_a_muscle_set_the_loops_read(tmp_path):
    import pytest

    pytest.importorskip("opensim", reason="the opensim extra (pip install exo-drake[opensim]) "
                                          "is not installed")
    from pathlib import Path

    from exo_drake.cli import main
    from exo_drake.human.muscle import load_muscle_set

    model = Path(__file__).parent / "data" / "arm26.osim"
    out = tmp_path / "muscles.yaml"
    assert main(["import-osim", str(model), "--muscles", "BIC=BIClong,TRI=TRIlong",
                 "--coordinates", "BIC=r_shoulder_elev,TRI=r_shoulder_elev", "--out",
                 str(out), "--samples", "11"]) == 0
    muscles = load_muscle_set(out)
    assert muscles.names == ["BIC", "TRI"]
    assert "moment arm" in out.read_text()


def test_stability_and_bench_help_name_the_loop_option(capsys):
    """Both take any loop (--loop REF); the stability help says what a time-varying loop's
    radius is, and the bench's run.py help names --loop."""
    with pytest.raises(SystemExit) as done:
        main(["stability", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert done.value.code == 0 and "--loop REF" in text and "--settle-s S" in text
    assert "not a stability (Floquet) certificate" in text and "lower_limb_impedance" in text
    from exo_drake.cli import bench
    proc = subprocess.run([sys.executable, str(bench.RUN_PY), "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and "--loop REF" in proc.stdout and "--duration S" in proc.stdout


def test_bench_loop_bad_reference_is_one_line(tmp_path, capfd):
    assert _run("bench", "--out", tmp_path / "b", "--loop", "no_such_loop", "--mc-runs",
                "0") == 2
    err = capfd.readouterr().err.strip()
    assert err.count("\n") == 0 and "'no_such_loop' is not registered" in err


def test_a_run_the_disk_cannot_hold_is_refused_before_it_simulates(tmp_path, monkeypatch, capsys):
    """``claim_out`` checks the free space against the run's estimate (its time series, samples
    x columns x 20 bytes, plus a margin) before anything is simulated or written: one line
    naming the folder, the free bytes and the estimate, exit 2. An --overwrite counts the files
    it would remove as free."""
    import shutil

    from exo_drake.cli import common

    free = [1000]
    monkeypatch.setattr(shutil, "disk_usage",
                        lambda path: shutil._ntuple_diskusage(2**40, 2**40 - free[0], free[0]))
    out = tmp_path / "run"
    code = run_main(main, ["upper-limb", "--duration", "200", "--out", str(out), "--no-html"])
    err = capsys.readouterr().err.strip()
    need = common.run_bytes(200.0, 0.01, 20)
    assert code == 2 and err == (
        f"error: --out={str(out)!r} has 1000 bytes free, less than the about {need:.0f} bytes "
        f"the run will write (an estimate); free some space or choose another folder"), err
    assert need > 200 / 0.01 * 21 * 20 * 2 and sorted(p.name for p in out.iterdir()) == [
        common.LOCK_NAME]
    (out / "metrics.json").write_bytes(b"x" * 5000)   # an earlier run, replaced on --overwrite
    common.claim_out(out, overwrite=True, need_bytes=5500)
    assert not (out / "metrics.json").exists()


def _interrupt_then(then: str):
    """A figure function (or writer) that gets SIGINT through the command's handler and then,
    as a plotting library might, lets the KeyboardInterrupt out (``raise``), turns it into an
    error of its own (``convert``), or swallows it (``swallow``)."""
    import os
    import signal
    import time

    def interrupted(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)                    # the handler raises here
        except KeyboardInterrupt:
            if then == "raise":
                raise
            if then == "convert":
                raise ValueError("could not convert string to float: 'made up'") from None
    return interrupted


@pytest.mark.parametrize("then", ["raise", "convert", "swallow"])
def test_an_interrupt_while_figures_are_drawn_is_exit_130_with_whole_metrics(tmp_path, capsys,
                                                                             monkeypatch, then):
    """Ctrl-C while the figures are drawn ends with 130 and one line, never exit 0 with a
    warning about a made-up error, however the plotting code passed the interrupt on; the
    metrics written before are whole and no temporary file is left."""
    import exo_drake.cli.upper_limb as upper_limb

    monkeypatch.setattr(upper_limb, "_figures", _interrupt_then(then))
    out = tmp_path / "run"
    code = run_main(main, ["upper-limb", "--duration", "0.3", "--out", str(out), "--no-html"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 130 and err[-1].startswith("interrupted: while the figures were drawn"), err
    assert not any(line.startswith("warning: figures not written") for line in err)
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
    assert not list(out.glob(".*.part"))


def test_an_interrupt_that_surfaces_as_another_error_after_the_run_is_exit_130(tmp_path,
                                                                              capsys, monkeypatch):
    """A signal while the time series are written, turned into a ValueError by the code it
    landed in, is an interrupt (130), not 'error: ...' (2); the metrics.json written before
    it is whole."""
    import exo_drake.cli.upper_limb as upper_limb

    monkeypatch.setattr(upper_limb, "write_timeseries", _interrupt_then("convert"))
    out = tmp_path / "run"
    code = run_main(main, ["upper-limb", "--duration", "0.3", "--out", str(out), "--no-html"])
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 130 and err == ("interrupted: SIGINT (it surfaced as ValueError: could not "
                                   "convert string to float: 'made up')"), err
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"
    assert not list(out.glob(".*.part")) and not list(out.glob("timeseries*"))


def test_run_any_loop_writes_its_metrics_signals_and_a_scenario_that_reruns_it(tmp_path):
    """``exo-drake run --loop`` on the user's loop file: metrics as the loop measures them, the
    loggers' signals, and scenario.yaml, which --config reruns to the same metrics."""
    ref = f"{Path(__file__).resolve().parent.parent / 'examples' / 'user_loop.py'}:LOOP"
    config = tmp_path / "short.yaml"
    config.write_text("duration_s: 0.2\ncontroller:\n  gamma: [5.0, 5.0]\n")
    assert _run("run", "--loop", ref, "--config", config, "--out", tmp_path / "a") == 0
    first = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert first["status"] == "ok" and first["loop_ref"] == ref
    assert len(first["rms_error_rad"]) == 2 and first["provenance"]["command"][:2] == [
        "exo-drake", "run"]
    with open(tmp_path / "a" / "timeseries.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][:3] == ["time_s", "q_0", "q_1"] and len(rows) == 1 + 21   # 0.2 s at 10 ms
    from exo_drake.studies.loops import get_loop
    s = load_yaml(get_loop(ref).scenario, filename=tmp_path / "a" / "scenario.yaml")
    assert list(s.controller.gamma) == [5.0, 5.0] and s.duration_s == 0.2
    assert _run("run", "--loop", ref, "--config", tmp_path / "a" / "scenario.yaml", "--out",
                tmp_path / "b") == 0
    again = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert again["rms_error_rad"] == first["rms_error_rad"]


def test_run_with_a_loop_that_does_not_exist_is_one_line(tmp_path, capfd):
    assert _run("run", "--loop", "no_such_loop", "--out", tmp_path / "o") == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_loop" in err[0] and not (tmp_path / "o").exists()
