"""Surface EMG: synthetic raw signals, processing to a normalised envelope, and activation, eq (1).

Li et al. 2017, Sections II-A, II-E and V: sEMG of four muscles (BILH, TRIM, PMJC, DELS) sampled at
1024 Hz, band-pass filtered 10-500 Hz and notch filtered at 50 Hz (Butterworth, in software),
full-wave rectified, low-pass filtered and normalised by the maximum voluntary contraction (MVC).

The filters are designed once (``design_semg_filters``) and used both by the offline function
``semg_envelope`` (``scipy.signal.sosfilt``) and by the Drake diagram ``SemgProcessing`` (the same
second-order sections realised as ``LinearSystem``s), so the two agree sample for sample.

Signals are in millivolts; the envelope divided by the MVC envelope is dimensionless. The raw
sEMG made online from a simulated human's excitations is ``exo_drake.human.semg_source``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from scipy import signal

from exo_drake.piecewise import trajectory_source
from exo_drake.block import Block, InputPort, KernelCall, OutputPort, block_system
from exo_drake.kernels import as_array, kernel
from exo_drake.params import check_finite, check_integer, check_positive, check_range, check_size
from exo_drake.scalar import clip

MUSCLES = ("BILH", "TRIM", "PMJC", "DELS")
"""Paper 1's four muscles: biceps long head, triceps medial head, pectoralis major clavicular
part, deltoid scapular part (Section V)."""

NYQUIST_FRACTION = 0.98
"""Rule for the upper band edge at any sampling rate: min(requested, 0.98 x Nyquist). At the
paper's 1024 Hz this keeps 500 Hz; at 1000 Hz it gives 490 Hz."""


@dataclasses.dataclass(frozen=True)
class SemgFilterParams:
    """Parameters of the sEMG processing chain (Section II-E).

    The paper gives the 10-500 Hz band, the 50 Hz notch and Butterworth filters; it does not give
    the orders, the notch width or the envelope cut-off. Chosen here: 4th-order band-pass, a notch
    of quality factor 30 (about 1.7 Hz wide), and a 2nd-order 4 Hz low-pass envelope, a common
    choice for muscle-force estimation (Lloyd and Besier 2003 use 6 Hz; 4 Hz gives a smoother
    stiffness estimate at the price of ~60 ms lag).
    """

    band_hz: tuple[float, float] = (10.0, 500.0)
    bandpass_order: int = 4
    notch_hz: float = 50.0
    notch_quality: float = 30.0
    envelope_cutoff_hz: float = 4.0
    envelope_order: int = 2

    def __post_init__(self):
        check_size("band_hz", self.band_hz, 2)
        check_positive("band_hz", self.band_hz)
        if self.band_hz[0] >= self.band_hz[1]:
            raise ValueError(f"band_hz={self.band_hz!r} must be (low, high) with low < high")
        check_integer("bandpass_order", self.bandpass_order, 1, 10)
        check_range("notch_hz", self.notch_hz, 0.0, low_open=True)
        check_positive("notch_quality", self.notch_quality)
        check_positive("envelope_cutoff_hz", self.envelope_cutoff_hz)
        check_integer("envelope_order", self.envelope_order, 1, 8)


@dataclasses.dataclass(frozen=True)
class SemgFilters:
    """Second-order sections of the two linear stages, for one sampling rate ``fs`` (Hz)."""

    fs: float
    band_hz: tuple[float, float]
    prefilter_sos: np.ndarray
    """Band-pass followed by the notch: raw -> filtered (before rectification)."""
    envelope_sos: np.ndarray
    """Low-pass: rectified -> envelope."""


