"""A study's parameters as dotted scenario fields, and every bad spec refused before any run."""

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.common.schema import Gaussian

from exo_drake.cli.monte_carlo import main
from exo_drake.cli_support import run_main
from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.experiments.upper_limb import UpperLimbScenario
from exo_drake.studies.montecarlo import load_spec
from exo_drake.studies.study_spec import GAUSSIAN_SIGMAS, get_field, sample, set_field

BAD_SPECS = [  # (loop, spec YAML, what the one-line error must say)
    ("upper_limb", "parameters:\n  controller.gama: !Uniform {min: 0.001, max: 0.002}",
     r"parameters.controller.gama: AdaptiveControllerParams has no field 'gama' \(in "
     r"controller\); its fields: K2, gamma,"),
    ("upper_limb", "parameters:\n  arm_length: !Uniform {min: 0.2, max: 0.3}",
     r"UpperLimbScenario has no field 'arm_length'; its fields: duration_s,"),
    ("upper_limb", "parameters:\n  deadzone.b_left[2]: !Uniform {min: -0.5, max: -0.1}",
     r"deadzone.b_left has 2 entries: index 2 is out of range 0-1"),
    ("upper_limb", "parameters:\n  duration_s[0]: !Uniform {min: 1, max: 2}",
     r"duration_s is a float, not a list"),
    ("upper_limb", "parameters:\n  human_model: !Uniform {min: 0, max: 1}",
     r"human_model='active' is not a number"),
    ("upper_limb", "parameters:\n  controller: !Uniform {min: 0, max: 1}",
     r"controller is a AdaptiveControllerParams, not a number; its fields: K2"),
    ("upper_limb", "parameters:\n  controller.gamma: !Gaussian {mean: 0.002}",
     r"parameters.controller.gamma: !Gaussian \{mean: 0.002\} lacks stddev \(Drake's loader "
     r"would silently take 0\)"),
    ("upper_limb", "parameters:\n  mass_scale[0]: !Uniform {min: 0.8}", r"!Uniform .* lacks max"),
    ("upper_limb", "fault_onset_s: !Uniform {max: 3}", r"fault_onset_s: !Uniform .* lacks min"),
    ("upper_limb", "parameters:\n  mass_scale[0]: !Uniform {min: 0.8, max: .inf}",
     r"parameters.mass_scale\[0\].max=inf must be finite"),
    ("upper_limb",
     "parameters:\n  desired_offset_rad[0]: !Uniform {min: -1.7e308, max: 1.7e308}",
     r"desired_offset_rad\[0\]: Uniform max - min overflows"),
    ("upper_limb", "parameters:\n  mass_scale[0]: !Uniform {min: 1.2, max: 0.8}",
     r"Uniform min=1.2 is above max=0.8"),
    ("upper_limb", "parameters:\n  mass_scale[0]: !Gaussian {mean: 1.0, stddev: -0.1}",
     r"stddev=-0.1 is outside the allowed range"),
    ("upper_limb", "parameters:\n  duration_s: !Deterministic {value: -1}",
     r"parameters.duration_s: !Deterministic \{value: -1\} reaches -1, which UpperLimbScenario "
     r"refuses: duration_s=-1.0 is outside the allowed range \(0.0, inf\]"),
    ("upper_limb", "parameters:\n  mass_scale[0]: !Gaussian {mean: 1.0, stddev: 0.3}",
     r"!Gaussian \{mean: 1, stddev: 0.3\} reaches -0.2, .* mass_scale"),
    ("upper_limb", "parameters:\n  deadzone.b_left[0]: !Uniform {min: -0.5, max: 0.1}",
     r"reaches 0.1, which UpperLimbScenario refuses: b_left="),
    ("lower_limb", "parameters:\n  duration_s: !Uniform {min: 5, max: 8}",
     r"LowerLimbScenario has no field 'duration_s'; its fields: cycles,"),
    ("lower_limb", "fault_probability: 0.5\nfault_kinds: [sensor_noise]\n"
                   "fault_onset_s: !Uniform {min: 0.5, max: 8.0}",
     r"fault_onset_s: !Uniform \{min: 0.5, max: 8\} reaches \[0.5, 8\] s; a fault must start "
     r"inside the run, in \[0, 7\) s"),
    ("lower_limb", "parameters:\n  cycles: !UniformDiscrete {values: [1, 2]}\n"
                   "fault_probability: 0.5\nfault_kinds: [sensor_noise]\n"
                   "fault_onset_s: !Uniform {min: 0.5, max: 6.0}",
     r"inside the run, in \[0, 3.5\) s \(the shortest run"),
    ("lower_limb", "parameters:\n  cycles: !UniformDiscrete {values: [1, 2]}\n"
                   "  cycle_s: !Uniform {min: 2.0, max: 3.5}\n"
                   "fault_probability: 0.5\nfault_kinds: [sensor_noise]\n"
                   "fault_onset_s: !Uniform {min: 0.5, max: 3.0}",
     r"inside the run, in \[0, 2\) s"),
    ("upper_limb", "fault_probability: 0.5\nfault_kinds: [sensor_noise]\n"
                   "fault_onset_s: !Gaussian {mean: 1.0, stddev: 0.5}",
     r"reaches \[-1, 3\] s; a fault must start inside the run"),
    ("upper_limb", "fault_probability: 0.5\nfault_kinds: [actuator_loss]\n"
                   "fault_magnitude: {actuator_loss: !Uniform {min: 0.5, max: 1.5}}",
     r"fault_magnitude.actuator_loss: !Uniform \{min: 0.5, max: 1.5\} reaches 1.5, which "
     r"Fault\(kind='actuator_loss'\) refuses: magnitude=1.5 is outside"),
    ("lower_limb", "fault_probability: 0.5\nfault_kinds: [electrode_dropout]",
     r"fault_kinds: 'electrode_dropout' cannot be injected in the lower_limb loop: it has "
     r"no sEMG channels"),
    ("lower_limb", "controller: impedance",
     r"controller: 'impedance' is not a study key: the lower limb's controller is its loop's"),
]


