"""Smoke test: the benchmark command runs and checks agreement (no speed is asserted)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_benchmark_quick_run(tmp_path, warm_loops):
    for scenario in ("upper_limb", "lower_limb"):   # every loop, compiled and modular
        warm_loops(scenario)
    subprocess.run([sys.executable, str(ROOT / "benchmarks/run.py"), "--out", str(tmp_path),
                    "--quick", "--mc-runs", "2"], check=True, capture_output=True, timeout=600)
    data = json.loads((tmp_path / "benchmarks.json").read_text())
    for key in ("upper_limb_section_v_eq19", "lower_limb_torque_feedback", "lower_limb_rbf_fvi"):
        assert data[key]["max_trajectory_difference_naive_rad"] < 1e-6
        assert data[key]["ratio_diagram_over_naive_numpy"] > 0
    for key in ("upper_limb_section_v_eq19", "upper_limb_section_v_active_human",
                "lower_limb_torque_feedback", "lower_limb_fvi", "lower_limb_rbf_fvi_active_human"):
        assert data[key]["max_trajectory_difference_competent_rad"] < 1e-6
        assert data[key]["competent_numpy_realtime_factor"] > 0
    for key in ("upper_limb_section_v_eq19", "upper_limb_section_v_active_human",
                "lower_limb_torque_feedback", "lower_limb_rbf_fvi_active_human", "user_loop",
                "user_loop_urdf_plant"):
        assert data[key]["max_compiled_modular_difference_rad"] < 1e-9
        assert data[key]["compiled_realtime_factor"] > 0
    mc = data["monte_carlo_upper_limb"]
    assert mc["processes_2_round_1_runs_per_min"] > 0 and mc["processes_2_round_1_fixed_s"] >= 0
    assert mc["speedup_2_over_1_processes_projected_1000_runs"] > 0
    assert mc["projected_minutes_for_1000_runs_of_20s_on_2_local_processes"] > 0
    assert (tmp_path / "benchmarks.md").read_text().startswith("Machine:")


def _bench_run():
    """benchmarks/run.py as a module (its folder on sys.path, as when it runs)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("exo_drake_bench_run", ROOT / "benchmarks/run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_a_users_loop_writes_its_row(tmp_path, capsys):
    """--loop path/file.py:LOOP: the user loop's row, modular and compiled, their ratio taken
    in the same run and their logs equal (no speed is asserted); a 2-run study's marginal cost."""
    ref = f"{ROOT / 'examples' / 'user_loop.py'}:LOOP"
    run = _bench_run()
    assert run.main(["--out", str(tmp_path), "--loop", ref, "--duration", "0.05", "--rounds",
                     "2", "--mc-runs", "2"]) == 0
    data = json.loads((tmp_path / "benchmarks.json").read_text())
    row = data["loops"][ref]
    assert row["loop"] == "user_loop" and row["simulated_s"] == 0.05 and row["rounds"] == 2
    assert row["compared_logger"] == "q" and row["compared_samples"] == row["modular_samples"]
    assert row["compared_samples"] == 6 and row["compiled_fell_back"] == ""
    assert row["max_compiled_modular_difference"] < 1e-9
    assert len(row["modular_realtime_factors"]) == len(row["compiled_realtime_factors"]) == 2
    assert row["compiled_over_modular"] > 0 and row["modular_realtime_factor"] > 0
    assert row["monte_carlo_runs"] == 2 and row["monte_carlo_failed"] == 0
    assert row["monte_carlo_marginal_s_per_run"] > 0
    md = (tmp_path / "benchmarks.md").read_text()
    assert md.startswith("Machine:") and "| user_loop | 0.05 s |" in md
    assert "compiled" in capsys.readouterr().out


def test_bench_loop_errors_are_one_line(tmp_path):
    import pytest
    run = _bench_run()
    with pytest.raises(ValueError, match="'no_such_loop' is not registered"):
        run.main(["--out", str(tmp_path), "--loop", "no_such_loop", "--mc-runs", "0"])
    ref = f"{ROOT / 'examples' / 'user_loop.py'}:LOOP"
    with pytest.raises(ValueError, match="lower_limb_impedance loop's scenario "
                                         "LowerLimbScenario has no duration_s field"):
        run.main(["--out", str(tmp_path), "--loop", ref, "--loop", "lower_limb_impedance",
                  "--duration", "0.1"])
    with pytest.raises(ValueError, match="--duration applies to --loop only"):
        run.main(["--out", str(tmp_path), "--duration", "1"])
    assert not (tmp_path / "benchmarks.json").exists()
