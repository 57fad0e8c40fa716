"""The results store: readers never stop a study, every store problem is one line and exit 2
with nothing lost, and any legal path is opened as that path."""

import hashlib
import sqlite3

import pytest
from pydrake.common.schema import Deterministic

import exo_drake.studies.montecarlo as mc
import exo_drake.studies.study_store as store
from exo_drake.cli.monte_carlo import main
from exo_drake.cli_support import run_main
from exo_drake.studies.montecarlo import MonteCarloSpec, read_rows, run_study

SPEC = MonteCarloSpec(parameters={"duration_s": Deterministic(0.05)})
SPEC_YAML = "parameters:\n  duration_s: !Deterministic {value: 0.05}\n"
IDENTITY = {"scenario": "upper_limb", "runs": "3"}


def _cli(argv, capsys):
    """``exo-drake monte-carlo`` in this process: (exit code, last stderr line)."""
    code = run_main(main, [str(a) for a in argv])
    err = capsys.readouterr().err.strip().splitlines() or [""]
    return code, err[-1]


def _study_args(tmp_path, out, runs=3):
    (tmp_path / "spec.yaml").write_text(SPEC_YAML)
    return ["--scenario", "upper_limb", "--runs", runs, "--out", out, "--config",
            tmp_path / "spec.yaml", "--no-progress"]


def test_a_reader_holding_a_read_transaction_does_not_stop_the_study(tmp_path, monkeypatch):
    """WAL: a monitor's read transaction, open from before the first run until after the last,
    never blocks a commit (with a rollback journal each commit would wait and fail)."""
    monkeypatch.setattr(store, "BUSY_TIMEOUT_S", 0.2)
    readers = []
    real = mc.stored_indices

    def open_a_reader_then(con, db_path):
        reader = sqlite3.connect(db_path, timeout=0.2)
        reader.execute("BEGIN")
        assert reader.execute("SELECT COUNT(*) FROM runs").fetchone() == (0,)
        readers.append(reader)
        return real(con, db_path)
    monkeypatch.setattr(mc, "stored_indices", open_a_reader_then)
    db = run_study(SPEC, "upper_limb", 3, tmp_path / "s", progress=False)
    (reader,) = readers
    assert reader.execute("SELECT COUNT(*) FROM runs").fetchone() == (0,)   # its snapshot
    reader.close()
    assert [r["status"] for r in read_rows(db)] == ["ok"] * 3


class _Faulty(sqlite3.Connection):
    """A connection whose insert of run ``FAIL_AT`` raises ``ERROR`` (a full disk cannot be
    made here, nor a read-only file for root)."""

    FAIL_AT = 1
    ERROR = None

    def execute(self, sql, *args):
        if sql.startswith("INSERT OR IGNORE INTO runs") and args[0][0] == self.FAIL_AT:
            raise self.ERROR
        return super().execute(sql, *args)


WRITE_ERRORS = [
    sqlite3.OperationalError("database or disk is full"),
    OSError(28, "No space left on device"),
    sqlite3.OperationalError("attempt to write a readonly database"),
    sqlite3.OperationalError("database is locked"),
]


@pytest.mark.parametrize("error", WRITE_ERRORS, ids=str)
def test_a_store_that_refuses_a_row_is_one_line_and_resume_runs_it(tmp_path, capsys,
                                                                   monkeypatch, error):
    out = tmp_path / "s"
    _Faulty.ERROR = error
    with monkeypatch.context() as m:
        m.setattr(store, "_connect", lambda target, uri=False: sqlite3.connect(
            target, uri=uri, timeout=1.0, factory=_Faulty))
        code, line = _cli(_study_args(tmp_path, out), capsys)
    assert code == 2 and line.startswith(f"error: {out / 'results.sqlite'}: cannot write run 1")
    assert str(error) in line and "1 of 3 runs are committed and kept" in line, line
    assert [r["run_index"] for r in read_rows(out / "results.sqlite")] == [0]
    code, line = _cli([*_study_args(tmp_path, out), "--resume"], capsys)
    assert code == 0, line
    assert [r["status"] for r in read_rows(out / "results.sqlite")] == ["ok"] * 3


def test_a_writer_holding_the_lock_past_the_busy_timeout_stops_the_study_cleanly(
        tmp_path, capsys, monkeypatch):
    """A real lock (another program writing) taken while run 1 runs: that row waits
    ``BUSY_TIMEOUT_S``, then the study stops; run 0 is kept and --resume runs the rest."""
    monkeypatch.setattr(store, "BUSY_TIMEOUT_S", 0.3)
    out = tmp_path / "s"
    holder = []
    real = mc.run_one

    def lock_during_run_1(task):
        if task["run_index"] == 1:
            holder.append(sqlite3.connect(out / "results.sqlite"))
            holder[0].execute("BEGIN IMMEDIATE")
        return real(task)
    monkeypatch.setattr(mc, "run_one", lock_during_run_1)
    code, line = _cli(_study_args(tmp_path, out), capsys)
    assert code == 2 and "cannot write run 1" in line and "database is locked" in line, line
    holder[0].rollback()
    holder[0].close()
    assert [r["run_index"] for r in read_rows(out / "results.sqlite")] == [0]


