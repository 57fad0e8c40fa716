"""Local stability of sampled closed loops: the Jacobian of the one-period map, by AutoDiff.

The papers' loops mix a continuous plant (and observer, reference model) with controllers sampled
at 1 kHz; Drake's ``Linearize`` handles a purely continuous or a purely discrete system, not the
mix. The exact discrete-time linearisation of such a loop is the Jacobian of the map
x(t0) -> x(t0 + T) over one control period T (the controller's update at t0, then the continuous
dynamics over the period). ``one_period_jacobian`` obtains it by simulating the AutoDiffXd-converted
diagram over one period with the state seeded as the independent variables; the loop is locally
stable about a periodic equilibrium when the spectral radius of that Jacobian is below one.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator_

from exo_drake.simulation import full_state, set_full_state


def state_indices_of(diagram, system, context=None) -> np.ndarray:
    """Indices, in ``full_state``, of ``system``'s own discrete state entries."""
    ctx = diagram.CreateDefaultContext() if context is None else context.Clone()
    sub = system.GetMyMutableContextFromRoot(ctx)
    for i in range(sub.num_discrete_state_groups()):
        n = sub.get_discrete_state(i).size()
        sub.SetDiscreteState(i, np.full(n, np.nan))
    return np.flatnonzero(np.isnan(full_state(ctx)))




def one_period_map(diagram, context, period: float, substeps: int = 8, seed_indices=None):
    """(F(x0), dF/dx0 restricted to ``seed_indices`` columns) over one period from ``context``.

    The continuous part is integrated by fixed-step RK3 with ``substeps`` steps per period; the
    same integrator gives the value, so an equilibrium residual and its Jacobian are consistent.
    """
    x0 = full_state(context)
    seed = np.arange(x0.size) if seed_indices is None else np.asarray(seed_indices)
    ad = diagram.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ctx.SetTimeStateAndParametersFrom(context)
    grad = np.zeros((x0.size, seed.size))
    grad[seed, np.arange(seed.size)] = 1.0
    x_ad = np.array([AutoDiffXd(v, g) for v, g in zip(x0, grad)])
    set_full_state(ctx, x_ad)
    simulator = Simulator_[AutoDiffXd](ad, ctx)
    integrator = ResetIntegratorFromFlags(simulator, "runge_kutta3", period / substeps)
    integrator.set_fixed_step_mode(True)
    simulator.Initialize()
    simulator.AdvanceTo(context.get_time() + period)
    x1 = full_state(simulator.get_context())
    return ExtractValue(x1).reshape(-1), ExtractGradient(x1)


@dataclasses.dataclass
class LocalStability:
    """The sampled loop's linearisation at one operating point."""

    eigenvalues: np.ndarray
    spectral_radius: float
    stable: bool
    equilibrium_residual: float
    """max |F(x*) - x*| over one period: how well x* is an equilibrium."""
    n_states: int
    accumulators: int = 0
    """States that integrate but feed nothing back (e.g. an error integral with Ki = 0): their
    eigenvalue is exactly 1 and says nothing about the loop, so they are left out of the radius."""

    def as_dict(self) -> dict:
        ev = self.eigenvalues
        return {"spectral_radius": self.spectral_radius, "stable": self.stable,
                "equilibrium_residual": self.equilibrium_residual, "n_states": self.n_states,
                "accumulator_states_left_out": self.accumulators,
                "eigenvalues_real": ev.real.tolist(), "eigenvalues_imag": ev.imag.tolist()}


def local_stability(diagram, context, period: float, *, exclude_indices=(), substeps: int = 8,
                    tolerance: float = 1e-9) -> LocalStability:
    """Spectral radius of the one-period Jacobian at ``context``'s state (an equilibrium).

    ``exclude_indices``: state entries held fixed (e.g. frozen network weights, or states that the
    loop never changes, such as those of constant sources); they are removed from the Jacobian.
    """
    x0 = full_state(context)
    keep = np.setdiff1d(np.arange(x0.size), np.asarray(exclude_indices, dtype=int))
    x1, J = one_period_map(diagram, context, period, substeps, keep)
    A = J[keep]
    unit = np.eye(keep.size)
    passive = np.all(np.abs(A - unit) < 1e-12, axis=0)
    A = A[np.ix_(~passive, ~passive)]
    ev = np.linalg.eigvals(A)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    return LocalStability(ev, rho, rho < 1.0 - tolerance, float(np.max(np.abs(x1 - x0))),
                          int(A.shape[0]), int(passive.sum()))