def design_semg_filters(fs: float, params: SemgFilterParams = SemgFilterParams()) -> SemgFilters:
    """Designs the Butterworth band-pass, the notch and the envelope low-pass for rate ``fs``.

    The upper band edge is min(requested, NYQUIST_FRACTION x fs/2); the rate must leave room for
    the lower edge, the notch and the envelope cut-off below that, else ``ValueError``.
    """
    check_positive("fs", fs)
    nyquist = fs / 2.0
    low, high = params.band_hz
    high = min(high, NYQUIST_FRACTION * nyquist)
    if low >= high:
        raise ValueError(f"fs={fs} Hz is too low for the band's lower edge {low} Hz "
                         f"(upper edge would be {high:.1f} Hz)")
    if params.notch_hz >= NYQUIST_FRACTION * nyquist:
        raise ValueError(f"fs={fs} Hz is too low for a {params.notch_hz} Hz notch "
                         f"(needs fs > {params.notch_hz / NYQUIST_FRACTION * 2:.0f} Hz)")
    if params.envelope_cutoff_hz >= nyquist:
        raise ValueError(f"envelope_cutoff_hz={params.envelope_cutoff_hz} must be below the "
                         f"Nyquist frequency {nyquist} Hz")
    band = signal.butter(params.bandpass_order, [low, high], btype="bandpass", fs=fs,
                         output="sos")
    b, a = signal.iirnotch(params.notch_hz, params.notch_quality, fs=fs)
    notch = signal.tf2sos(b, a)
    envelope = signal.butter(params.envelope_order, params.envelope_cutoff_hz, btype="lowpass",
                             fs=fs, output="sos")
    return SemgFilters(fs=fs, band_hz=(low, high), prefilter_sos=np.vstack([band, notch]),
                       envelope_sos=envelope)


def sos_to_state_space(sos: np.ndarray):
    """Discrete state-space (A, B, C, D) of a cascade of second-order sections.

    Each section is realised on its own (``scipy.signal.tf2ss``) and the sections are connected in
    series, which keeps the realisation as well conditioned as the sections themselves.
    """
    A = np.zeros((0, 0))
    B = np.zeros((0, 1))
    C = np.zeros((1, 0))
    D = np.ones((1, 1))
    for section in np.atleast_2d(sos):
        a2, b2, c2, d2 = signal.tf2ss(section[:3], section[3:])
        n1, n2 = A.shape[0], a2.shape[0]
        A = np.block([[A, np.zeros((n1, n2))], [b2 @ C, a2]])
        B = np.vstack([B, b2 @ D])
        C = np.hstack([d2 @ C, c2])
        D = d2 @ D
    return A, B, C, D


def _check_raw(raw, n_channels=None) -> np.ndarray:
    raw = np.asarray(raw, dtype=float)
    if raw.ndim != 2:
        raise ValueError(f"raw must have shape (n_samples, n_channels), got shape {raw.shape}")
    if n_channels is not None and raw.shape[1] != n_channels:
        raise ValueError(f"raw has {raw.shape[1]} channels, expected {n_channels}")
    check_finite("raw", raw)
    return raw


def _check_mvc(mvc, n_channels: int) -> np.ndarray:
    mvc = np.asarray(mvc, dtype=float).reshape(-1)
    if mvc.size != n_channels:
        raise ValueError(f"mvc={mvc!r} must have one value per channel ({n_channels})")
    check_positive("mvc", mvc)
    return mvc


def semg_envelope(raw, fs: float, mvc=None, params: SemgFilterParams = SemgFilterParams()):
    """Offline sEMG envelope: band-pass + notch, full-wave rectification, low-pass, / MVC.

    Args:
      raw: array (n_samples, n_channels), millivolts, any real recording.
      fs: its sampling rate in Hz (e.g. 1000, 1024, 2048).
      mvc: optional MVC envelope per channel (same units as the envelope); when given the output
        is the dimensionless u_i of eq (1).
    Returns:
      The envelope, same shape as ``raw``. The filters are causal (``sosfilt`` from rest), exactly
      the ones ``SemgProcessing`` runs online. Not clipped: ``MuscleActivation`` saturates u to
      [0, 1].
    """
    raw = _check_raw(raw)
    filters = design_semg_filters(fs, params)
    rectified = np.abs(signal.sosfilt(filters.prefilter_sos, raw, axis=0))
    env = signal.sosfilt(filters.envelope_sos, rectified, axis=0)
    if mvc is not None:
        env = env / _check_mvc(mvc, raw.shape[1])
    return env


