"""A user's own sEMG recording in: CSV and C3D files read into millivolts at a checked rate.

``read_emg(path, channels=None, fs=None)`` returns an ``EmgRecording``: ``raw`` (n_samples,
n_channels) in mV, ``fs`` in Hz, the channel names and the source file, ready for
``semg_envelope`` (offline) or the loops (``add_human_arm(..., raw=rec.raw)``,
``exo_drake.experiments.upper_limb.with_recording``).

CSV: the first row names the columns. A time column (``time``, ``time_s``, ``t`` in seconds or
``time_ms`` in milliseconds, any case) gives the rate, checked uniform; without one, ``fs=`` must
be given (with one, ``fs=`` must agree with it). Separators: comma, semicolon or tab.
C3D: the ANALOG channels through ``ezc3d`` (an optional extra, ``pip install exo-drake[c3d]``),
the rate from ANALOG:RATE, the units from ANALOG:UNITS.

Units, per column, in this order: a suffix of the column name (``BILH_mV``, ``BILH_uV`` or
``BILH_µV``, ``BILH_V``; the channel is then called ``BILH``), a unit row right under the CSV
header (``s, mV, mV, ...``) or C3D's ANALOG:UNITS, else the ``units=`` argument; a column with
none of these, or another unit, is refused.

Channel selection maps the model's muscles to the file's columns: ``channels={"BILH": "biceps",
"TRIM": "triceps"}`` (the CLI's ``--emg-channels BILH=biceps,TRIM=triceps``,
``parse_channel_map``) gives ``raw``'s columns in the mapping's order, named by the muscles; a
list of column names selects those columns; None takes every column but the time.

Every bad file is one ``ValueError`` line naming the file and the column: a missing channel (the
columns there listed), a time column that does not increase or is not uniform, a rate below twice
the filters' upper band edge (``SemgFilterParams.band_hz[1]``), a NaN or infinite sample (its
row), a recording shorter than the filters' settling (``min_duration_s``), an empty file, an
unknown unit.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from exo_drake.human.semg import SemgFilterParams, estimate_mvc, semg_envelope

TIME_COLUMNS = {"time": 1.0, "time_s": 1.0, "t": 1.0, "time_ms": 1e-3}
"""Time column names (lower case) and their scale to seconds."""

UNITS_TO_MV = {"mv": 1.0, "uv": 1e-3, "µv": 1e-3, "v": 1e3}
"""sEMG units (lower case) and their scale to millivolts."""

RATE_ROUNDING = 1e-4
"""A rate from time stamps within this relative distance of a whole number of Hz is taken as
that number (time stamps printed to a few digits: 1023.9998 Hz is 1024 Hz)."""

UNIFORM_TOLERANCE = 0.05
"""A time step may differ from the mean step by this fraction of it (printing round-off);
more is a non-uniform (dropped or repeated samples) recording."""

MVC_SETTLE_S = 1.0
"""The start of an MVC trial its mean envelope skips (``estimate_mvc``'s default)."""

SETTLING_PERIODS = 3.0
"""The shortest usable recording lasts this many periods of the envelope cut-off
(``min_duration_s``): before that the envelope low-pass has not settled."""


@dataclasses.dataclass(frozen=True, eq=False)
class EmgRecording:
    """A raw sEMG recording: ``raw`` (n_samples, n_channels) mV, ``fs`` Hz, ``channels`` the
    names of raw's columns (the model's muscles when read through a mapping), ``source`` the
    file (or a description of where the array came from), ``columns`` the file's columns read,
    in raw's order."""

    raw: np.ndarray
    fs: float
    channels: tuple[str, ...]
    source: str
    columns: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        """The time the recording covers: n_samples / fs (sample k held on [k/fs, (k+1)/fs))."""
        return self.raw.shape[0] / self.fs

    def select(self, names: Sequence[str]) -> EmgRecording:
        """The channels ``names`` (the model's muscles), in that order."""
        missing = [n for n in names if n not in self.channels]
        if missing:
            raise ValueError(f"{self.source}: no channel for muscle {missing[0]} (channels "
                             f"{', '.join(self.channels)}); map the muscles to the file's "
                             f"columns with channels= (--emg-channels BILH=biceps,...)")
        index = [self.channels.index(n) for n in names]
        return dataclasses.replace(self, raw=self.raw[:, index], channels=tuple(names),
                                   columns=tuple(self.columns[i] for i in index)
                                   if self.columns else ())

    def components(self, n: int, m: int, fs: float, seed: int):
        """The recording as ``ExcitationSemg``'s source (``SyntheticSemgParams.components``):
        carrier 0 (the excitations do not reach the raw signal) and the additive part the
        recorded samples, n rows (k / fs; past the end the last sample holds, as in
        ``semg_playback_trajectory``). ``seed`` is unused: the recording is the data."""
        if m != self.raw.shape[1] or abs(fs - self.fs) > RATE_ROUNDING * fs:
            raise ValueError(f"{self.source}: {self.raw.shape[1]} channels at {self.fs:g} Hz; "
                             f"the loop reads {m} at {fs:g} Hz")
        return np.zeros((n, m)), self.raw[np.minimum(np.arange(n), self.raw.shape[0] - 1)]


def min_duration_s(filters: SemgFilterParams = SemgFilterParams()) -> float:
    """The shortest recording ``read_emg`` accepts: ``SETTLING_PERIODS`` / envelope cut-off (s)."""
    return SETTLING_PERIODS / filters.envelope_cutoff_hz


def parse_channel_map(text: str, name: str = "--emg-channels") -> dict[str, str]:
    """``"BILH=biceps,TRIM=triceps"`` -> ``{"BILH": "biceps", "TRIM": "triceps"}`` (muscle ->
    file column, in the text's order); ``name`` is the option named in errors."""
    out: dict[str, str] = {}
    for entry in str(text).split(","):
        muscle, sep, column = (part.strip() for part in entry.partition("="))
        if not sep or not muscle or not column:
            raise ValueError(f"{name}={text!r}: entry {entry.strip()!r} must be MUSCLE=COLUMN "
                             f"(for example BILH=biceps,TRIM=triceps)")
        if muscle in out:
            raise ValueError(f"{name}={text!r}: muscle {muscle!r} is mapped twice")
        out[muscle] = column
    return out


def read_emg(path, channels=None, fs: float | None = None, units: str | None = None,
             filters: SemgFilterParams = SemgFilterParams()) -> EmgRecording:
    """Reads a CSV or C3D sEMG file (module docstring) into an ``EmgRecording`` in mV.

    Args:
      path: the file; ``.c3d`` is read as C3D, anything else as CSV.
      channels: None (every column but the time), a list of columns, or a mapping
        muscle -> column (``parse_channel_map``); a column is found by its full name or by its
        name without the unit suffix.
      fs: sampling rate (Hz) when the CSV has no time column; else it must agree with it.
      units: the unit (mV, uV, V) of columns that carry none.
      filters: the processing the recording is for; its band and envelope cut-off set the
        lowest rate and the shortest duration accepted.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such EMG file")
    if path.suffix.lower() == ".c3d":
        names, data, file_units, file_fs = _read_c3d(path)
        time = None
    else:
        names, data, file_units, time = _read_csv(path)
        file_fs = None
    if units is not None and units.lower() not in UNITS_TO_MV:
        raise ValueError(f"units={units!r} is not one of mV, uV, V")
    bases = [_split_unit(n)[0] for n in names]
    selected = _select(path, names, bases, channels, exclude=time)
    rate = _rate(path, names, data, time, fs if file_fs is None else file_fs, fs)
    if rate < 2.0 * filters.band_hz[1]:
        raise ValueError(f"{path}: sampling rate {rate:g} Hz is below twice the filters' upper "
                         f"band edge (2 x {filters.band_hz[1]:g} Hz); sEMG needs at least "
                         f"{2.0 * filters.band_hz[1]:g} Hz")
    columns = []
    for _label, index in selected:
        scale = _to_mv(path, names[index], file_units[index], units)
        column = data[:, index] * scale
        bad = np.flatnonzero(~np.isfinite(column))
        if bad.size:
            raise ValueError(f"{path}: column {names[index]!r} is {column[bad[0]]} at data row "
                             f"{bad[0] + 1} (sEMG samples must be finite)")
        columns.append(column)
    raw = np.column_stack(columns)
    if raw.shape[0] / rate < min_duration_s(filters):
        raise ValueError(f"{path}: the recording lasts {raw.shape[0] / rate:.3g} s, shorter "
                         f"than the {min_duration_s(filters):.3g} s the filters need to settle "
                         f"({SETTLING_PERIODS:g} periods of the "
                         f"{filters.envelope_cutoff_hz:g} Hz envelope cut-off)")
    return EmgRecording(raw=raw, fs=float(rate), channels=tuple(label for label, _ in selected),
                        source=str(path), columns=tuple(names[i] for _, i in selected))


def write_emg_csv(path, raw, fs: float, channels: Sequence[str]) -> Path:
    """Writes raw sEMG (n_samples, n_channels, mV) as a CSV ``read_emg`` reads back exactly: a
    ``time_s`` column (k / fs) and one ``<channel>_mV`` column per channel, every value with
    17 significant digits (float64 round trip)."""
    raw = np.asarray(raw, dtype=float)
    if raw.ndim != 2 or raw.shape[1] != len(channels):
        raise ValueError(f"raw has shape {raw.shape}; expected (n_samples, {len(channels)}) for "
                         f"channels {list(channels)}")
    path = Path(path)
    table = np.column_stack([np.arange(raw.shape[0]) / fs, raw])
    header = ",".join(["time_s", *(f"{c}_mV" for c in channels)])
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.17g")
    return path


@dataclasses.dataclass(frozen=True)
class EmgFileParams:
    """A user's recording as a loop's sEMG (YAML-loadable; ``load_emg``).

    ``file``: the raw sEMG (CSV or C3D, ``read_emg``; a relative path is taken from the working
    directory); empty: no recording (the loop's synthetic one). ``channels``: muscle -> column
    (``parse_channel_map``); empty: the columns named as the muscles. ``units``: the unit of
    columns that carry none (mV, uV, V). The MVC normaliser of eq (1) (envelope, mV): ``mvc_mV``
    per muscle (also for a recording given in memory), or ``mvc_file``, a maximal-contraction
    trial with the same columns (``estimate_mvc``), or, with neither, the recording's own peak
    envelope (u peaks at 1).
    """

    file: str = ""
    channels: dict[str, str] = dataclasses.field(default_factory=dict)
    units: str = ""
    mvc_mV: list[float] = dataclasses.field(default_factory=list)
    mvc_file: str = ""

    def __post_init__(self):
        if self.units and self.units.lower() not in UNITS_TO_MV:
            raise ValueError(f"emg.units={self.units!r} is not one of mV, uV, V")
        if not self.file and (self.channels or self.mvc_file):
            raise ValueError("emg.channels and emg.mvc_file need emg.file (the recording)")
        if self.mvc_mV and self.mvc_file:
            raise ValueError("give emg.mvc_mV or emg.mvc_file, not both")
        mvc = np.asarray(self.mvc_mV, dtype=float)
        if np.any(~np.isfinite(mvc) | (mvc <= 0)):
            raise ValueError(f"emg.mvc_mV={self.mvc_mV!r} must be positive and finite (mV)")


_LOADED: dict = {}
_LOADED_KEPT = 4


def load_emg(params: EmgFileParams, muscles: Sequence[str],
             filters: SemgFilterParams = SemgFilterParams()):
    """``params``' recording with the ``muscles``' channels in order and its MVC normaliser:
    (``EmgRecording``, mvc (n_muscles,) mV), or None without ``params.file``. Read once per
    file state (path, size, modification time) for the last ``_LOADED_KEPT`` files: a Monte
    Carlo study's runs share it."""
    if not params.file:
        return None
    files = [Path(f) for f in (params.file, params.mvc_file) if f]
    stamp = [(str(f.resolve()), f.stat().st_size, f.stat().st_mtime_ns) if f.is_file()
             else str(f) for f in files]
    key = repr((stamp, params, tuple(muscles), filters))
    if key not in _LOADED:
        read = functools.partial(read_emg, channels=params.channels or list(muscles),
                                 units=params.units or None, filters=filters)
        recording = read(params.file).select(muscles)
        while len(_LOADED) >= _LOADED_KEPT:
            _LOADED.pop(next(iter(_LOADED)))
        trial = read(params.mvc_file) if params.mvc_file else None
        _LOADED[key] = (recording, recording_mvc(recording, filters, params.mvc_mV, trial))
    return _LOADED[key]


def recording_mvc(recording: EmgRecording, filters: SemgFilterParams = SemgFilterParams(),
                  mvc_mV: Sequence[float] = (), mvc_trial: EmgRecording | None = None):
    """Eq (1)'s MVC normaliser (mV, one per channel) for ``recording``: ``mvc_mV`` when given,
    else the mean envelope of the maximal-contraction trial ``mvc_trial`` after
    ``MVC_SETTLE_S`` (``estimate_mvc``), else the recording's peak envelope
    (``semg_envelope``)."""
    n = recording.raw.shape[1]
    if len(mvc_mV):
        if len(mvc_mV) != n:
            raise ValueError(f"{recording.source}: mvc_mV={list(mvc_mV)!r} must have one value "
                             f"per channel ({', '.join(recording.channels)})")
        return np.asarray(mvc_mV, dtype=float)
    if mvc_trial:
        trial = mvc_trial.select(recording.channels)
        if trial.fs != recording.fs:
            raise ValueError(f"{trial.source}: the MVC trial is at {trial.fs:g} Hz, the "
                             f"recording {recording.source} at {recording.fs:g} Hz")
        if trial.duration_s <= MVC_SETTLE_S:
            raise ValueError(f"{trial.source}: the MVC trial lasts {trial.duration_s:.3g} s; it "
                             f"must be longer than the {MVC_SETTLE_S:g} s its mean skips")
        mvc = estimate_mvc(trial.raw, trial.fs, filters, settle_s=MVC_SETTLE_S)
        where = trial.source
    else:
        mvc = semg_envelope(recording.raw, recording.fs, params=filters).max(axis=0)
        where = recording.source
    if np.any(mvc <= 0):
        dead = recording.channels[int(np.argmin(mvc))]
        raise ValueError(f"{where}: channel {dead} has a zero envelope (a dead electrode): "
                         f"no MVC normaliser")
    return mvc


# ---------------------------------------------------------------------------------------------
# Readers: (column names, data (n_samples, n_columns) float, unit per column or None, ...)
# ---------------------------------------------------------------------------------------------

def _read_csv(path: Path):
    """(names, data, units, index of the time column or None)."""
    text = path.read_text(encoding="utf-8-sig", errors="replace")
    lines = [line for line in text.splitlines() if line.strip()]
    if not lines:
        raise ValueError(f"{path}: empty file (expected a header row naming the channels)")
    delimiter = max((",", ";", "\t"), key=lines[0].count)
    rows = list(csv.reader(lines, delimiter=delimiter))
    names = [n.strip() for n in rows[0]]
    if any(_is_number(n) for n in names):
        raise ValueError(f"{path}: the first row {rows[0][:4]!r} must name the columns (a header "
                         f"such as time_s,BILH_mV,...)")
    units = [None] * len(names)
    body = rows[1:]
    if body and not any(_is_number(cell) for cell in body[0]):
        units = [cell.strip() or None for cell in body[0]]
        body = body[1:]
    if not body:
        raise ValueError(f"{path}: no samples under the header")
    for k, row in enumerate(body):
        if len(row) != len(names):
            raise ValueError(f"{path}: data row {k + 1} has {len(row)} values for "
                             f"{len(names)} columns {names}")
    try:
        data = np.array(body, dtype=float)
    except ValueError:
        k, j = next((k, j) for k, row in enumerate(body) for j, cell in enumerate(row)
                    if not _is_number(cell))
        raise ValueError(f"{path}: column {names[j]!r} data row {k + 1}: {body[k][j]!r} is not "
                         f"a number") from None
    time = next((j for j, n in enumerate(names) if n.lower() in TIME_COLUMNS), None)
    return names, data, units, time


def _read_c3d(path: Path):
    """(names, data, units, rate) of the C3D file's analog channels."""
    try:
        import ezc3d
    except ImportError:
        raise ImportError(f"{path}: reading C3D files needs ezc3d: pip install "
                          f"exo-drake[c3d]") from None
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as err:           # ezc3d raises bare RuntimeErrors for unreadable files
        raise ValueError(f"{path}: not a readable C3D file ({err})") from None
    analog = c3d["parameters"]["ANALOG"]
    names = [str(n).strip() for n in analog["LABELS"]["value"]]
    data = np.asarray(c3d["data"]["analogs"], dtype=float)
    if not names or data.size == 0:
        raise ValueError(f"{path}: the C3D file has no analog samples")
    data = data.reshape(len(names), -1).T             # (1, channels, frames) -> (frames, ch)
    file_units = [str(u).strip() or None for u in analog.get("UNITS", {}).get("value", [])]
    file_units += [None] * (len(names) - len(file_units))
    rate = float(np.asarray(analog["RATE"]["value"]).reshape(-1)[0])
    return names, data, file_units, rate


# ---------------------------------------------------------------------------------------------
# Checks
# ---------------------------------------------------------------------------------------------

def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _split_unit(name: str) -> tuple[str, str | None]:
    """``"BILH_mV"`` -> ("BILH", "mV"); a name without a unit suffix -> (name, None)."""
    base, sep, suffix = name.rpartition("_")
    if sep and base and suffix.lower() in UNITS_TO_MV:
        return base, suffix
    return name, None


def _select(path, names, bases, channels, exclude) -> list[tuple[str, int]]:
    """(label, column index) of every channel asked for (module docstring)."""
    if channels is None:
        out = [(bases[j], j) for j in range(len(names)) if j != exclude]
        if not out:
            raise ValueError(f"{path}: no sEMG column (the file has only {', '.join(names)})")
        return out
    pairs = (channels.items() if isinstance(channels, Mapping)
             else [(None, c) for c in channels] if not isinstance(channels, str) else None)
    if pairs is None:
        raise ValueError(f"channels={channels!r} must be a list of columns or a mapping "
                         f"muscle -> column (parse_channel_map)")
    out = []
    for label, column in pairs:
        hits = [j for j in range(len(names)) if column in (names[j], bases[j]) and j != exclude]
        if not hits:
            raise ValueError(f"{path}: no column {column!r}" + (f" (for {label})" if label
                             else "") + f"; the file has {', '.join(names)}")
        out.append((label or bases[hits[0]], hits[0]))
    if not out:
        raise ValueError(f"{path}: channels={channels!r} selects no column")
    return out


def _rate(path, names, data, time, file_fs, fs) -> float:
    """The sampling rate: from the time column (checked uniform), else ``file_fs`` (C3D) or the
    ``fs`` argument; a given ``fs`` must agree."""
    if time is None:
        if file_fs is None:
            raise ValueError(f"{path}: no time column (one of {', '.join(TIME_COLUMNS)}) and no "
                             f"fs= given: the sampling rate is unknown")
        rate = float(file_fs)
    else:
        t = data[:, time] * TIME_COLUMNS[names[time].lower()]
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise ValueError(f"{path}: column {names[time]!r} is {t[bad[0]]} at data row "
                             f"{bad[0] + 1}")
        if t.size < 2:
            raise ValueError(f"{path}: column {names[time]!r} has one sample: no rate")
        steps = np.diff(t)
        mean = (t[-1] - t[0]) / (t.size - 1)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ValueError(f"{path}: column {names[time]!r} does not increase at data row "
                             f"{k + 2} ({t[k]:g} s then {t[k + 1]:g} s)")
        worst = int(np.argmax(np.abs(steps - mean)))
        if abs(steps[worst] - mean) > UNIFORM_TOLERANCE * mean:
            raise ValueError(f"{path}: column {names[time]!r} is not uniformly sampled: the step "
                             f"at data row {worst + 2} is {steps[worst]:.6g} s, the mean step "
                             f"{mean:.6g} s")
        rate = 1.0 / mean
        if abs(rate - round(rate)) <= RATE_ROUNDING * rate:
            rate = float(round(rate))
    if fs is not None and abs(fs - rate) > RATE_ROUNDING * rate:
        raise ValueError(f"{path}: fs={fs!r} Hz disagrees with the file's {rate:g} Hz")
    if not np.isfinite(rate) or rate <= 0:
        raise ValueError(f"{path}: sampling rate {rate!r} Hz must be positive")
    return rate


def _to_mv(path, name: str, file_unit: str | None, default: str | None) -> float:
    """The factor from the column's unit (suffix, unit row / ANALOG:UNITS, else ``default``)
    to mV."""
    suffix = _split_unit(name)[1]
    unit = suffix or file_unit or default
    if unit is None:
        raise ValueError(f"{path}: column {name!r} has no unit: name it {name}_mV (or _uV, _V), "
                         f"add a unit row under the header, or pass units='mV'")
    if unit.lower() not in UNITS_TO_MV:
        raise ValueError(f"{path}: column {name!r} has unit {unit!r}; sEMG units are mV, uV, V")
    return UNITS_TO_MV[unit.lower()]
