"""A study's rows as one flat table."""

import csv
import json

import pytest

from exo_drake.studies import study_export

ROWS = [
    {"run_index": 0, "seed": 11, "fault_kind": "none", "status": "ok", "error": "",
     "wall_time_s": 1.5, "params": {"mass_scale": 1.1}, "fault": {"kind": "none"},
     "metrics": {"rms_error_rad": [0.1, 0.2], "bounded": True, "warnings": ["w"],
                 "gain_ranges": {"K": [[1.0, 2.0], [3.0, 4.0]]}}},
    {"run_index": 1, "seed": 12, "fault_kind": "sensor_bias", "status": "diverged",
     "error": "state", "wall_time_s": 0.2, "params": {"mass_scale": 0.9},
     "fault": {"kind": "sensor_bias", "channel": 1}, "metrics": None},
]


@pytest.fixture
def store(monkeypatch):
    monkeypatch.setattr(study_export, "read_rows", lambda db: ROWS)


def test_columns_per_parameter_fault_and_metric(store, tmp_path):
    written = study_export.export_runs("results.sqlite", tmp_path)
    assert written[0] == tmp_path / "runs.csv"
    with written[0].open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    first, second = rows
    assert first["param.mass_scale"] == "1.1" and second["param.mass_scale"] == "0.9"
    assert first["metric.rms_error_rad.1"] == "0.2" and second["metric.rms_error_rad.1"] == ""
    assert json.loads(first["metric.warnings"]) == ["w"]
    assert json.loads(first["metric.gain_ranges.K"]) == [[1.0, 2.0], [3.0, 4.0]]
    assert second["fault.channel"] == "1" and first["fault.channel"] == ""
    assert second["status"] == "diverged"


def test_parquet_where_pyarrow_is_installed(store, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is not installed here")
    written = study_export.export_runs("results.sqlite", tmp_path)
    table = pq.read_table(tmp_path / "runs.parquet")
    assert tmp_path / "runs.parquet" in written and table.num_rows == 2
