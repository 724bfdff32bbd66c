"""``dropswell regime-map``: the paper's two regime maps, with simulations behind them.

Both maps are sweeps (:mod:`dropswell.sweep`), computed in one pool of workers
and kept in one results store (``DIR/points``), so a re-run with the same
``--out`` reuses every finished point and a Dask cluster runs them the same way.

(a) **Temporal map** — level-1 runs (``fv1d``, puddle contact) over a grid of
    train periods ``t_dt`` and droplet volumes ``V_d`` on a laterally
    constrained layer (default: the seed-disc sample, ``delta = 1 mm``,
    footprint 5 mm, ``count`` droplets, run to ``2 count t_dt``). Each point is
    drawn at (``t_dt``, ``t_a``) with ``t_a`` level 0's first-droplet absorption
    time (sorptivity of the similarity solution; ``t_a`` grows as ``V_d^2``) and
    coloured by the regime the *simulation* shows (rule of
    :func:`reduced.fv1d.simulated_regime`: flooding when the puddle never empties
    during the train, quantized when every droplet is absorbed before the next
    and the layer is then uniform to a tenth of one droplet's quantum of J,
    matched otherwise). Level 0's boundaries ``t_a = t_dt`` and
    ``t_a = 0.1 t_dt`` (:class:`hierarchy.classify.Thresholds`) are drawn over it,
    and the paper's experiments (seed-cylinder, seed-disc) are marked.

(b) **Geometric map** — ``delta/R_d`` against ``L/R_d`` (log axes, ``R_d`` the
    radius of the droplet before impact, ``L = 2 R_s``) with the case (i)–(vi)
    regions of level 0, and in each cell of the grid a level-2 run (``fv2d``,
    ``contact = "continuous"`` as in the paper's FE model, footprint
    ``min(5 mm, R_s)``) giving the shape class and the max displacement at the
    end of the train. The level-2 validity statement (from the cross-model
    table) is printed on the figure. When level 2 cannot run, the figure says so
    and shows the level-0 regions only.

Outputs in ``DIR``: ``temporal_map.png``, ``geometric_map.png``,
``regime_map.nc`` (one Dataset holding both grids), ``regime_map.csv`` (one row
per point), and the two sweeps' own datasets in ``DIR/temporal/sweep.nc`` and
``DIR/geometric/sweep.nc`` (with time series).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError

# ---------------------------------------------------------------------------
# LEVEL-2 VALIDITY STATEMENT — to be provided by the lead from the cross-model
# table (docs/validation.md). Replace the string below (or let reduced.fv2d
# expose VALIDITY, which takes precedence). It is printed on the geometric map.
# ---------------------------------------------------------------------------
LEVEL2_VALIDITY_PLACEHOLDER = (
    "Level-2 validity against level 3 (cross-model table, docs/validation.md): [statement pending]"
)

REGIME_COLOURS = {"flooding": "#4477aa", "matched": "#ee9944", "quantized": "#44aa66"}
FAILED_COLOUR = "#bbbbbb"
CASE_COLOURS = {"i": "#f2e6ff", "ii": "#e6f0ff", "iii": "#e6fff0", "iv": "#fff5e6", "v": "#ffe6e6", "vi": "#f5f5dc"}
SHAPE_MARKERS = {"mushroom": ("^", "#7b3294"), "mesa": ("s", "#d95f02"), "cap": ("o", "#1b9e77"),
                 "uniform": ("D", "#666666")}
CASE_WORDS = {
    "i": "R_d >> δ, R_d ~ L", "ii": "R_d ~ δ, R_d ~ L", "iii": "R_d << δ, R_d ~ L",
    "iv": "R_d >> δ, R_d << L", "v": "R_d ~ δ, R_d << L", "vi": "R_d << δ, R_d << L",
}


@dataclass
class RegimeMapOptions:
    """Everything the two maps depend on (defaults: the published material, 10 uL hexane droplets)."""

    material: str = "pdms33-hexane"
    overrides: tuple[str, ...] = ()  # extra --set overrides for both base cases (e.g. material.chi=0.5)
    droplet_volume: str = "10 uL"  # geometric map's droplet; the temporal map sweeps V_d
    footprint: str = "5 mm"  # temporal map's footprint radius
    # temporal map (level 1)
    temporal_model: str = "fv1d"
    layer_thickness: str = "1 mm"
    temporal_count: int = 6
    periods: tuple = ("0.3 s", "30000 s", 11)  # start, stop, num (log spacing): two per decade
    volumes: tuple = ("1 uL", "100 uL", 5)  # start, stop, num (log spacing): 1, 3.2, 10, 32, 100 uL
    # geometric map (level 2)
    geometric_model: str = "fv2d"  # or "fe", or "none" for level-0 regions only
    # default cells sit inside the level-0 regions (thin < 0.2 < comparable < 5 < thick; narrow < 10 < wide)
    thickness_ratios: tuple = (0.07, 11.0, 4)  # delta / R_d: start, stop, num (log): 0.07, 0.38, 2.0, 11
    width_ratios: tuple = (3.0, 35.0, 4)  # L / R_d: start, stop, num (log): 3, 6.8, 15.5, 35
    geometric_count: int = 10
    geometric_period: str = "15 s"
    geometric_contact: str = "continuous"
    temporal_resolution: float | None = None  # numerics.resolution of the level-1 runs (None: model default)
    # level 2 at half resolution: 5-20x faster; measured effect in docs/parts/sweeps.md
    geometric_resolution: float | None = 0.5
    # execution
    executor: str = "local"
    workers: int | None = None
    scheduler: str | None = None
    progress: bool | None = None
    dask_processes: bool = True
    thresholds: dict = field(default_factory=dict)  # hierarchy.classify.Thresholds fields

    def to_dict(self) -> dict:
        d = asdict(self)
        d["overrides"] = list(self.overrides)
        return d


def _range(option: str, spec) -> dict:
    if not (isinstance(spec, (list, tuple)) and len(spec) == 3):
        raise InputError(option, spec, "START STOP NUM")
    start, stop, num = spec
    try:
        num = int(num)
    except (TypeError, ValueError):
        raise InputError(option, spec, "START STOP NUM with NUM a whole number") from None
    return {"start": start, "stop": stop, "num": num, "spacing": "log"}


def _ratio_range(option: str, spec) -> np.ndarray:
    if not (isinstance(spec, (list, tuple)) and len(spec) == 3):
        raise InputError(option, spec, "START STOP NUM")
    try:
        start, stop, num = float(spec[0]), float(spec[1]), int(spec[2])
    except (TypeError, ValueError):
        raise InputError(option, spec, "three numbers START STOP NUM") from None
    if num < 1:
        raise InputError(option, spec, "NUM >= 1 (this range is empty)")
    if not (0 < start <= stop) or (num > 1 and start == stop):
        raise InputError(option, spec, "0 < START < STOP (or START = STOP with NUM = 1)")
    return np.geomspace(start, stop, num)


def _material_table(options: RegimeMapOptions) -> dict:
    from hierarchy import presets

    if options.material not in presets.MATERIAL_PRESETS:
        raise InputError("--material", options.material, "a material preset: " + ", ".join(presets.MATERIAL_PRESETS))
    return {"preset": options.material}


def temporal_base(options: RegimeMapOptions) -> dict:
    """The laterally constrained layer under a puddle (inline case table)."""
    return {
        "name": "regime-map-temporal",
        "material": _material_table(options),
        "sample": {"radius": "12.5 mm", "thickness": options.layer_thickness, "bottom": "roller", "side": "free"},
        "train": {"droplet_volume": options.droplet_volume, "period": "15 s", "count": options.temporal_count,
                  "footprint_radius": options.footprint, "contact": "puddle"},
        "run": {},  # duration: the case default, 2 count period (post-train equilibration included)
    }


def temporal_base_case(options: RegimeMapOptions):
    """The temporal map's base as a resolved :class:`Case` (period and volume at their base values)."""
    from hierarchy.case import apply_overrides, build_case

    raw = temporal_base(options)
    raw.pop("name")
    return build_case(apply_overrides(raw, list(options.overrides)))


