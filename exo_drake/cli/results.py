"""The measured results as one Markdown page, made from the runs' own outputs (nothing typed).

    exo-drake results --from results --out docs/results.md

reads what ``make demo`` wrote under ``--from`` (``stiffness_calibration/calibration.json``,
``muscle_chain/metrics.json``, ``upper_limb/metrics.json``, ``lower_limb/metrics.json`` and
``comparison.md``) and writes their figures of merit, each section with the commit, versions
and date of the run it comes from. A run that is missing is named as missing, never filled in.
The interpretation of these numbers is ``docs/findings.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

from exo_drake.cli.common import command_parser, parse
from exo_drake.simulation import write_whole

SECTIONS = ("stiffness_calibration", "muscle_chain", "upper_limb", "lower_limb")


def build_parser(prog=None):
    """The options of ``exo-drake results``."""
    parser = command_parser(__doc__, prog, simulates=False, run_folder=False)
    parser.add_argument("--from", dest="source", type=Path, default=Path("results"),
                        help="the folder make demo wrote (default: results)")
    return parser


def _pair(values, digits: int = 3) -> str:
    """'a / b' of a per-joint (or per-axis) list, 'n/a' for a missing or null value."""
    if values is None:
        return "n/a"
    if not isinstance(values, (list, tuple)):
        values = [values]
    return " / ".join("n/a" if v is None else f"{v:.{digits}g}" for v in values)


def _origin(data: dict) -> str:
    p = data.get("provenance") or {}
    v = p.get("versions") or {}
    return (f"*Run of {p.get('started_utc', 'an unknown date')} on commit "
            f"`{p.get('git_commit') or 'unknown'}` (exo-drake {v.get('exo_drake')}, Drake "
            f"{v.get('drake')}, Python {v.get('python')}): `{' '.join(p.get('command') or [])}`*")


def _table(rows: list[tuple[str, str]]) -> list[str]:
    return ["| quantity | value |", "| --- | --- |"] + [f"| {k} | {v} |" for k, v in rows]


def calibration_section(c: dict) -> list[str]:
    """Eqs (13)-(15) on the simulated human."""
    e = c["endpoint_stiffness"]
    rows = [("trials (fitted / with a saturated muscle)",
             f"{c['protocol']['trials']} ({c['fitted_trials']} / {c['saturated_trials']})"),
            ("good", str(c["good"]) + (f": {'; '.join(c['problems'])}" if c["problems"] else "")),
            ("R² per axis (x / z)", _pair(c["r_squared"])),
            ("condition number", _pair(c["condition_number"])),
            ("eq (15) vs true endpoint stiffness: correlation (x / z)", _pair(e["correlation"])),
            ("eq (15) RMS error (N/m)", _pair(e["estimate_rms_error_N_per_m"]))]
    for joint, fit in c["eq11_fit"].items():
        rows.append((f"eq (11) identified, {joint}: α (1/rad), β (N m/rad), R²",
                     _pair([fit["alpha_per_rad"], fit["beta_Nm_per_rad"], fit["r2"]])))
    return ["## Stiffness calibration (Li et al. eqs 13–15)", "", _origin(c), "", *_table(rows)]


def muscle_chain_section(m: dict) -> list[str]:
    """Paper 1's sEMG -> impedance chain."""
    rows = [("status", m["status"]),
            ("K_l relaxed — tight (N m/rad; shoulder / elbow)",
             f"{_pair(m['stiffness_mean_relaxed_Nm_per_rad'])} — "
             f"{_pair(m['stiffness_mean_tight_Nm_per_rad'])}"),
            ("envelope against the activation profile: correlation per muscle",
             ", ".join(f"{k} {v:.3f}" for k, v in
                       (m.get("envelope_profile_correlation") or {}).items()) or "n/a")]
    return ["## The muscle chain (Li et al. eqs 1–12)", "", _origin(m), "", *_table(rows)]


