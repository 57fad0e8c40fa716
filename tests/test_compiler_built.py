"""A built loop compiled (``exo_drake.compiler.built``): initial states set on the modular
diagram carry over, logs and member states read back by name, and the run is the same."""

from pathlib import Path

import dataclasses
import importlib

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, ZeroOrderHold

from exo_drake.compiler.built import compile_built, simulate_compiled
from exo_drake.compiler.system import FIX
from exo_drake.robot.plants import add_plant, upper_limb_params
from exo_drake.simulation import Built, SlicedLogger, find_logs, simulate
from exo_drake.studies.loops import get_loop, load_loop

LOOP = load_loop(f"{Path(__file__).resolve().parent.parent / 'examples' / 'user_loop.py'}:LOOP")
USER = importlib.import_module(LOOP.build.__module__)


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


def _held_loop():
    """The user's PD on the arm through a ``ZeroOrderHold`` (not compilable): the plant cannot
    join the group and stays a Drake system."""
    builder = DiagramBuilder()
    plant, _ = add_plant(builder, upper_limb_params(), with_scene_graph=False)
    split = builder.AddNamedSystem("split", Demultiplexer([2, 2]))
    builder.Connect(plant.get_state_output_port(), split.get_input_port())
    hold = builder.AddNamedSystem("hold", ZeroOrderHold(1e-3, 2))
    builder.Connect(split.get_output_port(0), hold.get_input_port())
    pd = builder.AddNamedSystem("user_pd", USER.DiscretePD())
    builder.Connect(hold.get_output_port(), pd.GetInputPort("error"))
    builder.Connect(split.get_output_port(1), pd.GetInputPort("error_rate"))
    builder.Connect(pd.GetOutputPort("torque"), plant.get_actuation_input_port())
    log = LogVectorOutput(split.get_output_port(0), builder, 0.01)
    return Built(builder.Build(), {"plant": plant, "user_pd": pd}, {"q": log})


def test_a_kept_plant_gets_its_state_in_its_copy():
    built = _held_loop()
    fast = compile_built(built)
    assert not fast.compiled.report.integrates
    assert fast.systems["plant"] is not fast.compiled.group
    start = fast.context_from(_start(built))
    np.testing.assert_array_equal(fast.state_of("plant", start), [0.02, 0.05, 0.0, 0.0])
    np.testing.assert_array_equal(fast.state_of("user_pd", start), [0.2, -0.1])
    modular, compiled = (simulate(built.diagram, 0.05, context=_start(built)),
                         simulate(fast.diagram, 0.05, context=start))
    np.testing.assert_allclose(fast.state_of("plant", compiled.context),
                               built.state_of("plant", modular.context), rtol=0, atol=1e-12)


def test_a_run_the_compiled_group_refuses_runs_modular_and_says_why():
    """Loggers every 10 ms read a group that advances 20 ms per update between its updates:
    the compiled run stops with its own error, and ``simulate_compiled`` runs the modular
    diagram instead, returning why."""
    s = LOOP.scenario(duration_s=0.1)
    built = LOOP.build(s)
    ran, result, why = simulate_compiled(built, 0.1, context=_start(built), block_s=0.02)
    assert ran is built and result.ok and FIX in why, why
    ran, result, why = simulate_compiled(built, 0.1, context=_start(built), block_s=0.01)
    assert ran is not built and result.ok and why == ""


def _shipped_cases():
    """(config name, loop, fault) for every shipped scenario and variant and, on the two main
    scenarios, every fault kind with its onset inside the short run."""
    from exo_drake.faults import Fault
    from exo_drake.models import packaged_configs
    cases = [(name, "lower_limb" if name.startswith("lower_limb") else "upper_limb", Fault())
             for name in packaged_configs() if name != "stiffness_calibration"]
    for kind in ("sensor_noise", "sensor_freeze", "actuator_loss", "electrode_dropout",
                 "electrode_saturation"):
        cases.append(("upper_limb", "upper_limb", Fault(kind, 1, 0.1234, 0.2, 0.01, 3)))
    for kind in ("sensor_noise", "sensor_freeze", "actuator_loss"):
        cases.append(("lower_limb", "lower_limb", Fault(kind, 0, 0.1234, 0.3, 0.01, 3)))
    return cases


@pytest.mark.filterwarnings("ignore:.*Assumption 3")     # the scenario's own deadzone range
@pytest.mark.parametrize("name, loop_name, fault", _shipped_cases(),
                         ids=lambda v: getattr(v, "kind", v))
def test_every_shipped_scenario_variant_and_fault_compiles_to_the_modular_logs(
        name, loop_name, fault):
    """Each shipped scenario, variant and fault, compiled whole (nothing left to Drake but
    the loggers), equals its modular diagram: joint angles within 1e-9 rad, every other log
    within 1e-9 of its own scale."""
    from exo_drake.models import packaged_configs
    from exo_drake.params import load_yaml
    loop = get_loop(loop_name)
    s = dataclasses.replace(load_yaml(loop.scenario, filename=packaged_configs()[name]),
                            **({"cycles": 1} if loop_name == "lower_limb" else
                               {"duration_s": 0.3}))
    built = loop.build(s, fault)
    fast = compile_built(built, block_s=loop.block_s(s))
    assert fast.compiled.report.integrates, fast.compiled.report
    duration = 0.3
    modular = simulate(built.diagram, duration, context=loop.initial_context(built, s))
    compiled = simulate(fast.diagram, duration,
                        context=fast.context_from(loop.initial_context(built, s)))
    assert modular.ok and compiled.ok, (modular.message, compiled.message)
    logs = [find_logs(b, r.context) for b, r in ((built, modular), (fast, compiled))]
    for key, log in logs[0].items():
        want, got = log.data(), logs[1][key].data()
        scale = 1.0 if key in ("state", "human_state") else max(1.0, np.max(np.abs(want)))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale, err_msg=key)