def geometric_base(options: RegimeMapOptions) -> dict:
    from hierarchy.units import parse_quantity

    period = parse_quantity(options.geometric_period, "time", "--geometric-period")
    return {
        "name": "regime-map-geometric",
        "material": _material_table(options),
        "sample": {"radius": "12.5 mm", "thickness": "1 mm", "bottom": "roller", "side": "free"},
        # no footprint_radius: the case default min(5 mm, R_s)
        "train": {"droplet_volume": options.droplet_volume, "period": options.geometric_period,
                  "count": options.geometric_count, "contact": options.geometric_contact},
        "run": {"duration": period * options.geometric_count},  # the shape at the end of the train
    }


def experiment_sweeps(options: RegimeMapOptions) -> dict:
    """The paper's two experiments as they are (material, sample, 28 or 34 droplets) but with
    puddle contact, run with the temporal model: their simulated regime colours their markers."""
    from .sweep import make_sweep

    overrides = tuple(options.overrides) + tuple(_numerics(options.temporal_resolution)) + (f"material.preset={json.dumps(options.material)}",)
    return {name: make_sweep(name, options.temporal_model, {"train.contact": ["puddle"]}, base_overrides=overrides)
            for name in ("seed-cylinder", "seed-disc")}


def _numerics(resolution: float | None) -> list[str]:
    if resolution is None:
        return []
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise InputError("--resolution", resolution, "a positive refinement factor")
    return [f"numerics.resolution={float(resolution)!r}"]


