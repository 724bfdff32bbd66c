"""``dropswell classify``: level-0 regime, geometric case and timescales."""

HELP = "level-0 temporal regime, geometric case (i)-(vi), timescales and quantized J_n of a case"
TAKES_CASE = True


def add_arguments(parser):
    from hierarchy.classify import Thresholds

    defaults = Thresholds()
    group = parser.add_argument_group("thresholds (see docs/theory.md)")
    group.add_argument("--flooding-ratio", type=float, default=defaults.flooding_ratio,
                       help="t_a/t_dt at and above which the regime is 'flooding' (default %(default)s)")
    group.add_argument("--quantized-ratio", type=float, default=defaults.quantized_ratio,
                       help="t_a/t_dt at and below which the regime is 'quantized' (default %(default)s)")
    group.add_argument("--thin-ratio", type=float, default=defaults.thin_ratio,
                       help="delta/R_d below which the sample counts as thin (default %(default)s)")
    group.add_argument("--thick-ratio", type=float, default=defaults.thick_ratio,
                       help="delta/R_d above which the sample counts as thick (default %(default)s)")
    group.add_argument("--wide-ratio", type=float, default=defaults.wide_ratio,
                       help="L/R_d above which the sample counts as wide (default %(default)s)")


def thresholds_from(args):
    """The thresholds, each option checked under its own name (``--flooding-ratio ...``)."""
    import math

    from hierarchy.classify import Thresholds
    from hierarchy.errors import InputError

    for option in ("flooding_ratio", "quantized_ratio", "thin_ratio", "thick_ratio", "wide_ratio"):
        value = getattr(args, option)
        if not (math.isfinite(value) and value > 0):
            raise InputError("--" + option.replace("_", "-"), value, "a positive finite number")
    if not args.quantized_ratio < args.flooding_ratio:
        raise InputError("--quantized-ratio", args.quantized_ratio, f"less than --flooding-ratio ({args.flooding_ratio:g})")
    if not args.thin_ratio < args.thick_ratio:
        raise InputError("--thin-ratio", args.thin_ratio, f"less than --thick-ratio ({args.thick_ratio:g})")
    return Thresholds(
        flooding_ratio=args.flooding_ratio, quantized_ratio=args.quantized_ratio,
        thin_ratio=args.thin_ratio, thick_ratio=args.thick_ratio, wide_ratio=args.wide_ratio,
    )


def execute(args):
    from hierarchy.classify import classify

    result = {"case": args.case.name}
    result.update(classify(args.case, thresholds_from(args)))
    return result
