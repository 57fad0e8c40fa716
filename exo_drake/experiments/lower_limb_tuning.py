"""The even-handed tuning of the four lower-limb controllers' free gains (one procedure for all).

Each controller has one free scalar that Table II does not fix: the torque feedback's gain scale
g (its Kp, Ki, Kd are g x Table II's), and the impedance family's inner-loop bandwidth (which
sets Kp0, Kd0 from the controller's model). Every controller gets it from the same optimisation:
a grid search minimising the larger of the two joints' RMS exoskeleton-human errors on a nominal
case that is not the evaluation case: a healthy subject (strength 1), the Slow gait, no model
error, no friction, no disturbance, one cycle. A run that a safety rule stops, or that diverges
or fails, scores infinity; when no value on the grid finishes, the default (Table II's, or the
documented rule's) is kept and the scores say so. A run that stalls (past its wall-time budget)
says nothing about the gains, only about the budget: the tuning stops there with an error
(``TuningStalled``) and reports no gains.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exo_drake.compiler.built import simulate_compiled
from exo_drake.control.variable_impedance import CONTROLLERS
from exo_drake.experiments.lower_limb import (
    LOG_PERIOD_S,
    LowerLimbScenario,
    build_lower_limb,
    initial_context,
    metrics,
)

GRIDS = {"torque_feedback": ("tf_gain_scale", (0.01, 0.03, 0.1, 0.3, 1.0)),
         "impedance": ("inner_bandwidth_hz", (0.75, 1.5, 3.0)),
         "fvi": ("inner_bandwidth_hz", (0.75, 1.5, 3.0)),
         "rbf_fvi": ("inner_bandwidth_hz", (0.75, 1.5, 3.0))}


def nominal_case(s: LowerLimbScenario) -> LowerLimbScenario:
    """The tuning case derived from the evaluation scenario ``s`` (module docstring)."""
    return dataclasses.replace(
        s, cycles=1, speed="Slow", human=dataclasses.replace(s.human, strength=1.0),
        model_mass_scale=[1.0, 1.0], model_inertia_scale=[1.0, 1.0], friction_Nms=[0.0, 0.0],
        disturbance_amplitude_Nm=0.0)


class TuningStalled(RuntimeError):
    """A tuning run ran past its wall-time budget: no score, so no tuned gain."""


def score(s: LowerLimbScenario, kind: str) -> float:
    """The largest joint's RMS error (deg) of one nominal run; inf when it diverged, failed or a
    safety rule stopped it. A stalled run raises ``TuningStalled``, an interrupted one
    ``KeyboardInterrupt``."""
    built = build_lower_limb(s, kind)
    built, result, _ = simulate_compiled(built, s.duration_s, context=initial_context(built, s),
                                         block_s=LOG_PERIOD_S, max_wall_s=s.max_wall_s)
    m = metrics(built, result)
    if m["status"] == "interrupted":
        raise KeyboardInterrupt(m["message"])
    if m["status"] == "stalled":
        raise TuningStalled(f"the {kind} tuning run stalled ({m['message']}): a stalled run "
                            f"scores nothing, so no gains are tuned; raise --max-wall-s "
                            f"(now {s.max_wall_s:g} s)")
    if m["status"] != "ok" or m["safety_stops"]:
        return float("inf")
    return float(np.max(m["rms_error_deg"]))


def tune(s: LowerLimbScenario, kinds=CONTROLLERS, progress=print, into: dict | None = None
         ) -> dict:
    """{kind: {"field", "value", "scores": {value: cost}}} from the grid search. ``into``: a
    dict filled as the scores come (a kind's ``value`` is None until its grid is done), so an
    interrupted search keeps what it scored."""
    nominal = nominal_case(s)
    out = {} if into is None else into
    for kind in kinds:
        field, grid = GRIDS[kind]
        scores = {}
        out[kind] = {"field": field, "value": None, "scores": scores}
        for value in grid:
            c = dataclasses.replace(nominal.controller, **{field: value})
            scores[value] = score(dataclasses.replace(nominal, controller=c), kind)
            progress(f"  {kind} {field}={value}: {scores[value]:.3f} deg")
        best = min(scores, key=scores.get)
        if not np.isfinite(scores[best]):       # nothing finishes: keep the paper's value
            best = getattr(s.controller, field)
        out[kind] = {"field": field, "value": best, "scores": scores}
    return out
