import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from exo_drake.studies.loops import Loop, get_loop
from exo_drake.studies.stability import (
    full_state,
    loop_stability,
    lower_limb_point,
    one_period_map,
    set_full_state,
    upper_limb_point,
)
from exo_drake.experiments.upper_limb import UpperLimbScenario, build_upper_limb

pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")
ROOT = Path(__file__).resolve().parent.parent


def rest_loop(**kw):
    s = UpperLimbScenario(duration_s=2.0, use_deadzone=False, disturbance_amplitude_Nm=0.0, **kw)
    s = dataclasses.replace(s, controller=dataclasses.replace(s.controller, learning=False))
    return s, build_upper_limb(s, human_source="constant", desired_posture=[0.0, 0.0])


def test_one_period_jacobian_matches_finite_differences():
    s, built = rest_loop()
    d = built.diagram
    ctx = d.CreateDefaultContext()
    x0 = full_state(ctx)
    x0[:4] = [0.01, -0.02, 0.05, 0.03]
    set_full_state(ctx, x0)
    keep = np.arange(12)
    _, J = one_period_map(d, ctx, 1e-3, 8, keep)
    from pydrake.systems.analysis import ResetIntegratorFromFlags

    def F(x):
        c = d.CreateDefaultContext()
        set_full_state(c, x)
        sim = Simulator(d, c)
        ResetIntegratorFromFlags(sim, "runge_kutta3", 1e-3 / 8).set_fixed_step_mode(True)
        sim.AdvanceTo(1e-3)
        return full_state(sim.get_context())
    h = 1e-7
    for i in (0, 3, 5, 10):
        e = np.zeros(x0.size)
        e[i] = h
        fd = (F(x0 + e) - F(x0 - e)) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-4, atol=1e-4 * max(1, np.abs(fd).max()))


def perturbation_growth(built, start=0.05, end=0.15):
    """Growth of a 1e-9 rad perturbation of the nonlinear loop from ``start`` to ``end`` (s),
    small enough that the loop stays in its linear range."""
    d = built.diagram
    ctx = d.CreateDefaultContext()
    x = full_state(ctx)
    x[0] = 1e-9
    set_full_state(ctx, x)
    sim = Simulator(d, ctx)
    sim.AdvanceTo(start)
    early = np.abs(full_state(sim.get_context())[:4]).max()
    sim.AdvanceTo(end)
    late = np.abs(full_state(sim.get_context())[:4]).max()
    assert late < 1e-3   # still linear
    return late / early


def test_paper_loop_is_classified_stable_and_a_perturbation_decays():
    r = upper_limb_point(UpperLimbScenario())
    assert r.stable and r.spectral_radius < 1.0 and r.equilibrium_residual == 0.0
    _, built = rest_loop()
    assert perturbation_growth(built) < 1.0


def test_loop_without_motor_inertia_is_classified_unstable_and_a_perturbation_grows():
    r = upper_limb_point(UpperLimbScenario(rotor_inertia_scale=0.0))
    assert not r.stable and r.spectral_radius > 1.001
    _, built = rest_loop(rotor_inertia_scale=0.0)
    growth = perturbation_growth(built)
    expected = r.spectral_radius ** 100   # 0.1 s of 1 kHz samples
    assert growth > 10.0 and expected / 3 < growth < expected * 3


def test_weights_as_state_and_lower_limb_points():
    r = upper_limb_point(UpperLimbScenario(), weights="state")
    assert r.n_states == 652 and r.stable
    # The slowest mode is W_tau's leakage: 1 - T Gamma_tau theta_tau = 1 - 1e-7.
    assert r.spectral_radius == pytest.approx(1 - 1e-3 * 1e-3 * 0.1, abs=1e-10)
    for kind in ("torque_feedback", "impedance"):
        p = lower_limb_point(kind)
        assert p.stable and p.accumulators > 0


