"""A Monte Carlo study's rows as one flat table: ``runs.csv`` and, where ``pyarrow`` is
installed, ``runs.parquet``.

One row per run (ordered by run index), read from the study's store through
``montecarlo.read_rows``; the columns: ``run_index``, ``seed``, ``fault_kind``, ``status``,
``error``, ``wall_time_s``, then ``param.<name>`` for every drawn parameter, ``fault.<key>`` for
the injected fault, and ``metric.<name>`` for every metric (per-joint lists as
``metric.<name>.0``, ``.1``; nested mappings by dotted path; lists of anything else, such as
warnings and safety events, as one JSON text). A value a run does not have is empty in the CSV
and null in Parquet.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from exo_drake.simulation import write_whole
from exo_drake.studies.montecarlo import read_rows

RUN_FIELDS = ("run_index", "seed", "fault_kind", "status", "error", "wall_time_s")


def _flatten(prefix: str, value, into: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}", v, into)
    elif isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) or v is None
            for v in value):
        for i, v in enumerate(value):
            into[f"{prefix}.{i}"] = v
    elif isinstance(value, (list, tuple)):        # warnings, safety events: one JSON cell
        into[prefix] = json.dumps(value)
    else:
        into[prefix] = value


def flat_rows(rows: list[dict]) -> tuple[list[str], list[dict]]:
    """(column names in first-seen order, one flat dict per run) of ``read_rows``' rows."""
    flat = []
    for r in rows:
        d = {k: r[k] for k in RUN_FIELDS}
        for group, key in (("params", "param"), ("fault", "fault"), ("metrics", "metric")):
            _flatten(key, r[group] or {}, d)
        flat.append(d)
    names = list(dict.fromkeys(k for d in flat for k in d))
    return names, flat


def export_runs(db_path: str | Path, out: str | Path) -> list[Path]:
    """Writes ``out/runs.csv`` (and ``out/runs.parquet`` with ``pyarrow``) from the study store
    ``db_path``, each whole or not at all (``simulation.write_whole``); returns the written
    paths."""
    out = Path(out)
    names, flat = flat_rows(read_rows(db_path))
    path = out / "runs.csv"
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=names, restval="")
    writer.writeheader()
    writer.writerows(flat)
    written = [write_whole(path, text.getvalue())]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.Table.from_pylist([{k: d.get(k) for k in names} for d in flat])
    buffer = pa.BufferOutputStream()
    pq.write_table(table, buffer)
    return written + [write_whole(out / "runs.parquet", buffer.getvalue().to_pybytes())]
