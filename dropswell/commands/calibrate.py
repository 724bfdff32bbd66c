"""``dropswell calibrate OBS.toml --vary NAME[=lo:hi],...``: fit material parameters
to observations of several kinds (method in :mod:`dropswell.calibration.engine`, file
format and examples in docs/parts/calibrate.md)."""

from __future__ import annotations

HELP = "fit material parameters to observations (95 % intervals, profile likelihood, held-out predictions)"
DESCRIPTION = (
    "Weighted least squares of material parameters (--vary) against the observations of OBS.toml "
    "(format: docs/parts/calibrate.md). Forward runs are cached by content hash in DIR/points, so a "
    "re-run reuses them. Prints best values with 95 % intervals (Jacobian and profile likelihood), the "
    "correlation matrix, each observation's normalised residual, chi-square and its p-value."
)


def add_arguments(parser) -> None:
    parser.add_argument("observations", metavar="OBS.toml", help="observation file (docs/parts/calibrate.md)")
    parser.add_argument("--vary", default=None, metavar="NAME[=lo:hi],...",
                        help="material (or environment) keys to fit, e.g. material.diffusivity=1e-10:1e-7,material.chi "
                             "(required unless --hypotheses)")
    parser.add_argument("--hypotheses", default=None, metavar="HYP.toml",
                        help="compare the named hypotheses of this file instead of one fit: chi-square, p, AICc, "
                             "BIC, admissibility against the sourced bounds, cross-predictions "
                             "(docs/parts/calibrate.md, 'Hypotheses')")
    parser.add_argument("--reading", default="", metavar="NAME,...",
                        help="use these alternative or optional observations of OBS.toml (another reading of "
                             "the source), each instead of the observation it is an alternative of")
    parser.add_argument("--fix", default="", metavar="NAME=VALUE,...", help="material values set in every case")
    parser.add_argument("--hold-out", dest="hold_out", action="append", default=[], metavar="NAME",
                        help="fit without this observation and predict it (repeatable)")
    parser.add_argument("--check-model", dest="check_model", choices=("fe", "fv2d", "fv1d"), default=None,
                        help="re-evaluate the optimum with this model and report the change of each fitted quantity")
    parser.add_argument("--model-error", dest="model_error", action="store_true",
                        help="estimate each run observation's forward-model error (runs again at 2x resolution, "
                             "0.1x time tolerance at the optimum), add it to its sigma and fit again")
    parser.add_argument("--no-profile", dest="profile", action="store_false",
                        help="skip the profile-likelihood intervals (Jacobian intervals only)")
    parser.add_argument("--workers", type=int, default=None, help="parallel forward runs (default: the cores)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="run store, result.json and figures (default: calibrate-<OBS stem>)")


def execute(args) -> dict:
    import sys
    from pathlib import Path

    from dropswell.calibration import engine as calibrate, figures as calibrate_figures
    from dropswell.calibration.forward import Forward, parse_fix, parse_vary
    from dropswell.calibration.observations import load_observations
    from dropswell.run.safe_io import OutputPathError, write_json
    from dropswell.sweeps import Store, default_workers
    from hierarchy.errors import InputError

    from dropswell.calibration.observations import reading

    observations = load_observations(args.observations)
    if args.hypotheses:
        return _compare(args, observations)
    if not args.vary:
        raise InputError("--vary", "(missing)", "the parameters to fit, NAME[=lo:hi],... (or --hypotheses HYP.toml)")
    chosen = [s.strip() for s in args.reading.split(",") if s.strip()]
    for name in chosen:
        if name not in [o.name for o in observations]:
            raise InputError("--reading", name, "the name of an observation of " + str(args.observations))
    observations = reading(observations, chosen)
    parameters = parse_vary(args.vary)
    fixed = parse_fix(args.fix, parameters)
    names = [o.name for o in observations]
    for name in args.hold_out:
        if name not in names:
            raise InputError("--hold-out", name, "the name of an observation: " + ", ".join(names))
    used = [o for o in observations if o.name not in args.hold_out]
    held = [o for o in observations if o.name in args.hold_out]
    if not used:
        raise InputError("--hold-out", args.hold_out, "at least one observation left to fit")
    if args.workers is not None and args.workers < 1:  # (0 was taken for "the default")
        raise InputError("--workers", args.workers, "a positive whole number")
    workers = args.workers or default_workers()
    out = Path(args.out or f"calibrate-{Path(args.observations).stem}")
    store = Store(out)
    forward = Forward(used, parameters, fixed, store, workers)
    forward.values([calibrate.start_values(parameters, used[0].case)])  # bad cases fail before the fit
    result = calibrate.fit(forward, do_profile=args.profile, model_error=args.model_error)
    if held:
        result["hold_out"] = calibrate.predict_held_out(result, Forward(held, parameters, fixed, store, workers))
    if args.check_model:
        result["check_model"] = calibrate.check_model(result, forward, args.check_model)
    try:
        result["figures"] = [str(p) for p in calibrate_figures.plot(result, out)]
        write_json(out / "result.json", calibrate.public(result))
    except OutputPathError as error:
        raise InputError("--out", str(out), f"a writable directory ({error})") from None
    if result["status"] != "ok":
        for warning in result["warnings"] or [result["status"]]:
            print(f"dropswell calibrate: warning: {warning}", file=sys.stderr)
    result = calibrate.public(result)
    result["units"] = "SI"
    result["out"] = str(out)
    return result


def _compare(args, observations) -> dict:
    """``--hypotheses``: every hypothesis of the file fitted and compared (one calibration engine)."""
    import sys
    from pathlib import Path

    from dropswell.calibration.hypotheses import compare, load_hypotheses
    from dropswell.run.safe_io import OutputPathError, write_json
    from dropswell.sweeps import Store, default_workers
    from hierarchy.errors import InputError

    if args.vary or args.hold_out or args.fix or args.reading:
        raise InputError("--hypotheses", args.hypotheses,
                         "no --vary, --fix, --hold-out or --reading beside it (each hypothesis names its own)")
    hypotheses = load_hypotheses(args.hypotheses)
    workers = args.workers or default_workers()
    if workers < 1:
        raise InputError("--workers", workers, "a positive whole number")
    out = Path(args.out or f"calibrate-{Path(args.observations).stem}")

    def progress(result):
        print(f"dropswell calibrate: {result['name']}: chi-square {result['chi_square']:.3g} with {result['dof']} dof, "
              f"AICc {result['aicc']:.3g}", file=sys.stderr, flush=True)

    result = compare(observations, hypotheses, Store(out), workers, profile=args.profile, progress=progress)
    try:
        write_json(out / "comparison.json", result)
    except OutputPathError as error:
        raise InputError("--out", str(out), f"a writable directory ({error})") from None
    result["units"] = "SI"
    result["out"] = str(out)
    return result


def _render_comparison(result: dict) -> str:
    lines = ["hypothesis              k  chi-square (dof)   p        AICc     dAICc  admissible"]
    for h in result["hypotheses"]:
        adm = h.get("admissibility")
        admissible = "-" if adm is None else ("yes" if adm["admissible"] else "no: " + ", ".join(adm["failing"]))
        lines.append(f"  {h['name'][:20]:20s} {h['n_parameters']:2d}  {h['chi_square']:8.3g} ({h['dof']})"
                     f"   {_fmt(h['p_value']):8s} {h['aicc']:8.4g} {h['delta_aicc']:6.3g}  {admissible}")
        for c in h.get("cross_predictions", []):
            if c.get("note"):
                lines.append(f"      fitted on {c['fitted_on']}: {c['note']}")
            for row in c.get("predictions", []):
                lines.append(f"      fitted on {c['fitted_on']}: {row['name']} predicted {_fmt(row['predicted'])}, "
                             f"measured {row['value']:.4g}: normalised error {_fmt(row['normalised_error'])}")
    lines.append(f"  written: {result['out']}/comparison.json")
    return "\n".join(lines)


def _fmt(v):
    return "-" if v is None or v != v else f"{v:.4g}"


def _unit(text: str) -> str:
    return f" {text}" if text else ""


def render(result: dict) -> str:
    if "hypotheses" in result:
        return _render_comparison(result)
    from dropswell.calibration.forward import UNITS
    from dropswell.calibration.observations import si_unit

    lines = [f"status: {result['status']}; chi-square {result['chi_square']:.4g} with {result['dof']} dof, "
             f"p = {_fmt(result['p_value'])}"]
    for name, p in result["parameters"].items():
        prof, scaled = p.get("ci95_profile"), p.get("ci95_scaled")
        lines.append(f"  {name} = {p['value']:.4g}{_unit(UNITS.get(name, ''))}  95 % [{_fmt(p['ci95'][0])}, "
                     f"{_fmt(p['ci95'][1])}] (Jacobian)"
                     + (f", [{_fmt(prof[0])}, {_fmt(prof[1])}] (profile)" if prof else "")
                     + (f", [{_fmt(scaled[0])}, {_fmt(scaled[1])}] (Jacobian x sqrt(chi2/dof): poor fit)"
                        if scaled else ""))
    names = list(result["correlation"])
    if len(names) > 1:
        def corr(a, b):
            value = result["correlation"][a][b]
            return "undetermined" if value is None else f"{value:+.3f}"

        lines.append("  correlation: " + "; ".join(
            f"{a.split('.')[-1]}/{b.split('.')[-1]} {corr(a, b)}" for i, a in enumerate(names) for b in names[i + 1:]))
    lines.append("  observation                                   value        sigma        fitted       residual  unit")
    for row in result["observations"]:
        unit = si_unit(row.get("quantity", "")) or "-"
        if isinstance(row["value"], list):
            lines.append(f"  {row['name'][:44]:44s}  (curve, {len(row['value'])} points)            RMS {row['residual']:+.3f}"
                         f"    {unit}")
        else:
            lines.append(f"  {row['name'][:44]:44s}  {row['value']:<11.4g}  {row['sigma']:<11.4g}  "
                         f"{row['fitted']:<11.4g}  {row['residual']:+.3f}    {unit}")
    lines.append("  (values in SI; residual = (fitted - value) / sigma)")
    if "model_error" in result:
        lines.append("  model error added to sigma (2 x |refined - forward|): " + "; ".join(
            f"{row['name']} {row['model_error']:.3g}" for row in result["observations"]
            if isinstance(row.get("model_error"), float)))
    for row in result.get("hold_out", []):
        lines.append(f"  held out {row['name']}: predicted {row['predicted']:.4g} "
                     f"[{row['ci95'][0]:.4g}, {row['ci95'][1]:.4g}] (linearised [{row['ci95_linear'][0]:.4g}, "
                     f"{row['ci95_linear'][1]:.4g}], re-run at its ends [{row['ci95_rerun'][0]:.4g}, "
                     f"{row['ci95_rerun'][1]:.4g}]: the linearisation {row['linearisation']}), measured {row['value']:.4g} "
                     f"+- {row['sigma']:.4g}: normalised error {row['normalised_error']:+.2f}")
    for row in result.get("check_model", {}).get("observations", []):
        lines.append(f"  {result['check_model']['model']} at the optimum: {row['name']}: {row['fitted']:.4g} -> "
                     f"{_fmt(row['checked'])} (change {_fmt(row['change'])})")
    runs = result["forward_runs"]
    lines.append(f"  forward runs: {runs['computed']} computed, {runs['reused']} reused; figures: "
                 + ", ".join(result.get("figures", [])))
    return "\n".join(lines)