def test_a_read_only_store_is_one_line_and_left_as_it_was(tmp_path, capsys):
    """A store the study may not write (immutable: even root cannot write it): --resume is one
    line naming it, exit 2, the file unchanged; once writable, --resume runs the missing run."""
    import shutil
    import subprocess
    out = tmp_path / "s"
    assert _cli(_study_args(tmp_path, out, runs=2), capsys)[0] == 0
    db = out / "results.sqlite"
    con = sqlite3.connect(db)
    con.execute("DELETE FROM runs WHERE run_index = 1")   # one run left to do
    con.commit()
    con.close()
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    if not shutil.which("chattr") or subprocess.run(["chattr", "+i", str(db)]).returncode:
        pytest.skip("chattr +i is not available here")
    try:
        code, line = _cli([*_study_args(tmp_path, out, runs=2), "--resume"], capsys)
    finally:
        subprocess.run(["chattr", "-i", str(db)], check=True)
    assert code == 2 and line == (f"error: {db}: cannot open the results store (attempt to "
                                  f"write a readonly database)"), line
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    assert _cli([*_study_args(tmp_path, out, runs=2), "--resume"], capsys)[0] == 0
    assert [r["status"] for r in read_rows(db)] == ["ok", "ok"]


FOREIGN = [   # (SQL of another program's store, what the one line says)
    ("CREATE TABLE notes (x);", "tables ['notes']"),
    ("CREATE TABLE study (key, value); CREATE TABLE runs (id, result);",
     "table 'runs' has columns ['id', 'result']"),
    (store.SCHEMA + "CREATE TABLE extra (x);", "tables ['extra', 'runs', 'study']"),
]


@pytest.mark.parametrize("sql, needle", FOREIGN)
def test_a_store_with_foreign_tables_is_refused_and_left_untouched(tmp_path, capsys, sql,
                                                                    needle):
    out = tmp_path / "s"
    out.mkdir()
    con = sqlite3.connect(out / "results.sqlite")
    con.executescript(sql)
    con.close()
    before = hashlib.sha256((out / "results.sqlite").read_bytes()).hexdigest()
    code, line = _cli([*_study_args(tmp_path, out, runs=1), "--resume"], capsys)
    assert code == 2 and line.startswith("error:") and needle in line, line
    assert "left untouched" in line
    assert hashlib.sha256((out / "results.sqlite").read_bytes()).hexdigest() == before


@pytest.mark.parametrize("name", ["a?b", "c#d", "e%41f", "g%", "two words", "ünï©ødé"])
def test_any_legal_path_is_opened_as_that_path(tmp_path, name):
    """The read-only check opens a percent-encoded URI: it reads this store (healthy: passes;
    garbage: refused naming it) and creates nothing anywhere else (its WAL side files go when
    the study's connection closes)."""
    db = tmp_path / name / "results.sqlite"
    db.parent.mkdir()
    store.open_store(db, IDENTITY, resume=False).close()
    store.check_store(db)      # what a --resume does: check, then open
    store.open_store(db, IDENTITY, resume=True).close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
    assert sorted(p.name for p in db.parent.iterdir()) == ["results.sqlite"]
    db.write_bytes(b"not a database" * 100)
    with pytest.raises(ValueError, match="is not a readable results store"):
        store.check_store(db)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_a_study_under_an_awkward_path_resumes(tmp_path, capsys):
    out = tmp_path / "r?n#1 %20 é"
    assert _cli(_study_args(tmp_path, out, runs=2), capsys)[0] == 0
    assert _cli([*_study_args(tmp_path, out, runs=2), "--resume"], capsys)[0] == 0
    assert len(read_rows(out / "results.sqlite")) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, "spec.yaml"])


def test_resume_drops_the_rows_older_versions_stored_for_lost_runs(tmp_path):
    """Before, a run lost to a dead worker was stored as failed with wall time 0 and --resume
    skipped it; now such a row is dropped so that the run runs again. Real failures stay."""
    db = tmp_path / "results.sqlite"
    con = store.open_store(db, IDENTITY, resume=False)
    row = {"seed": 1, "params": {}, "fault": {}, "metrics": None, "status": "failed",
           "wall_time_s": 0.0}
    store.insert_row(con, db, {**row, "run_index": 0, "error": "worker died: BrokenProcessPool: "
                                                               "A process ..."})
    store.insert_row(con, db, {**row, "run_index": 1, "error": "ValueError: mass_scale"})
    con.close()
    con = store.open_store(db, IDENTITY, resume=True)
    assert store.stored_indices(con, db) == {1}
    con.close()
