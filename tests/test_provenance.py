"""Provenance of a run: versions, commit, command, seeds, timings."""

import dataclasses
import datetime
import re
import shutil

import pytest

from exo_drake.provenance import PACKAGE_DIR, Provenance, git_commit, seeds_of, versions


def test_record_has_versions_command_seeds_and_times():
    record = Provenance.start(["exo-drake", "upper-limb", "--out", "x"], {"human.seed": 3})
    d = record.as_dict()
    assert set(d["versions"]) == {"exo_drake", "drake", "python", "numpy"}
    assert d["command"] == ["exo-drake", "upper-limb", "--out", "x"]
    assert d["seeds"] == {"human.seed": 3}
    started = datetime.datetime.fromisoformat(d["started_utc"])
    assert started.utcoffset() == datetime.timedelta(0)
    assert 0.0 <= d["wall_time_s"] < 60.0


@pytest.mark.skipif(shutil.which("git") is None or not (PACKAGE_DIR.parent / ".git").exists(),
                    reason="not a git checkout")
def test_commit_in_the_checkout():
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", git_commit())


def test_no_commit_outside_a_checkout(tmp_path):
    package = tmp_path / "exo_drake"
    package.mkdir()
    assert git_commit(package) is None          # no repository: None, never an error


def test_seeds_are_found_nested():
    @dataclasses.dataclass
    class Inner:
        seed: int = 4

    @dataclasses.dataclass
    class Outer:
        noise_seed: int = 1
        human: Inner = dataclasses.field(default_factory=Inner)
        gain: float = 2.0
    assert seeds_of(Outer()) == {"noise_seed": 1, "human.seed": 4}
    assert versions()["exo_drake"]
