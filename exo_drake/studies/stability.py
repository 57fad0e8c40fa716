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
from pydrake.systems.framework import Diagram

from exo_drake.faults import Fault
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

    Simulates ``settle_s`` seconds (fixed-step, as ``one_period_map``) from ``context``, restarts
    the clock at 0 (the loops linearised here are time-invariant: held posture, no disturbance;
    parameters stay those of ``context``) and refines with Newton steps on the one-period map
    over the ``keep`` states (``refine_equilibrium``).
    """
    simulator = _fixed_step_simulator(diagram, context.Clone(), period, substeps)
    simulator.AdvanceTo(round(settle_s / period) * period)
    settled = simulator.get_context().Clone()
    settled.SetTime(0.0)
    return refine_equilibrium(diagram, settled, period, keep=keep, substeps=substeps,
                              newton_steps=newton_steps)


def refine_equilibrium(diagram, context, period: float, *, keep=None, substeps: int = 8,
                       newton_steps: int = 4):
    """A copy of ``context`` whose state is refined towards a fixed point of the one-period map
    (period s) by Newton steps over the ``keep`` states (default: all); stops once the residual
    is below 1e-12."""
    x = full_state(context)
    ctx = context.Clone()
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


# ---- any registered loop (``exo-drake stability --loop``) ----

MAX_PERIOD_MULTIPLE = 1000
"""The longest one-period map ``control_period`` accepts, in multiples of the shortest period."""
DOMINANT = 6
"""How many eigenvalues (largest modulus first) a loop's report lists as dominant."""


def leaf_systems(diagram):
    """Every leaf system of ``diagram``, sub-diagrams opened, in the diagrams' order."""
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            yield from leaf_systems(system)
        else:
            yield system


def control_period(diagram, name: str) -> tuple[float, list[float]]:
    """(T, periods): the period T (s) of ``diagram``'s one-period map and the distinct periods
    (s) of its leaves' periodic discrete updates.

    T is the smallest period when every update shares it (the usual single-rate loop); with
    several rates it is their common period, the smallest multiple of the shortest one that
    every period divides (1/1024 s and 1/1000 s: 1/8 s), since only over a whole common period
    does the map repeat. Raises ValueError naming the loop ``name`` when it has no periodic
    discrete update, when a system's updates have no single period, or when the rates have no
    common period within ``MAX_PERIOD_MULTIPLE`` shortest periods."""
    unique = diagram.GetUniquePeriodicDiscreteUpdateAttribute()
    if unique is not None:
        return float(unique.period_sec()), [float(unique.period_sec())]
    periods = set()
    for leaf in leaf_systems(diagram):
        if not leaf.num_discrete_state_groups():
            continue
        attribute = leaf.GetUniquePeriodicDiscreteUpdateAttribute()
        if attribute is None:
            raise ValueError(f"the {name} loop's system {leaf.get_name()!r} "
                             f"({type(leaf).__name__}) has discrete state without a single "
                             f"periodic update: its one-period map is not defined")
        periods.add(float(attribute.period_sec()))
    if not periods:
        raise ValueError(f"the {name} loop has no periodic discrete update: stability "
                         f"linearises the one-period map of a sampled loop (a controller "
                         f"updated every T s)")
    shortest = min(periods)
    for m in range(1, MAX_PERIOD_MULTIPLE + 1):
        T = m * shortest
        if all(abs(T / p - round(T / p)) < 1e-9 * T / p for p in periods):
            return T, sorted(periods)
    raise ValueError(f"the {name} loop's update periods {sorted(periods)} s have no common "
                     f"period within {MAX_PERIOD_MULTIPLE} x {shortest:g} s")


def check_autodiff(diagram, name: str) -> None:
    """Raises ValueError, one line naming the loop ``name`` and the first leaf system that does
    not convert to AutoDiffXd (and why), when ``diagram`` does not convert."""
    try:
        diagram.ToAutoDiffXd()
        return
    except Exception as err:  # noqa: BLE001 - any failure becomes the one line below
        whole = err
    for leaf in leaf_systems(diagram):
        try:
            leaf.ToAutoDiffXd()
        except Exception as err:  # noqa: BLE001
            why = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ValueError(f"the {name} loop cannot be linearised: its system "
                             f"{leaf.get_name()!r} ({type(leaf).__name__}) does not convert to "
                             f"AutoDiffXd ({why})") from None
    why = str(whole).strip().splitlines()[0] if str(whole).strip() else type(whole).__name__
    raise ValueError(f"the {name} loop's diagram does not convert to AutoDiffXd ({why})")


