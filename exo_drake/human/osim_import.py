"""A subject's muscles from an OpenSim model: the Hill chain's parameters of eqs (2)-(8).

``import_osim(model_path, muscles, coordinates)`` opens the model with OpenSim itself (needed
only here, at import time: ``pip install exo-drake[opensim]``; the loops never use it), samples
each muscle-tendon unit's length ``muscle.getLength(state)`` and moment arm
``muscle.computeMomentArm(state, coordinate)`` over its coordinate's range, the model's other
coordinates at their default values, and fits the geometry ``exo_drake.human.muscle`` uses:

  (7)  l_mt = b0 + b1 theta      least squares on OpenSim's lengths over the range
  (8)  r = d l_mt / d theta = b1 the constant moment arm this implies

OpenSim's moment arm is r_osim = -d l_mt / d theta (positive when tension drives the coordinate
positive), so eq (8)'s b1 is compared with -r_osim; a muscle that shortens as its coordinate
grows (b1 < 0) is an ``agonist`` of that joint, one that lengthens an ``antagonist``, eq (9).
The fit report gives, per muscle, the error of (7) against OpenSim's lengths and of (8)
against OpenSim's moment arms, RMS and worst, in metres and in per cent (of the mean length,
of the mean |moment arm|). A constant moment arm cannot follow a moment arm that varies over a
wide range (the biceps' elbow moment arm goes from about 10 mm extended to 48 mm at 90 degrees),
so the per-cent error says how far the paper's linear geometry is from the model there; a
narrower ``ranges_rad`` (the loop's working range) fits better.

Copied as they are: max isometric force (N), optimal fibre length (m), tendon slack length (m),
pennation angle at optimal fibre length (rad); the fibre height h = l_opt sin(psi_o) of eq (3)
follows from them. ``write_muscle_set`` writes YAML that ``load_muscle_set`` reads.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import yaml

DEFAULT_SAMPLES = 41
"""Samples of each coordinate's range."""


def fit_geometry(theta, length, moment_arm) -> dict:
    """Eq (7) fitted to sampled muscle-tendon lengths, and eq (8)'s error against moment arms.

    Args:
      theta: coordinate values (rad), length: l_mt at them (m), moment_arm: OpenSim's
        r_osim = -d l_mt / d theta at them (m).
    Returns a dict: ``b0`` (m), ``b1`` (m/rad), ``length_rms_m``, ``length_max_m``,
    ``length_max_percent`` (of the mean length), ``moment_arm_rms_m``, ``moment_arm_max_m``,
    ``moment_arm_max_percent`` (of the mean |r_osim|), and the sampled moment-arm range
    ``moment_arm_range_m`` (of -r_osim, eq (8)'s sign).
    """
    theta, length, r = (np.asarray(v, dtype=float).reshape(-1) for v in
                        (theta, length, moment_arm))
    if not theta.size == length.size == r.size or theta.size < 3:
        raise ValueError(f"fit_geometry needs three or more samples of theta, length and "
                         f"moment_arm alike (got {theta.size}, {length.size}, {r.size})")
    if not np.all(np.isfinite(np.concatenate([theta, length, r]))):
        raise ValueError("fit_geometry: the samples must be finite")
    b1, b0 = np.polyfit(theta, length, 1)
    length_error = b0 + b1 * theta - length
    arm_error = b1 - (-r)
    mean_arm = np.mean(np.abs(r))
    return {
        "b0": float(b0), "b1": float(b1),
        "length_rms_m": float(np.sqrt(np.mean(length_error ** 2))),
        "length_max_m": float(np.max(np.abs(length_error))),
        "length_max_percent": float(100 * np.max(np.abs(length_error)) / np.mean(length)),
        "moment_arm_rms_m": float(np.sqrt(np.mean(arm_error ** 2))),
        "moment_arm_max_m": float(np.max(np.abs(arm_error))),
        "moment_arm_max_percent": float(100 * np.max(np.abs(arm_error)) / mean_arm)
        if mean_arm > 0 else float("inf"),
        "moment_arm_range_m": [float(np.min(-r)), float(np.max(-r))],
    }


