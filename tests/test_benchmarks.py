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
                "lower_limb_torque_feedback", "lower_limb_rbf_fvi_active_human", "user_loop"):
        assert data[key]["max_compiled_modular_difference_rad"] < 1e-9
        assert data[key]["compiled_realtime_factor"] > 0
    mc = data["monte_carlo_upper_limb"]
    assert mc["processes_2_round_1_runs_per_min"] > 0 and mc["processes_2_round_1_fixed_s"] >= 0
    assert mc["speedup_2_over_1_processes_projected_1000_runs"] > 0
    assert mc["projected_minutes_for_1000_runs_of_20s_on_2_local_processes"] > 0
    assert (tmp_path / "benchmarks.md").read_text().startswith("Machine:")
