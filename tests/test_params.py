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


def test_a_duration_the_machine_cannot_hold_is_refused_before_anything_is_allocated():
    import pytest

    from exo_drake.experiments.lower_limb import LowerLimbScenario
    from exo_drake.experiments.upper_limb import UpperLimbScenario
    from exo_drake.params import machine_memory_bytes

    for make, name in [(lambda: UpperLimbScenario(duration_s=1e7), "duration_s=1e\\+07"),
                       (lambda: UpperLimbScenario(duration_s=1e308), "duration_s=1e\\+308"),
                       (lambda: LowerLimbScenario(cycles=10**9), "cycles=1e\\+09")]:
        with pytest.raises(ValueError, match=f"^{name} would need about .* GiB"):
            make()
    with pytest.raises(ValueError, match=r"this machine allows at most [\d.e+]+ s \(50% of"):
        UpperLimbScenario(duration_s=1e7)        # the limit names its unit
    assert machine_memory_bytes() > 2**30
    UpperLimbScenario(duration_s=200.0)          # well inside: no error


def test_null_and_non_utf8_configs_name_the_field_or_the_file(tmp_path):
    import pytest

    from exo_drake.experiments.upper_limb import UpperLimbScenario
    from exo_drake.params import load_yaml

    for text, message in [("controller: null\n", "controller is null"),
                          ("controller: {K2: null}\n", "controller.K2 is null")]:
        with pytest.raises(ValueError, match=message):
            load_yaml(UpperLimbScenario, data=text)
    path = tmp_path / "latin1.yaml"
    path.write_bytes("duration_s: 1.0  # Müller\n".encode("latin-1"))
    with pytest.raises(ValueError, match=f"{path}: not UTF-8 text"):
        load_yaml(UpperLimbScenario, filename=path)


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
