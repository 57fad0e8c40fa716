"""Recordings drawn from logs after the run (``exo_drake.robot.replay``)."""

import numpy as np
import pytest

from exo_drake.recording import make_meshcat
from exo_drake.robot.plants import human_arm_params, upper_limb_exo_params
from exo_drake.robot.replay import LoggedLimb, record_logged_motion


@pytest.fixture(scope="module")
def meshcat():
    return make_meshcat()


def test_a_recording_of_logged_motion_is_written(meshcat, tmp_path):
    times = np.linspace(0.0, 1.0, 201)
    q = np.vstack([0.5 * np.sin(2 * np.pi * times), 1.0 + 0.3 * np.sin(4 * np.pi * times)])
    path = record_logged_motion(meshcat, times, [
        LoggedLimb(upper_limb_exo_params(), "exo", q),
        LoggedLimb(human_arm_params(), "human", q + 0.05),
        LoggedLimb(human_arm_params(), "ghost", q * 0, name="desired")], tmp_path / "r.html")
    assert "<html" in path.read_text()[:500].lower()
    longer = np.linspace(0.0, 3.0, 601)
    q3 = np.vstack([0.5 * np.sin(2 * np.pi * longer), 1.0 + 0.3 * np.sin(4 * np.pi * longer)])
    path3 = record_logged_motion(meshcat, longer, [LoggedLimb(upper_limb_exo_params(), "exo", q3),
                                                   LoggedLimb(human_arm_params(), "human", q3)],
                                 tmp_path / "r3.html")
    short = record_logged_motion(meshcat, times, [LoggedLimb(upper_limb_exo_params(), "exo", q),
                                                  LoggedLimb(human_arm_params(), "human", q)],
                                 tmp_path / "r1.html")
    # the frames are in the file: three times the motion, about three times the animation
    assert path3.stat().st_size - short.stat().st_size > 0.5 * (short.stat().st_size
                                                                 - _empty(meshcat, tmp_path))


def _empty(meshcat, tmp_path):
    """The size of a recording of two frames (the page and the models)."""
    path = record_logged_motion(meshcat, [0.0, 1e-3], [
        LoggedLimb(upper_limb_exo_params(), "exo", np.zeros((2, 2))),
        LoggedLimb(human_arm_params(), "human", np.zeros((2, 2)))], tmp_path / "e.html")
    return path.stat().st_size


def test_bad_logs_are_named(meshcat, tmp_path):
    times = np.linspace(0.0, 1.0, 11)
    with pytest.raises(ValueError, match=r"angles of shape \(2, 5\), expected \(2, 11\)"):
        record_logged_motion(meshcat, times, [LoggedLimb(human_arm_params(), "human",
                                                         np.zeros((2, 5)))], tmp_path / "r.html")
    with pytest.raises(ValueError, match="style='skin'"):
        record_logged_motion(meshcat, times, [LoggedLimb(human_arm_params(), "skin",
                                                         np.zeros((2, 11)))], tmp_path / "r.html")
    with pytest.raises(ValueError, match="times must be at least 2 increasing"):
        record_logged_motion(meshcat, times[::-1], [], tmp_path / "r.html")
