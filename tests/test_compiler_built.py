"""A built loop compiled (``exo_drake.compiler.built``): initial states set on the modular
diagram carry over, logs and member states read back by name, and the run is the same."""

from pathlib import Path

import numpy as np

from exo_drake.compiler.built import compile_built
from exo_drake.simulation import SlicedLogger, find_logs, simulate
from exo_drake.studies.loops import load_loop

LOOP = load_loop(f"{Path(__file__).resolve().parent.parent / 'examples' / 'user_loop.py'}:LOOP")


def _start(built):
    """The arm at rest off zero, and the user's PD holding a torque: states a default context
    does not have, set on the modular diagram."""
    context = built.diagram.CreateDefaultContext()
    plant = built.systems["plant"]
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), [0.02, 0.05])
    pd = built.systems["user_pd"]
    pd.GetMyMutableContextFromRoot(context).SetDiscreteState([0.2, -0.1])
    return context


def test_states_set_on_the_modular_diagram_carry_over_and_read_back():
    s = LOOP.scenario(duration_s=0.3)
    built = LOOP.build(s)
    built.loggers["q_shoulder"] = SlicedLogger(built.loggers["q"], 0, 1)
    fast = compile_built(built, block_s=s.log_period_s)
    assert fast.compiled.report.integrates               # the whole loop, plant inside
    start = fast.context_from(_start(built))
    np.testing.assert_array_equal(fast.state_of("plant", start), [0.02, 0.05, 0.0, 0.0])
    np.testing.assert_array_equal(fast.state_of("user_pd", start), [0.2, -0.1])
    modular, compiled = (simulate(built.diagram, 0.3, context=_start(built)),
                         simulate(fast.diagram, 0.3, context=start))
    logs = [find_logs(b, r.context) for b, r in ((built, modular), (fast, compiled))]
    for name in built.loggers:
        np.testing.assert_allclose(logs[1][name].data(), logs[0][name].data(), rtol=0,
                                   atol=1e-9, err_msg=name)
    assert logs[0]["q"].data()[0, 0] == 0.02              # the run started off zero
    for name in ("plant", "user_pd", "controller"):
        np.testing.assert_allclose(fast.state_of(name, compiled.context),
                                   built.state_of(name, modular.context), rtol=0, atol=1e-9)
    m0, m1 = (LOOP.metrics(b, r, s) for b, r in ((built, modular), (fast, compiled)))
    np.testing.assert_allclose(m1["rms_error_rad"], m0["rms_error_rad"], rtol=1e-9)


def test_a_kept_plant_gets_its_state_in_its_copy():
    """With steps shorter than the controller's period the group cannot integrate the plant
    (Drake would take two steps per period): the plant stays a Drake system, and its state is
    set in its copy."""
    s = LOOP.scenario(duration_s=0.05)
    built = LOOP.build(s)
    fast = compile_built(built, max_step_s=5e-4)
    assert not fast.compiled.report.integrates
    assert fast.systems["plant"] is not fast.compiled.group
    start = fast.context_from(_start(built))
    np.testing.assert_array_equal(fast.state_of("plant", start), [0.02, 0.05, 0.0, 0.0])
    np.testing.assert_array_equal(fast.state_of("user_pd", start), [0.2, -0.1])
    modular, compiled = (simulate(built.diagram, 0.05, context=_start(built), max_step_s=5e-4),
                         simulate(fast.diagram, 0.05, context=start, max_step_s=5e-4))
    np.testing.assert_allclose(fast.state_of("plant", compiled.context),
                               built.state_of("plant", modular.context), rtol=0, atol=1e-12)