def _vector_ports(context, ports) -> np.ndarray:
    """The values of the vector-valued ``ports`` in ``context`` (unconnected inputs skipped),
    concatenated."""
    from pydrake.systems.framework import PortDataType
    values = [np.atleast_1d(np.asarray(port.Eval(context), float)) for port in ports
              if port.get_data_type() == PortDataType.kVectorValued
              and (not hasattr(port, "HasValue") or port.HasValue(context))]
    return np.concatenate(values) if values else np.zeros(0)


def time_sources(diagram, context, shift_s: float) -> list[str]:
    """The leaf systems whose (vector) outputs change when the clock of ``context`` moves by
    ``shift_s`` while their inputs stay the same: the loop's sources that depend on time (a
    ``Sine`` reference, a trajectory), as "name (Type)"."""
    later = context.Clone()
    later.SetTime(context.get_time() + shift_s)
    found = []
    for leaf in leaf_systems(diagram):
        ins = [leaf.get_input_port(i) for i in range(leaf.num_input_ports())]
        outs = [leaf.get_output_port(i) for i in range(leaf.num_output_ports())]
        a, b = (leaf.GetMyContextFromRoot(c) for c in (context, later))
        if not np.array_equal(_vector_ports(a, ins), _vector_ports(b, ins)):
            continue
        if not np.array_equal(_vector_ports(a, outs), _vector_ports(b, outs)):
            found.append(f"{leaf.get_name()} ({type(leaf).__name__})")
    return found


def map_time_dependence(diagram, context, period: float, substeps: int = 8) -> float:
    """How much the one-period map from ``context``'s state depends on the clock: the largest
    |F_t(x) - F_t'(x)| / (1 + |F_t(x)|) over two later starts t' (whole periods after t, about
    0.27 s and 1.41 s). 0 for a time-invariant loop (round-off at most)."""
    def step(t):
        ctx = context.Clone()
        ctx.SetTime(t)
        simulator = _fixed_step_simulator(diagram, ctx, period, substeps)
        simulator.AdvanceTo(t + period)
        return full_state(simulator.get_context())
    t0 = context.get_time()
    x1 = step(t0)
    shifts = (max(1, round(0.2718 / period)) * period, max(2, round(1.4142 / period)) * period)
    return max(float(np.max(np.abs(step(t0 + d) - x1), initial=0.0)
                     / (1.0 + np.max(np.abs(x1), initial=0.0))) for d in shifts)


def check_loop(loop, scenario=None) -> float:
    """The period T (s) of ``loop``'s one-period map on ``scenario`` (default: its default),
    after the checks ``loop_stability`` makes before simulating (``control_period``,
    ``check_autodiff``): a caller refuses a loop before it writes anything."""
    s = loop.scenario() if scenario is None else scenario
    diagram = loop.build(s, Fault()).diagram
    period, _ = control_period(diagram, loop.name)
    check_autodiff(diagram, loop.name)
    return period


TIME_INVARIANT_TOLERANCE = 1e-10
"""``map_time_dependence`` above this: the loop is time-varying."""
EQUILIBRIUM_TOLERANCE = 1e-8
"""A time-invariant loop's refined state is an equilibrium when it moves less than this
(relative to 1 + its largest entry) over one period; otherwise no verdict is given."""


