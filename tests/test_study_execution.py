"""Where a study's runs execute: a dead local worker, a dead Dask worker or scheduler and a dead
parent never turn into failed rows, lost work or orphaned processes."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from exo_drake.studies import study_execution
from exo_drake.studies.study_store import read_rows

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
MC = str(ROOT / "analysis/monte_carlo.py")
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _flaky_run(task):
    """A stand-in run: its worker SIGKILLs itself when ``task["die"]`` is "always", or "once"
    (the first time, per ``task["mark"]``); the others take 0.3 s."""
    if task["die"] == "always" or (task["die"] == "once" and not Path(task["mark"]).exists()):
        Path(task["mark"]).touch()
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.3)
    return {"run_index": task["run_index"], "status": "ok"}


POOL_CASES = [   # (how run 0's worker dies, rows recorded, lost, what the ending says)
    ("once", 4, 0, "a new pool runs the"),
    ("always", None, None, f"broke {study_execution.POOL_REBUILDS + 1} times"),
]


@pytest.mark.parametrize("die, recorded, lost, says", POOL_CASES)
def test_a_broken_local_pool_is_rebuilt_a_bounded_number_of_times(tmp_path, die, recorded,
                                                                  lost, says):
    """A worker that dies once costs a new pool and nothing else; one that dies every time
    stops the study after ``POOL_REBUILDS`` new pools, its run and any run the breaks took
    down lost, never recorded as failed, and the hint about a main guard never given."""
    tasks = [{"run_index": i, "die": die if i == 0 else "", "mark": str(tmp_path / "died")}
             for i in range(4)]
    rows = []
    ending = study_execution.run_on_processes(_flaky_run, 2, tasks, rows.append)
    text = " ".join([ending.reason, *ending.warnings])
    assert says in text and "__main__" not in text, text
    assert all(r["status"] == "ok" for r in rows)
    assert len(rows) + ending.lost == 4 and len({r["run_index"] for r in rows}) == len(rows)
    if recorded is None:
        assert 0 not in {r["run_index"] for r in rows} and ending.lost >= 1
    else:
        assert (len(rows), ending.lost, len(ending.warnings)) == (recorded, lost, 1)


def _process(pid):
    """(parent pid, state, command line) of a process, or None when there is none."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    return int(fields[1]), fields[0], cmd


