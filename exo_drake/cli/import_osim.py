"""The user's own subject: a muscle set for the Hill chain fitted to an OpenSim model.

    exo-drake import-osim MODEL.osim --muscles BILH=BIClong,TRIM=TRIlong,PMJC=BRA,DELS=TRImed
        --coordinates BILH=r_shoulder_elev,TRIM=r_shoulder_elev,PMJC=r_elbow_flex,DELS=r_elbow_flex
        --out muscles.yaml

samples each muscle-tendon unit's length and moment arm over its coordinate's range with OpenSim
itself (``pip install exo-drake[opensim]``; needed here only, never at run time), fits eqs (7)-(8)
and copies the muscles' forces, fibre and tendon lengths and pennation
(``exo_drake.human.osim_import``). The YAML, with the fit error against OpenSim in its header,
loads with ``load_muscle_set`` or as a scenario's ``human: {muscles: ...}``.
"""

from __future__ import annotations

from pathlib import Path

from exo_drake.cli.common import command_parser, parse
from exo_drake.human.emg_files import parse_channel_map
from exo_drake.human.osim_import import DEFAULT_SAMPLES, import_osim, write_muscle_set


def build_parser(prog=None):
    """The options of ``exo-drake import-osim``."""
    parser = command_parser(__doc__, prog, simulates=False, run_folder=False)
    parser.add_argument("model", type=Path, help="the OpenSim model (.osim)")
    parser.add_argument("--muscles", required=True,
                        help="NAME=OPENSIM_MUSCLE,... in the set's order")
    parser.add_argument("--coordinates", required=True,
                        help="NAME=OPENSIM_COORDINATE,...: the joint each muscle acts on")
    parser.add_argument("--joint-order", help="the coordinates in joint order (joint 0, 1, ...), "
                                              "comma-separated; default: first appearance")
    parser.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                        help=f"samples per coordinate range (default {DEFAULT_SAMPLES})")
    return parser


def main(argv=None, prog=None):
    """Imports, writes the YAML (``--out``: a .yaml file, or a folder for muscles.yaml) and
    prints the fit error per muscle; returns 0."""
    args, _ = parse(build_parser(prog), argv)
    if not args.model.is_file():
        raise ValueError(f"MODEL={str(args.model)!r} is not a file")
    muscles = parse_channel_map(args.muscles, "--muscles")
    coordinates = parse_channel_map(args.coordinates, "--coordinates")
    order = [c.strip() for c in args.joint_order.split(",")] if args.joint_order else None
    muscle_set, report = import_osim(args.model, muscles, coordinates, joint_order=order,
                                     samples=args.samples)
    out = args.out if args.out.suffix in (".yaml", ".yml") else args.out / "muscles.yaml"
    write_muscle_set(out, muscle_set, report, source=str(args.model))
    for name, r in report.items():
        print(f"{name} ({r['opensim_muscle']} on {r['coordinate']}): length RMS "
              f"{r['length_rms_m'] * 1e3:.2f} mm, moment arm RMS {r['moment_arm_rms_m'] * 1e3:.2f}"
              f" mm (worst {r['moment_arm_max_percent']:.0f} %)")
    print(f"wrote {out}")
    return 0
