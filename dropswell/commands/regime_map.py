"""``dropswell regime-map``: the temporal and geometric regime maps, simulated."""

HELP = "compute and draw the temporal-regime map (level 1) and the geometric-case/shape map (level 2)"
DESCRIPTION = (
    "The main job. (a) Temporal map: level-1 (fv1d) runs with the puddle condition on a dense grid of train "
    "periods and droplet volumes (default 48 x 48, run in batches in compiled code), drawn as absorption "
    "time t_a (level 0) against period t_dt, regions coloured by the simulated regime (flooding / matched / "
    "quantized) with their boundaries as contour lines, level 0's lines and the paper's two experiments at "
    "the map's material. (b) Geometric map: delta/R_d against L/R_d, level-2 (fv2d) runs on a coarse grid "
    "refined (quadtree) wherever a cell's corners disagree in shape class or level-0 case (default 5 x 5 "
    "nodes, 3 levels: effective 32 x 32): shape regions and boundaries, level 0's case lines, max "
    "displacement at the coarse nodes, and the runs whose shape differs from level 0's expected class. "
    "Writes temporal_map.png, geometric_map.png, regime_map.nc, regime_map.csv in --out; both maps are "
    "kept in DIR/store (one dataset per map, by content hash) and resumed by a re-run. Ranges are "
    "START STOP NUM, spaced logarithmically."
)


def add_arguments(parser):
    from dropswell.maps.regime_map import RegimeMapOptions

    d = RegimeMapOptions()
    parser.add_argument("--out", default="regime-map", metavar="DIR", help="output directory (default: %(default)s)")
    from hierarchy.presets import MATERIAL_PRESETS

    parser.add_argument("--material", default=d.material, choices=tuple(MATERIAL_PRESETS), metavar="NAME",
                        help="material preset: " + ", ".join(MATERIAL_PRESETS) + " (default: %(default)s; "
                             "`dropswell presets NAME` shows one)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help='extra override for every run, e.g. --set "material.diffusivity=2.6e-9 m^2/s"')
    parser.add_argument("--droplet-volume", default=d.droplet_volume,
                        help="droplet of the geometric map (default: %(default)s)")
    temporal = parser.add_argument_group("temporal map (a)")
    temporal.add_argument("--periods", nargs=3, default=list(d.periods), metavar=("START", "STOP", "NUM"),
                          help="train periods (default: %(default)s)")
    temporal.add_argument("--volumes", nargs=3, default=list(d.volumes), metavar=("START", "STOP", "NUM"),
                          help="droplet volumes (default: %(default)s)")
    temporal.add_argument("--footprint", default=d.footprint, help="puddle footprint radius (default: %(default)s)")
    temporal.add_argument("--layer-thickness", default=d.layer_thickness,
                          help="thickness of the laterally constrained layer (default: %(default)s)")
    temporal.add_argument("--count", type=int, default=d.temporal_count,
                          help="droplets per train (default: %(default)s)")
    temporal.add_argument("--temporal-model", default=d.temporal_model,
                          help="model of the temporal map: fv1d, run in batches (default: %(default)s)")
    temporal.add_argument("--temporal-resolution", type=float, default=d.temporal_resolution,
                          help="numerics.resolution of its runs (default: %(default)s; see docs)")
    geometric = parser.add_argument_group("geometric map (b)")
    geometric.add_argument("--thickness-ratios", nargs=3, default=list(d.thickness_ratios),
                           metavar=("START", "STOP", "NUM"),
                           help="delta/R_d of the coarse grid (default: %(default)s)")
    geometric.add_argument("--width-ratios", nargs=3, default=list(d.width_ratios),
                           metavar=("START", "STOP", "NUM"),
                           help="L/R_d of the coarse grid, L = 2 R_s (default: %(default)s)")
    geometric.add_argument("--refine-levels", type=int, default=d.refine_levels, metavar="N",
                           help="quadtree levels below the coarse grid (default: %(default)s)")
    geometric.add_argument("--geometric-count", type=int, default=d.geometric_count,
                           help="droplets per train (default: %(default)s)")
    geometric.add_argument("--geometric-period", default=d.geometric_period, help="train period (default: %(default)s)")
    geometric.add_argument("--contact", default=d.geometric_contact, choices=("continuous", "puddle", "bath"),
                           help="contact mode of the geometric runs (default: %(default)s, as the paper's FE model)")
    geometric.add_argument("--geometric-model", default=d.geometric_model,
                           help="fv2d (default), fe (slow), or none (level-0 regions only)")
    geometric.add_argument("--geometric-resolution", type=float, default=d.geometric_resolution,
                           help="numerics.resolution of its runs (default: %(default)s; see docs)")
    run = parser.add_argument_group("execution")
    run.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes (default: all cores)")
    run.add_argument("--executor", choices=("local", "dask"), default="local", help="local processes or Dask")
    run.add_argument("--scheduler", default=None, metavar="ADDR", help="a running Dask scheduler (implies dask)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")


def execute(args):
    from dropswell.maps.regime_map import RegimeMapOptions, regime_map
    from dropswell.run.runner import MODELS
    from hierarchy.errors import InputError

    if args.geometric_model not in tuple(MODELS) + ("none",):
        raise InputError("--geometric-model", args.geometric_model, "one of: " + ", ".join(MODELS) + ", none")
    options = RegimeMapOptions(
        material=args.material, overrides=tuple(args.overrides), droplet_volume=args.droplet_volume,
        footprint=args.footprint, temporal_model=args.temporal_model, layer_thickness=args.layer_thickness,
        temporal_count=args.count, periods=tuple(args.periods), volumes=tuple(args.volumes),
        geometric_model=args.geometric_model, thickness_ratios=tuple(args.thickness_ratios),
        width_ratios=tuple(args.width_ratios), refine_levels=args.refine_levels, geometric_count=args.geometric_count,
        geometric_period=args.geometric_period, geometric_contact=args.contact,
        temporal_resolution=args.temporal_resolution, geometric_resolution=args.geometric_resolution,
        executor=args.executor, workers=args.workers, scheduler=args.scheduler,
        progress=False if args.quiet else None,
    )
    return regime_map(args.out, options)