def test_script_writes_maps_and_theorem1(tmp_path):
    cfg = tmp_path / "study.yaml"
    cfg.write_text("points: 2\nrotor_scale_values: [0.0, 1.0]\nsettle_s: 0.5\n")
    out = tmp_path / "out"
    subprocess.run([sys.executable, str(ROOT / "analysis/stability.py"), "--out",
                    str(out), "--config", str(cfg)], check=True, capture_output=True,
                   timeout=300)
    data = json.loads((out / "stability.json").read_text())
    t1 = data["theorem1"]
    assert t1["satisfied"] is False
    assert t1["conditions"]["K2 - 7/2 I > 0"]["margin"] == pytest.approx(-0.986)
    sweep = data["sweep_rotor_inertia_epsilon"]
    assert np.array(sweep["stable"]).shape == (2, 2)
    assert data["operating_points"]["upper_limb_rest_frozen_weights"]["stable"]
    for name in ("stability_K2_epsilon.png", "stability_inertia_epsilon.png"):
        assert (out / name).stat().st_size > 0


def test_an_interrupted_sweep_keeps_what_it_finished_marked_partial(tmp_path):
    """SIGINT during the sweeps: exit 130, stability.json holds Theorem 1 and the operating
    points with complete: false (it kept nothing)."""
    import os
    import signal
    import time
    cfg = tmp_path / "study.yaml"
    cfg.write_text("points: 6\nsettle_s: 0.5\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(ROOT / "analysis/stability.py"), "--out",
                             str(out), "--config", str(cfg)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for line in proc.stdout:                        # the operating points are done
        if line.startswith("sweeping K2"):
            break
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    data = json.loads((out / "stability.json").read_text())
    assert data["complete"] is False and "theorem1" in data and "operating_points" in data
    assert "sweep_rotor_inertia_epsilon" not in data


# ---- any loop: ``loop_stability`` and ``exo-drake stability --loop`` ----

A_TINY = np.array([[0.6, 0.5], [-0.4, 0.7]])
"""x+ = A x of the tiny loop: complex eigenvalues of modulus sqrt(0.62) = 0.787."""


@dataclasses.dataclass(frozen=True)
class TinyScenario:
    """x+ = A_TINY x every ``period_s`` (0: continuous x' = (A - I) x); with ``slow_period_s``
    a second, independent y+ = 0.5 y at that period; ``opaque``: a Python system (no AutoDiff);
    ``gain``: A_TINY scaled."""

    duration_s: float = 0.01
    period_s: float = 1e-3
    gain: float = 1.0
    slow_period_s: float = 0.0
    opaque: bool = False


def _build_tiny(s, fault):
    from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
    from pydrake.systems.primitives import LinearSystem, LogVectorOutput

    from exo_drake.simulation import Built
    builder = DiagramBuilder()
    none = np.zeros((2, 0))
    A = s.gain * A_TINY if s.period_s else A_TINY - np.eye(2)
    fast = builder.AddNamedSystem("fast", LinearSystem(A, none, np.eye(2), np.zeros((2, 0)),
                                                       s.period_s))
    if s.slow_period_s:
        builder.AddNamedSystem("slow", LinearSystem([[0.5]], np.zeros((1, 0)), [[1.0]],
                                                    np.zeros((1, 0)), s.slow_period_s))
    if s.opaque:
        class Opaque(LeafSystem):
            def __init__(self):
                super().__init__()
                self.DeclareVectorInputPort("u", BasicVector(2))
        opaque = builder.AddNamedSystem("opaque", Opaque())
        builder.Connect(fast.get_output_port(), opaque.get_input_port())
    logger = LogVectorOutput(fast.get_output_port(), builder, 1e-3)
    return Built(builder.Build(), {"fast": fast}, {"x": logger})


def _tiny_context(built, s):
    ctx = built.diagram.CreateDefaultContext()
    fast = built.systems["fast"].GetMyMutableContextFromRoot(ctx)
    x0 = [1.0, -0.5]
    if s.period_s:
        fast.SetDiscreteState(x0)
    else:
        fast.SetContinuousState(x0)
    return ctx


def _tiny_metrics(built, result, s):
    return {"status": result.status}


TINY_LOOP = Loop(name="tiny_linear", scenario=TinyScenario, build=_build_tiny,
                 initial_context=_tiny_context, metrics=_tiny_metrics, compiled=False)


def test_a_linear_loops_radius_is_that_of_its_matrix_over_the_common_period():
    """x+ = A x sampled at 1 ms: the radius is max |eig(A)|; beside y+ = 0.5 y at 2 ms the map
    runs over their common 2 ms, and the radius is max(|eig(A^2)|, 0.5) (numpy's)."""
    r = loop_stability(TINY_LOOP)
    assert r["time_invariant"] and r["stable"] and r["period_s"] == 1e-3
    assert r["spectral_radius"] == pytest.approx(np.max(np.abs(np.linalg.eigvals(A_TINY))),
                                                 abs=1e-12)
    assert r["equilibrium_residual"] < 1e-12 and r["n_states"] == 2
    assert "certifies" in r["reading"]
    r = loop_stability(TINY_LOOP, TinyScenario(slow_period_s=2e-3))
    assert r["period_s"] == 2e-3 and r["update_periods_s"] == [1e-3, 2e-3]
    expected = max(np.max(np.abs(np.linalg.eigvals(A_TINY @ A_TINY))), 0.5)
    assert r["spectral_radius"] == pytest.approx(expected, abs=1e-12)
    assert sorted(r["dominant_eigenvalues_abs"], reverse=True) == r["dominant_eigenvalues_abs"]
    r = loop_stability(TINY_LOOP, TinyScenario(gain=1.5))     # unstable: x = 0 still a fixed point
    assert r["stable"] is False and r["spectral_radius"] == pytest.approx(
        1.5 * np.sqrt(0.62), abs=1e-12)


def test_a_loop_without_periodic_update_or_autodiff_is_one_line_naming_it():
    with pytest.raises(ValueError, match="the tiny_linear loop has no periodic discrete update"):
        loop_stability(TINY_LOOP, TinyScenario(period_s=0.0))
    with pytest.raises(ValueError, match=r"the tiny_linear loop cannot be linearised: its system "
                                         r"'opaque' \(Opaque\) does not convert to AutoDiffXd"):
        loop_stability(TINY_LOOP, TinyScenario(opaque=True))
    with pytest.raises(ValueError, match="cannot be linearised: its system 'controller'"):
        loop_stability(get_loop("lower_limb"), settle_s=0.0)


def test_stability_of_the_user_loop_names_it_time_varying(tmp_path, capsys):
    """examples/user_loop.py's loop tracks a Sine: linearised along its trajectory, its radius
    is finite and reported as a contraction measure at t, not as stable; the module reference
    (user_loop:LOOP, examples/ on sys.path) gives the same figures."""
    from exo_drake.cli import main
    out = tmp_path / "out"
    ref = f"{ROOT / 'examples' / 'user_loop.py'}:LOOP"
    assert main(["stability", "--loop", ref, "--settle-s", "0.05", "--out", str(out)]) == 0
    data = json.loads((out / "stability.json").read_text())
    r = data["loop_stability"]
    assert data["complete"] and r["loop"] == "user_loop" and r["period_s"] == 1e-3
    assert np.isfinite(r["spectral_radius"]) and r["n_states"] > 600
    assert r["time_invariant"] is False and r["stable"] is None
    assert "desired (Sine)" in r["time_sources"] and "not a stability" in r["reading"]
    assert r["t_s"] == pytest.approx(0.05)
    text = capsys.readouterr().out
    assert "time-varying: no verdict" in text and "not a stability (Floquet) certificate" in text
    assert "--loop " + ref in (out / "scenario.yaml").read_text()
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        again = loop_stability(get_loop("user_loop:LOOP"), settle_s=0.05)
    finally:
        sys.path.remove(str(ROOT / "examples"))
    assert again["spectral_radius"] == r["spectral_radius"]


def test_stability_loop_bad_reference_and_misplaced_option_are_one_line(tmp_path, capsys):
    from exo_drake.cli import main
    from exo_drake.cli_support import run_main
    assert run_main(lambda _: main(["stability", "--loop", "no_such_loop", "--out",
                                    str(tmp_path / "a")])) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'no_such_loop' is not registered" in err
    assert run_main(lambda _: main(["stability", "--settle-s", "1", "--out",
                                    str(tmp_path / "b")])) == 2
    assert "--settle-s applies to --loop only" in capsys.readouterr().err
    assert run_main(lambda _: main(["stability", "--loop", "lower_limb", "--out",
                                    str(tmp_path / "c")])) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "the lower_limb loop cannot be linearised" in err
    assert not (tmp_path / "c").exists()
