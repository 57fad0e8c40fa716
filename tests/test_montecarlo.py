import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pydrake.common.schema import Deterministic, Gaussian, Uniform

from exo_drake.studies.montecarlo import (
    MonteCarloSpec,
    draw,
    load_spec,
    read_rows,
    run_seeds,
    run_study,
    summarise,
    validate_spec,
    wilson_interval,
)

ROOT = Path(__file__).resolve().parent.parent
SPEC = MonteCarloSpec(
    parameters={"duration_s": Deterministic(0.25), "mass_scale[0]": Uniform(0.8, 1.2),
                "disturbance_amplitude_Nm": Uniform(0.0, 1.0)},
    fault_probability=0.7, fault_kinds=["sensor_noise", "actuator_loss", "electrode_dropout"],
    fault_magnitude={"sensor_noise": Uniform(0.0, 0.02), "actuator_loss": Uniform(0.2, 0.8)},
    fault_onset_s=Uniform(0.0, 0.2))


def comparable(rows):
    return [(r["run_index"], r["seed"], r["params"], r["fault"], r["status"],
             r["metrics"]["rms_error_rad"] if r["metrics"] else None) for r in rows]


def test_seeds_and_draws_do_not_depend_on_study_size_or_order():
    assert run_seeds(3, 10)[:4] == run_seeds(3, 4)
    seeds = run_seeds(3, 4)
    assert draw(SPEC, "upper_limb", seeds[2]) == draw(SPEC, "upper_limb", seeds[2])
    assert draw(SPEC, "upper_limb", seeds[1]) != draw(SPEC, "upper_limb", seeds[2])