def estimate_mvc(raw_mvc_trial, fs: float, params: SemgFilterParams = SemgFilterParams(),
                 settle_s: float = 1.0):
    """MVC envelope per channel from a maximal-contraction trial: mean envelope after ``settle_s``.

    The usual clinical protocol records a few seconds of maximal isometric contraction per muscle;
    the mean of its envelope (after the filters settle) is the normaliser.
    """
    env = semg_envelope(raw_mvc_trial, fs, params=params)
    start = int(round(settle_s * fs))
    if start >= env.shape[0]:
        raise ValueError(f"the MVC trial ({env.shape[0] / fs:.2f} s) must be longer than "
                         f"settle_s={settle_s}")
    return env[start:].mean(axis=0)


# ---------------------------------------------------------------------------------------------
# Synthetic recordings
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SyntheticSemgParams:
    """Synthetic raw sEMG: band-limited Gaussian noise amplitude-modulated by activation.

    raw_i(t) = peak_mv a_i(t) n_i(t) + hum_mv sin(2 pi 50 t + phi_i) + electrode_noise_mv w_i
    with n_i unit-variance Gaussian noise band-limited to ``band_hz`` (the physiological sEMG
    spectrum, about 20-450 Hz) and w_i white. Seeded: the same seed gives the same array.
    """

    peak_mv: float = 1.0
    band_hz: tuple[float, float] = (20.0, 450.0)
    hum_mv: float = 0.05
    hum_hz: float = 50.0
    electrode_noise_mv: float = 0.01

    def __post_init__(self):
        check_positive("peak_mv", self.peak_mv)
        check_size("band_hz", self.band_hz, 2)
        check_positive("band_hz", self.band_hz)
        if self.band_hz[0] >= self.band_hz[1]:
            raise ValueError(f"band_hz={self.band_hz!r} must be (low, high) with low < high")
        check_range("hum_mv", self.hum_mv, 0.0)
        check_positive("hum_hz", self.hum_hz)
        check_range("electrode_noise_mv", self.electrode_noise_mv, 0.0)

    def components(self, n: int, m: int, fs: float, seed: int):
        """``semg_components`` of these parameters: the raw sEMG source ``ExcitationSemg`` reads
        (a recording, ``exo_drake.human.emg_files.EmgRecording``, is the other source)."""
        return semg_components(n, m, fs, seed, self)


def cocontraction_profile(t, tight_s=(5.0, 13.0), relaxed_level=0.08, tight_level=0.5,
                          ramp_s=0.5, n_channels: int = 4):
    """Activation of every muscle over time: relaxed, co-contracted ("tight") during ``tight_s``.

    Section II-E: "the limb of the subject is in tight during 5-13 s, and at the rest of time the
    limb is on the relax situation". Smooth (raised-cosine) ramps of ``ramp_s`` seconds.
    Returns an array (len(t), n_channels).
    """
    t = np.asarray(t, dtype=float)
    check_range("relaxed_level", relaxed_level, 0.0, 1.0)
    check_range("tight_level", tight_level, 0.0, 1.0)
    check_positive("ramp_s", ramp_s)

    def smoothstep(x):
        x = np.clip(x, 0.0, 1.0)
        return 0.5 - 0.5 * np.cos(np.pi * x)

    rise = smoothstep((t - tight_s[0]) / ramp_s)
    fall = smoothstep((t - tight_s[1]) / ramp_s)
    level = relaxed_level + (tight_level - relaxed_level) * (rise - fall)
    return np.repeat(level[:, None], n_channels, axis=1)


def synthetic_semg(activation, fs: float, seed: int,
                   params: SyntheticSemgParams = SyntheticSemgParams()):
    """Raw sEMG (n_samples, n_channels) in mV for an activation array of the same shape."""
    activation = np.asarray(activation, dtype=float)
    if activation.ndim != 2:
        raise ValueError(f"activation must have shape (n_samples, n_channels), got "
                         f"{activation.shape}")
    check_range("activation", activation, 0.0, 1.0)
    carrier, additive = semg_components(*activation.shape, fs, seed, params)
    return activation * carrier + additive