def build_sweeps(options: RegimeMapOptions):
    """The temporal sweep and the geometric sweep (``None`` when ``geometric_model == "none"``)."""
    from hierarchy.case import build_case

    from .sweep import make_sweep

    overrides = tuple(options.overrides)
    temporal = make_sweep(temporal_base(options), options.temporal_model, {
        "train.period": _range("--periods", options.periods),
        "train.droplet_volume": _range("--volumes", options.volumes),
    }, base_overrides=overrides + tuple(_numerics(options.temporal_resolution)), description="regime map (a): temporal regimes, level-1 runs with the puddle condition")
    raw = geometric_base(options)
    raw.pop("name")
    droplet_radius = build_case(raw).train.droplet_radius
    thickness = _ratio_range("--thickness-ratios", options.thickness_ratios) * droplet_radius
    radius = _ratio_range("--width-ratios", options.width_ratios) * droplet_radius / 2.0
    geometric = None
    if options.geometric_model != "none":
        geometric = make_sweep(geometric_base(options), options.geometric_model, {
            "sample.thickness": [float(v) for v in thickness],
            "sample.radius": [float(v) for v in radius],
        }, base_overrides=overrides + tuple(_numerics(options.geometric_resolution)), description="regime map (b): geometric cases and shapes, level-2 runs")
    return temporal, geometric, droplet_radius, thickness, radius


def _level2_status(model: str) -> tuple[bool, str]:
    """Can the geometric model run? (False, reason) when it is missing or a stub."""
    from .runner import model_module

    if model == "none":
        return False, "no level-2 runs requested (--geometric-model none)"
    try:
        module = model_module(model)
    except InputError as error:
        return False, str(error)
    except ImportError as error:
        return False, f"model {model} cannot be imported ({error})"
    if not hasattr(module, "simulate"):
        return False, f"model {model} is not implemented yet"
    return True, ""


def validity_statement(model: str) -> str:
    """Level-2 validity statement: ``reduced.fv2d.VALIDITY`` when the model provides one."""
    if model == "fv2d":
        try:
            from reduced import fv2d

            text = getattr(fv2d, "VALIDITY", None)
            if isinstance(text, str) and text.strip():
                return text.strip()
        except ImportError:
            pass
    if model == "fe":
        return "Level 3 (large-deformation FE) is the hierarchy's reference model."
    return LEVEL2_VALIDITY_PLACEHOLDER


