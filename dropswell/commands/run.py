"""``dropswell run``: simulate one case with one model and write its files."""

HELP = "simulate a case with one model (fv1d | fv2d | fe | fipy1d) and write summary, time series, profiles, fields, figures"
TAKES_CASE = True
# every file is written and closed when execute returns: the console script may end the process
# without the interpreter's teardown (dropswell.cli.entry)
FAST_EXIT = True


def add_arguments(parser):
    from dropswell.run.runner import DEFAULT_MODEL, MODELS

    parser.add_argument("--model", default=DEFAULT_MODEL, choices=tuple(MODELS),
                        help="fv1d: level-1 constrained column (fastest, 1-D); fv2d: level-2 axisymmetric reduced model "
                             "(seconds); fe: level-3 large-deformation FE (reference, minutes); fipy1d: FiPy twin of "
                             "fv1d (teaching, slow). Default: %(default)s")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output directory (default: run-<case>-<model>); the files of another run in it are "
                             "removed first")
    parser.add_argument("--resume", action="store_true",
                        help="continue from the checkpoint in DIR left by an interrupted run of the same case and model")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-figures", action="store_true",
                        help="skip timeseries.png and profiles.png (the figures cost about as much as a level-1 solve)")


def execute(args):
    import sys
    from pathlib import Path

    from dropswell.run import interrupts

    # a first SIGINT / SIGTERM stops the model at its next report with its last good state written
    # (docs/interface.md "Signals"), or the run before its model starts; a second one stops at once
    interrupts.install(notice=lambda name: print(
        f"dropswell run: {name}: stopping at the model's next report, its last good state kept (again: at once)",
        file=sys.stderr, flush=True))
    with interrupts.deferred():
        from dropswell.run.runner import MODEL_TITLES, run_case

        out = Path(args.out) if args.out else Path(f"run-{args.case.name}-{args.model}")
        if not args.quiet:  # the model that runs, before a run that may take minutes
            print(f"dropswell run: {args.case.name} with {args.model} ({MODEL_TITLES[args.model]}) -> {out}",
                  file=sys.stderr, flush=True)
        summary = run_case(args.case, args.model, out, resume=args.resume, progress=not args.quiet,
                           warn=getattr(args, "warn", None), figures=not args.no_figures, stop=interrupts.requested)
        late = interrupts.requested()
        if late:  # the run had finished when the signal came: its files are complete
            print(f"dropswell run: {late} after the run had finished: its files are complete", file=sys.stderr)
    keys = ("model", "temporal_regime", "geometric_case", "shape", "center_displacement_m", "max_displacement_m",
            "dispensed_volume_m3", "absorbed_volume_m3", "puddle_volume_m3", "mass_balance_error",
            "final_mean_J", "final_min_J", "final_max_J", "wall_time_s", "compile_time_s", "steps",
            "post_instability")
    shown = {key: summary[key] for key in keys}
    shown["warnings"] = summary["warnings"]
    shown["out"] = str(out)
    return shown


def render(result: dict) -> str:
    """Text output; the first line names the model that ran."""
    from dropswell.cli import render_text
    from dropswell.run.runner import MODEL_TITLES

    rest = {k: v for k, v in result.items() if k not in ("model", "warnings")}
    lines = [f"model: {result['model']} ({MODEL_TITLES.get(result['model'], 'custom')})", render_text(rest)]
    if result.get("warnings"):
        lines.append("warnings (also on stderr and in summary.json):")
        lines.extend(f"  {w}" for w in result["warnings"])
    return "\n".join(lines)
