"""Li et al. 2017 Section II-E: the stiffness calibration protocol, run on the simulated human.

Exoskeleton locked, the human pushes 4, 8, 12, 16 N at the handle along +-x and +-z of the arm's
plane, three repetitions (exo_drake.experiments.stiffness_calibration). Writes into --out:
scenario.yaml (every field of the resolved scenario: --config reruns it), calibration.json
(eq (13) coefficients, R^2, residuals, condition number, trial count, estimated against true
endpoint stiffness, and its provenance), trials.csv (one row per trial: target and measured
handle force, co-contraction, true and estimated endpoint stiffness; trials are static, so there
is no time series) and endpoint_stiffness.png. Exit code 2 when the fit is not good.
"""

from __future__ import annotations

from exo_drake.cli.common import (
    claim_out,
    command_parser,
    load_config,
    parse,
    write_results,
    write_scenario,
)
from exo_drake.cli_support import figures_or_warning
from exo_drake.experiments.stiffness_calibration import CalibrationScenario, run_calibration
from exo_drake.figures import new_figure, save_figure
from exo_drake.timeseries import Column, write_csv


def build_parser(prog=None):
    """The options of ``exo-drake stiffness-calibration`` (and
    ``diagrams/stiffness_calibration.py``)."""
    return command_parser(__doc__, prog, config=CalibrationScenario, simulates=False)


def trial_columns(result: dict) -> list[Column]:
    """The per-trial table of ``run_calibration``'s result."""
    k = result["endpoint_stiffness"]["per_trial"]
    cols = [Column("trial", range(result["protocol"]["trials"])),
            Column("cocontraction", k["cocontraction"]),
            Column("saturated", [int(v) for v in k["saturated"]])]
    for j, axis in enumerate(result["protocol"]["axes"]):
        cols += [Column(f"target_force_{axis}_N", k["target_N"][:, j]),
                 Column(f"measured_force_{axis}_N", k["measured_N"][:, j]),
                 Column(f"true_K{axis}{axis}_N_per_m", k["true_N_per_m"][:, j]),
                 Column(f"estimated_K{axis}{axis}_N_per_m", k["estimated_N_per_m"][:, j])]
    return cols


def main(argv=None, prog=None):
    """Runs the protocol; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    s = load_config(CalibrationScenario, args.config)
    claim_out(args.out, args.overwrite)
    write_scenario(args.out, s, record)
    result = run_calibration(s)
    result.pop("report")
    write_results(args.out / "calibration.json", result, record)
    write_csv(args.out / "trials.csv", trial_columns(result))
    figures_or_warning(_figure, args.out, result)
    print(f"{result['protocol']['trials']} trials ({result['saturated_trials']} with a saturated "
          f"muscle, left out of the fit); "
          f"R^2 {', '.join(f'{r:.3f}' for r in result['r_squared'])}; condition number "
          f"{result['condition_number']:.3g}; wrote {args.out}")
    if not result["good"]:
        raise RuntimeError("calibration is not good: " + "; ".join(result["problems"]))
    return 0


def _figure(out, result):
    k = result["endpoint_stiffness"]["per_trial"]
    fig = new_figure((9, 4))
    axes = fig.subplots(1, 2)
    for j, (ax, axis) in enumerate(zip(axes, result["protocol"]["axes"])):
        true, est = k["true_N_per_m"][:, j], k["estimated_N_per_m"][:, j]
        ax.scatter(true, est, s=14)
        lo, hi = min(true.min(), est.min()), max(true.max(), est.max())
        ax.plot([lo, hi], [lo, hi], "k--", linewidth=1, label="estimate = truth")
        ax.set_xlabel(f"true K_{axis}{axis} (N/m)")
        ax.set_ylabel("eq (15) estimate (N/m)")
        ax.set_title(f"{axis}: correlation "
                     f"{result['endpoint_stiffness']['correlation'][j]:.2f}", fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle("Endpoint stiffness from sEMG (eq 15) against the simulated human's truth")
    save_figure(fig, out / "endpoint_stiffness.png", dpi=130)
