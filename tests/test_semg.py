import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Sine
from scipy import signal
from test_stiffness_transfer import TRUE, assert_compiles_to_the_same_logs

from exo_drake.human.semg import (
    ActivationParams,
    MuscleActivation,
    Rectifier,
    SemgProcessing,
    activation,
    cocontraction_profile,
    design_semg_filters,
    estimate_mvc,
    semg_envelope,
    semg_playback_source,
    sos_to_state_space,
    synthetic_semg,
)
from exo_drake.human.semg_source import ExcitationSemg, sample_row
from exo_drake.human.stiffness_transfer import EndpointStiffnessEstimator

FS = 1024.0


def gain_db(sos, f, fs):
    _, h = signal.sosfreqz(sos, worN=[f], fs=fs)
    return 20 * np.log10(np.abs(h[0]))


@pytest.mark.parametrize("fs", [1000.0, 1024.0, 2048.0])
def test_prefilter_frequency_response(fs):
    sos = design_semg_filters(fs).prefilter_sos
    for f in (30.0, 100.0, 200.0, 300.0):
        assert abs(gain_db(sos, f, fs)) < 1.0, f
    assert gain_db(sos, 50.0, fs) < -30.0
    assert gain_db(sos, 2.0, fs) < -40.0
    assert gain_db(sos, 5.0, fs) < -20.0


def test_band_edge_rule():
    assert design_semg_filters(1024.0).band_hz == (10.0, 500.0)
    assert design_semg_filters(1000.0).band_hz[1] == pytest.approx(490.0)
    assert design_semg_filters(2048.0).band_hz[1] == 500.0
    with pytest.raises(ValueError, match="notch"):
        design_semg_filters(90.0)


def test_state_space_matches_sosfilt():
    sos = design_semg_filters(FS).prefilter_sos
    A, B, C, D = sos_to_state_space(sos)
    u = np.random.default_rng(1).standard_normal(500)
    x = np.zeros(A.shape[0])
    y = []
    for uk in u:
        y.append((C @ x + D[:, 0] * uk)[0])
        x = A @ x + B[:, 0] * uk
    np.testing.assert_allclose(y, signal.sosfilt(sos, u), atol=1e-9)


def make_recording(duration=8.0, seed=3):
    t = np.arange(int(duration * FS)) / FS
    profile = cocontraction_profile(t, tight_s=(3.0, 6.0), relaxed_level=0.1, tight_level=0.6)
    return t, profile, synthetic_semg(profile, FS, seed)


def test_synthetic_semg_is_seeded():
    _, profile, raw = make_recording(1.0, seed=5)
    np.testing.assert_array_equal(raw, synthetic_semg(profile, FS, 5))
    assert not np.allclose(raw, synthetic_semg(profile, FS, 6))


def test_envelope_follows_activation_profile():
    t, profile, raw = make_recording()
    mvc = estimate_mvc(synthetic_semg(np.ones((4096, 4)), FS, 11), FS)
    env = semg_envelope(raw, FS, mvc)
    settled = t > 0.5
    for i in range(4):
        assert np.corrcoef(env[settled, i], profile[settled, i])[0, 1] > 0.97
    tight = (t > 3.5) & (t < 5.5)
    # Normalised by MVC, the envelope recovers the activation level (the modulation is linear).
    np.testing.assert_allclose(env[tight].mean(axis=0), 0.6, rtol=0.1)


def test_online_system_equals_offline_function():
    _, _, raw = make_recording(1.5)
    mvc = np.array([0.8, 0.9, 1.0, 1.1])
    builder = DiagramBuilder()
    src = builder.AddSystem(semg_playback_source(raw, FS))
    proc = builder.AddSystem(SemgProcessing(FS, 4, mvc))
    builder.Connect(src.get_output_port(), proc.get_input_port())
    log = LogVectorOutput(proc.get_output_port(), builder, 1.0 / FS)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(1.0)
    data = log.FindLog(sim.get_context())
    k = np.rint(data.sample_times() * FS).astype(int)
    offline = semg_envelope(raw, FS, mvc)
    # A publish at t_k precedes the discrete update at t_k, so the log holds sample k-1; the value
    # held on (t_k, t_{k+1}) is sample k: the online chain adds no delay to the offline filters.
    np.testing.assert_allclose(data.data().T[1:], offline[k[1:] - 1], atol=1e-10)
    ctx = proc.GetMyContextFromRoot(sim.get_context())
    sim.AdvanceTo(1.0 + 0.5 / FS)
    np.testing.assert_allclose(proc.get_output_port().Eval(ctx), offline[k[-1]], atol=1e-10)


