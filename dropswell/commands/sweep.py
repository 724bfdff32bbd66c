"""``dropswell sweep SWEEP.toml --out DIR``: a grid of cases on local processes or Dask."""

HELP = "run a grid of cases (any case field over lists or ranges, any model) into one xarray Dataset; resumable"
DESCRIPTION = (
    "Run every point of SWEEP.toml (base case + one --set override per swept field; the grid is the product "
    "of the axes) and collect the summaries, time series and profiles into DIR/<stem>.nc (one dataset per sweep "
    "file, named by its stem: sweep.toml -> DIR/sweep.nc). Finished points are kept in DIR/points/ the moment "
    "they finish, so a re-run with the same --out computes only what is missing; several sweep files may share "
    "one store, one at a time (a running sweep locks it). "
    "With --plot, band plots over the (single) swept field: DIR/bands_displacement.png and DIR/bands_profiles.png."
)


def add_arguments(parser):
    parser.add_argument("sweep_file", metavar="SWEEP.toml", help="sweep description (see docs: base, model, [sweep])")
    parser.add_argument("--out", metavar="DIR", help="results store and output directory (required unless --dry-run)")
    parser.add_argument("--dry-run", action="store_true",
                        help="validate SWEEP.toml and every grid point's case, print the grid, compute and write nothing")
    parser.add_argument("--executor", choices=("local", "dask"), default="local",
                        help="local: a pool of worker processes (default); dask: Dask distributed "
                             "(a LocalCluster sized to the machine, or --scheduler)")
    parser.add_argument("--scheduler", metavar="ADDR", default=None,
                        help="address of a running Dask scheduler (e.g. tcp://10.0.0.1:8786); implies --executor dask")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="worker processes (default: all cores available to this process)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="recompute points whose stored status is a solver or input error")
    parser.add_argument("--plot", action="store_true", help="write band plots over the swept field")
    parser.add_argument("--band-axis", default=None, metavar="KEY",
                        help="the swept key to draw bands over when the sweep has several axes")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--allow-model", dest="allow_models", action="append", default=[],
                        metavar="MODULE:FUNCTION",
                        help="let SWEEP.toml run this custom model (model = \"package.module:function\", imported "
                             "on every worker); a sweep file alone never chooses code to run: without this, only the "
                             "built-in models and those installed packages register (entry points "
                             "\"dropswell.models\") are accepted (repeatable)")


def execute(args):
    import sys
    from pathlib import Path

    from dropswell.sweeps import load_sweep, plot_bands, run_sweep

    from hierarchy.errors import InputError

    sweep = load_sweep(args.sweep_file, allow_models=args.allow_models)
    if args.dry_run:
        points = sweep.points()  # resolves and validates every point's case
        return {"sweep": str(args.sweep_file), "dataset": sweep.dataset_name, "model": sweep.model,
                "points": len(points), "dimensions": {axis.key: len(axis.values) for axis in sweep.axes}}
    if args.out is None:
        raise InputError("--out", "(missing)", "a results directory (or --dry-run)")
    from dropswell.run import interrupts

    # a first SIGINT / SIGTERM stops the sweep between points (every file of the store complete), a second at once
    interrupts.install(notice=lambda name: print(
        f"dropswell sweep: {name}: stopping, the points in flight are dropped (again: at once)",
        file=sys.stderr, flush=True))
    with interrupts.deferred():
        dataset, stats = run_sweep(sweep, args.out, executor=args.executor, workers=args.workers,
                                   scheduler=args.scheduler, progress=False if args.quiet else None,
                                   retry_failed=args.retry_failed)
    late = interrupts.requested()
    if late:  # every point had finished when the signal came
        print(f"dropswell sweep: {late} after the last point had finished: its files are complete", file=sys.stderr)
    _report_failures(args, dataset, stats)
    result = {
        "dataset": str(Path(args.out) / sweep.dataset_name),
        "points": stats.points, "computed": stats.computed, "reused": stats.reused, "failed": stats.failed,
        "executor": stats.executor, "workers": stats.workers, "wall_time_s": stats.wall_time_s,
        "dimensions": {axis.key: len(axis.values) for axis in sweep.axes},
    }
    if args.plot:
        result["figures"] = [str(p) for p in plot_bands(dataset, args.out, args.band_axis)]
    return result


def _report_failures(args, dataset, stats) -> None:
    """Failed points on stderr (one line per kind, with the first error); every point failed: exit 3."""
    import collections

    if not stats.failed:
        return
    statuses = dataset["status"].values.ravel().tolist()
    errors = dataset["error"].values.ravel().tolist()
    kinds = collections.Counter(s for s in statuses if s != "ok")
    messages = []
    for kind, count in kinds.items():
        first = next(e for s, e in zip(statuses, errors) if s == kind)
        messages.append(f"{count} of {stats.points} points: {kind} (first: {first[:200]})")
    args.warn(messages)
    if stats.failed == stats.points:
        args.failure = (f"every point of the sweep failed ({', '.join(f'{n} {k}' for k, n in kinds.items())}); "
                        f"the dataset records them (status, error)")