def _fixed_step_simulator(diagram, context, period: float, substeps: int):
    from pydrake.systems.analysis import Simulator
    simulator = Simulator(diagram, context)
    ResetIntegratorFromFlags(simulator, "runge_kutta3", period / substeps).set_fixed_step_mode(
        True)
    return simulator


def settle_to_equilibrium(diagram, context, period: float, settle_s: float, *, keep=None,
                          substeps: int = 8, newton_steps: int = 4):
    """A context at time 0 holding a periodic equilibrium near where the loop settles.

    Simulates ``settle_s`` seconds (fixed-step, as ``one_period_map``), restarts the clock at 0
    (the loops linearised here are time-invariant: held posture, no disturbance) and refines with
    Newton steps on the one-period map over the ``keep`` states.
    """
    simulator = _fixed_step_simulator(diagram, context.Clone(), period, substeps)
    simulator.AdvanceTo(round(settle_s / period) * period)
    x = full_state(simulator.get_context())
    ctx = diagram.CreateDefaultContext()
    keep = np.arange(x.size) if keep is None else np.asarray(keep)
    for _ in range(newton_steps):
        set_full_state(ctx, x)
        x1, J = one_period_map(diagram, ctx, period, substeps, keep)
        r = (x1 - x)[keep]
        if np.max(np.abs(r)) < 1e-12:
            break
        step = np.linalg.lstsq(J[keep] - np.eye(keep.size), -r, rcond=None)[0]
        x = x.copy()
        x[keep] += step
    set_full_state(ctx, x)
    return ctx


def upper_limb_point(scenario=None, *, posture=(0.0, 0.0), weights: str = "frozen",
                     settle_s: float = 0.0) -> LocalStability:
    """Section V's loop linearised at a held posture (sEMG chain replaced by its relaxed level).

    The deadzone is taken out: at a rest point the command sits inside the dead band, where the
    linearisation has zero gain and says nothing about the loop around it (the deadzone's slope
    outside the band is about 1). ``weights``: ``"frozen"`` (W held, learning off, not in the
    state) or ``"state"`` (the 640 weights are states of the linearisation). The disturbance is off.
    """
    from exo_drake.experiments.upper_limb import UpperLimbScenario, build_upper_limb

    s = scenario if scenario is not None else UpperLimbScenario()
    frozen = weights == "frozen"
    s = dataclasses.replace(s, use_deadzone=False, disturbance_amplitude_Nm=0.0,
                            controller=dataclasses.replace(s.controller, learning=not frozen))
    built = build_upper_limb(s, human_source="constant", desired_posture=list(posture))
    diagram = built.diagram
    ctx = diagram.CreateDefaultContext()
    controller = built.systems["controller"]
    weight_idx = state_indices_of(diagram, controller, ctx)[2:]
    exclude = weight_idx if frozen else []
    keep = np.setdiff1d(np.arange(full_state(ctx).size), exclude)
    if settle_s > 0:
        ctx = settle_to_equilibrium(diagram, ctx, s.controller.period_s, settle_s, keep=keep)
    return local_stability(diagram, ctx, s.controller.period_s, exclude_indices=exclude)


def lower_limb_point(kind: str, scenario=None, posture=(0.0, 0.0)) -> LocalStability:
    """Zhang et al.'s loop with a smooth controller, linearised with the leg held at ``posture``.

    At the hanging posture (default) gravity, friction and the model-based feed-forward all vanish,
    so the origin is an exact equilibrium. The safety supervisor (on/off) is left out.
    """
    from exo_drake.experiments.lower_limb import LowerLimbScenario, build_lower_limb, set_posture

    s = scenario if scenario is not None else LowerLimbScenario(cycles=1)
    s = dataclasses.replace(s, disturbance_amplitude_Nm=0.0)
    built = build_lower_limb(s, kind, desired_posture=list(posture), with_safety=False)
    ctx = built.diagram.CreateDefaultContext()
    set_posture(built, ctx, posture)
    return local_stability(built.diagram, ctx, s.controller.period_s)


def sweep(evaluate, xs, ys) -> dict:
    """``evaluate(x, y) -> LocalStability`` over a grid; returns the grid and its flags."""
    rho = np.array([[evaluate(x, y).spectral_radius for x in xs] for y in ys])
    return {"x": list(map(float, xs)), "y": list(map(float, ys)),
            "spectral_radius": rho.tolist(), "stable": (rho < 1.0).tolist()}
