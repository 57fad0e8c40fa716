import pytest

from exo_drake.cli_support import RunStopped, partial_results_on_interrupt, run_main


def test_a_signal_between_runs_keeps_the_finished_ones_and_says_so(tmp_path, capsys):
    written = []

    def main(argv):
        with partial_results_on_interrupt(lambda: written.append("metrics"), tmp_path / "m.json"):
            raise KeyboardInterrupt("signal 15")      # as the handler raises outside a run

    assert run_main(main, []) == 130
    assert written == ["metrics"]
    assert capsys.readouterr().err.strip() == (
        f"interrupted: between runs; partial results in {tmp_path / 'm.json'}")


def test_other_endings_pass_through_unwritten(tmp_path):
    written = []
    with pytest.raises(RunStopped, match="diverged"):
        with partial_results_on_interrupt(lambda: written.append(1), tmp_path):
            raise RunStopped("diverged", "diverged at t=1")
    assert written == []


def test_a_signal_while_figures_are_drawn_says_the_metrics_are_written(capsys):
    from exo_drake.cli_support import figures_or_warning

    def draw():
        raise KeyboardInterrupt("SIGINT outside a simulation step")

    assert run_main(lambda argv: figures_or_warning(draw), []) == 130
    err = capsys.readouterr().err.strip()
    assert err.startswith("interrupted: while the figures were drawn") and "metrics" in err


def test_a_signal_outside_any_run_names_itself(capsys):
    def main(argv):
        raise KeyboardInterrupt("SIGTERM outside a simulation step")

    assert run_main(main, []) == 130
    assert capsys.readouterr().err.strip() == "interrupted: SIGTERM outside a simulation step"


def test_a_swallowed_or_converted_interrupt_is_never_exit_0_or_an_error(capsys):
    """``run_main`` counts the signals its handler takes: a main that returns normally after
    one (a library swallowed the KeyboardInterrupt) or raises another error is 130."""
    import os
    import signal
    import time

    def main(then):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
        except KeyboardInterrupt:
            if then == "convert":
                raise RuntimeError("wrapped by C++") from None
        return 0

    assert run_main(main, "swallow") == 130
    assert capsys.readouterr().err.strip() == ("interrupted: SIGTERM arrived and was swallowed "
                                               "on the way; the run's files may be incomplete")
    assert run_main(main, "convert") == 130
    assert capsys.readouterr().err.strip() == ("interrupted: SIGTERM (it surfaced as "
                                               "RuntimeError: wrapped by C++)")
    assert run_main(lambda argv: 0, []) == 0            # an earlier signal is not this run's