def test_online_system_converts_scalar_type():
    proc = SemgProcessing(FS)
    proc.ToAutoDiffXd()
    proc.ToSymbolic()


@pytest.mark.parametrize("bad, match", [
    (np.full((10, 4), np.nan), "finite"),
    (np.ones(10), "shape"),
    (np.ones((10, 4, 1)), "shape"),
])
def test_envelope_rejects_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        semg_envelope(bad, FS)


def test_envelope_rejects_bad_mvc():
    with pytest.raises(ValueError, match="mvc"):
        semg_envelope(np.ones((100, 4)), FS, mvc=[1.0, 1.0])
    with pytest.raises(ValueError, match="mvc"):
        semg_envelope(np.ones((100, 4)), FS, mvc=[1.0, -1.0, 1.0, 1.0])


def test_activation_eq1_hand_computed():
    # A = -1.5, u = 0.5: (e^-0.75 - 1) / (e^-1.5 - 1) = -0.527633 / -0.776870
    assert activation(0.5, -1.5) == pytest.approx(0.679178, abs=1e-6)
    assert activation(0.0, -1.5) == 0.0
    assert activation(1.0, -1.5) == pytest.approx(1.0)
    # Documented saturation of u to [0, 1].
    assert activation(1.7, -1.5) == pytest.approx(1.0)
    assert activation(-0.2, -1.5) == 0.0


@pytest.mark.parametrize("A", [-3.0, 0.0, 0.5, -3.5, float("nan")])
def test_activation_rejects_shape_factor_outside_range(A):
    with pytest.raises(ValueError, match="shape_factor"):
        ActivationParams(shape_factor=A)


def test_activation_scalar_conversion(scalar_conversion):
    u = np.array([0.1, 0.4, 0.7, 0.9])
    values, grads = scalar_conversion(MuscleActivation(ActivationParams(shape_factor=-2.0)), [u])
    np.testing.assert_allclose(values[0], activation(u, -2.0))
    np.testing.assert_allclose(np.diag(grads[0]), -2.0 * np.exp(-2.0 * u) / (np.exp(-2.0) - 1))


def test_rectifier_is_the_absolute_value_under_every_scalar_type(scalar_conversion):
    y = np.array([-0.3, 0.0, 0.2, -1.5])
    values, grads = scalar_conversion(Rectifier(4), [y])
    np.testing.assert_array_equal(values[0], [0.3, 0.0, 0.2, 1.5])
    np.testing.assert_array_equal(np.diag(grads[0])[[0, 2, 3]], [-1.0, 1.0, -1.0])


def test_rectifier_and_activation_compile_to_the_same_logs():
    """A signal of both signs, rectified, then eq (1), into eq (16)'s estimator (the stateful
    block the stateless ones fuse next to): all fused, the logs unchanged."""
    builder = DiagramBuilder()
    filtered = builder.AddNamedSystem("filtered", Sine([0.6, 0.9, 0.4, 1.2], [5.0, 7.0, 3.0,
                                                       11.0], [0.0, 1.0, 2.0, 3.0], 4))
    rect = builder.AddNamedSystem("rectifier", Rectifier(4))
    builder.Connect(filtered.get_output_port(0), rect.get_input_port())
    act = builder.AddNamedSystem("activation", MuscleActivation())
    builder.Connect(rect.get_output_port(), act.get_input_port())
    est = builder.AddNamedSystem("estimator", EndpointStiffnessEstimator(TRUE))
    builder.Connect(act.get_output_port(), est.get_input_port())
    loggers = {name: LogVectorOutput(port, builder, 1.0 / FS) for name, port in (
        ("rectified", rect.get_output_port()), ("activation", act.get_output_port()),
        ("k_p", est.get_output_port()))}
    assert_compiles_to_the_same_logs(builder.Build(), loggers,
                                     ("rectifier", "activation", "estimator"))