def loop_stability(loop, scenario=None, *, settle_s: float | None = None,
                   substeps: int = 8) -> dict:
    """Local stability of any registered ``loop`` (an ``exo_drake.studies.loops.Loop``) on its
    ``scenario`` (default: the loop's default scenario), nominal (no fault).

    Builds ``loop.build(scenario, Fault())``, starts from ``loop.initial_context``, finds the
    control period T (``control_period``), simulates ``settle_s`` s (default: the loop's
    duration; rounded to whole periods) with fixed-step RK3 (``substeps`` steps per shortest
    update period, the report's ``substeps`` per T) and linearises the one-period map
    x(t) -> x(t + T) there by AutoDiff (``local_stability``).

    Time-invariant loop (the one-period map does not depend on the clock, ``map_time_dependence``):
    the settled state is refined to a fixed point by Newton steps, and a spectral radius below
    one certifies local (exponential) stability of that equilibrium.

    Time-varying loop (a source depends on time: a ``Sine`` reference, a trajectory): there is no
    equilibrium, and the Jacobian of one period's map at one instant is no stability
    certificate (a periodic loop's is the product over a whole period of the reference, its
    Floquet multipliers; a loop can contract at every instant of one sample and still not be
    stable, or the reverse). Such a loop is linearised as it is, along its trajectory at
    t = settle_s, with the time-varying inputs as they are: the radius is then a local
    contraction measure of one period at t, reported as such (``reading``), never as stable or
    unstable; ``equilibrium_residual`` is then the state's motion over that period. The same
    holds for a time-invariant loop whose state Newton's steps leave moving by more than
    ``EQUILIBRIUM_TOLERANCE`` per period (a limit cycle, a loop still drifting).

    Returns a plain dict: the loop, T and the update periods (s), t (s), ``time_invariant``,
    ``time_sources`` and ``time_dependence``, ``reading``, the spectral radius, the dominant
    eigenvalues (``DOMINANT``, largest modulus first) and ``LocalStability.as_dict``'s fields
    (``stable`` is None where no verdict is given: a time-varying loop, no equilibrium).
    Raises ValueError naming the loop when it has no periodic update or does not convert to
    AutoDiffXd."""
    s = loop.scenario() if scenario is None else scenario
    built = loop.build(s, Fault())
    diagram = built.diagram
    period, periods = control_period(diagram, loop.name)
    check_autodiff(diagram, loop.name)
    substeps *= round(period / periods[0])      # steps of the shortest period / substeps
    settle_s = loop.duration_s(s) if settle_s is None else float(settle_s)
    if not np.isfinite(settle_s) or settle_s < 0:
        raise ValueError(f"settle_s={settle_s!r} must be 0 or more (s)")
    simulator = _fixed_step_simulator(diagram, loop.initial_context(built, s).Clone(), period,
                                      substeps)
    simulator.AdvanceTo(round(settle_s / period) * period)
    ctx = simulator.get_context().Clone()
    dependence = map_time_dependence(diagram, ctx, period, substeps)
    invariant = dependence <= TIME_INVARIANT_TOLERANCE
    if invariant:
        ctx.SetTime(0.0)
        ctx = refine_equilibrium(diagram, ctx, period, substeps=substeps)
    t = ctx.get_time() if not invariant else round(settle_s / period) * period
    r = local_stability(diagram, ctx, period, substeps=substeps)
    order = np.argsort(-np.abs(r.eigenvalues), kind="stable")[:DOMINANT]
    dominant = r.eigenvalues[order]
    at_rest = r.equilibrium_residual <= EQUILIBRIUM_TOLERANCE * (1.0 + np.max(
        np.abs(full_state(ctx)), initial=0.0))
    if invariant and at_rest:
        reading = (f"one-period map at its equilibrium (residual {r.equilibrium_residual:.2g}):"
                   f" the loop is time-invariant, a spectral radius below 1 certifies local "
                   f"stability of that equilibrium")
    elif invariant:
        reading = (f"one-period map of a time-invariant loop at a state that is no equilibrium "
                   f"(it moves {r.equilibrium_residual:.2g} per period after Newton's steps): "
                   f"a local contraction measure there, not a stability certificate")
    else:
        reading = (f"one-period map at t = {t:g} s along the trajectory of a time-varying loop:"
                   f" a local contraction measure over one period, not a stability (Floquet) "
                   f"certificate")
    out = r.as_dict() | {
        "loop": loop.name, "period_s": period, "update_periods_s": periods, "t_s": t,
        "settle_s": settle_s, "substeps": substeps, "time_invariant": bool(invariant),
        "time_dependence": dependence, "reading": reading,
        "time_sources": time_sources(diagram, ctx, 0.2718) if not invariant else [],
        "dominant_eigenvalues_real": dominant.real.tolist(),
        "dominant_eigenvalues_imag": dominant.imag.tolist(),
        "dominant_eigenvalues_abs": np.abs(dominant).tolist()}
    if not (invariant and at_rest):
        out["stable"] = None
    return out
