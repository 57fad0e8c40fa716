"""The sEMG an upper-limb loop reads: the synthetic recording or the user's own (issue 25, item 6).

``UpperLimbScenario.emg`` (``EmgFileParams``) names a recording; ``with_recording`` sets it from
a file, and ``build_upper_limb(..., recording=...)`` takes one in memory. ``session_semg`` is
what every form of the loop (modular, fused, the whole loop in one system) builds from, so they
play the same samples:

- the eq (19) loop's open-loop sEMG (``open_loop_semg``) is the recording's raw array in place
  of ``synthetic_recording``'s (faults are applied to it the same way, ``apply_semg_fault``);
- with the active human, the recording is the raw source of ``ExcitationSemg`` (and of the fused
  loops' ``ExcitationSemgSamples``): carrier 0, additive the recorded samples
  (``EmgRecording.components``), so the robot's electrodes read the recording while the
  simulated human's excitations drive only its own muscles.

The MVC normaliser of eq (1) comes with the recording (``recording_mvc``): the scenario's
``emg.mvc_mV`` or ``emg.mvc_file``, else the recording's peak envelope.
"""

from __future__ import annotations

import dataclasses

from exo_drake.human.arm_chain import synthetic_mvc, synthetic_recording
from exo_drake.human.emg_files import (
    RATE_ROUNDING,
    EmgFileParams,
    EmgRecording,
    load_emg,
    recording_mvc,
)


def with_recording(s, emg_file, channels: dict | None = None, mvc_mV=(), mvc_file: str = "",
                   units: str = ""):
    """The scenario ``s`` (``UpperLimbScenario``) playing the raw sEMG of ``emg_file`` (CSV or
    C3D, ``read_emg``) at its own rate (``human.fs`` is set to it); ``channels``: muscle ->
    column (``parse_channel_map`` of the CLI's ``--emg-channels``); ``mvc_mV``, ``mvc_file``,
    ``units``: ``EmgFileParams``. Reads the file now, so a bad file or a recording shorter than
    ``s.duration_s`` fails here, in one line naming it."""
    emg = EmgFileParams(file=str(emg_file), channels=dict(channels or {}),
                        mvc_mV=[float(v) for v in mvc_mV], mvc_file=str(mvc_file or ""),
                        units=units)
    recording, _ = load_emg(emg, s.human.muscles.names, s.human.filters)
    out = dataclasses.replace(s, emg=emg, human=dataclasses.replace(s.human, fs=recording.fs))
    session_semg(out)
    return out


def session_semg(s, recording: EmgRecording | None = None) -> tuple:
    """(the raw sEMG source, eq (1)'s MVC normaliser (mV, one per muscle)) of the loop of
    ``s``: ``recording`` (in memory, its MVC ``recording_mvc`` of ``s.emg.mvc_mV``), else
    ``s.emg``'s file (``load_emg``), with the muscles' channels in order, checked to be at
    ``human.fs`` and to cover ``duration_s``; without either, ``human.synthetic`` and
    ``synthetic_mvc``. A source's ``components(n, m, fs, seed)`` feeds ``ExcitationSemg``."""
    muscles = s.human.muscles.names
    if recording is None:
        loaded = load_emg(s.emg, muscles, s.human.filters)
        if loaded is None:
            return s.human.synthetic, synthetic_mvc(s.human)
        recording, mvc = loaded
    else:
        if s.emg.file:
            raise ValueError(f"recording={recording.source!r} given and emg.file="
                             f"{s.emg.file!r} set: give one recording")
        recording = recording.select(muscles)
        mvc = recording_mvc(recording, s.human.filters, s.emg.mvc_mV)
    if abs(recording.fs - s.human.fs) > RATE_ROUNDING * s.human.fs:
        raise ValueError(f"{recording.source}: recorded at {recording.fs:g} Hz but human.fs="
                         f"{s.human.fs:g} Hz (with_recording sets it to the file's rate)")
    if recording.duration_s < s.duration_s:
        raise ValueError(f"{recording.source}: the recording lasts {recording.duration_s:.3f} "
                         f"s, shorter than duration_s={s.duration_s:g} s")
    return recording, mvc


def open_loop_semg(s, recording: EmgRecording | None = None) -> tuple:
    """Eq (19)'s open-loop sEMG: (raw (n_samples, n_muscles) mV, MVC normaliser): the
    recording of ``session_semg``, or ``synthetic_recording`` of the scenario."""
    if recording is None and not s.emg.file:
        raw, _, mvc = synthetic_recording(s.human, s.duration_s)
        return raw, mvc
    source, mvc = session_semg(s, recording)
    return source.raw, mvc