def semg_components(n: int, m: int, fs: float, seed: int,
                    params: SyntheticSemgParams = SyntheticSemgParams()):
    """The two parts of synthetic raw sEMG, (n, m) each: the carrier peak_mv n_i(t) that the
    activation modulates, and the additive hum plus electrode noise (``SyntheticSemgParams``)."""
    rng = np.random.default_rng(seed)
    high = min(params.band_hz[1], 0.9 * fs / 2.0)
    band = signal.butter(4, [params.band_hz[0], high], btype="bandpass", fs=fs, output="sos")
    noise = signal.sosfiltfilt(band, rng.standard_normal((n + 2048, m)), axis=0)[1024:-1024]
    noise /= noise.std(axis=0, keepdims=True)
    t = np.arange(n)[:, None] / fs
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(1, m))
    hum = params.hum_mv * np.sin(2.0 * np.pi * params.hum_hz * t + phase)
    electrode = params.electrode_noise_mv * rng.standard_normal((n, m))
    return params.peak_mv * noise, hum + electrode


def semg_playback_trajectory(raw, fs: float) -> PiecewisePolynomial:
    """A raw sEMG array (recorded or synthetic) as a sample-and-hold trajectory: sample k on
    [k/fs, (k+1)/fs); after the last sample the last value holds (one row per channel)."""
    raw = _check_raw(raw)
    times = np.arange(raw.shape[0] + 1) / fs
    return PiecewisePolynomial.ZeroOrderHold(times, np.vstack([raw, raw[-1:]]).T)


def semg_playback_source(raw, fs: float) -> TrajectorySource:
    """A Drake source that plays back a raw sEMG array (``semg_playback_trajectory``). Output
    port 0 (named "y0" by Drake) has one entry per channel."""
    source = trajectory_source(semg_playback_trajectory(raw, fs))
    source.set_name("semg_playback")
    return source


# ---------------------------------------------------------------------------------------------
# Online processing as a Drake diagram
# ---------------------------------------------------------------------------------------------

def latched_realisation(A, B, C, D):
    """Strictly proper form whose output is the stage's last sampled output y[k].

    With x~ = [x; y], x~[k+1] = [A x + B u; C x + D u], y = [0 I] x~, the value seen between samples
    k and k+1 is exactly y[k] = C x[k] + D u[k], as the offline filter computes it.
    """
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    A2 = np.block([[A, np.zeros((n, p))], [C, np.zeros((p, p))]])
    B2 = np.vstack([B, D])
    C2 = np.hstack([np.zeros((p, n)), np.eye(p)])
    return A2, B2, C2, np.zeros((p, m))


@kernel
def rectify_kernel(filtered):
    """Full-wave rectification |y| (mV), any scalar type."""
    return np.abs(filtered)


@block_system("Rectifier_")
def Rectifier_(n: int = 4) -> Block:
    """Full-wave rectification |y|: input ``filtered`` (n, mV), output ``rectified`` (n, mV).
    Stateless."""
    return Block(inputs=(InputPort("filtered", n),),
                 outputs=(OutputPort("rectified", n, call=KernelCall(rectify_kernel,
                                                                      ("filtered",))),))


Rectifier = Rectifier_[None]