# ---------------------------------------------------------------------------
# run
# ---------------------------------------------------------------------------
def regime_map(out_dir: Path | str, options: RegimeMapOptions = RegimeMapOptions()) -> dict:
    """Compute both maps, write PNGs, the Dataset and the CSV; return a summary."""
    from hierarchy.classify import Thresholds

    from .sweep import Store, collect, compute, write_netcdf

    started = time.perf_counter()
    out_dir = Path(out_dir)
    try:
        thresholds = Thresholds(**options.thresholds)
    except TypeError as error:
        raise InputError("thresholds", options.thresholds, f"fields of hierarchy.classify.Thresholds ({error})") from None
    temporal, geometric, droplet_radius, thickness, radius = build_sweeps(options)
    level2_ok, level2_reason = _level2_status(options.geometric_model)
    store = Store(out_dir)
    experiments = experiment_sweeps(options)
    temporal_points = temporal.points()
    jobs = []
    if geometric is not None and level2_ok:  # the long level-2 runs first, so no core idles at the end
        jobs.append((geometric, geometric.points()))
    jobs += [(sweep, sweep.points()) for sweep in experiments.values()]
    jobs.append((temporal, temporal_points))
    counts = compute(jobs, store, options.executor, options.workers, options.scheduler, options.progress,
                     dask_processes=options.dask_processes, desc="regime map")
    temporal_ds = collect(temporal, store, temporal_points)
    (out_dir / "temporal").mkdir(exist_ok=True)
    write_netcdf(temporal_ds, out_dir / "temporal" / "sweep.nc")
    geometric_ds = None
    if geometric is not None and level2_ok:
        geometric_ds = collect(geometric, store, jobs[0][1])
        if np.all(geometric_ds["status"].values != "ok"):
            level2_ok = False
            level2_reason = "every level-2 run failed: " + str(geometric_ds["error"].values.flat[0])
        (out_dir / "geometric").mkdir(exist_ok=True)
        write_netcdf(geometric_ds, out_dir / "geometric" / "sweep.nc")
    validity = validity_statement(options.geometric_model) if level2_ok else ""
    dataset = combine(temporal_ds, geometric_ds, options, thresholds, droplet_radius, thickness, radius,
                      level2_ok, level2_reason, validity)
    for name, sweep in experiments.items():
        record = collect(sweep, store)
        regime = str(record["temporal_regime"].values.flat[0]) if "temporal_regime" in record else ""
        dataset.attrs[f"experiment_{name}_temporal_regime"] = regime
    nc_path = write_netcdf(dataset, out_dir / "regime_map.nc")
    csv_path = write_csv(dataset, out_dir / "regime_map.csv")
    figures = [plot_temporal(dataset, out_dir / "temporal_map.png", options, thresholds),
               plot_geometric(dataset, out_dir / "geometric_map.png", options, thresholds)]
    regimes = sorted({str(v) for v in dataset["temporal_regime"].values.ravel()} - {""})
    cases = sorted({str(v) for v in dataset["geometric_case"].values.ravel()} - {""})
    shapes = sorted({str(v) for v in dataset["shape"].values.ravel()} - {""}) if "shape" in dataset else []
    return {
        "out": str(out_dir),
        "dataset": str(nc_path), "csv": str(csv_path), "figures": [str(p) for p in figures],
        "temporal_points": int(temporal_ds["status"].size),
        "geometric_points": int(geometric_ds["status"].size) if geometric_ds is not None else 0,
        "computed": counts["computed"], "failed": int(np.sum(dataset["temporal_status"].values != "ok"))
        + (int(np.sum(dataset["geometric_status"].values != "ok")) if "geometric_status" in dataset else 0),
        "temporal_regimes_found": regimes, "geometric_cases_found": cases, "shapes_found": shapes,
        "level2": "ok" if level2_ok else f"not available: {level2_reason}",
        "executor": counts["executor"], "workers": counts["workers"],
        "wall_time_s": time.perf_counter() - started,
    }


# ---------------------------------------------------------------------------
# the combined Dataset and the CSV
# ---------------------------------------------------------------------------
TEMPORAL_VARIABLES = {
    "temporal_regime": "temporal_regime",  # simulated (level 1)
    "temporal_regime_level0": "temporal_regime_level0",
    "timescales_absorption_s": "absorption_s",
    "timescales_equilibration_s": "equilibration_s",
    "max_displacement_m": "temporal_max_displacement_m",
    "absorbed_volume_m3": "temporal_absorbed_volume_m3",
    "mass_balance_error": "temporal_mass_balance_error",
    "status": "temporal_status",
    "error": "temporal_error",
}
GEOMETRIC_VARIABLES = {
    "shape": "shape",
    "train_end_max_displacement_m": "train_end_max_displacement_m",
    "max_displacement_m": "max_displacement_m",
    "center_displacement_m": "center_displacement_m",
    "absorbed_volume_m3": "geometric_absorbed_volume_m3",
    "temporal_regime": "geometric_temporal_regime",
    "mass_balance_error": "geometric_mass_balance_error",
    "status": "geometric_status",
    "error": "geometric_error",
}
COORD_NAMES = {"train.period": "period_s", "train.droplet_volume": "droplet_volume_m3",
               "sample.thickness": "thickness_m", "sample.radius": "radius_m"}


