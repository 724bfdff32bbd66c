"""``dropswell profile IMAGE... --pixel-size LENGTH --out CSV``: sample profiles
from backlit side-view images (see :mod:`dropswell.imaging.profiles` for the method)."""

from __future__ import annotations

HELP = "extract sample profiles (time_s,r_m,z_m) from backlit side-view images"
TAKES_CASE = False


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="+", metavar="IMAGE", help="PNG, TIFF or JPEG side views (a time sequence)")
    scale = parser.add_mutually_exclusive_group()
    scale.add_argument("--pixel-size", metavar="LENGTH", help="length of one pixel with a unit, e.g. '12 um'")
    scale.add_argument(
        "--reference-width", metavar="LENGTH",
        help="known width of the silhouette at its foot in the first image (e.g. the as-made diameter '10 mm'); "
        "sets the pixel size instead of --pixel-size",
    )
    parser.add_argument("--out", required=True, metavar="CSV", help="output CSV (columns time_s,r_m,z_m)")
    parser.add_argument("--times", metavar="CSV", help="CSV with columns image,time_s (default: times from the file names, e.g. frame_120s.png)")
    parser.add_argument("--overlay-dir", metavar="DIR", help="where the overlay PNGs go (default: <out stem>_overlays next to the CSV)")
    parser.add_argument("--no-symmetrize", action="store_true", help="use the right half of the outline only instead of the mean of both halves")
    parser.add_argument("--smoothing", type=float, default=1.0, metavar="PX", help="Gaussian smoothing before thresholding, pixels (default 1)")


def execute(args) -> dict:
    from hierarchy.errors import InputError

    from dropswell.imaging.profiles import profiles_from_images

    if args.pixel_size is None and getattr(args, "reference_width", None) is None:
        raise InputError("--pixel-size", "(missing)", "a length with a unit such as '12 um' (or --reference-width)")
    if not (args.smoothing >= 0):
        raise InputError("--smoothing", args.smoothing, "a non-negative number of pixels")
    return profiles_from_images(
        args.images, args.out, pixel_size=args.pixel_size, reference_width=getattr(args, "reference_width", None),
        times_csv=args.times, overlay_dir=args.overlay_dir, symmetrize=not args.no_symmetrize,
        smoothing_px=args.smoothing, defer_overlays=args.deferred.append if hasattr(args, "deferred") else None,
    )


def render(result: dict) -> str:
    lines = [f"wrote {result['out']} ({result['images']} images, pixel {result['pixel_size_m'] * 1e6:.4g} um, {result['pixel_size_source']})"]
    for frame in result["frames"]:
        lines.append(
            f"  t = {frame['time_s']:g} s: height {frame['height_m'] * 1e3:.4f} mm, width {frame['width_m'] * 1e3:.4f} mm, "
            f"{frame['points']} points ({frame['image']})"
        )
    lines.append("overlays: " + ", ".join(result["overlays"]))
    return "\n".join(lines)