def SemgProcessing(fs: float, n_channels: int = 4, mvc=None,
                   params: SemgFilterParams = SemgFilterParams()):
    """The online sEMG chain as a Diagram of Drake primitives (all C++, scalar-convertible).

    Input port ``raw_semg`` (n_channels, mV); output port ``semg_envelope`` (n_channels): the
    envelope divided by ``mvc`` when given (dimensionless u_i), else in mV.

    Stage 1 (band-pass + notch) is a discrete ``LinearSystem`` in latched form, stage 2 a
    ``Rectifier`` |y| (full-wave rectification), stage 3 the envelope low-pass with the
    MVC normalisation folded into its output matrices. Between samples k and k+1 the output is the
    offline ``semg_envelope`` value at sample k: no extra delay.
    """
    (A1, B1, C1, D1), (A2, B2, C2, D2) = semg_processing_matrices(fs, n_channels, mvc, params)
    period = 1.0 / fs
    builder = DiagramBuilder()
    pre = builder.AddNamedSystem("bandpass_notch", LinearSystem(A1, B1, C1, D1, period))
    rect = builder.AddNamedSystem("rectifier", Rectifier(n_channels))
    env = builder.AddNamedSystem("envelope_lowpass", LinearSystem(A2, B2, C2, D2, period))
    builder.Connect(pre.get_output_port(), rect.get_input_port())
    builder.Connect(rect.get_output_port(), env.get_input_port())
    builder.ExportInput(pre.get_input_port(), "raw_semg")
    builder.ExportOutput(env.get_output_port(), "semg_envelope")
    diagram = builder.Build()
    diagram.set_name("semg_processing")
    return diagram


def semg_processing_matrices(fs: float, n_channels: int = 4, mvc=None,
                             params: SemgFilterParams = SemgFilterParams()):
    """``SemgProcessing``'s two discrete stages as ((A, B, C, D) of the latched band-pass +
    notch, (A, B, C, D) of the envelope low-pass with the 1 / mvc normalisation in its output
    matrices), every channel's filter on the block diagonal."""
    filters = design_semg_filters(fs, params)
    mvc = np.ones(n_channels) if mvc is None else _check_mvc(mvc, n_channels)
    eye = np.eye(n_channels)

    def per_channel(A, B, C, D, out_scale=None):
        scale = eye if out_scale is None else np.diag(out_scale)
        return (np.kron(eye, A), np.kron(eye, B), scale @ np.kron(eye, C), scale @ np.kron(eye, D))

    return (per_channel(*latched_realisation(*sos_to_state_space(filters.prefilter_sos))),
            per_channel(*sos_to_state_space(filters.envelope_sos), out_scale=1.0 / mvc))




# ---------------------------------------------------------------------------------------------
# Activation dynamics, eq (1)
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ActivationParams:
    """Eq (1): a = (exp(A u) - 1) / (exp(A) - 1), -3 < A < 0 (nonlinear shape factor).

    The paper does not give A; -1.5 (mid-range) is the default. The OCR prints e^{Au-1}; the
    denominator e^A - 1 and a(0)=0, a(1)=1 fix the reading (e^{Au} - 1), as in Shin et al. 2009.
    """

    shape_factor: float = -1.5
    n_channels: int = 4

    def __post_init__(self):
        check_range("shape_factor", self.shape_factor, -3.0, 0.0, low_open=True, high_open=True)
        check_integer("n_channels", self.n_channels, 1)


def activation(u, shape_factor: float):
    """Eq (1) for any scalar type; u is saturated to [0, 1] first (documented saturation)."""
    out = activation_kernel(as_array(u), float(shape_factor))
    return out if np.ndim(u) else out[0]


@kernel
def activation_kernel(u, shape_factor):
    """Eq (1) on an array of any shape."""
    u = clip(u, 0.0, 1.0)
    return (np.exp(shape_factor * u) - 1.0) / (np.exp(shape_factor) - 1.0)


@block_system("MuscleActivation_")
def MuscleActivation_(params: ActivationParams = ActivationParams()) -> Block:
    """Activation dynamics, Li et al. 2017 eq (1); see ``ActivationParams``.

    Input ``semg_envelope`` (n, dimensionless u, saturated to [0, 1]); output ``activation``
    (n, in [0, 1]). Stateless.
    """
    n = params.n_channels
    return Block(inputs=(InputPort("semg_envelope", n),),
                 outputs=(OutputPort("activation", n, call=KernelCall(
                     activation_kernel, ("semg_envelope",), (float(params.shape_factor),))),))


MuscleActivation = MuscleActivation_[None]
