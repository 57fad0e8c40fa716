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
    parameters={"duration_s": Deterministic(0.25), "mass_scale_shoulder": Uniform(0.8, 1.2),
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
    warm_loops("upper_limb", fast=(True,))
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
    spec = MonteCarloSpec(parameters={"duration_s": Deterministic(0.2),
                                      "mass_scale_shoulder": Uniform(-1.0, -0.5)})
    rows = read_rows(run_study(spec, "upper_limb", 2, tmp_path, progress=False))
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("mass" in r["error"] and "ValueError" in r["error"] for r in rows)
    summary = summarise(rows)
    assert summary["overall"]["success_rate"] == 0.0
    assert summary["overall"]["failures"][0]["run_index"] == 0


@pytest.mark.parametrize("spec, match", [
    (dict(parameters={"mass_scale_shoulder": Gaussian(1.0, -0.1)}), "stddev"),
    (dict(parameters={"arm_length": Uniform(0.2, 0.3)}), "arm_length"),
    (dict(parameters={"mass_scale_shoulder": Uniform(1.2, 0.8)}), "min"),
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
    warm_loops("lower_limb", fast=(True,))     # a run's wall budget is a minute
    spec = MonteCarloSpec(parameters={"cycles": Deterministic(1),
                                      "k_imp": Uniform(12.0, 22.0)}, controller="impedance")
    rows = read_rows(run_study(spec, "lower_limb", 1, tmp_path, progress=False))
    assert rows[0]["status"] == "ok", rows[0]["error"]
    assert len(rows[0]["metrics"]["max_error_deg"]) == 2


def test_wilson_interval():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_a_study_script_without_a_main_guard_is_told_why_its_runs_failed(tmp_path, warm_loops):
    """Spawned workers run the starting script again; each refuses to start the study a second
    time and names the fix, and the parent's failed rows carry the same hint."""
    warm_loops("upper_limb")     # what the study's parent warms before its workers start
    script = tmp_path / "study.py"
    script.write_text(
        "from pydrake.common.schema import Deterministic\n"
        "from exo_drake.studies.montecarlo import MonteCarloSpec, read_rows, run_study\n"
        "spec = MonteCarloSpec(parameters={'duration_s': Deterministic(0.1)})\n"
        "rows = read_rows(run_study(spec, 'upper_limb', 2, 'out', workers=2, progress=False))\n"
        "print('ERRORS', [r['error'] for r in rows])\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300, env=env)
    guard = 'under `if __name__ == "__main__":`'
    assert "run_study was called while a worker process was starting" in done.stderr
    assert guard in done.stderr
    errors = done.stdout.split("ERRORS", 1)[1]
    assert errors.count("BrokenProcessPool") == 2 and errors.count(guard) == 2


def test_a_draw_too_stiff_for_the_fast_path_runs_on_the_modular_diagram(warm_loops):
    """The fast path refuses a loop whose fixed steps are too coarse (``FusedSectionVLoop``); the
    study runs that draw on the modular diagram instead and says so in the row."""
    warm_loops("upper_limb")     # a run's wall budget is a minute
    from exo_drake.studies.montecarlo import run_one
    row = run_one({"run_index": 0, "seed": 1, "params": {"duration_s": 0.1}, "fault": {},
                   "scenario": "upper_limb",
                   "config_yaml": "observer: {epsilon: 3.0e-4}\nstiffness_source: eq11\n"})
    assert row["status"] == "ok", row["error"]
    assert any("modular diagram" in w for w in row["metrics"]["warnings"])
