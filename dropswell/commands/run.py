"""``dropswell run``: simulate one case with one model and write its files."""

HELP = "simulate a case with one model (fv1d | fv2d | fe | fipy1d) and write summary, time series, profiles, fields, figures"
TAKES_CASE = True


def add_arguments(parser):
    from dropswell.runner import MODELS

    parser.add_argument("--model", default="fv1d", choices=tuple(MODELS),
                        help="fv1d: level-1 constrained column (fast); fv2d: level-2 axisymmetric reduced model; "
                             "fe: level-3 large-deformation FE (reference); fipy1d: FiPy twin of fv1d (teaching, slow). "
                             "Default: %(default)s")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output directory (default: run-<case>-<model>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the checkpoint in DIR left by an interrupted run of the same case and model")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def execute(args):
    from pathlib import Path

    from dropswell.runner import run_case

    out = Path(args.out) if args.out else Path(f"run-{args.case.name}-{args.model}")
    summary = run_case(args.case, args.model, out, resume=args.resume, progress=not args.quiet)
    keys = ("model", "temporal_regime", "geometric_case", "shape", "center_displacement_m", "max_displacement_m",
            "dispensed_volume_m3", "absorbed_volume_m3", "puddle_volume_m3", "mass_balance_error",
            "final_mean_J", "final_min_J", "final_max_J", "wall_time_s", "compile_time_s", "steps")
    shown = {key: summary[key] for key in keys}
    shown["out"] = str(out)
    return shown
