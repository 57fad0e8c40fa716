"""The exo-drake command: dispatch, help, one-line errors, and what a run writes."""

import csv
import json
import subprocess
import sys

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
