"""A run's logged time series as files: CSV (SI units in the column names) and OpenSim storage;
any other table of named columns as CSV (``write_csv``).

``write_timeseries(out, stem, time_s, columns, name)`` writes ``<stem>.csv`` and ``<stem>.sto``:

- CSV: a ``time_s`` column, then one column per ``Column``, its unit at the end of its name
  (``shoulder_angle_rad``, ``knee_exo_torque_Nm``); values as the loggers hold them.
- STO: OpenSim's storage format (``name``, ``version=1``, ``nRows``, ``nColumns`` counting the
  time column, ``inDegrees=yes``, ``endheader``, then tab-separated ``time`` and the columns that
  have an OpenSim label). Coordinates are in degrees under OpenSim's names (arm26's
  ``r_shoulder_elev``, ``r_elbow_flex``; gait2392's ``hip_flexion_r``, ``knee_angle_r``); other
  columns (``<coordinate>_moment`` in N m, ``<coordinate>_stiffness`` in N m/rad) keep the SI
  units of their CSV column. Signs are the models' own: angles from the downward vertical,
  positive in flexion at the shoulder, elbow and hip; the leg's knee angle is measured like
  OpenSim's ``knee_angle_r``, negative in flexion (``exo_drake.robot.plants``), so no column
  changes sign.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

FORMAT = "%.10g"
"""Ten significant digits: beyond what any logged signal resolves."""

BYTES_PER_VALUE = 20
"""Disk space one written value takes at most (bytes): ``FORMAT``'s ten digits, a sign, a
decimal point, an exponent and the separator."""


def timeseries_bytes(samples: float, columns: int) -> float:
    """A conservative estimate of what ``write_timeseries`` writes for ``samples`` rows of
    ``columns`` columns besides the time (bytes, the CSV and the STO file together)."""
    return 2.0 * float(samples) * (columns + 1) * BYTES_PER_VALUE


@dataclasses.dataclass(frozen=True)
class Column:
    """One logged signal, one value per sample."""

    name: str
    """The CSV header, its unit at the end: ``shoulder_angle_rad``."""
    values: np.ndarray
    sto: str | None = None
    """Its label in the ``.sto`` file (an OpenSim coordinate name for an angle); None: CSV
    only."""
    degrees: bool = False
    """An angle in rad, written in degrees in the ``.sto`` file."""


def per_joint(joints, quantity: str, unit: str, rows, sto: str | None = None,
              degrees: bool = False) -> list[Column]:
    """One ``Column`` ``<joint>_<quantity>_<unit>`` (no unit: dimensionless) per joint, or per
    muscle, of a (n, n_samples) array ``rows``; ``sto`` formats its OpenSim label from the
    joint's coordinate (``OPENSIM_COORDINATES``, else the name itself): ``"{}"`` for the angle,
    ``"{}_moment"``; None for CSV only."""
    suffix = f"_{unit}" if unit else ""
    return [Column(f"{j}_{quantity}{suffix}", np.asarray(rows[i]),
                   None if sto is None else sto.format(OPENSIM_COORDINATES.get(j, j)), degrees)
            for i, j in enumerate(joints)]


OPENSIM_COORDINATES = {"shoulder": "r_shoulder_elev", "elbow": "r_elbow_flex",
                       "hip": "hip_flexion_r", "knee": "knee_angle_r"}
"""The OpenSim coordinate of each joint the experiments log."""


def _check(columns, n: int) -> None:
    for c in columns:
        if np.shape(c.values) != (n,):
            raise ValueError(f"column {c.name}: {np.shape(c.values)} values for {n} rows")
    names = [c.name for c in columns]
    if len(set(names)) != len(names):
        raise ValueError(f"duplicate column names in {names}")


def write_csv(path: str | Path, columns: list[Column]) -> Path:
    """The columns (equally long) as CSV: a header row of their names, one row per sample."""
    _check(columns, np.size(columns[0].values))
    data = np.column_stack([np.asarray(c.values, float) for c in columns])
    return _save_text(path, data, ",", ",".join(c.name for c in columns))


def write_sto(path: str | Path, time_s, columns: list[Column], name: str) -> Path:
    """The columns with an OpenSim label as an OpenSim storage (``.sto``) file."""
    t = np.asarray(time_s, float)
    _check(columns, t.size)
    kept = [c for c in columns if c.sto is not None]
    data = np.column_stack([t] + [np.rad2deg(c.values) if c.degrees else np.asarray(c.values)
                                  for c in kept])
    header = [name, "version=1", f"nRows={t.size}", f"nColumns={len(kept) + 1}",
              "inDegrees=yes", "endheader", "\t".join(["time"] + [c.sto for c in kept])]
    return _save_text(path, data, "\t", "\n".join(header))


def _save_text(path, data, delimiter: str, header: str) -> Path:
    """``np.savetxt`` of ``data`` under ``header``, written whole (``simulation.write_whole``)."""
    import io

    from exo_drake.simulation import write_whole

    buffer = io.StringIO()
    np.savetxt(buffer, data, fmt=FORMAT, delimiter=delimiter, comments="", header=header)
    return write_whole(path, buffer.getvalue())


def write_timeseries(out: str | Path, stem: str, time_s, columns: list[Column],
                     name: str) -> tuple[Path, Path]:
    """``out/<stem>.csv`` and ``out/<stem>.sto`` (its first line ``name``)."""
    out = Path(out)
    return (write_csv(out / f"{stem}.csv", [Column("time_s", np.asarray(time_s))] + columns),
            write_sto(out / f"{stem}.sto", time_s, columns, name))


def read_sto(path: str | Path) -> tuple[dict, list[str], np.ndarray]:
    """(header: ``{"name": ..., "version": "1", "nRows": ..., ...}``, column labels, data) of a
    ``.sto`` file as ``write_sto`` writes it (and as OpenSim's own parser reads it: header lines
    up to ``endheader``, then a tab-separated label row and the rows)."""
    lines = Path(path).read_text().splitlines()
    end = lines.index("endheader")
    header = {"name": lines[0]}
    for line in lines[1:end]:
        key, _, value = line.partition("=")
        header[key.strip()] = value.strip()
    labels = lines[end + 1].split("\t")
    data = np.loadtxt(lines[end + 2:], delimiter="\t", ndmin=2).reshape(-1, len(labels))
    return header, labels, data
