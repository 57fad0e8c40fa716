import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LinearSystem

from exo_drake.simulation import simulate, write_diagram_svg, write_json


def unstable_system():
    builder = DiagramBuilder()
    builder.AddSystem(LinearSystem([[5.0]], np.zeros((1, 0)), np.zeros((0, 1)),
                                   np.zeros((0, 0))))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    ctx.SetContinuousState([1.0])
    return diagram, ctx


def test_monitor_stops_a_diverging_run_with_a_reason():
    diagram, ctx = unstable_system()
    result = simulate(diagram, 100.0, context=ctx, state_bound=1e3, check_every=1)
    assert result.status == "diverged" and "exceeds" in result.message
    assert result.final_time_s < 2.0 and not result.ok


def test_monitor_stops_a_stalled_run():
    diagram, ctx = unstable_system()
    result = simulate(diagram, 1e6, context=ctx, state_bound=1e300, max_wall_s=0.0,
                      check_every=1)
    assert result.status == "stalled" and "wall time" in result.message


def test_outputs(tmp_path):
    diagram, _ = unstable_system()
    svg = write_diagram_svg(diagram, tmp_path / "d" / "diagram.svg")
    assert svg.suffix == ".svg" and svg.read_text().lstrip().startswith("<?xml")
    path = write_json(tmp_path / "m.json", {"a": np.array([1.0, 2.0]), "b": np.float64(3)})
    assert path.read_text().replace(" ", "").replace("\n", "") == '{"a":[1.0,2.0],"b":3.0}'


def test_a_signal_during_a_simulation_stops_it_at_the_next_step():
    """Under interrupt_signals the handler never raises inside the simulation (an exception at
    an arbitrary point of compiled or C++ code would come back as a SystemError): the monitor
    ends the run with status interrupted and the loggers keep what was simulated."""
    import os
    import signal
    import threading

    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, Sine

    from exo_drake.cli_support import interrupt_signals
    from exo_drake.simulation import simulate

    builder = DiagramBuilder()
    sine = builder.AddSystem(Sine(1.0, 1.0, 0.0, 1))
    LogVectorOutput(sine.get_output_port(0), builder, 1e-3)
    diagram = builder.Build()
    timer = threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT))
    with interrupt_signals():
        timer.start()
        result = simulate(diagram, 1e6, max_step_s=1e-4)
    assert result.status == "interrupted" and 0.0 < result.final_time_s < 1e6
    assert "interrupted at simulated t=" in result.message


@pytest.mark.parametrize("kwargs, name", [
    ({"duration_s": float("nan")}, "duration_s"),
    ({"duration_s": -1.0}, "duration_s"),
    ({"duration_s": float("inf")}, "duration_s"),
    ({"state_bound": float("nan")}, "state_bound"),
    ({"state_bound": 0.0}, "state_bound"),
    ({"check_every": 0}, "check_every"),
    ({"check_every": 2.5}, "check_every"),
    ({"max_wall_s": -1.0}, "max_wall_s"),
    ({"max_step_s": float("nan")}, "max_step_s"),
    ({"accuracy": 0.0}, "accuracy"),
])
def test_bad_arguments_are_value_errors_naming_the_argument(kwargs, name):
    """Not a Drake assertion (which exits the process) and not a silently disabled check."""
    diagram, ctx = unstable_system()
    args = {"duration_s": 1.0, **kwargs}
    duration = args.pop("duration_s")
    with pytest.raises(ValueError, match=f"^{name}="):
        simulate(diagram, duration, context=ctx, **args)


def test_a_file_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    """A failing write (a full disk, faked) leaves the earlier file as it was and no partial
    file beside it."""
    import os

    from exo_drake.simulation import write_whole

    target = write_json(tmp_path / "metrics.json", {"status": "ok"})
    before = target.read_bytes()
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask     # as open() makes files

    def full_disk(fd):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space"):
        write_whole(target, b"x" * 1000)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]
