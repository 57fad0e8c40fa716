"""The Section V experiment's figures of merit (``metrics``): tracking, torque and, with the
active human, each estimate (stiffness, endpoint stiffness, eq (11)) beside the truth it
estimates, from a finished run's logs (any form of the loop: modular or compiled)."""

from __future__ import annotations

import numpy as np

from exo_drake.human.stiffness_transfer import fit_stiffness_trend
from exo_drake.simulation import Built, find_logs, only_what_was_computed
from exo_drake.stats import correlation


TORQUE_PER_AMP_NM = 3.69
"""Joint torque per motor ampere: EC45 flat torque constant 36.9 mN m/A (datasheet, 70 W, 24 V)
through the assumed 100:1 gear of ``exo_drake.robot.plants.upper_limb_params``."""


def _mean(rows):
    """Column means, or None for an empty selection (a run shorter than the phase)."""
    return rows.mean(axis=0) if len(rows) else None


def _rms(rows):
    """Column RMS, or None for an empty selection."""
    return np.sqrt(np.mean(rows ** 2, axis=0)) if len(rows) else None


def _human_metrics(logs, t, tight, settled) -> dict:
    """Truth beside estimate for the active human (issue's metrics; SI units)."""
    true_k = logs["true_stiffness"].data().T
    est_k = logs["stiffness"].data().T
    use = settled & np.all(np.isfinite(true_k), axis=1) & np.all(np.isfinite(est_k), axis=1)
    corr = [correlation(true_k[use, j], est_k[use, j]) for j in range(2)]
    sti = logs["sti"].data().T
    fits = {}
    for j in range(2):
        rows = tight & use
        if rows.sum() > 2:
            alpha, beta, r2 = fit_stiffness_trend(sti[rows, j], true_k[rows, j])
            fits[f"joint_{j}"] = {"alpha_per_rad": alpha, "beta_Nm_per_rad": beta, "r2": r2}
    return {
        "rms_interaction_torque_Nm": np.sqrt(np.mean(logs["cuff_torque"].data() ** 2, axis=1)),
        "human_effort": float(np.mean(np.sum(logs["human_activation"].data() ** 2, axis=0))),
        "true_stiffness_mean_tight_Nm_per_rad": _mean(true_k[tight]),
        "true_stiffness_mean_relaxed_Nm_per_rad": _mean(true_k[~tight & settled]),
        "stiffness_estimate_correlation": corr,
        "stiffness_estimate_rms_error_Nm_per_rad": _rms(est_k[use] - true_k[use]),
        "max_error_human_to_intent_rad": np.max(np.abs(
            logs["human_state"].data()[:2] - logs["desired"].data()[:2]), axis=1),
        "eq11_identified_from_truth": fits,
        "eq11_stiffness_correlation": [
            correlation(true_k[use, j], logs["eq11_stiffness"].data().T[use, j])
            for j in range(2)],
        "eq11_stiffness_rms_error_Nm_per_rad": _rms(
            logs["eq11_stiffness"].data().T[use] - true_k[use]),
        "rms_handle_force_N": np.sqrt(np.mean(logs["handle_force"].data() ** 2, axis=1)),
        "true_endpoint_stiffness_mean_N_per_m": _mean(
            logs["true_endpoint_stiffness"].data().T[settled]),
    } | (_endpoint_estimate(logs, settled) if "estimated_endpoint_stiffness" in logs else {})


def _endpoint_estimate(logs, settled) -> dict:
    """Eq (16)-(17)'s endpoint stiffness against the truth (K_xx, K_zz)."""
    true_k = logs["true_endpoint_stiffness"].data().T[settled]
    est = logs["estimated_endpoint_stiffness"].data().T[settled]
    return {
        "estimated_endpoint_stiffness_mean_N_per_m": _mean(est),
        "endpoint_stiffness_correlation": [correlation(true_k[:, j], est[:, j])
                                           for j in range(2)],
        "endpoint_stiffness_rms_error_N_per_m": _rms(est - true_k),
    }


LAST_WINDOW_S = 5.0
"""The window of ``rms_error_last5s_rad``: the run's last 5 s (s), the paper's steady state."""


def metrics(built: Built, result, s) -> dict:
    """The experiment's figures of merit from a finished run; of a stopped one, only what its
    data support (``simulation.only_what_was_computed``)."""
    logs = find_logs(built, result.context)
    t = logs["state"].sample_times()
    if t.size < 2:
        return only_what_was_computed(_bookkeeping(result), result)
    e = (logs["state"].data()[:2] - logs["desired"].data()[:2]).T
    tau = logs["torque_command"].data().T
    k = logs["stiffness"].data().T
    last = t >= t[-1] - LAST_WINDOW_S
    whole_window = t[-1] - t[0] >= LAST_WINDOW_S - 1e-9
    tight = (t >= s.human.tight_s[0]) & (t <= s.human.tight_s[1])
    settled = t > 1.0
    finite = bool(np.all(np.isfinite(e)) and np.all(np.isfinite(tau)))
    human = _human_metrics(logs, t, tight, settled) if "true_stiffness" in logs else {}
    warnings = [] if np.any(tight) else [
        f"human.tight_s={tuple(s.human.tight_s)} lies outside the run (0 to "
        f"{t[-1]:.2f} s): no tight-phase metrics"]
    if not whole_window:
        warnings.append(f"the run is {t[-1] - t[0]:.2f} s long, shorter than the "
                        f"{LAST_WINDOW_S:g} s window of rms_error_last5s_rad: null")
    return only_what_was_computed(human | {"warnings": warnings} | _bookkeeping(result) | {
        "rms_error_rad": np.sqrt(np.mean(e ** 2, axis=0)),
        "max_error_rad": np.max(np.abs(e), axis=0),
        "rms_error_last5s_rad": (np.sqrt(np.mean(e[last] ** 2, axis=0)) if whole_window
                                 else None),
        "rms_error_last5s_window_s": [float(t[-1] - LAST_WINDOW_S), float(t[-1])],
        "max_abs_torque_Nm": np.max(np.abs(tau), axis=0),
        "bounded": bool(result.ok and finite and np.max(np.abs(e)) < 1.5),
        "stiffness_mean_tight_Nm_per_rad": _mean(k[tight]),
        "stiffness_mean_relaxed_Nm_per_rad": _mean(k[~tight & settled]),
    }, result)


def _bookkeeping(result) -> dict:
    return {"status": result.status, "message": result.message,
            "duration_s": float(result.final_time_s), "wall_time_s": result.wall_time_s,
            "realtime_factor": result.realtime_factor}
