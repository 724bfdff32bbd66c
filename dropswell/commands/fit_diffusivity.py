"""``dropswell fit-diffusivity DATA.csv --geometry ...``: least-squares D (and
optionally chi) from bath-uptake or ATR-onset data (method in
:mod:`dropswell.calibration`)."""

from __future__ import annotations

HELP = "fit the diffusivity D (95 % interval) to uptake data or ATR onset times"
TAKES_CASE = True


def add_arguments(parser) -> None:
    parser.add_argument(
        "data", metavar="DATA.csv",
        help="uptake: time_s and mass_gain_g or absorbed_volume_m3; ATR onsets: thickness_m,onset_time_s",
    )
    parser.add_argument(
        "--geometry", required=True, choices=("bonded-film", "free-sheet", "sphere", "cylinder"),
        help="forward model; sample dimensions from the case (sphere: radius = sample.radius; "
             "cylinder: product-rule surrogate, see docs). ATR-onset data need bonded-film",
    )
    parser.add_argument("--J-eq", dest="J_eq", type=float, metavar="X",
                        help="measured free-swelling J_eq: chi is first calibrated to it (fit_chi)")
    parser.add_argument("--fit-chi", action="store_true", help="fit chi together with D (uptake data only)")
    parser.add_argument("--onset-fraction", type=float, default=None, metavar="PHI",
                        help="ATR onset threshold on the solvent volume fraction at the crystal (default 0.02)")
    parser.add_argument("--onset-uncertainty", type=float, default=None, metavar="REL",
                        help="known relative standard uncertainty of each ATR onset time (e.g. 0.1); allows one onset")
    parser.add_argument("--cylinder-bottom", choices=("wetted", "substrate"), default="wetted",
                        help="cylinder: 'wetted' (immersed, all faces wet; default) or 'substrate' (bottom on a "
                             "roller substrate, dry)")
    parser.add_argument("--figure", metavar="PNG", help="data-against-fit figure (default: <DATA stem>_fit.png next to DATA)")
    parser.add_argument("--cells", type=int, default=None, help="cells of the level-1 forward model (default: the model's)")


def execute(args) -> dict:
    from pathlib import Path

    from hierarchy.errors import InputError

    from dropswell import calibration

    case = args.case
    if args.J_eq is not None and args.fit_chi:
        raise InputError("--fit-chi", True, "either --J-eq (chi from the measured J_eq) or --fit-chi, not both")
    if args.cells is not None and args.cells < 4:
        raise InputError("--cells", args.cells, "at least 4 cells")
    if not Path(args.data).is_file():
        raise InputError("DATA.csv", args.data, "an existing CSV file")
    if calibration.is_onset_file(args.data):
        if args.geometry != "bonded-film":
            raise InputError("--geometry", args.geometry, "bonded-film for ATR onset data (a film on the crystal)")
        if args.fit_chi:
            raise InputError("--fit-chi", True, "uptake data (onset times alone do not constrain chi)")
        thickness, onset = calibration.read_onsets(args.data)
        threshold = calibration.DEFAULT_ONSET_FRACTION if args.onset_fraction is None else args.onset_fraction
        result = calibration.fit_onsets(case, thickness, onset, threshold, J_eq=args.J_eq,
                                        onset_uncertainty=getattr(args, "onset_uncertainty", None),
                                        **({} if args.cells is None else {"cells": args.cells}))
    else:
        if args.onset_fraction is not None:
            raise InputError("--onset-fraction", args.onset_fraction, "ATR onset data (columns thickness_m,onset_time_s)")
        if getattr(args, "onset_uncertainty", None) is not None:
            raise InputError("--onset-uncertainty", args.onset_uncertainty, "ATR onset data (columns thickness_m,onset_time_s)")
        data = calibration.read_uptake(args.data, case.material)
        result = calibration.fit_uptake(case, data, args.geometry, J_eq=args.J_eq, fit_chi_too=args.fit_chi, cells=args.cells,
                                        cylinder_bottom=getattr(args, "cylinder_bottom", "wetted"))
    figure = Path(args.figure) if args.figure else Path(args.data).with_name(Path(args.data).stem + "_fit.png")
    figure.parent.mkdir(parents=True, exist_ok=True)
    calibration.fit_figure(result, figure)
    result.pop("_family", None)
    result["figure"] = str(figure)
    result["case"] = case.name
    return result


def render(result: dict) -> str:
    lo, hi = result["ci95"]
    lines = [
        f"{result['geometry']}: D = {result['D']:.4g} m^2/s, 95 % interval [{lo:.4g}, {hi:.4g}] m^2/s "
        f"({result['n_points']} points, {result['parameters']} parameter(s))",
        f"  chi = {result['chi']:.4g} ({result['chi_source']}); implied J_eq free = {result['J_eq_free_implied']:.4g}, "
        f"lateral = {result['J_eq_lateral_implied']:.4g}",
        f"  residual RMS = {result['residual_rms']:.4g}; interval: {result['ci_method']}",
        f"  forward model: {result['forward_model']}; figure: {result['figure']}",
    ]
    lines += [f"  warning: {w}" for w in result.get("warnings", [])]
    return "\n".join(lines)
