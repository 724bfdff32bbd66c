"""``dropswell fit-diffusivity DATA.csv --geometry ...``: least-squares D (and
optionally chi) from bath-uptake or ATR-onset data (method in
:mod:`dropswell.calibration.uptake_fit`)."""

from __future__ import annotations

import math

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
    parser.add_argument("--max-refinement", type=int, default=None, metavar="N",
                        help="at most N refinements (each doubles cells and steps) of the forward model while its "
                             "estimated discretisation error exceeds a third of the statistical half-width (default: "
                             "3 for bonded-film, 1 otherwise; 0 keeps the default resolution, the error is still added)")
    parser.add_argument("--figure", metavar="PNG", help="data-against-fit figure (default: <DATA stem>_fit.png next to DATA)")
    parser.add_argument("--cells", type=int, default=None,
                        help="cells of the bath-uptake forward model at refinement 0 (default: the model's 60); the fit "
                             "refines and adds the estimated discretisation error to the interval (see docs)")


def fit(args) -> dict:
    """The fit, no files written (``result["_family"]`` holds the uptake forward family)."""
    from pathlib import Path

    from dropswell.calibration import uptake_fit
    from hierarchy.errors import InputError

    case = args.case
    if args.J_eq is not None and args.fit_chi:
        raise InputError("--fit-chi", True, "either --J-eq (chi from the measured J_eq) or --fit-chi, not both")
    if getattr(args, "max_refinement", None) is not None and not 0 <= args.max_refinement <= 4:
        raise InputError("--max-refinement", args.max_refinement, "an integer from 0 to 4")
    if args.cells is not None and args.cells < 4:
        raise InputError("--cells", args.cells, "at least 4 cells")
    if not Path(args.data).is_file():
        raise InputError("DATA.csv", args.data, "an existing CSV file")
    if uptake_fit.is_onset_file(args.data):
        if args.geometry != "bonded-film":
            raise InputError("--geometry", args.geometry, "bonded-film for ATR onset data (a film on the crystal)")
        if args.fit_chi:
            raise InputError("--fit-chi", True, "uptake data (onset times alone do not constrain chi)")
        thickness, onset = uptake_fit.read_onsets(args.data)
        threshold = uptake_fit.DEFAULT_ONSET_FRACTION if args.onset_fraction is None else args.onset_fraction
        result = uptake_fit.fit_onsets(case, thickness, onset, threshold, J_eq=args.J_eq,
                                        onset_uncertainty=getattr(args, "onset_uncertainty", None),
                                        **({} if args.cells is None else {"cells": args.cells}))
    else:
        if args.onset_fraction is not None:
            raise InputError("--onset-fraction", args.onset_fraction, "ATR onset data (columns thickness_m,onset_time_s)")
        if getattr(args, "onset_uncertainty", None) is not None:
            raise InputError("--onset-uncertainty", args.onset_uncertainty, "ATR onset data (columns thickness_m,onset_time_s)")
        data = uptake_fit.read_uptake(args.data, case.material)
        result = uptake_fit.fit_uptake(case, data, args.geometry, J_eq=args.J_eq, fit_chi_too=args.fit_chi, cells=args.cells,
                                        cylinder_bottom=getattr(args, "cylinder_bottom", "wetted"),
                                        max_refinement=getattr(args, "max_refinement", None))
    result.setdefault("status", "ok")
    result["figure"] = str(figure_path(args))
    result["case"] = case.name
    return result


def figure_path(args):
    from pathlib import Path

    return Path(args.figure) if args.figure else Path(args.data).with_name(Path(args.data).stem + "_fit.png")


def write_figure(result: dict) -> None:
    """The data-against-fit PNG, written atomically; an unwritable path is bad
    input (``--figure``), reported after the fit was printed."""
    from pathlib import Path

    from dropswell.calibration import uptake_fit
    from dropswell.run.safe_io import atomic_path
    from hierarchy.errors import InputError

    path = Path(result["figure"])
    file_format = path.suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            uptake_fit.fit_figure(result, tmp, file_format=file_format)
    except OSError as error:  # safe_io.OutputPathError and any other write failure
        raise InputError("--figure", str(path), f"a writable file path; the fit above is complete ({error})") from None
    except ValueError as error:  # matplotlib: unknown format
        raise InputError("--figure", str(path), f"a figure file name matplotlib can write, e.g. .png ({error})") from None


def run(args) -> dict:
    """:func:`fit` and the figure (the library form of the command, without printing)."""
    result = fit(args)
    write_figure(result)
    result.pop("_family", None)
    return result


def execute(args) -> None:
    """Fit, print the result (text or ``--json``) at once, then write the figure:
    a failing figure path (exit 2) cannot lose the fit. A fit whose ``status`` is
    not ``ok`` exits 3 after printing (docs/parts/calibration.md, section 4, "Status"; the
    status is the calibration engine's, ``calibrate`` exits 0 on the same words: docs/interface.md)."""
    import json
    import sys

    from dropswell.run.safe_io import json_safe
    from hierarchy.errors import SolverError

    result = fit(args)
    printed = json_safe({k: v for k, v in result.items() if not k.startswith("_")})
    try:
        print(json.dumps(printed) if getattr(args, "json", False) else render(printed), flush=True)
    except BrokenPipeError:  # e.g. piped into head: not an error of ours
        sys.stderr.close()
    write_figure(result)
    if result["status"] != "ok":
        raise SolverError(f"fit status '{result['status']}': {result.get('status_reason', '')} "
                          "(the result is printed on stdout; exit status 3)")


def render(result: dict) -> str:
    lo, hi = (math.nan if v is None else v for v in result["ci95"])
    lines = [
        f"{result['geometry']}: D = {result['D']:.4g} m^2/s, 95 % interval [{lo:.4g}, {hi:.4g}] m^2/s "
        f"({result['n_points']} points, {result['parameters']} parameter(s)); status: {result.get('status', 'ok')}",
        f"  chi = {result['chi']:.4g} ({result['chi_source']}); implied J_eq free = {result['J_eq_free_implied']:.4g}, "
        f"lateral = {result['J_eq_lateral_implied']:.4g}",
        f"  residual RMS = {result['residual_rms']:.4g}; interval: {result['ci_method']}",
        *_discretisation_line(result),
        f"  forward model: {result['forward_model']}; figure: {result['figure']}",
    ]
    lines += [f"  warning: {w}" for w in result.get("warnings", [])]
    return "\n".join(lines)


def _discretisation_line(result: dict) -> list:
    error = result.get("ln_D_discretisation_error")
    if error is None:
        return []
    statistical = math.expm1(result["ln_D_statistical_half_width"])
    text = (f"  forward model's estimated discretisation error in D: {math.expm1(error):.3%} (added to the "
            f"statistical half-width {statistical:.3%})")
    return [text]
