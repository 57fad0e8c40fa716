"""Bad inputs end in one clear line that names the field, before any work (issue: fail safe)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.experiments.upper_limb import UpperLimbScenario
from exo_drake.params import load_yaml
from exo_drake.simulation import write_json

ROOT = Path(__file__).resolve().parent.parent

YAML_CASES = [
    (LowerLimbScenario, "cycles: 1\ncycles: 2\n", "duplicate key 'cycles'"),
    (LowerLimbScenario, "human: {strength: 0.5, strength: 0.7}\n", "duplicate key 'strength'"),
    (LowerLimbScenario, "human: {strength: 2.0}\n", "strength"),
    (LowerLimbScenario, "friction_Nms: [1.0]\n", "friction_Nms"),
    (LowerLimbScenario, "straps: {damping_Nms_per_rad: -1.0}\n", "damping_Nms_per_rad"),
    (LowerLimbScenario, "human_model: puppet\n", "human_model"),
    (LowerLimbScenario, "controller: {e_range: [1.0]}\n", "e_range"),
    (LowerLimbScenario, "sensor: {source: camera}\n", "source"),
    (LowerLimbScenario, "no_such_key: 1\n", "no_such_key"),
    (UpperLimbScenario, "human: {tight_s: [4.0]}\n", "tight_s"),
    (UpperLimbScenario, "desired_offset_rad: [0.0, .nan]\n", "desired_offset_rad"),
    (UpperLimbScenario, "mass_scale: [3.0]\n", "mass_scale"),
    (UpperLimbScenario, "cycles: [\n", "not valid YAML"),
]


@pytest.mark.parametrize("cls, text, needle", YAML_CASES)
def test_yaml_errors_name_the_field_in_one_line(cls, text, needle):
    with pytest.raises(ValueError) as err:
        load_yaml(cls, data=text)
    assert needle in str(err.value) and "\n" not in str(err.value).strip()


def test_pair_fields_load_from_yaml():
    s = load_yaml(UpperLimbScenario, data="human: {tight_s: [4.0, 12.0]}\n")
    assert s.human.tight_s == (4.0, 12.0)


def test_json_is_strict_nan_becomes_null_with_a_warning(tmp_path):
    path = write_json(tmp_path / "m.json", {"a": [1.0, float("nan")], "b": {"c": math.inf}})
    data = json.loads(path.read_text())          # strict: would fail on NaN
    assert data["a"] == [1.0, None] and data["b"]["c"] is None
    assert len(data["warnings"]) == 2 and "a[1]" in data["warnings"][0]


@pytest.mark.parametrize("script, extra", [
    ("diagrams/lower_limb.py", ["--cycles", "0"]),
    ("diagrams/upper_limb.py", ["--duration", "-1"]),
])
def test_scripts_refuse_bad_options_with_one_line(tmp_path, script, extra):
    r = subprocess.run([sys.executable, str(ROOT / script), "--out", str(tmp_path / "o"),
                        *extra], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_unwritable_out_is_refused_before_any_simulation(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = subprocess.run([sys.executable, str(ROOT / "diagrams/upper_limb.py"), "--out",
                        str(blocker / "sub"), "--no-html"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "--out" in r.stderr and "simulating" not in r.stdout


def test_duplicate_keys_in_a_config_file_stop_the_script(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("cycles: 1\ncycles: 1\n")
    r = subprocess.run([sys.executable, str(ROOT / "diagrams/lower_limb.py"), "--out",
                        str(tmp_path / "o"), "--config", str(cfg)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "duplicate key 'cycles'" in r.stderr


@pytest.mark.parametrize("window", [[5.0, 4.0], [-1.0, 3.0], [float("nan"), 3.0]])
def test_tight_window_must_be_ordered_and_non_negative(window):
    from exo_drake.human.arm_chain import HumanArmParams
    with pytest.raises(ValueError, match="tight_s"):
        UpperLimbScenario(human=HumanArmParams(tight_s=tuple(window)))
