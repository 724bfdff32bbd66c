"""``dropswell compare PROFILES.csv RUN_DIR``: experimental profiles against a run
(method in :mod:`dropswell.imaging.compare`)."""

from __future__ import annotations

HELP = "compare experimental profiles (time_s,r_m,z_m) with a run's profiles.csv: RMS / max distance, overlays"
TAKES_CASE = False


def add_arguments(parser) -> None:
    parser.add_argument("profiles", metavar="PROFILES.csv", help="experimental profiles, e.g. from 'dropswell profile'")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="output directory of 'dropswell run'")
    parser.add_argument("--figure-dir", metavar="DIR", help="where the overlay PNGs go (default: <PROFILES stem>_compare next to it)")
    parser.add_argument(
        "--reference-thickness", metavar="LENGTH",
        help="as-made thickness for the relative errors (default: from RUN_DIR/summary.json)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the overlay figures")


def execute(args) -> dict:
    from hierarchy.units import parse_quantity

    from dropswell.imaging.compare import compare_profiles

    thickness = None
    if getattr(args, "reference_thickness", None) is not None:
        thickness = parse_quantity(args.reference_thickness, "length", "--reference-thickness")
    return compare_profiles(
        args.profiles, args.run_dir, figure_dir=getattr(args, "figure_dir", None),
        reference_thickness=thickness, figures=not getattr(args, "no_figures", False),
        defer_figures=args.deferred.append if hasattr(args, "deferred") else None,
    )


def render(result: dict) -> str:
    from dropswell.imaging.compare import render as render_text

    return render_text(result)