def upper_limb_section(m: dict) -> list[str]:
    """Section V with the active human: tracking, cuffs, stiffness estimate against truth."""
    rows = [("status", m["status"]),
            ("RMS tracking error, last 5 s (rad; shoulder / elbow)",
             _pair(m["rms_error_last5s_rad"])),
            ("max tracking error (rad)", _pair(m["max_error_rad"])),
            ("RMS cuff torque (N m)", _pair(m.get("rms_interaction_torque_Nm"))),
            ("true joint stiffness relaxed / tight (N m/rad)",
             f"{_pair(m.get('true_stiffness_mean_relaxed_Nm_per_rad'))} — "
             f"{_pair(m.get('true_stiffness_mean_tight_Nm_per_rad'))}"),
            ("stiffness sent to the reference model relaxed / tight (N m/rad)",
             f"{_pair(m['stiffness_mean_relaxed_Nm_per_rad'])} — "
             f"{_pair(m['stiffness_mean_tight_Nm_per_rad'])}"),
            ("its correlation with the truth / RMS error (N m/rad)",
             f"{_pair(m.get('stiffness_estimate_correlation'))} — "
             f"{_pair(m.get('stiffness_estimate_rms_error_Nm_per_rad'))}"),
            ("K_l of eq (11): correlation / RMS error (N m/rad)",
             f"{_pair(m.get('eq11_stiffness_correlation'))} — "
             f"{_pair(m.get('eq11_stiffness_rms_error_Nm_per_rad'))}"),
            ("true / estimated endpoint stiffness, mean (N/m; x / z)",
             f"{_pair(m.get('true_endpoint_stiffness_mean_N_per_m'))} — "
             f"{_pair(m.get('estimated_endpoint_stiffness_mean_N_per_m'))}"),
            ("real-time factor", _pair(m["realtime_factor"]))]
    return ["## Li et al. 2017 Section V, with a human who acts", "", _origin(m), "",
            *_table(rows)]


def lower_limb_section(m: dict, comparison: str | None) -> list[str]:
    """Zhang et al. Sections 4-5: the comparison table the run wrote, and its Section 5 runs."""
    lines = ["## Zhang et al. 2022 Sections 4–5, with a human who acts", "", _origin(m), ""]
    if comparison is None:
        return lines + ["`comparison.md` is missing from the run's folder."]
    body = comparison.split("\n", 1)[1] if comparison.startswith("#") else comparison
    return lines + [body.strip()]


def page(source: Path) -> str:
    """The Markdown page from the runs under ``source``."""
    def load(name: str, file: str):
        path = source / name / file
        return json.loads(path.read_text()) if path.is_file() else None

    out = ["# Results", "",
           f"Made by `exo-drake results` from the runs in `{source}/` (`make demo`); every number "
           "below is read from a run's own output files. What they mean, and what changed a "
           "conclusion, is in [findings.md](findings.md); speeds are `make bench`'s "
           "(`results/benchmarks/`).", ""]
    makers = {"stiffness_calibration": (lambda: load("stiffness_calibration", "calibration.json"),
                                        calibration_section),
              "muscle_chain": (lambda: load("muscle_chain", "metrics.json"),
                               muscle_chain_section),
              "upper_limb": (lambda: load("upper_limb", "metrics.json"), upper_limb_section)}
    for name in SECTIONS[:3]:
        read, section = makers[name]
        data = read()
        out += (section(data) if data is not None
                else [f"## {name}", "", f"No run: `{source / name}` is missing."]) + [""]
    leg = load("lower_limb", "metrics.json")
    comparison = source / "lower_limb" / "comparison.md"
    out += (lower_limb_section(leg, comparison.read_text() if comparison.is_file() else None)
            if leg is not None else ["## lower_limb", "", "No run."]) + [""]
    return "\n".join(out)


def main(argv=None, prog=None):
    """Writes the page; returns 0."""
    args, _ = parse(build_parser(prog), argv)
    if not args.source.is_dir():
        raise ValueError(f"--from={str(args.source)!r} is not a folder of runs (make demo "
                         f"writes results/)")
    out = args.out if args.out.suffix == ".md" else args.out / "results.md"
    write_whole(out, page(args.source) + "\n")
    print(f"wrote {out}")
    return 0
