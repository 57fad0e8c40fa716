"""Li et al. 2017 Section II-E: the stiffness calibration protocol, run on the simulated human.

    python diagrams/stiffness_calibration.py --out DIR [--config FILE]

Exoskeleton locked, the human pushes 4, 8, 12, 16 N at the handle along +-x and +-z of the arm's
plane, three repetitions (exo_drake.experiments.stiffness_calibration). Writes calibration.json
(eq (13) coefficients, R^2, residuals, condition number, trial count, estimated against true
endpoint stiffness) and endpoint_stiffness.png into DIR. Exit code 2 when the fit is not good.
"""

from __future__ import annotations

import sys

from exo_drake.cli_support import experiment_parser, load_scenario, prepare_out, run_main
from exo_drake.experiments.stiffness_calibration import CalibrationScenario, run_calibration
from exo_drake.figures import plt
from exo_drake.simulation import write_json


def main(argv=None):
    parser = experiment_parser(__doc__, "diagrams/stiffness_calibration.yaml", html=False,
                               simulates=False)
    args = parser.parse_args(argv)
    prepare_out(args.out)
    s = load_scenario(CalibrationScenario, args.config)
    result = run_calibration(s)
    result.pop("report")
    write_json(args.out / "calibration.json", result)
    k = result["endpoint_stiffness"]["per_trial"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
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
    fig.tight_layout()
    fig.savefig(args.out / "endpoint_stiffness.png", dpi=130)
    plt.close(fig)
    print(f"{result['protocol']['trials']} trials ({result['saturated_trials']} with a saturated "
          f"muscle, left out of the fit); "
          f"R^2 {', '.join(f'{r:.3f}' for r in result['r_squared'])}; condition number "
          f"{result['condition_number']:.3g}; wrote {args.out}")
    if not result["good"]:
        raise RuntimeError("calibration is not good: " + "; ".join(result["problems"]))
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