def combine(temporal_ds, geometric_ds, options, thresholds, droplet_radius, thickness, radius,
            level2_ok, level2_reason, validity):
    """One Dataset: dims (period_s, droplet_volume_m3) for map (a), (thickness_m, radius_m) for map (b)."""
    import xarray as xr

    from hierarchy.classify import geometric_case

    from . import __version__

    t = temporal_ds.rename({k: v for k, v in COORD_NAMES.items() if k in temporal_ds.dims})
    data = {}
    for source, target in TEMPORAL_VARIABLES.items():
        if source in t:
            data[target] = t[source]
        elif source in ("temporal_regime", "temporal_regime_level0"):
            data[target] = xr.full_like(t["status"], "", dtype=object).astype(str)
    # how much of the layer's equilibrium capacity the whole train dispenses (> 1: the layer
    # cannot take it all, the puddle must stay: flooding by capacity rather than by rate)
    base = temporal_base_case(options)
    J0 = base.material.reference_swelling
    from hierarchy.equilibrium import equilibrium_swelling

    capacity_per_area = base.sample.thickness * (equilibrium_swelling(base.material, "lateral") - J0) / J0
    dispensed_per_area = base.train.count * t["droplet_volume_m3"] / base.train.footprint_area
    data["capacity_fraction"] = (dispensed_per_area / capacity_per_area).broadcast_like(t["status"])
    data["capacity_fraction"].attrs["long_name"] = (
        "count V_d / (pi a^2 delta (J_lateral_eq - J0)/J0): train volume over what the column absorbs at equilibrium")
    dims = ("thickness_m", "radius_m")
    cases = np.array([[geometric_case(droplet_radius, h, 2.0 * r, thresholds) for r in radius] for h in thickness])
    data["geometric_case"] = (dims, cases)
    if geometric_ds is not None and level2_ok:
        g = geometric_ds.rename({k: v for k, v in COORD_NAMES.items() if k in geometric_ds.dims})
        for source, target in GEOMETRIC_VARIABLES.items():
            if source in g:
                data[target] = g[source]
    coords = {
        "period_s": ("period_s", t["period_s"].values, {"units": "s", "long_name": "train period t_dt"}),
        "droplet_volume_m3": ("droplet_volume_m3", t["droplet_volume_m3"].values,
                              {"units": "m^3", "long_name": "droplet volume V_d"}),
        "thickness_m": ("thickness_m", thickness, {"units": "m", "long_name": "sample thickness delta"}),
        "radius_m": ("radius_m", radius, {"units": "m", "long_name": "sample radius R_s"}),
        "thickness_over_droplet_radius": ("thickness_m", thickness / droplet_radius),
        "width_over_droplet_radius": ("radius_m", 2.0 * radius / droplet_radius),
    }
    dataset = xr.Dataset(data, coords=coords)
    dataset = dataset.drop_vars([c for c in ("time",) if c in dataset.coords])
    dataset.attrs = {
        "title": "dropswell regime maps: (a) temporal regimes from level-1 runs, (b) geometric cases and shapes",
        "software": "dropswell", "software_version": __version__,
        "options_json": json.dumps(options.to_dict()),
        "thresholds_json": json.dumps(asdict(thresholds)),
        "droplet_radius_m": float(droplet_radius),
        "temporal_model": options.temporal_model,
        "temporal_base_case_json": temporal_ds.attrs["base_case_json"],
        "geometric_model": options.geometric_model,
        "geometric_base_case_json": geometric_ds.attrs["base_case_json"] if geometric_ds is not None else "",
        "level2_available": int(bool(level2_ok)),
        "level2_note": "" if level2_ok else f"level 2 not available: {level2_reason}; geometric map shows level-0 regions only",
        "level2_validity": validity,
        "temporal_regime_rule": ("simulated (reduced.fv1d.simulated_regime): flooding when the puddle never empties "
                                 "during the train; quantized when every droplet is absorbed before the next and the "
                                 "layer is then uniform to 0.1 of one droplet's quantum of J; matched otherwise"),
        "absorption_time_note": "absorption_s: level 0's first-droplet absorption time (sorptivity), not simulated",
    }
    return dataset