def _raw_update(system, u, t):
    """``system``'s next held sample for the excitations u at the sample time t (s)."""
    ctx = system.CreateDefaultContext()
    system.get_input_port().FixValue(ctx, u)
    ctx.SetTime(t)
    return system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()


def test_excitation_semg_samples_the_tables_from_a_faults_onset_to_past_their_end():
    """raw = clip(u, 0, 1) carrier[k] + additive[k] at k = round(t fs); a saturating electrode
    clips its channel to +-magnitude from the onset's sample on; after the tables' last row
    (duration 0.05 s: 54 rows) that row serves."""
    from exo_drake.faults import Fault
    from exo_drake.human.semg import semg_components
    fault = Fault("electrode_saturation", channel=1, onset_s=20 / FS, magnitude=0.05)
    block = ExcitationSemg(2, FS, 0.05, 3, fault=fault)
    carrier, additive = semg_components(54, 2, FS, 3)
    u = np.array([0.5, 1.4])                                # u_2 saturates to 1
    assert sample_row(np.array([10 / FS]), FS, 54) == 10
    assert sample_row(np.array([1.0]), FS, 54) == 53
    before = _raw_update(block, u, 19 / FS)
    np.testing.assert_array_equal(before, [0.5, 1.0] * carrier[19] + additive[19])
    assert abs(before[1]) > 0.5                             # not clipped before the onset
    for k in (20, 25):                                      # 1.52 and -2.46 mV unclipped
        after = _raw_update(block, u, k / FS)
        assert after[0] == 0.5 * carrier[k, 0] + additive[k, 0]
        assert after[1] == np.clip(carrier[k, 1] + additive[k, 1], -0.05, 0.05)
        assert abs(after[1]) == 0.05
    np.testing.assert_array_equal(_raw_update(block, u, 1.0),
                                  _raw_update(block, u, 53 / FS))
    np.testing.assert_array_equal(block.get_output_port().Eval(block.CreateDefaultContext()),
                                  [0.0, 0.0])               # held sample before the first


def test_excitation_semg_converts_to_autodiff_and_refuses_a_symbolic_sample():
    """AutoDiff: the float samples, d raw / d u = the carrier (u inside (0, 1)); symbolic: the
    system converts, its update raises (a symbolic time has no sample row)."""
    from exo_drake.human.semg import semg_components
    block = ExcitationSemg(2, FS, 0.05, 3)
    carrier, _ = semg_components(54, 2, FS, 3)
    u, t = np.array([0.5, 0.2]), 12 / FS
    ad = _raw_update(block.ToAutoDiffXd(), InitializeAutoDiff(u).reshape(-1), t)
    np.testing.assert_array_equal([v.value() for v in ad], _raw_update(block, u, t))
    np.testing.assert_array_equal(ExtractGradient(ad), np.diag(carrier[12]))
    with pytest.raises(TypeError):
        _raw_update(block.ToSymbolic(), u, t)


def test_excitation_semg_compiles_to_the_same_logs():
    builder = DiagramBuilder()
    excitation = builder.AddNamedSystem("excitation", Sine([0.6, 0.9, 0.4, 1.2], [5.0, 7.0, 3.0,
                                                           11.0], [0.0, 1.0, 2.0, 3.0], 4))
    source = builder.AddNamedSystem("semg_source", ExcitationSemg(4, FS, 0.05, 3))
    builder.Connect(excitation.get_output_port(0), source.get_input_port())
    loggers = {"raw": LogVectorOutput(source.get_output_port(), builder, 1.0 / FS)}
    assert_compiles_to_the_same_logs(builder.Build(), loggers, ("semg_source",), 0.08)