def test_processes_and_dask_give_identical_rows(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    local = run_study(SPEC, "upper_limb", 4, tmp_path / "local", workers=2, seed=5,
                      progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_study(SPEC, "upper_limb", 4, tmp_path / "dask", seed=5,
                           scheduler=cluster.scheduler_address, progress=False)
    a, b = read_rows(local), read_rows(remote)
    assert len(a) == 4 and all(r["status"] == "ok" for r in a)
    assert comparable(a) == comparable(b)


def test_killed_study_resumes_to_exactly_n_rows(tmp_path, warm_loops):
    warm_loops("upper_limb", forms=("compiled",))
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text("parameters:\n  duration_s: !Deterministic {value: 0.6}\n")
    out = tmp_path / "study"
    cmd = [sys.executable, str(ROOT / "analysis/monte_carlo.py"), "--scenario", "upper_limb",
           "--runs", "6", "--out", str(out), "--config", str(spec_file), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = out / "results.sqlite"
    deadline = time.time() + 120
    while time.time() < deadline:
        try:                         # the store may exist a moment before its tables do
            if db.exists() and 1 <= len(read_rows(db)) < 6:
                break
        except sqlite3.Error:
            pass
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = len(read_rows(db))
    assert 1 <= partial < 6
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 2 and "--resume" in rerun.stderr   # refuses to overwrite
    subprocess.run(cmd + ["--resume"], check=True, capture_output=True, timeout=300)
    rows = read_rows(db)
    assert [r["run_index"] for r in rows] == list(range(6))
    assert (out / "summary.json").exists() and (out / "metrics_by_fault.png").exists()


def test_run_that_raises_is_a_failed_row_with_its_message(tmp_path):
    """Each value is valid alone (checked up front); together they make every run's scenario
    invalid, which the run reports as its failure."""
    spec = MonteCarloSpec(parameters={"duration_s": Deterministic(0.2),
                                      "human.tight_s[0]": Deterministic(12.0),
                                      "human.tight_s[1]": Deterministic(5.5)})
    rows = read_rows(run_study(spec, "upper_limb", 2, tmp_path, progress=False))
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("tight_s" in r["error"] and "ValueError" in r["error"] for r in rows)
    summary = summarise(rows)
    assert summary["overall"]["success_rate"] == 0.0
    assert summary["overall"]["failures"][0]["run_index"] == 0


@pytest.mark.parametrize("spec, match", [
    (dict(parameters={"mass_scale[0]": Gaussian(1.0, -0.1)}), "stddev"),
    (dict(parameters={"arm_length": Uniform(0.2, 0.3)}), "arm_length"),
    (dict(parameters={"mass_scale[0]": Uniform(1.2, 0.8)}), "min"),
    (dict(fault_probability=0.5, fault_kinds=["meteor"]), "meteor"),
    (dict(fault_probability=1.5, fault_kinds=["sensor_noise"]), "fault_probability"),
])
def test_bad_specs_fail_before_any_run(tmp_path, spec, match):
    """Refused when the spec is made (scenario-free checks) or when the study starts."""
    with pytest.raises(ValueError, match=match):
        run_study(MonteCarloSpec(**spec), "upper_limb", 3, tmp_path / "s", progress=False)
    assert not (tmp_path / "s" / "results.sqlite").exists()


def test_semg_fault_rejected_for_lower_limb_and_yaml_typos(tmp_path):
    with pytest.raises(ValueError, match="sEMG"):
        validate_spec(MonteCarloSpec(fault_probability=1.0, fault_kinds=["electrode_dropout"]),
                      "lower_limb")
    bad = tmp_path / "bad.yaml"
    bad.write_text("paramters: {}\n")
    with pytest.raises(ValueError, match="paramters"):
        load_spec(bad, "upper_limb")
    for name in ("upper_limb", "lower_limb"):
        load_spec(ROOT / f"analysis/monte_carlo_{name}.yaml", name)


def test_lower_limb_study_runs(tmp_path, warm_loops):
    warm_loops("lower_limb", forms=("compiled",))     # a run's wall budget is a minute
    spec = MonteCarloSpec(parameters={"cycles": Deterministic(1),
                                      "straps.stiffness_Nm_per_rad": Uniform(12.0, 22.0)})
    rows = read_rows(run_study(spec, "lower_limb_impedance", 1, tmp_path, progress=False))
    assert rows[0]["status"] == "ok", rows[0]["error"]
    assert len(rows[0]["metrics"]["max_error_deg"]) == 2


def test_wilson_interval():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_a_study_script_without_a_main_guard_stops_with_the_fix_and_stores_nothing(tmp_path,
                                                                                 warm_loops):
    """Spawned workers run the starting script again; each refuses to start the study a second
    time and leaves a mark, and the parent stops at once with the fix named: no run is stored
    (none ran), no pool is rebuilt."""
    warm_loops("upper_limb")     # what the study's parent warms before its workers start
    script = tmp_path / "study.py"
    script.write_text(
        "from pydrake.common.schema import Deterministic\n"
        "from exo_drake.studies.montecarlo import MonteCarloSpec, run_study\n"
        "spec = MonteCarloSpec(parameters={'duration_s': Deterministic(0.1)})\n"
        "run_study(spec, 'upper_limb', 2, 'out', workers=2, progress=False)\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, env=env)
    guard = 'under `if __name__ == "__main__":`'
    assert "run_study was called while a worker process was starting" in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("exo_drake.studies.montecarlo.StudyStopped: the local workers died "
                           "as they started") and guard in last, last
    assert "2 lost of 2 runs" in last and "a new pool" not in done.stderr
    assert read_rows(tmp_path / "out" / "results.sqlite") == []


def test_a_draw_that_makes_drake_shrink_its_steps_still_runs_compiled(warm_loops):
    """A much faster observer makes Drake's error control shrink its steps: the compiled group
    follows them (no modular fallback, no warning), and the run finishes."""
    warm_loops("upper_limb", forms=("compiled",))     # a run's wall budget is a minute
    from exo_drake.studies.montecarlo import run_one
    row = run_one({"run_index": 0, "seed": 1, "params": {"duration_s": 0.1}, "fault": {},
                   "scenario": "upper_limb",
                   "config_yaml": "observer: {epsilon: 3.0e-4}\nstiffness_source: eq11\n"})
    assert row["status"] == "ok", row["error"]
    assert not any("modular diagram" in w for w in row["metrics"].get("warnings", []))


def _cli(argv, capsys):
    """``exo-drake monte-carlo`` in this process: (exit code, stdout, last stderr line)."""
    from exo_drake.cli.monte_carlo import main
    from exo_drake.cli_support import run_main
    code = run_main(main, [str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, (err.strip().splitlines() or [""])[-1]


STUDY_ENDINGS = [   # (scenario, spec YAML, exit code, last line of stdout or stderr, statuses)
    ("upper_limb", "parameters:\n  duration_s: !Deterministic {value: 0.05}\n", 0,
     "2 runs: 2 ok, 0 failed, 0 lost", ["ok", "ok"]),
    ("upper_limb", "parameters:\n  duration_s: !Deterministic {value: 0.05}\n"
     "  human.tight_s[0]: !Deterministic {value: 12.0}\n"
     "  human.tight_s[1]: !Deterministic {value: 5.5}\n", 2,
     "failed: all 2 runs failed (run 0: ValueError", ["failed", "failed"]),
]


@pytest.mark.parametrize("scenario, spec, code, line, statuses", STUDY_ENDINGS)
def test_how_a_study_ends_exit_code_summary_and_rows(tmp_path, capsys, scenario, spec, code,
                                                     line, statuses):
    """Every run ok: exit 0 with the counts; every run failed: exit 2, the rows and the summary
    kept (a study whose runs all fail is not a success)."""
    (tmp_path / "spec.yaml").write_text(spec)
    got, out, err = _cli(["--scenario", scenario, "--runs", 2, "--out", tmp_path / "s",
                          "--config", tmp_path / "spec.yaml", "--no-progress"], capsys)
    assert got == code and line in (out if code == 0 else err), (out, err)
    assert [r["status"] for r in read_rows(tmp_path / "s" / "results.sqlite")] == statuses
    assert (tmp_path / "s" / "summary.json").exists()


def test_a_setup_error_is_one_line_before_anything_is_written(tmp_path, capsys, monkeypatch):
    """The parent builds and steps the scenario before any worker starts: a missing data file
    (the lower limb's gait table) is one line and exit 2, and no --out folder is made."""
    import exo_drake.human.gait as gait
    missing = tmp_path / "no_such_gait.csv"
    monkeypatch.setattr(gait, "DATA", missing)
    code, _, err = _cli(["--scenario", "lower_limb", "--runs", 2, "--workers", 2, "--out",
                         tmp_path / "s", "--no-progress"], capsys)
    assert code == 2 and err.startswith("error: the lower_limb scenario cannot be set up: "
                                        "FileNotFoundError") and str(missing) in err, err
    assert not (tmp_path / "s").exists()


def test_the_setup_probe_passes_a_draw_that_makes_drake_shrink_its_steps():
    """A scenario that makes Drake shrink its steps is a run, not a setup error."""
    from exo_drake.studies.loops import get_loop
    from exo_drake.studies.montecarlo import _scenario, probe_scenario
    loop = get_loop("upper_limb")
    stiff = _scenario(loop, {}, 1, "observer: {epsilon: 3.0e-4}\nstiffness_source: eq11\n")
    probe_scenario(loop, stiff)
    probe_scenario(loop, _scenario(loop, {}, 1, None))


def _disk_with(monkeypatch, free: int):
    """``shutil.disk_usage`` faked: every filesystem has ``free`` bytes left."""
    import shutil
    monkeypatch.setattr(shutil, "disk_usage",
                        lambda path: shutil._ntuple_diskusage(10 * 2**30, 10 * 2**30 - free, free))


def test_a_study_the_disk_cannot_hold_is_refused_before_it_starts(tmp_path, capsys, monkeypatch):
    """Free space is checked before the probe, the store or any run: one line naming the
    folder, the free bytes and the estimate (runs times ROW_BYTES plus a margin); exit 2 and
    no --out folder."""
    from exo_drake.cli_support import RUN_MARGIN_BYTES
    from exo_drake.studies.montecarlo import ROW_BYTES
    _disk_with(monkeypatch, 1000)
    out = tmp_path / "s"
    code, _, err = _cli(["--scenario", "upper_limb", "--runs", 50, "--out", out,
                         "--no-progress"], capsys)
    assert code == 2 and err == (
        f"error: --out={str(out)!r} has 1000 bytes free, less than the about "
        f"{50 * ROW_BYTES + RUN_MARGIN_BYTES} bytes a study of 50 runs will write (an "
        f"estimate); free some space or choose another folder")
    assert not out.exists()
