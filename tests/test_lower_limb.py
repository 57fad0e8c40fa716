import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_drake.experiments.lower_limb import (
    LowerLimbScenario,
    build_lower_limb,
    initial_context,
    metrics,
)
from exo_drake.simulation import simulate
from exo_drake.control.variable_impedance import CONTROLLERS

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_every_controller_stays_bounded_over_one_cycle(kind):
    s = LowerLimbScenario(cycles=1)
    built = build_lower_limb(s, kind)
    result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
    m = metrics(built, result)
    assert m["status"] == "ok"
    assert np.all(np.asarray(m["max_error_deg"]) < 10.0)
    assert m["safety_stops"] == 0
    assert np.all(np.asarray(m["max_abs_exo_torque_Nm"]) < 200.0)


def test_estop_input_stops_both_joints():
    s = LowerLimbScenario(cycles=1)
    built = build_lower_limb(s, "impedance")
    ctx = initial_context(built, s)
    estop = built.systems["estop"]
    estop.get_mutable_source_value(estop.GetMyContextFromRoot(ctx)).SetFromVector([1.0])
    result = simulate(built.diagram, 0.5, context=ctx)
    events = built.systems["safety"].events(result.context)
    assert [(e["joint"], e["cause"]) for e in events] == [(0, "emergency stop"),
                                                          (1, "emergency stop")]
    assert all(e["time_s"] <= 1e-3 for e in events)


def test_script_writes_the_comparison(tmp_path):
    out = tmp_path / "ll"
    subprocess.run([sys.executable, str(ROOT / "diagrams/lower_limb.py"), "--out", str(out),
                    "--cycles", "1", "--no-html"], check=True, capture_output=True, timeout=300)
    data = json.loads((out / "metrics.json").read_text())
    for kind in CONTROLLERS:
        for key in ("max_error_deg", "rms_error_deg", "mean_abs_interaction_torque_Nm"):
            assert len(data[kind][key]) == 2
        assert data[kind]["safety_stops"] == 0 and data[kind]["realtime_factor"] > 0
    table = (out / "comparison.md").read_text()
    assert "7.8" in table and "RBF-FVI" in table
    for name in ("tracking_hip.png", "tracking_knee.png", "errors.png", "torques.png",
                 "diagram.svg"):
        assert (out / name).stat().st_size > 0
    bad = subprocess.run([sys.executable, str(ROOT / "diagrams/lower_limb.py"), "--out",
                          str(out), "--cycles", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--cycles" in bad.stderr
