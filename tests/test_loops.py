"""Registered loops, a user's loop named by module or file, and a study of it via the command."""

import dataclasses
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from exo_drake.cli.monte_carlo import main
from exo_drake.cli_support import run_main
from exo_drake.faults import Fault
from exo_drake.simulation import Built
from exo_drake.studies.loops import LOOPS, Loop, get_loop, load_loop, reference, simulate_run
from exo_drake.studies.montecarlo import read_rows

ROOT = Path(__file__).resolve().parent.parent
USER_LOOP = str(ROOT / "examples" / "user_loop.py")


def test_the_shipped_loops_are_registered():
    assert {"upper_limb", "lower_limb", "lower_limb_impedance", "lower_limb_fvi",
            "lower_limb_torque_feedback"} <= set(LOOPS)
    assert get_loop("upper_limb").channels("electrode_dropout") == 4
    assert get_loop("lower_limb").channels("electrode_dropout") == 0
    assert get_loop("lower_limb_fvi").scenario is get_loop("lower_limb").scenario


@pytest.mark.parametrize("ref, match", [
    ("no_such_package.loops:LOOP",
     r"cannot import 'no_such_package.loops' \(ModuleNotFoundError: No module named"),
    ("exo_drake.studies.loops:NOPE", r"module 'exo_drake.studies.loops' has no attribute 'NOPE'"),
    ("exo_drake.studies.loops:LOOPS", r"exo_drake.studies.loops:LOOPS is a dict, not an "
                                      r"exo_drake.studies.loops.Loop"),
    ("examples/missing.py:LOOP", r"cannot import 'examples/missing.py' \(FileNotFoundError"),
    ("exo_drake.studies.loops", r"not registered .* nor a 'package.module:NAME'"),
    (":LOOP", r"must be 'package.module:NAME' or 'file.py:NAME'"),
])
def test_a_bad_loop_reference_is_one_line_naming_it(ref, match):
    with pytest.raises(ValueError, match=match) as err:
        get_loop(ref)
    assert "\n" not in str(err.value)


def test_a_users_loop_by_file_path_or_module(monkeypatch):
    by_path = load_loop(f"{USER_LOOP}:LOOP")
    assert isinstance(by_path, Loop) and by_path.name == "user_loop"
    assert load_loop(f"{USER_LOOP}:LOOP") is by_path           # imported once
    assert reference(LOOPS["upper_limb"]) == "upper_limb"
    with pytest.raises(ValueError, match="the user_loop loop is not registered: pass its"):
        reference(by_path)                                     # workers could not import it
    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    by_module = load_loop("user_loop:LOOP")
    assert by_module.name == "user_loop" and by_module.scenario().controller.gamma


def _arguments(out: Path, *extra) -> list[str]:
    return ["--loop", f"{USER_LOOP}:LOOP", "--config", str(ROOT / "examples/user_loop_study.yaml"),
            "--runs", "3", "--seed", "4", "--scenario-config", str(out.parent / "scenario.yaml"),
            "--out", str(out), "--no-progress", *extra]


def test_a_user_loop_study_runs_and_a_killed_one_resumes_to_n_rows(tmp_path):
    """The command runs 3 draws of the user's loop (rows hold the drawn controller.gamma); the
    same study, its process SIGKILLed after its first row and resumed, ends with the same 3
    rows. (The uninterrupted study and the resume run in this process: the command's ``main``.)"""
    (tmp_path / "scenario.yaml").write_text("duration_s: 1.5\n")
    whole = tmp_path / "whole"
    assert run_main(main, _arguments(whole)) == 0
    rows = read_rows(whole / "results.sqlite")
    assert [r["run_index"] for r in rows] == [0, 1, 2]
    gammas = [r["params"]["controller.gamma"] for r in rows]
    assert all(0.0005 <= g <= 0.005 for g in gammas) and len(set(gammas)) == 3
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and all(len(r["metrics"]["rms_error_rad"]) == 2 for r in ok)
    assert (whole / "metrics_by_fault.png").exists() and (whole / "summary.json").exists()

    killed = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "exo_drake", "monte-carlo",
                             *_arguments(killed)], env={**os.environ, "PYTHONPATH": str(ROOT)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = killed / "results.sqlite"
    deadline = time.time() + 120
    while time.time() < deadline:
        try:                         # the store may exist a moment before its tables do
            if db.exists() and 1 <= len(read_rows(db)) < 3:
                break
        except sqlite3.Error:
            pass
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 1 <= len(read_rows(db)) < 3
    assert run_main(main, _arguments(killed, "--resume")) == 0
    resumed = read_rows(db)
    assert [(r["run_index"], r["params"], r["fault"]) for r in resumed] == [
        (r["run_index"], r["params"], r["fault"]) for r in rows]


@dataclasses.dataclass(frozen=True)
class _SlowBuildScenario:
    """A loop whose build sleeps ``build_s`` (a big diagram, a slow model file)."""

    duration_s: float = 0.05
    max_wall_s: float = 0.2
    build_s: float = 0.0


def _slow_build(s, fault):
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
    time.sleep(s.build_s)
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([1.0]))
    logger = LogVectorOutput(source.get_output_port(), builder, 0.01)
    return Built(builder.Build(), {}, {"x": logger})


def _slow_loop(compiled: bool) -> Loop:
    return Loop(name="slow_build", scenario=_SlowBuildScenario, build=_slow_build,
                initial_context=lambda built, s: built.diagram.CreateDefaultContext(),
                metrics=lambda built, result, s: {}, compiled=compiled)


def test_a_build_longer_than_the_wall_budget_ends_the_run_stalled():
    """The budget covers building: a build of 0.3 s against a 0.1 s budget is a stalled run
    that says so (not an exception, nothing simulated)."""
    loop = _slow_loop(compiled=False)
    _, result, why = simulate_run(loop, _SlowBuildScenario(build_s=0.3, max_wall_s=0.1), Fault())
    assert result.status == "stalled" and result.final_time_s == 0.0 and why == ""
    assert result.message.startswith("building took 0.3")
    assert "over the run's wall-time budget of 0.1 s: nothing was simulated" in result.message
    assert result.context is not None and result.wall_time_s >= 0.3


def test_compiling_counts_against_the_wall_budget_too(monkeypatch):
    import exo_drake.compiler.built as compiler_built

    def slow_compile(built, **options):
        time.sleep(0.15)

    monkeypatch.setattr(compiler_built, "compile_built", slow_compile)
    _, result, _ = simulate_run(_slow_loop(compiled=True),
                                _SlowBuildScenario(max_wall_s=0.1), Fault())
    assert result.status == "stalled"
    assert result.message.startswith("building and compiling took")


def test_the_simulation_gets_what_building_left_of_the_wall_budget(monkeypatch):
    import exo_drake.simulation as simulation
    given = []
    real = simulation.simulate

    def spy(diagram, duration_s, **options):
        given.append(options["max_wall_s"])
        return real(diagram, duration_s, **options)

    monkeypatch.setattr(simulation, "simulate", spy)
    _, result, _ = simulate_run(_slow_loop(compiled=False),
                                _SlowBuildScenario(build_s=0.1, max_wall_s=0.5), Fault())
    assert result.ok and len(given) == 1 and 0.0 < given[0] <= 0.4
