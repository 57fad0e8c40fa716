"""The time-series writers: CSV with units in the names, OpenSim storage files."""

import csv

import numpy as np
import pytest

from exo_drake.timeseries import Column, per_joint, read_sto, write_csv, write_timeseries

T = np.array([0.0, 0.01, 0.02])
Q = np.array([[0.0, 0.5, 1.0], [-0.1, -0.2, -0.3]])        # hip, knee (rad)
TAU = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])


def _columns():
    return (per_joint(("hip", "knee"), "angle", "rad", Q, "{}", degrees=True)
            + per_joint(("hip", "knee"), "exo_torque", "Nm", TAU, "{}_moment")
            + [Column("note_only_in_csv_s", T * 2)])


def test_csv_reads_back_with_names_units_and_values(tmp_path):
    csv_path, _ = write_timeseries(tmp_path, "ts", T, _columns(), "leg")
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["time_s", "hip_angle_rad", "knee_angle_rad", "hip_exo_torque_Nm",
                             "knee_exo_torque_Nm", "note_only_in_csv_s"]
    assert len(rows) == 3
    assert float(rows[1]["hip_angle_rad"]) == 0.5 and float(rows[2]["knee_exo_torque_Nm"]) == 6


def test_sto_has_opensim_header_degrees_and_coordinate_names(tmp_path):
    _, sto = write_timeseries(tmp_path, "ts", T, _columns(), "leg")
    lines = sto.read_text().splitlines()
    assert lines[:6] == ["leg", "version=1", "nRows=3", "nColumns=5", "inDegrees=yes",
                         "endheader"]
    header, labels, data = read_sto(sto)
    assert header["nRows"] == "3" and header["inDegrees"] == "yes"
    assert labels == ["time", "hip_flexion_r", "knee_angle_r", "hip_flexion_r_moment",
                      "knee_angle_r_moment"]
    assert data.shape == (3, 5)
    np.testing.assert_allclose(data[:, 1], np.rad2deg(Q[0]), rtol=1e-9)
    np.testing.assert_allclose(data[:, 2], np.rad2deg(Q[1]), rtol=1e-9)   # knee < 0 in flexion
    np.testing.assert_allclose(data[:, 3], TAU[0])                        # torques stay N m
    assert all("\t" in line for line in lines[6:])


def test_opensim_reads_the_sto(tmp_path):
    opensim = pytest.importorskip(
        "opensim", reason="OpenSim's Python bindings are not installed here (they ship through "
                          "conda); the header is checked by parsing it in the test above")
    _, sto = write_timeseries(tmp_path, "ts", T, _columns(), "leg")
    table = opensim.TimeSeriesTable(str(sto))
    assert table.getNumRows() == 3 and list(table.getColumnLabels())[0] == "hip_flexion_r"


def test_mismatched_or_duplicate_columns_are_refused(tmp_path):
    with pytest.raises(ValueError, match="hip_angle_rad"):
        write_timeseries(tmp_path, "ts", T[:2], _columns(), "leg")
    with pytest.raises(ValueError, match="duplicate"):
        write_csv(tmp_path / "t.csv", [Column("a_s", T), Column("a_s", T)])
