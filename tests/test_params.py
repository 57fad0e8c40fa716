import dataclasses

import pytest

from exo_drake.human.arm_chain import HumanArmParams
from exo_drake.params import check_positive_definite, load_yaml
from exo_drake.human.semg import ActivationParams


def test_load_yaml_fills_nested_and_keeps_defaults():
    p = load_yaml(HumanArmParams, data="seed: 7\nactivation:\n  shape_factor: -2.5\n")
    assert p.seed == 7 and p.activation.shape_factor == -2.5
    assert p.muscles == HumanArmParams().muscles
    assert dataclasses.is_dataclass(p) and isinstance(p.activation, ActivationParams)


def test_load_yaml_rejects_unknown_key():
    with pytest.raises(ValueError, match="sed"):
        load_yaml(HumanArmParams, data="sed: 7\n")


def test_load_yaml_rejects_wrong_type():
    with pytest.raises(ValueError):
        load_yaml(HumanArmParams, data="seed: [1, 2]\n")


def test_load_yaml_validates_values():
    with pytest.raises(ValueError, match="shape_factor"):
        load_yaml(HumanArmParams, data="activation: {shape_factor: 0.5}\n")


def test_positive_definite_check():
    check_positive_definite("M", [[1.0, 0.0], [0.0, 2.0]])
    with pytest.raises(ValueError, match="M_r"):
        check_positive_definite("M_r", [[1.0, 0.0], [0.0, -2.0]])
    with pytest.raises(ValueError, match="symmetric"):
        check_positive_definite("M_r", [[1.0, 0.5], [0.0, 2.0]])


def test_dump_yaml_round_trips_every_shipped_scenario():
    """``dump_yaml`` writes every field; ``load_yaml`` reads it back to an equal scenario, the
    shipped variants included (what a run's scenario.yaml relies on)."""
    from exo_drake.experiments.lower_limb import LowerLimbScenario
    from exo_drake.experiments.stiffness_calibration import CalibrationScenario
    from exo_drake.experiments.upper_limb import UpperLimbScenario
    from exo_drake.models import packaged_configs
    from exo_drake.params import dump_yaml

    loaded = 0
    for path in packaged_configs().values():
        for cls in (UpperLimbScenario, LowerLimbScenario, CalibrationScenario):
            try:
                s = load_yaml(cls, filename=path)
            except ValueError:
                continue
            text = dump_yaml(s)
            assert load_yaml(cls, data=text) == s, path.name
            assert text.count("\n") > 20           # every field, not only the file's own
            loaded += 1
    assert loaded >= len(packaged_configs())