def write_csv(dataset, path: Path) -> Path:
    """One row per point of either map (the other map's columns empty)."""
    columns = ["map", "period_s", "droplet_volume_m3", "absorption_s", "temporal_regime", "temporal_regime_level0",
               "thickness_m", "radius_m", "thickness_over_droplet_radius", "width_over_droplet_radius",
               "geometric_case", "shape", "train_end_max_displacement_m", "status", "error"]
    rows = []
    for i, period in enumerate(dataset["period_s"].values):
        for j, volume in enumerate(dataset["droplet_volume_m3"].values):
            sel = {"period_s": i, "droplet_volume_m3": j}
            rows.append({"map": "temporal", "period_s": period, "droplet_volume_m3": volume,
                         "absorption_s": _value(dataset, "absorption_s", sel),
                         "temporal_regime": _value(dataset, "temporal_regime", sel),
                         "temporal_regime_level0": _value(dataset, "temporal_regime_level0", sel),
                         "status": _value(dataset, "temporal_status", sel),
                         "error": _value(dataset, "temporal_error", sel)})
    for i, h in enumerate(dataset["thickness_m"].values):
        for j, r in enumerate(dataset["radius_m"].values):
            sel = {"thickness_m": i, "radius_m": j}
            rows.append({"map": "geometric", "thickness_m": h, "radius_m": r,
                         "thickness_over_droplet_radius": float(dataset["thickness_over_droplet_radius"].values[i]),
                         "width_over_droplet_radius": float(dataset["width_over_droplet_radius"].values[j]),
                         "geometric_case": _value(dataset, "geometric_case", sel),
                         "shape": _value(dataset, "shape", sel),
                         "train_end_max_displacement_m": _value(dataset, "train_end_max_displacement_m", sel),
                         "status": _value(dataset, "geometric_status", sel) or "level-0 only",
                         "error": _value(dataset, "geometric_error", sel)})
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None or (isinstance(v, float) and math.isnan(v)) else v)
                             for k, v in row.items()})
    return path


def _value(dataset, name, sel):
    if name not in dataset:
        return None
    value = dataset[name].isel(sel).values.item()
    return value


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------
def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges of a log-spaced grid (geometric midpoints)."""
    logv = np.log(np.asarray(values, float))
    if logv.size == 1:
        return np.exp(np.array([logv[0] - 0.5, logv[0] + 0.5]))
    mid = 0.5 * (logv[1:] + logv[:-1])
    return np.exp(np.concatenate([[2 * logv[0] - mid[0]], mid, [2 * logv[-1] - mid[-1]]]))


@functools.lru_cache(maxsize=1)
def _experiments():
    """Where the paper's two experiments sit on both maps (level 0; computed once per process)."""
    from hierarchy.case import load_case
    from hierarchy.classify import classify

    marks = []
    for name, label in (("seed-cylinder", "seed-cylinder (case iii)"), ("seed-disc", "seed-disc (case v)")):
        info = classify(load_case(name))
        marks.append({"name": name, "label": label, "period_s": info["timescales"]["period_s"],
                      "absorption_s": info["timescales"]["absorption_s"],
                      "thickness_ratio": info["ratios"]["thickness_over_droplet_radius"],
                      "width_ratio": info["ratios"]["width_over_droplet_radius"]})
    return tuple(marks)


