"""``dropswell report``: regenerate the validation report (figures and tables)."""

HELP = "regenerate the validation report: the paper's experiments, cases ii-vi, regime maps, statements table"
DESCRIPTION = (
    "Runs everything the validation report shows (the material presets: published and calibrated to J_eq; "
    "both contact models; the band over D) "
    "through the sweep machinery (parallel, cached and resumable in DIR/report-runs) and writes DIR/validation.md "
    "with its figures in DIR/figures. docs/validation.md is the output of `dropswell report --out docs`."
)


def add_arguments(parser):
    from dropswell.run.runner import MODELS

    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--quick", action="store_true",
                        help="coarse settings (coarse resolution, small regime maps): a smoke test in minutes")
    parser.add_argument("--model", default="fe", choices=tuple(MODELS),
                        help="model behind the profiles and shapes (default: %(default)s, the reference level)")
    parser.add_argument("--resolution", type=float, default=None,
                        help="numerics.resolution of those runs (default: fe 0.5, other models their own; "
                             "--quick: fe 0.35, others 0.5)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--executor", choices=("local", "dask"), default="local", help="default: %(default)s")
    parser.add_argument("--scheduler", default=None, metavar="ADDR", help="address of a running Dask scheduler")
    parser.add_argument("--store", default=None, metavar="DIR",
                        help="where the runs are cached (default: OUT/report-runs); a re-run with the same store "
                             "reuses every finished run")
    parser.add_argument("--no-regime-map", action="store_true", help="skip the regime maps")
    parser.add_argument("--reuse-only", action="store_true",
                        help="render from the runs already finished in the store, compute nothing "
                             "(missing runs are listed in the report)")
    parser.add_argument("--materials", default="published,calibrated",
                        help="comma-separated material presets to include (default: %(default)s)")
    parser.add_argument("--contacts", default="continuous,puddle",
                        help="comma-separated contact models to include (default: %(default)s)")


def _choices(option, text, allowed):
    from hierarchy.errors import InputError

    items = tuple(item.strip() for item in text.split(",") if item.strip())
    if not items or any(item not in allowed for item in items):
        raise InputError(option, text, "a comma-separated list of: " + ", ".join(allowed))
    return items


def execute(args):
    from dropswell.report.build import CONTACTS, MATERIALS, ReportOptions, build_report

    options = ReportOptions(quick=args.quick, model=args.model, resolution=args.resolution, workers=args.workers,
                            executor=args.executor, scheduler=args.scheduler, regime_map=not args.no_regime_map,
                            store=args.store, reuse_only=args.reuse_only, materials=_choices("--materials", args.materials, tuple(MATERIALS)),
                            contacts=_choices("--contacts", args.contacts, CONTACTS))
    result = build_report(args.out, options)
    return {"out": args.out, "validation": f"{args.out}/validation.md", "figures": list(result["figures"].values()),
            "computed_runs": result["computed_runs"], "failed_runs": result["failed_runs"],
            "wall_time_s": result["wall_time_s"]}
