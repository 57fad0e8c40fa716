"""Local stability of the papers' closed loops, stability maps and Theorem 1's conditions; or,
with --loop, of any registered loop.

Without --loop: writes into --out scenario.yaml (every StabilityStudy field: --config reruns it),
stability.json (Theorem 1 with margins, spectral radii and eigenvalues at the
default operating points, each sweep as a grid with a stable flag per point, and its provenance)
and stability_*.png.

With --loop REF (a registered name: upper_limb, lower_limb_impedance, ...; or a user's Loop,
package.module:NAME or path/to/file.py:NAME): the loop's default scenario (or --config FILE, a
YAML file of its scenario's fields) is built without fault, simulated --settle-s s (default: its
duration) from its initial context and linearised over one control period T by AutoDiff (the
Jacobian of x(t) -> x(t + T); T: the period of its periodic discrete updates, their common
period when they have several).
A time-invariant loop is refined to its equilibrium first and its spectral radius certifies
local stability; a loop with a source that depends on time (a Sine reference) is linearised at
t along its trajectory, and its radius is reported as what it is: a local contraction measure
over one period at t, not a stability (Floquet) certificate. Writes scenario.yaml (the loop's
scenario: --config reruns it) and stability.json (the radius, the dominant eigenvalues,
time_invariant, reading, provenance). A loop whose diagram does not convert to AutoDiffXd, or has
no periodic update, is a one-line error naming it.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
from matplotlib.colors import TwoSlopeNorm

from exo_drake.cli.common import (
    claim_out,
    command_parser,
    load_config,
    parse,
    write_results,
    write_scenario,
)
from exo_drake.cli_support import RunStopped
from exo_drake.control.adaptive import check_theorem1
from exo_drake.figures import new_figure, save_figure
from exo_drake.simulation import caused_by_interrupt
from exo_drake.params import (
    check_finite,
    check_integer,
    check_positive,
    check_range,
    check_size,
)
from exo_drake.robot.observers import HighGainObserverParams
from exo_drake.robot.plants import mass_matrix
from exo_drake.control.reference_model import factorise
from exo_drake.studies.loops import LOOPS, get_loop
from exo_drake.studies.stability import (
    check_loop,
    loop_stability,
    lower_limb_point,
    sweep,
    upper_limb_point,
)
from exo_drake.experiments.upper_limb import RELAXED_HUMAN_STIFFNESS, UpperLimbScenario


@dataclasses.dataclass(frozen=True)
class StabilityStudy:
    """Grids of the sweeps (log-spaced) and the operating points."""

    epsilon_range: tuple[float, float] = (0.002, 0.2)
    k2_range: tuple[float, float] = (0.3, 30.0)
    rotor_scale_values: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0])
    points: int = 8
    held_posture: list[float] = dataclasses.field(default_factory=lambda: [0.3, 0.4])
    settle_s: float = 6.0

    def __post_init__(self):
        """Every option checked before any linearisation runs (one line naming it)."""
        for name in ("epsilon_range", "k2_range"):
            low, high = getattr(self, name)
            check_positive(name, [low, high])
            if not low < high:
                raise ValueError(f"{name}={getattr(self, name)!r} must be (low, high) with "
                                 f"low < high")
        check_range("rotor_scale_values", self.rotor_scale_values, 0.0)
        if not self.rotor_scale_values:
            raise ValueError("rotor_scale_values must name at least one value")
        check_integer("points", self.points, 2, 200)
        check_size("held_posture", self.held_posture, 2)
        check_finite("held_posture", self.held_posture)
        check_positive("settle_s", self.settle_s)


def theorem1(s: UpperLimbScenario, stiffness) -> dict:
    k = np.asarray(stiffness, float)
    lam, _ = factorise(np.asarray(s.human.impedance.nu) * np.sqrt(k), k,
                       s.reference.mass_diagonal, s.reference.lambda_root)
    p = s.plant_params()
    lo, hi = zip(*p.joint_limits)
    grid = np.linspace(lo, hi, 25)
    max_inertia = max(np.max(np.linalg.eigvalsh(mass_matrix(p, q))) for q in grid)
    c = s.controller
    r = check_theorem1(lam, c.K2, c.theta, c.theta_tau, c.gamma, c.gamma_tau, max_inertia)
    return {"satisfied": r.satisfied, "conditions": r.conditions, "kappa": r.kappa,
            "Lambda": lam.tolist(), "lambda_max_M": float(max_inertia)}


def plot_map(path, result, xlabel, ylabel, marker, title):
    rho = np.array(result["spectral_radius"])
    x, y = np.array(result["x"]), np.array(result["y"])
    fig = new_figure((6.4, 4.8))
    ax = fig.subplots()
    margin = rho - 1.0
    norm = TwoSlopeNorm(vmin=min(margin.min(), -1e-9), vcenter=0.0,
                        vmax=max(margin.max(), 1e-9))
    mesh = ax.pcolormesh(x, y, margin, shading="nearest", cmap="RdYlGn_r", norm=norm)
    ax.contour(x, y, rho, levels=[1.0], colors="k", linewidths=1.5)
    ax.plot(*marker, "k*", markersize=14, label="paper's values")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label("spectral radius - 1 (green: stable, red: unstable)")
    ax.legend(loc="lower right")
    save_figure(fig, path, dpi=130)


def build_parser(prog=None):
    """The options of ``exo-drake stability`` (and ``analysis/stability.py``)."""
    parser = command_parser(__doc__, prog, config=StabilityStudy, simulates=False)
    parser.add_argument("--loop", metavar="REF",
                        help="analyse this loop instead of the papers': a registered name "
                             f"({', '.join(sorted(LOOPS))}) or a user's Loop, "
                             "package.module:NAME or path/to/file.py:NAME")
    config = parser._option_string_actions["--config"]
    config.help += ("; with --loop: a YAML file of the loop's scenario fields (default: its "
                    "default scenario; a shipped one by name where it is the loop's kind)")
    parser.add_argument("--settle-s", type=float, metavar="S",
                        help="with --loop: simulated seconds before the linearisation "
                             "(default: the loop's duration)")
    return parser


def main(argv=None, prog=None):
    """Runs the analysis; returns 0 (or raises what ``cli_support.run_main`` reports)."""
    args, record = parse(build_parser(prog), argv)
    warnings.filterwarnings("ignore", message=".*Assumption 3")
    if args.loop is not None:
        return main_loop(args, record)
    if args.settle_s is not None:
        raise ValueError("--settle-s applies to --loop only (the papers' analysis reads "
                         "settle_s from --config)")
    study = load_config(StabilityStudy, args.config)
    s = UpperLimbScenario()
    out = claim_out(args.out, args.overwrite)
    write_scenario(out, study, record)
    result = {"theorem1": theorem1(s, RELAXED_HUMAN_STIFFNESS)}
    try:
        _analyse(s, study, result)
    except (KeyboardInterrupt, RuntimeError, SystemError) as err:
        if not caused_by_interrupt(err):
            raise
        write_results(out / "stability.json", {"complete": False} | result, record)
        raise RunStopped("interrupted", f"{', '.join(result)} kept in {out / 'stability.json'}, "
                                        f"marked complete: false") from None
    write_results(out / "stability.json", {"complete": True} | result, record)
    plot_map(out / "stability_K2_epsilon.png", result["sweep_K2_epsilon"], "K2 (both joints)",
             "observer epsilon", (np.mean(s.controller.K2), s.observer.epsilon),
             "Section V loop at rest, frozen weights: spectral radius (1 kHz)")
    r = dict(result["sweep_rotor_inertia_epsilon"])
    r["x"] = [max(v, 0.01) for v in r["x"]]
    plot_map(out / "stability_inertia_epsilon.png", r,
             "reflected motor inertia scale (0 plotted at 0.01)", "observer epsilon",
             (1.0, s.observer.epsilon), "Motor inertia against observer gain")
    t1 = result["theorem1"]
    print(f"Theorem 1 {'holds' if t1['satisfied'] else 'does not hold'} for the paper's gains: "
          + ", ".join(f"{k} margin {v['margin']:.3g}" for k, v in t1["conditions"].items()))
    print(f"wrote {out}")
    return 0


def _analyse(s: UpperLimbScenario, study: StabilityStudy, result: dict) -> None:
    """The operating points and the two sweeps into ``result``, each as it finishes (an
    interrupt keeps the finished ones)."""
    print("linearising the default operating points")
    points = {
        "upper_limb_rest_frozen_weights": upper_limb_point(s, weights="frozen"),
        "upper_limb_rest_weights_as_state": upper_limb_point(s, weights="state"),
        "upper_limb_held_posture_frozen_weights": upper_limb_point(
            s, posture=study.held_posture, weights="frozen", settle_s=study.settle_s),
        "lower_limb_torque_feedback_rest": lower_limb_point("torque_feedback"),
        "lower_limb_impedance_rest": lower_limb_point("impedance"),
    }
    result["operating_points"] = {k: v.as_dict() for k, v in points.items()}
    result["operating_points"]["lower_limb_fvi_and_rbf_fvi"] = {
        "note": "not linearised: the fuzzy min/max inference runs in double only"}
    for k, v in points.items():
        print(f"  {k}: spectral radius {v.spectral_radius:.8f} "
              f"({'stable' if v.stable else 'UNSTABLE'}), {v.n_states} states"
              + (f" ({v.accumulators} accumulators left out)" if v.accumulators else ""))
    eps = np.geomspace(*study.epsilon_range, study.points)
    k2 = np.geomspace(*study.k2_range, study.points)

    def k2_eps(x, y):
        c = dataclasses.replace(s.controller, K2=[x, x])
        return upper_limb_point(dataclasses.replace(s, controller=c, observer=
                                                    HighGainObserverParams(epsilon=y)))

    def inertia_eps(x, y):
        return upper_limb_point(dataclasses.replace(s, rotor_inertia_scale=x, observer=
                                                    HighGainObserverParams(epsilon=y)))
    print(f"sweeping K2 x epsilon ({study.points}^2 points)")
    result["sweep_K2_epsilon"] = sweep(k2_eps, k2, eps)
    print(f"sweeping motor inertia x epsilon ({len(study.rotor_scale_values)} x {study.points})")
    rotor = np.asarray(study.rotor_scale_values, float)
    result["sweep_rotor_inertia_epsilon"] = sweep(inertia_eps, rotor, eps)
    result["sweep_rotor_inertia_epsilon"]["x_meaning"] = (
        "scale of the reflected motor inertia (1 = 0.181 kg m^2 per joint)")


def main_loop(args, record) -> int:
    """``--loop REF``: ``studies.stability.loop_stability`` of that loop on its scenario
    (``--config``: a YAML file of the loop's scenario fields), written to
    ``stability.json`` (with ``scenario.yaml``) and summarised in three lines."""
    loop = get_loop(args.loop)
    s = load_config(loop.scenario, args.config)
    check_loop(loop, s)                 # a loop that cannot be linearised writes nothing
    out = claim_out(args.out, args.overwrite)
    rerun = f"--loop {args.loop}" + (f" --settle-s {args.settle_s:g}"
                                     if args.settle_s is not None else "")
    write_scenario(out, s, record, rerun=rerun)
    try:
        r = loop_stability(loop, s, settle_s=args.settle_s)
    except (KeyboardInterrupt, RuntimeError, SystemError) as err:
        if not caused_by_interrupt(err):
            raise
        raise RunStopped("interrupted", f"the {loop.name} loop's linearisation was interrupted;"
                                        f" nothing written to {out / 'stability.json'}") from None
    write_results(out / "stability.json", {"complete": True, "loop_ref": args.loop,
                                           "loop_stability": r}, record)
    verdict = ("time-varying: no verdict" if not r["time_invariant"] else "no equilibrium: no "
               "verdict" if r["stable"] is None else "stable" if r["stable"] else "NOT stable")
    print(f"{loop.name}: spectral radius {r['spectral_radius']:.8f} of the one-period map "
          f"(T = {r['period_s']:g} s, {r['n_states']} states) ({verdict})")
    print("  dominant eigenvalues: " + ", ".join(
        f"{complex(a, b):.9g}" for a, b in zip(r["dominant_eigenvalues_real"],
                                                r["dominant_eigenvalues_imag"])))
    sources = f" (time sources: {', '.join(r['time_sources'])})" if r["time_sources"] else ""
    print(f"  {r['reading']}{sources}")
    print(f"wrote {out}")
    return 0