def _children(pid):
    """(pid, command line) of the live processes whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        info = _process(entry.name) if entry.name.isdigit() else None
        if info and info[0] == pid and info[1] != "Z":
            found.append((int(entry.name), info[2]))
    return found


def _alive(pid):
    info = _process(pid)
    return info is not None and info[1] != "Z"


def _workers(pid):
    return [p for p, cmd in _children(pid) if "spawn_main" in cmd]


def _initialized(pid):
    """Whether a local worker has run its initializer (it ignores SIGHUP and SIGINT, bits 0
    and 1 of /proc's SigIgn mask, just before it asks for the parent-death signal)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn"))
    return int(mask, 16) & 0b11 == 0b11


def _cpu_s(pid):
    """CPU time (user + system, s) a live process has used; 0 once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"no {what} within {timeout_s} s")


def _rows(db):
    try:
        return read_rows(db) if db.exists() else []
    except sqlite3.Error:         # the store may exist a moment before its tables do
        return []


def _study(tmp_path, *extra, runs=6, duration=0.6):
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"parameters:\n  duration_s: !Deterministic {{value: {duration}}}\n")
    return [PY, MC, "--scenario", "upper_limb", "--runs", str(runs), "--out",
            str(tmp_path / "study"), "--config", str(spec), "--no-progress", *extra]


def test_a_killed_local_worker_costs_a_new_pool_not_the_study(tmp_path):
    """SIGKILL of one of two workers after the first row: the pool is rebuilt, the study ends 0
    with every run ok (none stored as failed), saying what happened and not blaming a main
    guard. Runs of 4 s (about half a second of wall time each, compiled): the kill lands
    while the other runs are still running (0.1 s runs could all finish before it)."""
    db = tmp_path / "study" / "results.sqlite"
    proc = subprocess.Popen(_study(tmp_path, "--workers", "2", runs=3, duration=4.0),
                            stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    _wait_for(lambda: len(_rows(db)) >= 1 and _workers(proc.pid), 180, "first row")
    os.kill(_workers(proc.pid)[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    assert "warning: a local worker died (BrokenProcessPool" in err and "__main__" not in err
    rows = read_rows(db)
    assert [r["run_index"] for r in rows] == list(range(3))
    assert all(r["status"] == "ok" and r["wall_time_s"] > 0 for r in rows)
    assert "3 runs: 3 ok, 0 failed, 0 lost" in out


@pytest.mark.parametrize("sig, code", [(signal.SIGKILL, -9), (signal.SIGHUP, 130)])
def test_no_worker_outlives_the_parent_whatever_kills_it(tmp_path, sig, code):
    """SIGKILL (nothing runs in the parent) or SIGHUP (handled like SIGTERM: finished runs
    committed, exit 130) of a study's parent while its workers are inside 30 s runs: within a
    few seconds no worker and no resource tracker is left."""
    err_file = tmp_path / "stderr.txt"     # a pipe would stay open in an orphaned worker
    with open(err_file, "w") as err:
        proc = subprocess.Popen(_study(tmp_path, "--workers", "2", runs=4, duration=30.0),
                                stdout=subprocess.DEVNULL, stderr=err, env=ENV)
    _wait_for(lambda: len(_workers(proc.pid)) == 2, 120, "two workers")
    workers = _workers(proc.pid)
    _wait_for(lambda: all(_initialized(p) for p in workers), 120, "initialized workers")
    started = {p: _cpu_s(p) for p in workers}      # then 1 s of CPU into their first runs
    _wait_for(lambda: all(_cpu_s(p) > started[p] + 1.0 for p in workers), 120, "runs")
    family = _children(proc.pid)
    assert any("resource_tracker" in cmd for _, cmd in _children(proc.pid))
    proc.send_signal(sig)
    try:
        assert proc.wait(timeout=60) == code, err_file.read_text()
        if sig == signal.SIGHUP:
            assert err_file.read_text().strip().splitlines()[-1].startswith("interrupted: ")
        _wait_for(lambda: not any(_alive(p) for p, _ in family), 5,
                  f"end of every one of {family}")
    finally:
        for p, cmd in family:   # a failed check must not leave them running
            info = _process(p)
            if info and info[1] != "Z" and info[2] == cmd:
                os.kill(p, signal.SIGKILL)


def _dask_processes(tmp_path):
    """A Dask scheduler and one worker (no nanny), each its own process."""
    info = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen(
        [PY, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(info)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    _wait_for(lambda: info.exists() and info.stat().st_size > 0, 60, "scheduler")
    time.sleep(0.2)
    address = json.loads(info.read_text())["address"]
    worker = subprocess.Popen(
        [PY, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-nanny",
         "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    return address, {"scheduler": scheduler, "worker": worker}


DASK_KILLS = [   # (which process is SIGKILLed, what the study's last line says)
    ("scheduler", "lost the connection to the Dask scheduler"),
    ("worker", "has had no worker for 3 s"),
]


@pytest.mark.slow
@pytest.mark.parametrize("victim, says", DASK_KILLS)
def test_a_dead_dask_scheduler_or_only_worker_stops_the_study_in_seconds(tmp_path, victim,
                                                                        says):
    """Killed after the first row: the study stops within seconds (the only worker: after
    ``--worker-timeout``), exit 2, the lost runs not stored; ``--resume`` (here on a local
    process) finishes with every run ok."""
    address, procs = _dask_processes(tmp_path)
    db = tmp_path / "study" / "results.sqlite"
    try:
        cmd = _study(tmp_path, "--scheduler", address, "--worker-timeout", "3",
                     "--connect-timeout", "3")
        study = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, env=ENV)
        _wait_for(lambda: len(_rows(db)) >= 1, 180, "first row")
        procs[victim].kill()
        killed = time.monotonic()
        _, err = study.communicate(timeout=60)
        detected = time.monotonic() - killed
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
    line = err.strip().splitlines()[-1]
    kept = len(read_rows(db))
    assert study.returncode == 2 and line.startswith("stopped: ") and says in line, err
    assert f"{6 - kept} lost of 6 runs" in line and kept < 6
    assert all(r["status"] == "ok" for r in read_rows(db))
    print(f"{victim} killed: the study ended {detected:.1f} s later")
    assert detected < 15
    done = subprocess.run(cmd[:cmd.index("--scheduler")] + ["--resume"], capture_output=True,
                          text=True, timeout=300, env=ENV)
    assert done.returncode == 0, done.stderr
    assert [r["status"] for r in read_rows(db)] == ["ok"] * 6