def _plain_log_ticks(ax) -> None:
    """Log axes labelled 0.1, 1, 10 (not 10^-1) with 2 and 5 in between when a decade is wide."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis in (ax.xaxis, ax.yaxis):
        lo, hi = axis.get_view_interval()
        decades = math.log10(hi / lo)
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if decades < 3 else (1.0,)))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(NullFormatter())


def plot_temporal(dataset, path: Path, options: RegimeMapOptions, thresholds) -> Path:
    from .plot import subplots
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    periods = dataset["period_s"].values
    volumes = dataset["droplet_volume_m3"].values
    t_a = dataset["absorption_s"].transpose("period_s", "droplet_volume_m3").values  # (period, volume)
    regime = dataset["temporal_regime"].transpose("period_s", "droplet_volume_m3").values
    status = dataset["temporal_status"].transpose("period_s", "droplet_volume_m3").values
    # t_a depends on V_d only (fixed footprint and material): one value per volume
    ta_row = np.nanmean(t_a, axis=0)
    order = ["flooding", "matched", "quantized"]
    codes = np.full(regime.shape, 3.0)
    for k, name in enumerate(order):
        codes[(regime == name) & (status == "ok")] = k
    cmap = ListedColormap([REGIME_COLOURS[n] for n in order] + [FAILED_COLOUR])

    fig, ax = subplots(figsize=(8.6, 7.6), layout="constrained")
    x_edges, y_edges = _edges(periods), _edges(ta_row)
    ax.pcolormesh(x_edges, y_edges, codes.T, cmap=cmap, vmin=-0.5, vmax=3.5, shading="flat",
                  edgecolors="white", linewidth=0.6)
    if "capacity_fraction" in dataset:
        over = dataset["capacity_fraction"].transpose("period_s", "droplet_volume_m3").values > 1.0
        from matplotlib.patches import Rectangle

        for i, j in zip(*np.nonzero(over)):
            ax.add_patch(Rectangle((x_edges[i], y_edges[j]), x_edges[i + 1] - x_edges[i], y_edges[j + 1] - y_edges[j],
                                   facecolor="none", edgecolor="#222222", hatch="///", lw=0, zorder=2))
    x_line = np.geomspace(x_edges[0], x_edges[-1], 50)
    ax.plot(x_line, thresholds.flooding_ratio * x_line, color="black", lw=1.6,
            label=f"level 0: t_a = {thresholds.flooding_ratio:g} t_dt (flooding above)")
    ax.plot(x_line, thresholds.quantized_ratio * x_line, color="black", lw=1.6, ls="--",
            label=f"level 0: t_a = {thresholds.quantized_ratio:g} t_dt (quantized below)")
    for mark, style in zip(_experiments(), ("*", "P")):
        simulated = dataset.attrs.get(f"experiment_{mark['name']}_temporal_regime", "")
        face = REGIME_COLOURS.get(simulated, "white")
        note = f": simulated {simulated} (its own train, puddle contact)" if simulated else ""
        ax.plot(mark["period_s"], mark["absorption_s"], marker=style, ms=16, color=face, mec="black", mew=1.5,
                ls="none", label=f"paper: {mark['label']}, t_dt = {mark['period_s']:.3g} s{note}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(y_edges[0], y_edges[-1])
    ax.set_xlabel("train period t_dt (s)")
    ax.set_ylabel("absorption time of one droplet t_a (s, level 0)")
    factor = ta_row[0] / volumes[0] ** 2  # t_a = factor V_d^2 exactly (fixed footprint, material)
    secondary = ax.secondary_yaxis("right", functions=(lambda ta: np.sqrt(np.maximum(ta, 1e-300) / factor) * 1e9,
                                                       lambda v: factor * (v * 1e-9) ** 2))
    secondary.set_ylabel("droplet volume V_d (uL)")
    from matplotlib.ticker import FuncFormatter

    secondary.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    base = json.loads(dataset.attrs["temporal_base_case_json"])
    ax.set_title(
        f"(a) Temporal regimes simulated by level 1 ({options.temporal_model}, puddle contact)\n"
        f"{base['train']['count']} droplets on a laterally constrained {base['sample']['thickness'] * 1e3:g} mm layer, "
        f"footprint {base['train']['footprint_radius'] * 1e3:g} mm, material {base['material']['name']}",
        fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    handles = [Patch(color=REGIME_COLOURS[n], label=f"simulated: {n}") for n in order] + handles
    if np.any(codes == 3):
        handles.append(Patch(color=FAILED_COLOUR, label="run failed (see regime_map.csv)"))
    if "capacity_fraction" in dataset and np.any(dataset["capacity_fraction"].values > 1.0):
        handles.append(Patch(facecolor="white", edgecolor="black", hatch="///",
                             label="hatched: the train exceeds the layer's equilibrium capacity"))
    _plain_log_ticks(ax)
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8, title_fontsize=8,
               title="simulated regime (colour): flooding = the puddle never empties during the train; quantized = "
                     "every droplet absorbed\nand the layer uniform (to 0.1 of one droplet's J quantum) before the "
                     "next lands; matched = otherwise. Lines: level 0's estimate from t_a / t_dt")
    fig.savefig(path, dpi=130)
    return path


def plot_geometric(dataset, path: Path, options: RegimeMapOptions, thresholds) -> Path:
    from .plot import subplots
    from matplotlib.lines import Line2D

    x = dataset["width_over_droplet_radius"].values
    y = dataset["thickness_over_droplet_radius"].values
    x_edges, y_edges = _edges(x), _edges(y)
    marks = _experiments()
    x_lo = min(x_edges[0], *(m["width_ratio"] / 1.3 for m in marks))
    x_hi = max(x_edges[-1], *(m["width_ratio"] * 1.3 for m in marks))
    y_lo, y_hi = min(y_edges[0], thresholds.thin_ratio / 2), max(y_edges[-1], thresholds.thick_ratio * 2)

    fig, ax = subplots(figsize=(8.6, 7.8), layout="constrained")
    x_bands = [(x_lo, thresholds.wide_ratio, 0), (thresholds.wide_ratio, x_hi, 3)]
    y_bands = [(y_lo, thresholds.thin_ratio, 0), (thresholds.thin_ratio, thresholds.thick_ratio, 1),
               (thresholds.thick_ratio, y_hi, 2)]
    names = ("i", "ii", "iii", "iv", "v", "vi")
    from hierarchy.classify import SHAPES

    for x0, x1, offset in x_bands:
        for y0, y1, k in y_bands:
            name = names[k + offset]
            ax.fill_between([x0, x1], y0, y1, color=CASE_COLOURS[name], lw=0, zorder=0)
            ax.text(math.sqrt(x0 * x1), y1 / 1.12, f"({name}) {CASE_WORDS[name]}\nlevel 0 expects: {SHAPES[name]}",
                    ha="center", va="top", fontsize=7.5, color="#333333", zorder=1)
    ax.axvline(thresholds.wide_ratio, color="#555555", lw=1.0)
    for level in (thresholds.thin_ratio, thresholds.thick_ratio):
        ax.axhline(level, color="#555555", lw=1.0)
    handles = []
    level2 = bool(dataset.attrs.get("level2_available", 0)) and "shape" in dataset
    if level2:
        shape = dataset["shape"].transpose("thickness_m", "radius_m").values
        status = dataset["geometric_status"].transpose("thickness_m", "radius_m").values
        u_max = dataset["train_end_max_displacement_m"].transpose("thickness_m", "radius_m").values
        for i, yi in enumerate(y):
            for j, xj in enumerate(x):
                if status[i, j] != "ok":
                    ax.plot(xj, yi, marker="x", color="#aa0000", ms=9, mew=2, zorder=3)
                    continue
                marker, colour = SHAPE_MARKERS.get(shape[i, j], ("o", "black"))
                ax.plot(xj, yi, marker=marker, color=colour, ms=10, mec="black", mew=0.6, zorder=3)
                ax.annotate(f"{u_max[i, j] * 1e3:.2g} mm", (xj, yi), xytext=(0, -13), textcoords="offset points",
                            ha="center", va="top", fontsize=7, zorder=4)
        for name, (marker, colour) in SHAPE_MARKERS.items():
            if np.any(shape == name):
                handles.append(Line2D([], [], marker=marker, color=colour, mec="black", ls="none", ms=9,
                                      label=f"level 2 shape: {name}"))
        if np.any(status != "ok"):
            handles.append(Line2D([], [], marker="x", color="#aa0000", ls="none", ms=9, mew=2, label="run failed"))
        base = json.loads(dataset.attrs["geometric_base_case_json"])
        subtitle = (f"level-2 runs ({options.geometric_model}): shape class (marker) and max displacement (label) "
                    f"at the end of the train\n{base['train']['count']} droplets of "
                    f"{base['train']['droplet_volume'] * 1e9:.3g} uL every {base['train']['period']:g} s, "
                    f"{base['train']['contact']} contact, footprint min(5 mm, R_s), material {base['material']['name']}")
        note = dataset.attrs.get("level2_validity", "")
    else:
        ax.plot(x, np.full_like(x, np.nan), alpha=0)
        xx, yy = np.meshgrid(x, y)
        ax.plot(xx.ravel(), yy.ravel(), ls="none", marker=".", color="#999999", ms=4, zorder=2)
        handles.append(Line2D([], [], ls="none", marker=".", color="#999999", ms=6,
                              label="grid of level-2 runs (not computed)"))
        subtitle = "LEVEL 2 NOT AVAILABLE: level-0 case regions only, no simulated shapes"
        note = dataset.attrs.get("level2_note", "")
        ax.text(math.sqrt(x_lo * x_hi), math.sqrt(y_lo * y_hi), "level-2 model not available:\nno simulated shapes",
                ha="center", va="center", fontsize=14, color="#aa0000", alpha=0.8, zorder=5,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "#aa0000"})
    for mark, style in zip(marks, ("*", "P")):
        handles.append(Line2D([], [], marker=style, color="white", mec="black", mew=1.3, ms=14, ls="none",
                              label=f"paper: {mark['label']}"))
        ax.plot(mark["width_ratio"], mark["thickness_ratio"], marker=style, ms=14, color="white", mec="black",
                mew=1.3, zorder=5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel("sample width over droplet radius  L / R_d  (L = 2 R_s)")
    ax.set_ylabel("sample thickness over droplet radius  δ / R_d")
    r_d = dataset.attrs["droplet_radius_m"]
    ax.set_title(f"(b) Geometric cases (level 0 regions, R_d = {r_d * 1e3:.3g} mm) and shapes\n{subtitle}",
                 fontsize=9.5)
    _plain_log_ticks(ax)
    import textwrap

    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8, title_fontsize=7.5,
               title="\n".join(textwrap.wrap(note, 130)) if note else None)
    fig.savefig(path, dpi=130)
    return path
