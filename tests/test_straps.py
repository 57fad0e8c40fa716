"""The straps between the exoskeleton and the human limb (Zhang et al. 2022 eqs (6)-(8), with
damping): their equation, scalar conversion and compiled form."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

from exo_drake.compiler import compile_diagram
from exo_drake.robot.straps import StrapParams, add_straps, strap_gain
from exo_drake.simulation import simulate

EXO, HUMAN = np.array([0.2, -0.4, 1.0, 0.5]), np.array([0.35, -0.1, 0.2, 1.5])


def _straps(params=StrapParams(), exo=EXO, human=HUMAN):
    builder = DiagramBuilder()
    sources = [builder.AddSystem(ConstantVectorSource(x)) for x in (exo, human)]
    strap, reaction = add_straps(builder, *(s.get_output_port() for s in sources), params)
    builder.ExportOutput(strap, "strap")
    builder.ExportOutput(reaction, "reaction")
    return builder.Build()


def test_strap_torque_is_stiffness_and_damping_of_the_joint_differences():
    """tau_strap = K (q_h - q_e) + D (v_h - v_e) on the exoskeleton, -tau_strap on the human."""
    p = StrapParams(stiffness_Nm_per_rad=17.0, damping_Nms_per_rad=0.5)
    diagram = _straps(p)
    context = diagram.CreateDefaultContext()
    expected = 17.0 * (HUMAN[:2] - EXO[:2]) + 0.5 * (HUMAN[2:] - EXO[2:])
    np.testing.assert_allclose(diagram.GetOutputPort("strap").Eval(context), expected, rtol=1e-15)
    np.testing.assert_allclose(diagram.GetOutputPort("reaction").Eval(context), -expected,
                               rtol=1e-15)
    np.testing.assert_allclose(strap_gain(p) @ np.concatenate([EXO, HUMAN]), expected, rtol=1e-15)
    with pytest.raises(ValueError, match="stiffness"):
        StrapParams(stiffness_Nm_per_rad=0.0)


def test_straps_convert_to_autodiff_and_symbolic():
    diagram = _straps()
    expected = diagram.GetOutputPort("strap").Eval(diagram.CreateDefaultContext())
    for converted in (diagram.ToAutoDiffXd(), diagram.ToSymbolic()):
        out = converted.GetOutputPort("strap").Eval(converted.CreateDefaultContext())
        values = [y.value() if hasattr(y, "value") else y.Evaluate() for y in out]
        np.testing.assert_allclose(values, expected, rtol=1e-15)


def test_straps_are_fused_between_the_blocks_that_read_them():
    """The straps' Multiplexer, MatrixGain and Gain join a compiled group whose discrete block
    (the user's PD) reads the strap torque and its reaction; the logs equal the modular ones."""
    from test_compiler import DiscretePD

    builder = DiagramBuilder()
    exo = builder.AddNamedSystem("exo", Sine([0.3] * 4, [2.0, 3.0, 2.0, 3.0], [0.0, 1.0, 1.6, 2.6],
                                             4))
    human = builder.AddNamedSystem("human", ConstantVectorSource(HUMAN))
    strap, reaction = add_straps(builder, exo.get_output_port(0), human.get_output_port())
    pd = builder.AddNamedSystem("pd", DiscretePD())
    builder.Connect(strap, pd.GetInputPort("error"))
    builder.Connect(reaction, pd.GetInputPort("error_rate"))
    LogVectorOutput(pd.GetOutputPort("torque"), builder, 1e-3).set_name("log")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    dispositions = {e.system.rsplit("::", 1)[-1]: e.disposition for e in compiled.report.entries}
    assert all(dispositions[n] == "fused" for n in ("strap_states", "straps", "strap_reaction"))

    def log(d):
        result = simulate(d, 0.3)
        assert result.ok
        return next(s for s in d.GetSystems() if s.get_name() == "log").FindLog(
            result.context).data()
    modular = log(diagram)
    assert np.abs(modular).max() > 1.0
    np.testing.assert_allclose(log(compiled.diagram), modular, rtol=0, atol=1e-12)