def import_osim(model_path, muscles: Mapping[str, str], coordinates: Mapping[str, str],
                joint_order: Sequence[str] | None = None,
                ranges_rad: Mapping[str, Sequence[float]] | None = None,
                samples: int = DEFAULT_SAMPLES) -> tuple[dict, dict]:
    """The Hill chain's muscle set from an OpenSim model (module docstring).

    Args:
      model_path: the ``.osim`` file.
      muscles: model name -> OpenSim muscle (``{"BILH": "BIClong", ...}``), in the set's order.
      coordinates: model name -> the OpenSim coordinate that muscle acts on in the Hill chain
        (one joint per muscle; a two-joint muscle is sampled along this one, the others held).
      joint_order: the coordinates in the model's joint order (joint 0, 1, ...); default: in
        order of first appearance in ``coordinates``.
      ranges_rad: coordinate -> (low, high) to fit over, inside the model's range; default
        the model's range of each coordinate.
      samples: samples per range.
    Returns (fields of ``MuscleSetParams`` as plain lists, fit report per muscle: the model's
    names -> ``fit_geometry``'s dict plus the OpenSim muscle, coordinate and range). The set's
    ``joint_ranges_rad`` are the fitted ranges, joint by joint (``joint_range_rad`` spans them).
    """
    try:
        import opensim
    except ImportError:
        raise ImportError(f"{model_path}: importing an OpenSim model needs opensim: pip install "
                          f"exo-drake[opensim] (or conda install -c opensim-org opensim)") from None
    path = Path(model_path)
    if not path.is_file():
        raise ValueError(f"{path}: no such OpenSim model")
    if set(muscles) != set(coordinates):
        raise ValueError(f"muscles {sorted(muscles)} and coordinates {sorted(coordinates)} must "
                         f"name the same muscles")
    order = list(joint_order) if joint_order else list(dict.fromkeys(coordinates.values()))
    opensim.Logger.removeFileSink()     # else OpenSim writes opensim.log beside the model
    level = opensim.Logger.getLevelString()
    opensim.Logger.setLevelString("error")  # not a warning per missing mesh file
    try:
        return _import(opensim, path, muscles, coordinates, order, ranges_rad, samples)
    finally:
        opensim.Logger.setLevelString(level)


def _import(opensim, path, muscles, coordinates, order, ranges_rad, samples):
    """``import_osim`` once OpenSim is imported and its logging quietened."""
    model = opensim.Model(str(path))
    state = model.initSystem()
    coordinate_set, muscle_set = model.getCoordinateSet(), model.getMuscles()
    for c in order:
        if not coordinate_set.contains(c):
            raise ValueError(f"{path}: no coordinate {c!r}; the model has "
                             f"{_names(coordinate_set)}")
    out = {key: [] for key in ("names", "joint", "role", "max_isometric_force_N",
                               "optimal_fiber_length_m", "pennation_at_optimal_rad",
                               "tendon_slack_length_m", "moment_arm_m", "length_at_zero_m")}
    report = {}
    joint_ranges = [_range(path, coordinate_set.get(c), (ranges_rad or {}).get(c)) for c in order]
    for name, osim_name in muscles.items():
        if not muscle_set.contains(osim_name):
            raise ValueError(f"{path}: no muscle {osim_name!r} (for {name}); the model has "
                             f"{_names(muscle_set)}")
        coord_name = coordinates[name]
        if coord_name not in order:
            raise ValueError(f"coordinates[{name!r}]={coord_name!r} is not in joint_order "
                             f"{order}")
        muscle, coord = muscle_set.get(osim_name), coordinate_set.get(coord_name)
        lo, hi = joint_ranges[order.index(coord_name)]
        theta = np.linspace(lo, hi, samples)
        length, arm = np.empty(samples), np.empty(samples)
        for k, q in enumerate(theta):
            coord.setValue(state, float(q), False)
            model.realizePosition(state)
            length[k], arm[k] = muscle.getLength(state), muscle.computeMomentArm(state, coord)
        coord.setValue(state, coord.getDefaultValue(), False)
        fit = fit_geometry(theta, length, arm)
        report[name] = {"opensim_muscle": osim_name, "coordinate": coord_name,
                        "range_rad": [float(lo), float(hi)]} | fit
        out["names"].append(name)
        out["joint"].append(order.index(coord_name))
        out["role"].append("agonist" if fit["b1"] < 0 else "antagonist")
        out["max_isometric_force_N"].append(float(muscle.getMaxIsometricForce()))
        out["optimal_fiber_length_m"].append(float(muscle.getOptimalFiberLength()))
        out["pennation_at_optimal_rad"].append(
            float(muscle.getPennationAngleAtOptimalFiberLength()))
        out["tendon_slack_length_m"].append(float(muscle.getTendonSlackLength()))
        out["moment_arm_m"].append(fit["b1"])
        out["length_at_zero_m"].append(fit["b0"])
    out["n_joints"] = len(order)
    out["joint_range_rad"] = [min(r[0] for r in joint_ranges), max(r[1] for r in joint_ranges)]
    out["joint_ranges_rad"] = [list(r) for r in joint_ranges]
    return out, report