@pytest.mark.parametrize("loop, text, match", BAD_SPECS)
def test_bad_specs_are_one_line_before_any_run(tmp_path, loop, text, match):
    path = tmp_path / "spec.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ValueError, match=match) as err:
        load_spec(path, loop)
    assert "\n" not in str(err.value)


def test_the_command_refuses_a_bad_spec_with_exit_2_and_writes_nothing(tmp_path, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text("parameters:\n  duration_s: !Deterministic {value: -1}\n")
    out = tmp_path / "study"
    code = run_main(main, ["--scenario", "upper_limb", "--runs", "3", "--out", out,
                           "--config", spec, "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("error: parameters.duration_s: !Deterministic {value: -1}")
    assert not out.exists()


def test_scenario_config_is_what_the_spec_is_checked_against(tmp_path, capsys):
    """A fault at 25 s is outside the default 20 s run but inside a 30 s one."""
    spec = tmp_path / "spec.yaml"
    spec.write_text("fault_probability: 1.0\nfault_kinds: [sensor_noise]\n"
                    "fault_onset_s: !Deterministic {value: 25.0}\n")
    with pytest.raises(ValueError, match=r"in \[0, 20\) s"):
        load_spec(spec, "upper_limb")
    assert load_spec(spec, "upper_limb", "duration_s: 30.0\n").fault_onset_s.value == 25.0
    with pytest.raises(ValueError, match="scenario config: duration_s=-3"):
        load_spec(spec, "upper_limb", "duration_s: -3.0\n")


@pytest.mark.parametrize("scenario, path, value, field, expected", [
    (UpperLimbScenario(), "controller.gamma", 0.004, "controller.gamma", [0.004, 0.004]),
    (UpperLimbScenario(), "controller.gamma[1]", 0.004, "controller.gamma", [0.001, 0.004]),
    (UpperLimbScenario(), "deadzone.operating_range_Nm[0]", -3.0, "deadzone.operating_range_Nm",
     (-3.0, 10.0)),                                                     # a tuple stays one
    (UpperLimbScenario(), "human.synthetic.electrode_noise_mv", 0.02,
     "human.synthetic.electrode_noise_mv", 0.02),
    (LowerLimbScenario(), "cycles", 2.6, "cycles", 3),                  # an int: rounded
    (LowerLimbScenario(), "human.strength", 0.3, "human.strength", 0.3),
])
def test_set_field_along_a_dotted_path(scenario, path, value, field, expected):
    s = set_field(scenario, path, value)
    got = get_field(s, field)
    assert got == expected and type(got) is type(expected)
    assert type(s) is type(scenario) and s.max_wall_s == scenario.max_wall_s


def test_a_gaussian_is_truncated_at_its_checked_support():
    g = RandomGenerator(3)
    draws = np.array([sample(Gaussian(0.0, 1.0), g) for _ in range(100_000)])
    assert np.max(np.abs(draws)) == GAUSSIAN_SIGMAS       # some draws were clipped, none beyond
    assert 0.99 < np.std(draws) < 1.01


def test_the_shipped_specs_vary_dotted_fields():
    from exo_drake.models import STUDIES_DIR
    upper = load_spec(STUDIES_DIR / "monte_carlo_upper_limb.yaml", "upper_limb")
    lower = load_spec(STUDIES_DIR / "monte_carlo_lower_limb.yaml", "lower_limb")
    assert len(upper.parameters) == 14 and "human.mvc_error[3]" in upper.parameters
    assert len(lower.parameters) == 9 and "straps.stiffness_Nm_per_rad" in lower.parameters


# Run 0 of study seed 0, as the shipped specs drew it with the former parameter names
# (commit 5f87289), translated to the dotted fields they set.
FORMER_DRAWS = {
    "upper_limb": ({"deadzone.b_left[1]": -0.35893395417204416, "mass_scale[0]": 1.036703059214662,
                    "human.mvc_error[3]": -0.20026382503672835,
                    "human.synthetic.electrode_noise_mv": 0.03779271448708257},
                   {"kind": "electrode_dropout", "channel": 1, "onset_s": 4.784110599604206,
                    "magnitude": 0.0, "bias": 0.010632657833283918, "seed": 3757552657}),
    "lower_limb": ({"friction_Nms[0]": 0.390713923129694,
                    "straps.stiffness_Nm_per_rad": 20.705203898388696,
                    "human.strength": 0.5458788240183277},
                   {"kind": "sensor_noise", "channel": 0, "onset_s": 1.3545199962241603,
                    "magnitude": 0.004930630002962694, "bias": -0.000317665131597894,
                    "seed": 3757552657}),
}


@pytest.mark.parametrize("loop", sorted(FORMER_DRAWS))
def test_the_shipped_specs_draw_what_they_drew_before_the_dotted_names(loop):
    from exo_drake.models import STUDIES_DIR
    from exo_drake.studies.montecarlo import draw, run_seeds
    values, fault = draw(load_spec(STUDIES_DIR / f"monte_carlo_{loop}.yaml", loop), loop,
                         run_seeds(0, 1)[0])
    want_values, want_fault = FORMER_DRAWS[loop]
    assert {k: values[k] for k in want_values} == want_values and fault == want_fault
