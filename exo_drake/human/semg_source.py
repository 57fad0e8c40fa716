"""Raw sEMG made online from the simulated human's own muscle excitations (closed loop).

Li et al. 2017 record the sEMG of the subject's muscles; with a simulated human the electrodes
read its excitations u (dimensionless), sampled at fs (Hz) and held:

    raw_i(t_k) = clip(clip(u_i(t_k), 0, 1) carrier_i[k] + additive_i[k], -limit_i[k], limit_i[k])

with carrier and additive the two parts of a raw source (``SyntheticSemgParams.components``:
band-limited noise and hum plus electrode noise; or a recording, ``emg_files.EmgRecording``:
carrier 0, additive the recorded samples), all in mV, and limit the clip level of a saturating
electrode (mV; inf otherwise). ``ExcitationSemgSamples`` precomputes the three as tables with
one row per sample k = round(t fs) (the last row serving every later sample);
``ExcitationSemg`` is the block that reads them at each sample.
"""

from __future__ import annotations

import numpy as np

from exo_drake.block import (
    STATE,
    TIME,
    Block,
    DiscreteState,
    InputPort,
    KernelCall,
    OutputPort,
    block_system,
)
from exo_drake.faults import SEMG_FAULTS, apply_semg_fault
from exo_drake.human.semg import SyntheticSemgParams
from exo_drake.kernels import kernel
from exo_drake.scalar import clip, result_array


class ExcitationSemgSamples:
    """``ExcitationSemg``'s tables of raw(t_k) = u_k carrier_k + additive_k, clipped to
    +-limit_k (mV), one row per sample (module docstring).

    ``fault`` (an electrode fault of ``exo_drake.faults``) acts as it does on a recording
    (``apply_semg_fault``): dropout leaves only electrode noise from its onset, saturation clips
    the channel's raw value to +-magnitude (mV) from its onset.
    """

    def __init__(self, n: int, fs: float, duration_s: float, seed: int,
                 params: SyntheticSemgParams = SyntheticSemgParams(), fault=None):
        samples = int(np.ceil(duration_s * fs)) + 2
        self._carrier, self._additive = params.components(samples, n, fs, seed)
        clip_mv, clip_from = np.full(n, np.inf), 0.0
        if fault is not None and fault.kind in SEMG_FAULTS:
            if fault.channel >= n:
                raise ValueError(f"fault channel={fault.channel} but there are {n} channels")
            if fault.kind == "electrode_dropout":   # as offline: electrode noise only
                self._carrier[min(int(round(fault.onset_s * fs)), samples):, fault.channel] = 0.0
                self._additive = apply_semg_fault(self._additive, fs, fault)
            else:                                   # clipping depends on u: applied per sample
                clip_from, clip_mv[fault.channel] = fault.onset_s, fault.magnitude
        self._limit = np.where((np.arange(samples) / fs >= clip_from)[:, None], clip_mv, np.inf)
        self.fs = fs

    def tables(self) -> tuple:
        """(carrier, additive, limit), one row per sample k (at t = k / fs; the last row serves
        every later sample)."""
        return self._carrier, self._additive, self._limit


@kernel
def raw_semg_kernel(u, carrier, additive, limit):
    """One raw sample (mV): the excitations u saturated to [0, 1] times the carrier, plus the
    additive hum and noise, clipped to +-limit (a saturating electrode; inf otherwise); one
    channel at a time."""
    out = result_array(u.shape[0], u, carrier)
    for i in range(u.shape[0]):
        out[i] = clip(clip(u[i], 0.0, 1.0) * carrier[i] + additive[i], -limit[i], limit[i])
    return out


@kernel
def sample_row(time, fs, rows):
    """The table row of the sample at ``time`` (one entry, s): k = floor(t fs + 1/2), which is
    round(t fs) at the sample times k / fs, and the last row (rows - 1) for every later sample.
    For float and AutoDiffXd times (NumPy's floor of an AutoDiffXd is a float); a symbolic time
    has no row (``int`` of an Expression raises TypeError)."""
    return min(int(np.floor(time[0] * fs + 0.5)), rows - 1)


@kernel
def excitation_semg_update(u, time, carrier, additive, limit, fs):
    """``ExcitationSemg``'s next held sample (mV): ``raw_semg_kernel`` of the excitations u on
    the tables' row of the sample ``time`` (``sample_row``; the tables of
    ``ExcitationSemgSamples.tables``, 2-D, one row per sample at ``fs`` Hz)."""
    k = sample_row(time, fs, carrier.shape[0])
    return raw_semg_kernel(u, carrier[k], additive[k], limit[k])


@block_system("ExcitationSemg_")
def ExcitationSemg_(n: int, fs: float, duration_s: float, seed: int,
                    params: SyntheticSemgParams = SyntheticSemgParams(), fault=None) -> Block:
    """Raw sEMG made online from the human's own muscle excitations (module docstring).

    Input ``excitation`` (n, dimensionless, saturated to [0, 1]); output ``raw_semg`` (n, mV),
    the discrete state: sampled every 1 / ``fs`` s from t = 0 (``excitation_semg_update``, which
    reads the time to find the sample's row) and held, 0 before the first sample. The tables
    cover ``duration_s`` (and two samples more; later samples repeat the last row) and come from
    ``ExcitationSemgSamples(n, fs, duration_s, seed, params, fault)``: ``params`` is the raw
    source, ``SyntheticSemgParams`` (seeded by ``seed``) or a recording
    (``emg_files.EmgRecording``) that the electrodes then read instead of the excitations;
    ``fault`` an electrode fault. Scalar conversion: AutoDiffXd runs the same samples (the
    gradient in u is the carrier where u is in (0, 1) and the electrode does not clip); a
    symbolic update raises TypeError (a symbolic time has no sample row, ``sample_row``).
    """
    samples = ExcitationSemgSamples(n, fs, duration_s, seed, params, fault)
    update = KernelCall(excitation_semg_update, ("excitation", TIME),
                        (*samples.tables(), float(fs)))
    return Block(inputs=(InputPort("excitation", n),),
                 state=DiscreteState(np.zeros(n), 1.0 / fs, update),
                 outputs=(OutputPort("raw_semg", n, slice_of=(STATE, 0, n)),))


ExcitationSemg = ExcitationSemg_[None]