def _names(component_set) -> str:
    """The names in an OpenSim set, comma separated."""
    return ", ".join(component_set.get(i).getName() for i in range(component_set.getSize()))


def _range(path, coord, wanted) -> tuple[float, float]:
    """The fitting range of ``coord``: ``wanted`` (checked inside the model's range) or the
    model's range."""
    lo, hi = coord.getRangeMin(), coord.getRangeMax()
    if wanted is None:
        return float(lo), float(hi)
    a, b = (float(v) for v in wanted)
    if not lo - 1e-9 <= a < b <= hi + 1e-9:
        raise ValueError(f"{path}: ranges_rad[{coord.getName()!r}]=({a}, {b}) must be (low, "
                         f"high) inside the model's range ({lo:.4g}, {hi:.4g}) rad")
    return a, b


def write_muscle_set(path, muscle_set: dict, report: dict, source: str) -> Path:
    """Writes ``import_osim``'s muscle set as YAML for ``load_muscle_set``, the fit report and
    the ``source`` (model file, licence) in its header comment."""
    lines = textwrap.wrap(
        f"Hill-muscle parameters imported from {source} by exo_drake.human.osim_import. F_max, "
        f"optimal fibre length, tendon slack length, pennation: copied from the model; eq (7) "
        f"l_mt = b0 + b1 theta fitted by least squares to OpenSim's lengths (length_at_zero_m = "
        f"b0, moment_arm_m = b1). Errors against OpenSim (lengths; moment arms, -b1 against "
        f"computeMomentArm), RMS (worst, worst in per cent of the mean):",
        width=98, initial_indent="# ", subsequent_indent="# ")
    for name, r in report.items():
        lines += [
            f"#   {name} = {r['opensim_muscle']} on {r['coordinate']} over "
            f"[{r['range_rad'][0]:.3f}, {r['range_rad'][1]:.3f}] rad:",
            f"#     length {r['length_rms_m'] * 1e3:.2f} mm ({r['length_max_m'] * 1e3:.2f} mm, "
            f"{r['length_max_percent']:.1f} %), moment arm {r['moment_arm_rms_m'] * 1e3:.2f} mm "
            f"({r['moment_arm_max_m'] * 1e3:.2f} mm, {r['moment_arm_max_percent']:.0f} %)"]
    body = yaml.safe_dump(muscle_set, sort_keys=False, default_flow_style=None, width=100)
    path = Path(path)
    path.write_text("\n".join(lines) + "\n" + body)
    return path
