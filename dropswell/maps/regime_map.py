"""``dropswell regime-map``: the paper's two regime maps, dense, with simulations behind them.

(a) **Temporal map** — level 1 (``fv1d``, puddle contact) on a dense grid
    (default 48 x 48) of train periods ``t_dt`` and droplet volumes ``V_d`` on a
    laterally constrained layer (default: ``delta = 1 mm``, footprint 5 mm,
    ``count`` droplets, run to ``2 count t_dt``). All points of a block run in
    one compiled call (:mod:`reduced.fv1d_batch`: ``prange`` over points, one
    result array per quantity, no per-point files). Each point is drawn at
    (``t_dt``, ``t_a``), ``t_a`` level 0's first-droplet absorption time (grows
    as ``V_d^2``), coloured by the regime the *simulation* shows (rule of
    :func:`reduced.fv1d.simulated_regime`); the regions' boundaries are contour
    lines, level 0's lines ``t_a = t_dt`` and ``t_a = 0.1 t_dt`` are drawn over
    them, and the paper's experiments (seed-cylinder, seed-disc) are marked at
    their ``t_a`` for the material of the map (``--material``, ``--set``).

(b) **Geometric map** — ``delta/R_d`` against ``L/R_d`` (log axes, ``L = 2 R_s``),
    refined adaptively: a coarse grid of level-2 runs (``fv2d``, continuous
    contact as in the paper's FE model, footprint ``min(5 mm, R_s)``), then
    quadtree refinement of every cell whose four corners disagree in the
    simulated shape class or in level 0's case (i)-(vi), ``refine_levels``
    times (default: 5 x 5 coarse nodes, 3 levels: effective 32 x 32 cells).
    Shape regions are filled, their boundaries drawn, level 0's case lines
    overlaid, the max displacement labelled at the coarse nodes, and every
    run whose shape differs from level 0's expected class for its case marked.

Store (``DIR/store``): one dataset per map, named by the content hash of its
grid, base case, model and model version; the temporal map is saved after
every block of points and the geometric map after every refinement round, so
an interrupted map resumes where it stopped and a finished one is reused.

Outputs in ``DIR``: ``temporal_map.png``, ``geometric_map.png``,
``regime_map.nc`` (both maps: the temporal grid, the geometric runs and the
refined raster), ``regime_map.csv`` (one row per temporal point and per
level-2 run). Rule, run counts and resolution: attributes of the Dataset and
the summary (``--json``): ``temporal_points``, ``geometric_runs``,
``geometric_effective_resolution``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError

# bumped when the map's own rules change (refinement, block layout, stored variables)
# 3: the batched level-1 points carry the model forms (they ran the Hong law before); 4: the crease variables
MAP_VERSION = 4
# hard limits, checked before anything is allocated (docs/interface.md "Limits"): the temporal grid's points
# (NUM x NUM runs of level 1, ~120 bytes each in memory) and the nodes of the geometric map's refined lattice
# ((coarse - 1) 2^levels + 1 per axis: every node the refinement could run, and the raster drawn from them)
MAX_TEMPORAL_POINTS = 100_000
MAX_LATTICE_NODES = 100_000
MAX_REFINE_LEVELS = 16
BYTES_PER_POINT = 120  # the temporal store's arrays per point (11 fields, the grid's coordinates)
REFINEMENT_RULE = ("quadtree: split every cell whose four corner runs disagree in simulated shape class "
                   "(a failed run counts as its own class) or in level 0's geometric case (i)-(vi)")


@dataclass
class RegimeMapOptions:
    """Everything the two maps depend on (defaults: the published material, 10 uL hexane droplets)."""

    material: str = "pdms33-hexane"
    overrides: tuple[str, ...] = ()  # extra --set overrides for both base cases (e.g. material.chi=0.5)
    droplet_volume: str = "10 uL"  # geometric map's droplet; the temporal map sweeps V_d
    footprint: str = "5 mm"  # temporal map's footprint radius
    # temporal map (level 1, batch)
    temporal_model: str = "fv1d"
    layer_thickness: str = "1 mm"
    temporal_count: int = 6
    periods: tuple = ("0.3 s", "30000 s", 48)  # start, stop, num (log spacing)
    volumes: tuple = ("1 uL", "100 uL", 48)  # start, stop, num (log spacing)
    # half resolution: 3x cheaper, no regime changed on a 24 x 24 grid, train-end
    # displacement within 0.8% (docs/parts/regime-map.md)
    temporal_resolution: float | None = 0.5
    block_size: int = 256  # temporal points per compiled call and per store save
    # geometric map (level 2, adaptive)
    geometric_model: str = "fv2d"  # or "fe", or "none" for level-0 regions only
    thickness_ratios: tuple = (0.07, 11.0, 5)  # delta / R_d: start, stop, coarse nodes (log)
    width_ratios: tuple = (3.0, 35.0, 5)  # L / R_d: start, stop, coarse nodes (log)
    refine_levels: int = 3  # quadtree levels below the coarse grid
    geometric_count: int = 10
    geometric_period: str = "15 s"
    geometric_contact: str = "continuous"
    geometric_resolution: float | None = 0.25  # accuracy traded: docs/parts/regime-map.md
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


# ---------------------------------------------------------------------------
# options -> grids and base cases
# ---------------------------------------------------------------------------
def _range_spec(option: str, spec) -> tuple:
    if not (isinstance(spec, (list, tuple)) and len(spec) == 3):
        raise InputError(option, spec, "START STOP NUM")
    try:
        num = int(spec[2])
    except (TypeError, ValueError):
        raise InputError(option, spec, "START STOP NUM with NUM a whole number") from None
    return spec[0], spec[1], num


def _check_grid(sizes: dict, limit: int, what: str) -> None:
    """The product of the axes' sizes within ``limit`` (before any array of that size exists)."""
    total = math.prod(sizes.values())
    if total > limit:
        raise InputError(" x ".join(sizes), " x ".join(str(n) for n in sizes.values()) + f" = {total} {what}",
                         f"at most {limit} (hard limit: each is a run, its arrays alone would take "
                         f"~{total * BYTES_PER_POINT / 2 ** 20:.0f} MiB)")


def _quantity_range(option: str, spec, dimension: str) -> np.ndarray:
    """START STOP NUM with units, log spaced (START <= STOP)."""
    from hierarchy.units import parse_quantity

    start, stop, num = _range_spec(option, spec)
    _check_grid({option: max(num, 1)}, MAX_TEMPORAL_POINTS, "points")
    lo = parse_quantity(start, dimension, f"{option} START")
    hi = parse_quantity(stop, dimension, f"{option} STOP")
    return _geomspace(option, spec, lo, hi, num)


def _geomspace(option, spec, lo, hi, num) -> np.ndarray:
    if num < 1:
        raise InputError(option, spec, "NUM >= 1 (this range is empty)")
    if not (0 < lo <= hi) or (num > 1 and lo == hi):
        raise InputError(option, spec, "0 < START < STOP (or START = STOP with NUM = 1)")
    return np.geomspace(lo, hi, num)


def _ratio_range(option: str, spec) -> np.ndarray:
    start, stop, num = _range_spec(option, spec)
    try:
        lo, hi = float(start), float(stop)
    except (TypeError, ValueError):
        raise InputError(option, spec, "three numbers START STOP NUM") from None
    return _geomspace(option, spec, lo, hi, num)


def _material_table(options: RegimeMapOptions) -> dict:
    from hierarchy import presets

    if options.material not in presets.MATERIAL_PRESETS:
        raise InputError("--material", options.material, "a material preset: " + ", ".join(presets.MATERIAL_PRESETS))
    return {"preset": options.material}


def _numerics(option: str, resolution: float | None) -> list[str]:
    if resolution is None:
        return []
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise InputError(option, resolution, "a positive refinement factor")
    return [f"numerics.resolution={float(resolution)!r}"]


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


def _build(raw: dict, overrides):
    from hierarchy.case import apply_overrides, build_case

    raw = dict(raw)
    name = raw.pop("name")
    return build_case(apply_overrides(raw, list(overrides)), name=name)


def temporal_base_case(options: RegimeMapOptions):
    """The temporal map's base as a resolved :class:`Case` (period and volume at their base values)."""
    return _build(temporal_base(options), tuple(options.overrides)
                  + tuple(_numerics("--temporal-resolution", options.temporal_resolution)))


def _fixed_duration(options: RegimeMapOptions, base) -> float | None:
    """``run.duration`` set by --set applies to every point; otherwise each point runs to 2 count t_dt."""
    from hierarchy.case import parse_override

    keys = [parse_override(text)[0] for text in options.overrides]
    return base.run.duration if ["run", "duration"] in keys else None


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


def geometric_case_at(options: RegimeMapOptions, width_ratio: float, thickness_ratio: float, droplet_radius: float):
    """The level-2 case of one node of the geometric map."""
    return _build(geometric_base(options), tuple(options.overrides) + (
        f"sample.thickness={float(thickness_ratio * droplet_radius)!r}",
        f"sample.radius={float(width_ratio * droplet_radius / 2.0)!r}")
        + tuple(_numerics("--geometric-resolution", options.geometric_resolution)))


def experiment_cases(options: RegimeMapOptions) -> dict:
    """The paper's two experiments as they are (sample, 28 or 34 droplets) with the map's material
    and ``--set`` overrides, and puddle contact (their markers' regime is simulated by level 1)."""
    from hierarchy.case import read_case

    overrides = [f"material.preset={json.dumps(options.material)}", *options.overrides, "train.contact=puddle"]
    overrides += _numerics("--temporal-resolution", options.temporal_resolution)
    return {name: read_case(name, overrides) for name in ("seed-cylinder", "seed-disc")}


def experiment_marks(options: RegimeMapOptions, thresholds) -> tuple:
    """Where the paper's experiments sit on both maps (level 0) for the map's material."""
    from hierarchy.classify import classify

    labels = {"seed-cylinder": "seed-cylinder (case iii)", "seed-disc": "seed-disc (case v)"}
    marks = []
    for name, case in experiment_cases(options).items():
        info = classify(case, thresholds)
        marks.append({"name": name, "label": labels[name], "period_s": info["timescales"]["period_s"],
                      "absorption_s": info["timescales"]["absorption_s"],
                      "thickness_ratio": info["ratios"]["thickness_over_droplet_radius"],
                      "width_ratio": info["ratios"]["width_over_droplet_radius"]})
    return tuple(marks)


def _level2_status(model: str) -> tuple[bool, str]:
    """Can the geometric model run? (False, reason) when it is none or unknown."""
    from ..run.runner import model_function

    if model == "none":
        return False, "no level-2 runs requested (--geometric-model none)"
    try:
        model_function(model)
    except InputError as error:
        return False, str(error)
    return True, ""


def validity_statement(model: str) -> str:
    """What the shapes of the geometric map are worth: level 2's measured validity
    against level 3 (``reduced.fv2d.VALIDITY``), or the FE as the reference."""
    if model == "fv2d":
        from reduced import fv2d

        return fv2d.VALIDITY.strip()
    if model == "fe":
        return "Level 3 (large-deformation FE) is the hierarchy's reference model."
    return (f"{model}: no measured validity against level 3 for the shapes of this map "
            "(docs/parts/cross-model-table.md compares fv2d and fv1d with the FE)")


def _content_hash(payload: dict) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------
# tasks (run in the pool's workers, or in this process with one worker)
# ---------------------------------------------------------------------------
def _temporal_block(base, periods, volumes, fixed_duration, threads):
    """One block of temporal points: arrays of the batch result."""
    import numba

    from reduced import fv1d_batch

    if threads:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    result = fv1d_batch.run_batch(base, periods, volumes, fixed_duration)
    return {name: getattr(result, name) for name in TEMPORAL_FIELDS}


def _level2_run(case, model):
    """One node of the geometric map: shape, displacements, status (never raises for the model)."""
    from hierarchy.errors import SolverError

    from ..run.runner import model_function

    started = time.perf_counter()
    record = {"status": "ok", "error": "", "shape": "", "train_end_max_displacement_m": math.nan,
              "temporal_regime": "", "crease_onset_s": math.nan, "crease_max_margin": math.nan}
    try:
        result = model_function(model)(case)
        record.update(shape=str(result.shape), train_end_max_displacement_m=float(result.train_end_max_displacement))
        events = result.crease_events()
        record.update(crease_onset_s=math.nan if events["onset_s"] is None else float(events["onset_s"]),
                      crease_max_margin=math.nan if events["max_margin"] is None else float(events["max_margin"]))
    except SolverError as error:
        record.update(status="solver_error", error=str(error))
    except InputError as error:
        record.update(status="input_error", error=str(error))
    except Exception as error:  # noqa: BLE001 (one broken node must not kill the map; recorded)
        record.update(status="error", error=f"{type(error).__name__}: {error}")
    record["elapsed_s"] = time.perf_counter() - started
    return record


def _experiment_run(case):
    from reduced import fv1d

    try:
        return fv1d.solve(case).temporal_regime
    except Exception as error:  # noqa: BLE001 (a marker without its simulated colour, reported)
        return f"failed: {error}"


class _InlineTask:
    """A task of the one-worker pool: run when it is waited for."""

    def __init__(self, fn, args):
        self.fn, self.args = fn, args


class _Pool:
    """Submit/wait over local processes (forked before any numba thread starts in this process),
    a Dask cluster, or this process (one worker)."""

    def __init__(self, executor: str, workers: int, scheduler: str | None, dask_processes: bool):
        self.kind, self.client, self.cluster, self.pool = executor, None, None, None
        if executor == "dask":
            import logging

            from distributed import Client, LocalCluster

            from ..sweeps import SCHEDULER_TIMEOUT_S

            if scheduler:
                try:
                    self.client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
                except (OSError, TimeoutError) as error:
                    raise InputError("--scheduler", scheduler, f"the address of a running Dask scheduler ({error})") from None
            else:
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=dask_processes,
                                            dashboard_address=None, silence_logs=logging.CRITICAL)
                self.client = Client(self.cluster)
        elif workers > 1:
            from ..run.pools import local_pool

            self.pool = local_pool(workers)
        else:
            self.kind = "inline"
        self.queue = []  # inline: tasks run when waited for

    def submit(self, fn, *args):
        if self.client is not None:
            return self.client.submit(fn, *args, pure=False)
        if self.pool is not None:
            return self.pool.submit(fn, *args)
        task = _InlineTask(fn, args)
        self.queue.append(task)
        return task

    def wait_some(self, pending):
        """Some finished futures among ``pending`` and their results: list of (future, result)."""
        if self.kind == "inline":
            task = next(t for t in self.queue if any(t is p for p in pending))
            self.queue.remove(task)
            return [(task, task.fn(*task.args))]
        if self.client is not None:
            from distributed import wait
        else:
            from concurrent.futures import wait
        done, _ = wait(list(pending), return_when="FIRST_COMPLETED")
        return [(f, f.result()) for f in done]

    def close(self, interrupted: bool = False):
        """Shut down; ``interrupted`` (SIGINT / SIGTERM): end the workers now, the tasks in flight are
        recomputed by the next run (the stores keep what finished)."""
        if self.pool is not None:
            if interrupted:
                from ..run.pools import end_workers

                end_workers(self.pool)
            else:
                self.pool.shutdown(wait=True, cancel_futures=True)
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


# ---------------------------------------------------------------------------
# the temporal map's store
# ---------------------------------------------------------------------------
TEMPORAL_FIELDS = ("regime", "train_end_displacement", "final_displacement", "max_displacement", "final_min_J",
                   "final_max_J", "final_mean_J", "max_spread_over_quantum", "crease_onset", "crease_max_margin", "steps",
                   "status", "fallback")


class TemporalStore:
    """One dataset per temporal map: the grid's points (C order, period slowest) in blocks."""

    def __init__(self, store_dir: Path, base, periods, volumes, fixed_duration, block_size: int):
        from ..run.runner import MODEL_VERSIONS

        self.base, self.periods, self.volumes, self.fixed_duration = base, periods, volumes, fixed_duration
        self.block_size = int(block_size)
        self.key = _content_hash({"base": base.to_dict(), "periods": periods.tolist(), "volumes": volumes.tolist(),
                                  "fixed_duration": fixed_duration, "model": "fv1d_batch",
                                  "model_version": MODEL_VERSIONS.get("fv1d", 0), "map_version": MAP_VERSION,
                                  "block_size": self.block_size})
        self.path = Path(store_dir) / f"temporal-{self.key}.nc"
        n = periods.size * volumes.size
        grid_p, grid_v = np.meshgrid(periods, volumes, indexing="ij")
        self.flat_periods, self.flat_volumes = grid_p.ravel(), grid_v.ravel()
        self.blocks = [(start, min(start + self.block_size, n)) for start in range(0, n, self.block_size)]
        self.arrays = {name: np.full(n, -1 if name in ("regime", "steps", "status") else np.nan,
                                     dtype=np.int64 if name in ("regime", "steps", "status") else np.float64)
                       for name in TEMPORAL_FIELDS}
        self.arrays["fallback"] = np.zeros(n, dtype=bool)
        self.done = np.zeros(len(self.blocks), dtype=bool)
        self._load()

    def _load(self):
        if not self.path.exists():
            return
        import xarray as xr

        try:
            with xr.open_dataset(self.path) as ds:
                if ds.attrs.get("content_hash") != self.key:
                    return
                done = ds["block_done"].values.astype(bool)
                arrays = {name: ds[name].values.copy() for name in TEMPORAL_FIELDS}
        except (OSError, KeyError, ValueError):  # unreadable: recompute (the file is replaced atomically)
            return
        self.done = done
        for name, values in arrays.items():
            self.arrays[name] = values.astype(self.arrays[name].dtype)

    def pending_blocks(self) -> list[int]:
        return [k for k in range(len(self.blocks)) if not self.done[k]]

    def block_points(self, k: int):
        start, stop = self.blocks[k]
        return self.flat_periods[start:stop], self.flat_volumes[start:stop]

    def put(self, k: int, values: dict):
        start, stop = self.blocks[k]
        for name in TEMPORAL_FIELDS:
            self.arrays[name][start:stop] = values[name]
        self.done[k] = True

    def save(self):
        import xarray as xr

        from ..run.safe_io import atomic_path

        data = {name: ("point", values.astype(np.int8) if values.dtype == bool else values)
                for name, values in self.arrays.items()}
        data["block_done"] = ("block", self.done.astype(np.int8))
        ds = xr.Dataset(data, coords={"period_s": ("point", self.flat_periods),
                                      "droplet_volume_m3": ("point", self.flat_volumes)})
        ds.attrs = {"content_hash": self.key, "block_size": self.block_size,
                    "base_case_json": json.dumps(self.base.to_dict(), default=str)}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            ds.to_netcdf(tmp)

    def grid(self, name):
        return self.arrays[name].reshape(self.periods.size, self.volumes.size)


# ---------------------------------------------------------------------------
# the geometric map: quadtree over the coarse grid
# ---------------------------------------------------------------------------
class QuadTree:
    """Nodes on a lattice of ``(n - 1) 2^levels + 1`` points per axis (log spaced); cells
    ``(i, j, size)`` in lattice units, coarse cells of size ``2^levels``."""

    def __init__(self, x_coarse: np.ndarray, y_coarse: np.ndarray, levels: int):
        self.levels = int(levels)
        self.step = 2 ** self.levels
        self.nx = (x_coarse.size - 1) * self.step + 1
        self.ny = (y_coarse.size - 1) * self.step + 1
        self.x = self._lattice(x_coarse, self.nx)
        self.y = self._lattice(y_coarse, self.ny)
        self.cells = [(i, j, self.step) for i in range(0, self.nx - 1, self.step)
                      for j in range(0, self.ny - 1, self.step)]
        self.leaves = []  # cells that were not split
        self.round = 0

    @staticmethod
    def _lattice(coarse, n):
        if coarse.size == 1:
            return coarse.copy()
        return np.exp(np.linspace(math.log(coarse[0]), math.log(coarse[-1]), n))

    def coarse_nodes(self):
        return sorted({(i, j) for i in range(0, self.nx, self.step) for j in range(0, self.ny, self.step)})

    @staticmethod
    def corners(cell):
        i, j, s = cell
        return ((i, j), (i + s, j), (i, j + s), (i + s, j + s))

    def refine(self, label) -> list:
        """Split the current cells whose corners disagree (``label(node)``); return the new nodes."""
        split, new = [], set()
        for cell in self.cells:
            i, j, s = cell
            if s > 1 and len({label(c) for c in self.corners(cell)}) > 1:
                h = s // 2
                for di in (0, h):
                    for dj in (0, h):
                        child = (i + di, j + dj, h)
                        split.append(child)
                        new.update(self.corners(child))
            else:
                self.leaves.append(cell)
        self.cells = split
        if split:
            self.round += 1
        return sorted(new)

    def effective_resolution(self) -> int:
        """Cells per axis of the finest level reached (the coarse cell count when nothing was split)."""
        finest = min([s for _, _, s in self.leaves + self.cells], default=self.step)
        return int(max(self.nx - 1, self.ny - 1) // finest)

    def raster(self, label) -> np.ndarray:
        """A class per lattice node: a leaf whose corners agree fills its area with their class,
        a leaf that could not be split more gives each node its nearest corner's class."""
        out = np.full((self.nx, self.ny), "", dtype=object)
        for cell in self.leaves + self.cells:
            i, j, s = cell
            corners = self.corners(cell)
            classes = {label(c) for c in corners}
            if len(classes) == 1:
                out[i:i + s + 1, j:j + s + 1] = classes.pop()
                continue
            for a in range(i, i + s + 1):
                for b in range(j, j + s + 1):
                    if out[a, b] == "":
                        nearest = min(corners, key=lambda c: (c[0] - a) ** 2 + (c[1] - b) ** 2)
                        out[a, b] = label(nearest)
        return out


class GeometricStore:
    """One dataset per geometric map: every level-2 run by lattice node, saved per round."""

    def __init__(self, store_dir: Path, payload: dict):
        self.key = _content_hash(payload)
        self.path = Path(store_dir) / f"geometric-{self.key}.nc"
        self.runs: dict = {}
        if self.path.exists():
            import xarray as xr

            try:
                with xr.open_dataset(self.path) as ds:
                    if ds.attrs.get("content_hash") == self.key:
                        for k in range(ds.sizes["run"]):
                            record = {name: ds[name].values[k].item() for name in RUN_FIELDS}
                            self.runs[(int(ds["i"].values[k]), int(ds["j"].values[k]))] = record
            except (OSError, KeyError, ValueError):
                self.runs = {}

    def save(self, attrs: dict):
        import xarray as xr

        from ..run.safe_io import atomic_path

        nodes = sorted(self.runs)
        data = {"i": ("run", np.array([n[0] for n in nodes], dtype=np.int64)),
                "j": ("run", np.array([n[1] for n in nodes], dtype=np.int64))}
        for name in RUN_FIELDS:
            values = [self.runs[n][name] for n in nodes]
            data[name] = ("run", np.array(values, dtype=float if name in FLOAT_RUN_FIELDS else str))
        ds = xr.Dataset(data)
        ds.attrs = {"content_hash": self.key, **attrs}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            ds.to_netcdf(tmp)


RUN_FIELDS = ("shape", "train_end_max_displacement_m", "crease_onset_s", "crease_max_margin", "status", "error",
              "elapsed_s")
FLOAT_RUN_FIELDS = ("train_end_max_displacement_m", "crease_onset_s", "crease_max_margin", "elapsed_s")


# ---------------------------------------------------------------------------
# run
# ---------------------------------------------------------------------------
def _check_options(options: RegimeMapOptions):
    from hierarchy.classify import Thresholds

    from ..sweeps import check_executor

    try:
        thresholds = Thresholds(**options.thresholds)
    except TypeError as error:
        raise InputError("thresholds", options.thresholds, f"fields of hierarchy.classify.Thresholds ({error})") from None
    if options.temporal_model != "fv1d":
        raise InputError("--temporal-model", options.temporal_model, "fv1d (the dense map runs level 1 in batches)")
    for name, value, low in (("--refine-levels", options.refine_levels, 0), ("block_size", options.block_size, 1),
                             ("--count", options.temporal_count, 1), ("--geometric-count", options.geometric_count, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InputError(name, value, f"a whole number >= {low}")
    if options.refine_levels > MAX_REFINE_LEVELS:
        raise InputError("--refine-levels", options.refine_levels, f"at most {MAX_REFINE_LEVELS} (hard limit)")
    executor, workers = check_executor(options.executor, options.workers, options.scheduler)
    return thresholds, executor, workers


def regime_map(out_dir: Path | str, options: RegimeMapOptions = RegimeMapOptions(), max_temporal_blocks=None) -> dict:
    """Compute both maps, write PNGs, the Dataset and the CSV; return a summary.

    ``max_temporal_blocks``: compute at most this many new temporal blocks and stop before
    the figures (an interrupted map, for the resume test); the summary then has ``complete: False``.
    """
    started = time.perf_counter()
    run = _MapRun(Path(out_dir), options)
    run.compute(max_temporal_blocks)
    temporal = run.temporal
    if max_temporal_blocks is not None and temporal.pending_blocks():
        return {"out": str(run.out_dir), "complete": False, "temporal_blocks_done": int(temporal.done.sum()),
                "temporal_blocks": len(temporal.blocks)}
    dataset = run.dataset()
    return {**run.write(dataset), "wall_time_s": time.perf_counter() - started}


class _MapRun:
    """One ``regime_map`` call: the two grids and their stores, the labels the quadtree refines on,
    the scheduling of the runs over one pool, and the files written from them."""

    def __init__(self, out_dir: Path, options: RegimeMapOptions):
        from hierarchy.classify import geometric_case

        from ..run.runner import MODEL_VERSIONS
        from ..run.safe_io import check_output_directory

        self._geometric_case = geometric_case
        self.out_dir, self.options = out_dir, options
        self.thresholds, self.executor, self.workers = _check_options(options)
        _check_grid({name: max(_range_spec(name, spec)[2], 1) for name, spec in (("--periods", options.periods),
                                                                                 ("--volumes", options.volumes))},
                    MAX_TEMPORAL_POINTS, "temporal points")
        coarse = {name: max(_range_spec(name, spec)[2], 1) for name, spec in (("--width-ratios", options.width_ratios),
                                                                              ("--thickness-ratios", options.thickness_ratios))}
        _check_grid({name: (n - 1) * 2 ** options.refine_levels + 1 for name, n in coarse.items()}, MAX_LATTICE_NODES,
                    f"lattice nodes ({options.refine_levels} refinement levels)")
        periods = _quantity_range("--periods", options.periods, "time")
        volumes = _quantity_range("--volumes", options.volumes, "volume")
        self.t_base = temporal_base_case(options)
        self.fixed_duration = _fixed_duration(options, self.t_base)
        self.marks = experiment_marks(options, self.thresholds)
        self.experiments = experiment_cases(options)
        self.g_base = _build(dict(geometric_base(options)), options.overrides)
        self.droplet_radius = self.g_base.train.droplet_radius
        x_coarse = _ratio_range("--width-ratios", options.width_ratios)
        y_coarse = _ratio_range("--thickness-ratios", options.thickness_ratios)
        self.tree = QuadTree(x_coarse, y_coarse, options.refine_levels)
        self.level2_ok, self.level2_reason = _level2_status(options.geometric_model)
        store_dir = out_dir / "store"
        check_output_directory(out_dir)
        self.temporal = TemporalStore(store_dir, self.t_base, periods, volumes, self.fixed_duration, options.block_size)
        self.geometric = GeometricStore(store_dir, {
            "base": self.g_base.to_dict(), "x": x_coarse.tolist(), "y": y_coarse.tolist(),
            "levels": options.refine_levels, "model": options.geometric_model,
            "model_version": MODEL_VERSIONS.get(options.geometric_model, 0), "map_version": MAP_VERSION,
            "overrides": list(options.overrides), "resolution": options.geometric_resolution,
            "thresholds": asdict(self.thresholds)})
        self.coarse_size = (x_coarse.size, y_coarse.size)
        self.pending = {}  # future -> (kind, key)
        self.computed = {"temporal_blocks": 0, "geometric_runs": 0}
        self.experiment_regimes = {}
        self.pool = self.bar = None

    # the labels the quadtree refines on: level 0's case and the simulated shape at a lattice node
    def case_label(self, node):
        tree, radius = self.tree, self.droplet_radius
        return self._geometric_case(radius, tree.y[node[1]] * radius, tree.x[node[0]] * radius, self.thresholds)

    def shape_label(self, node):
        run = self.geometric.runs[node]
        return run["shape"] if run["status"] == "ok" else "failed"

    def label(self, node):
        return (self.case_label(node), self.shape_label(node) if self.level2_ok else "")

    # scheduling
    def compute(self, max_temporal_blocks=None) -> None:
        """Every pending block of the temporal map, the geometric map's runs round by round as the
        quadtree refines, and the experiments' level-1 regimes, on one pool."""
        options, temporal, tree = self.options, self.temporal, self.tree
        self.pool = _Pool(self.executor, self.workers, options.scheduler, options.dask_processes)
        self.bar = _bar(options.progress, first=(
            f"(temporal map: {temporal.periods.size} x {temporal.volumes.size} level-1 points in "
            f"{len(temporal.pending_blocks())} blocks to compute; geometric map: {self.coarse_size[0]} x "
            f"{self.coarse_size[1]} coarse nodes, {options.refine_levels} refinement levels, {options.geometric_model}; "
            f"a cold start compiles the kernels first)"))
        try:
            blocks = temporal.pending_blocks()
            if max_temporal_blocks is not None:
                blocks = blocks[:max_temporal_blocks]
            # one temporal block first: on a cold numba cache one worker compiles level 1 while the
            # others compile level 2, instead of all compiling the same kernels; then the long
            # level-2 runs, so no core idles at the end
            if blocks:
                self._submit_block(blocks[0])
            if self.level2_ok:
                self._submit_nodes(tree.coarse_nodes())
            for name, case in self.experiments.items():
                self.pending[self.pool.submit(_experiment_run, case)] = ("experiment", name)
            for k in blocks[1:]:
                self._submit_block(k)
            if not self.level2_ok:
                while tree.cells:
                    tree.refine(lambda node: (self.case_label(node), ""))
            else:
                self._advance_tree()
            while self.pending:
                self._collect_finished()
        except KeyboardInterrupt:
            self.pool.close(interrupted=True)
            raise
        except BaseException:
            self.pool.close()
            raise
        else:
            self.pool.close()
        finally:
            if self.bar is not None:
                self.bar.close()

    def _threads(self):
        return 1 if self.pool.kind != "inline" else None  # one numba thread per worker: the pool is the parallelism

    def _submit_block(self, k):
        p, v = self.temporal.block_points(k)
        args = (self.t_base, p, v, self.fixed_duration, self._threads())
        self.pending[self.pool.submit(_temporal_block, *args)] = ("temporal", k)
        _grow(self.bar, 1)

    def _level2_pending(self) -> bool:
        return any(kind == "level2" for kind, _ in self.pending.values())

    def _submit_nodes(self, nodes):
        for node in nodes:
            if node in self.geometric.runs or any(key == node for kind, key in self.pending.values() if kind == "level2"):
                continue
            case = geometric_case_at(self.options, self.tree.x[node[0]], self.tree.y[node[1]], self.droplet_radius)
            self.pending[self.pool.submit(_level2_run, case, self.options.geometric_model)] = ("level2", node)
            _grow(self.bar, 1)

    def _advance_tree(self):
        """Refine as far as the finished runs allow; submit the next round's new nodes."""
        if self._level2_pending():
            return
        while self.tree.cells:
            new = [n for n in self.tree.refine(self.label) if n not in self.geometric.runs]
            if new:
                self._submit_nodes(new)
                return

    def _collect_finished(self):
        """Store what has finished; after a finished refinement round, save it and start the next."""
        round_done = False
        for future, result in self.pool.wait_some(list(self.pending)):
            kind, key = self.pending.pop(future)
            if kind == "temporal":
                self.temporal.put(key, result)
                self.temporal.save()
                self.computed["temporal_blocks"] += 1
            elif kind == "level2":
                self.geometric.runs[key] = result
                self.computed["geometric_runs"] += 1
                round_done = not self._level2_pending()
            else:
                self.experiment_regimes[key] = result
            if self.bar is not None and kind != "experiment":
                self.bar.update(1)
        if self.level2_ok and round_done:
            self.geometric.save({"refinement_rule": REFINEMENT_RULE})
            self._advance_tree()

    # outputs
    def dataset(self):
        """The combined Dataset of both maps (level 2 dropped when every run of it failed)."""
        from hierarchy.classify import SHAPES

        runs = self.geometric.runs
        if self.level2_ok and runs and all(r["status"] != "ok" for r in runs.values()):
            self.level2_ok = False
            self.level2_reason = "every level-2 run failed: " + next(iter(runs.values()))["error"]
        validity = validity_statement(self.options.geometric_model) if self.level2_ok else ""
        dataset = combine(self, validity, SHAPES)
        for mark in self.marks:  # where the markers are drawn: level 0 of the map's material
            dataset.attrs[f"experiment_{mark['name']}_absorption_s"] = float(mark["absorption_s"])
            dataset.attrs[f"experiment_{mark['name']}_period_s"] = float(mark["period_s"])
        return dataset

    def write(self, dataset) -> dict:
        """regime_map.nc, regime_map.csv and the two figures; the summary (without its wall time)."""
        from ..run.safe_io import atomic_path
        from . import figures as plots

        out_dir, thresholds, level2_ok = self.out_dir, self.thresholds, self.level2_ok
        nc_path = out_dir / "regime_map.nc"
        with atomic_path(nc_path) as tmp:
            dataset.to_netcdf(tmp)
        csv_path = write_csv(dataset, out_dir / "regime_map.csv")
        figures = [plots.plot_temporal(dataset, out_dir / "temporal_map.png", thresholds, self.marks),
                   plots.plot_geometric(dataset, out_dir / "geometric_map.png", thresholds, self.marks)]
        regimes = sorted({str(v) for v in dataset["temporal_regime"].values.ravel()} - {""})
        cases = sorted({str(v) for v in dataset["raster_case"].values.ravel()} - {""})
        shapes = sorted({str(v) for v in dataset["run_shape"].values} - {"", "failed"}) if level2_ok else []
        failed_t = int(np.sum(dataset["temporal_status"].values != "ok"))
        failed_g = int(np.sum(dataset["run_status"].values != "ok")) if level2_ok else 0
        periods, volumes, computed = self.temporal.periods, self.temporal.volumes, self.computed
        return {
            "out": str(out_dir), "complete": True,
            "dataset": str(nc_path), "csv": str(csv_path), "figures": [str(p) for p in figures],
            "temporal_points": int(periods.size * volumes.size),
            "temporal_grid": [int(periods.size), int(volumes.size)],
            "geometric_runs": int(dataset.attrs["geometric_runs"]),
            "geometric_effective_resolution": int(dataset.attrs["geometric_effective_resolution"]),
            "geometric_refinement_rule": REFINEMENT_RULE,
            "geometric_points": int(dataset.attrs["geometric_runs"]),
            "computed": computed["temporal_blocks"] + computed["geometric_runs"],
            "computed_temporal_blocks": computed["temporal_blocks"], "computed_geometric_runs": computed["geometric_runs"],
            "failed": failed_t + failed_g,
            "temporal_regimes_found": regimes, "geometric_cases_found": cases, "shapes_found": shapes,
            "level2": "ok" if level2_ok else f"not available: {self.level2_reason}",
            "executor": self.pool.kind if self.pool.kind != "inline" else "local", "workers": self.workers,
        }


def _bar(show, first: str = ""):
    """A tqdm bar on a terminal (or when ``show`` is True); off a terminal (``show`` None) lines on
    stderr, the first at once (:class:`dropswell.run.progress.TaskLines`: a map takes minutes, a batch job
    must not sit silent); nothing with ``show`` False (``--quiet``)."""
    if show is False:
        return None
    if show is None and not sys.stderr.isatty():
        from ..run.progress import TaskLines

        return TaskLines("dropswell regime-map", sys.stderr, first=first)
    from tqdm import tqdm

    return tqdm(total=0, desc="regime map", unit="task", file=sys.stderr, leave=False)


def _grow(bar, n):
    if bar is not None:
        bar.total += n
        bar.refresh()


# ---------------------------------------------------------------------------
# the combined Dataset and the CSV
# ---------------------------------------------------------------------------
def combine(run: _MapRun, validity: str, expected_shapes):
    """One Dataset: dims (period_s, droplet_volume_m3) for map (a); ``run`` (the level-2 runs) and
    (width_node, thickness_node) (the refined lattice) for map (b)."""
    import xarray as xr

    temporal, tree = run.temporal, run.tree
    geometric = run.geometric if run.level2_ok else None
    data = _temporal_variables(temporal, run.thresholds)
    data.update(_geometric_variables(tree, geometric, run.case_label, run.shape_label if run.level2_ok else None,
                                     expected_shapes))
    coords = {
        "period_s": ("period_s", temporal.periods, {"units": "s", "long_name": "train period t_dt"}),
        "droplet_volume_m3": ("droplet_volume_m3", temporal.volumes, {"units": "m^3", "long_name": "droplet volume V_d"}),
        "width_over_droplet_radius": ("width_node", tree.x, {"long_name": "L / R_d (refined lattice)"}),
        "thickness_over_droplet_radius": ("thickness_node", tree.y, {"long_name": "delta / R_d (refined lattice)"}),
    }
    dataset = xr.Dataset(data, coords=coords)
    dataset.attrs = _attributes(run, geometric, validity, n_runs=len(geometric.runs) if geometric is not None else 0)
    for name, regime_name in run.experiment_regimes.items():
        dataset.attrs[f"experiment_{name}_temporal_regime"] = str(regime_name)
    return dataset


def _temporal_variables(temporal: TemporalStore, thresholds) -> dict:
    """Map (a): the simulated regime and its numbers per (period, volume), with level 0's regime beside it."""
    from hierarchy.classify import REGIMES, classify, temporal_regime
    from hierarchy.equilibrium import equilibrium_swelling

    base = temporal.base
    periods, volumes = temporal.periods, temporal.volumes
    # level 0's t_a of the first droplet: (V_d / (pi a^2 S sqrt D))^2, one value per volume
    t_a0 = classify(base, thresholds)["timescales"]["absorption_s"]
    t_a = t_a0 * (volumes / base.train.droplet_volume) ** 2
    tdims = ("period_s", "droplet_volume_m3")
    regime_code = temporal.grid("regime")
    status_code = temporal.grid("status")
    fallback = temporal.grid("fallback").astype(bool)
    regime = np.where(regime_code >= 0, np.array(REGIMES + ("",))[np.where(regime_code >= 0, regime_code, 3)], "")
    status = np.where(regime_code >= 0, "ok", "solver_error")
    level0 = np.array([[temporal_regime(ta, p, thresholds) for ta in t_a] for p in periods])
    J0 = base.material.reference_swelling
    capacity_per_area = base.sample.thickness * (equilibrium_swelling(base.material, "lateral") - J0) / J0
    capacity = base.train.count * volumes / base.train.footprint_area / capacity_per_area
    return {
        "temporal_regime": (tdims, regime.astype(str)),
        "temporal_regime_level0": (tdims, level0.astype(str)),
        "absorption_s": (tdims, np.broadcast_to(t_a, regime.shape).copy(), {"units": "s"}),
        "temporal_train_end_displacement_m": (tdims, temporal.grid("train_end_displacement"), {"units": "m"}),
        "temporal_max_displacement_m": (tdims, temporal.grid("max_displacement"), {"units": "m"}),
        "temporal_final_mean_J": (tdims, temporal.grid("final_mean_J")),
        "temporal_max_spread_over_quantum": (tdims, temporal.grid("max_spread_over_quantum")),
        "temporal_crease_onset_s": (tdims, temporal.grid("crease_onset"), {"units": "s", "long_name": (
            "first instant the top face reaches the crease criterion (NaN: never)")}),
        "temporal_crease_max_margin": (tdims, temporal.grid("crease_max_margin"), {"long_name": (
            "largest margin of the crease criterion over the run (>= 0: the skin creases)")}),
        "temporal_steps": (tdims, temporal.grid("steps")),
        "temporal_kernel_status": (tdims, status_code),
        "temporal_fallback": (tdims, fallback.astype(np.int8)),
        "temporal_status": (tdims, status.astype(str)),
        "capacity_fraction": (tdims, np.broadcast_to(capacity, regime.shape).copy(), {"long_name": (
            "count V_d / (pi a^2 delta (J_lateral_eq - J0)/J0): train volume over what the column absorbs at "
            "equilibrium")}),
    }


def _geometric_variables(tree: QuadTree, geometric, case_label, shape_label, expected_shapes) -> dict:
    """Map (b): one entry per level-2 run (``run``) and the refined raster of cases, shapes and creases."""
    nodes = sorted(geometric.runs) if geometric is not None else []
    xr_, yr_ = tree.x, tree.y
    data = {}
    data["run_width_over_droplet_radius"] = ("run", np.array([xr_[n[0]] for n in nodes], dtype=float))
    data["run_thickness_over_droplet_radius"] = ("run", np.array([yr_[n[1]] for n in nodes], dtype=float))
    data["run_i"] = ("run", np.array([n[0] for n in nodes], dtype=np.int64))
    data["run_j"] = ("run", np.array([n[1] for n in nodes], dtype=np.int64))
    data["run_case"] = ("run", np.array([case_label(n) for n in nodes], dtype=str))
    data["run_expected_shape"] = ("run", np.array([expected_shapes[case_label(n)] for n in nodes], dtype=str))
    for name in RUN_FIELDS:
        values = [geometric.runs[n][name] for n in nodes]
        data["run_" + name] = ("run", np.array(values, dtype=float if name in FLOAT_RUN_FIELDS else str))
    data["run_coarse"] = ("run", np.array([n[0] % tree.step == 0 and n[1] % tree.step == 0 for n in nodes],
                                          dtype=np.int8))
    gdims = ("width_node", "thickness_node")
    data["raster_case"] = (gdims, tree.raster(case_label).astype(str))
    if shape_label is not None:
        data["raster_shape"] = (gdims, tree.raster(shape_label).astype(str))

        def crease_label(node):
            margin = geometric.runs[node].get("crease_max_margin", math.nan)
            return "" if not margin == margin else ("creased" if margin >= 0.0 else "smooth")

        data["raster_crease"] = (gdims, tree.raster(crease_label).astype(str))
    return data


def _attributes(run: _MapRun, geometric, validity: str, n_runs: int) -> dict:
    """The Dataset's attributes: options, base cases, rules, counts, level 2's availability."""
    from hierarchy.crease import CREASE_RATIO, CRITERION

    from .. import __version__

    options, temporal, tree = run.options, run.temporal, run.tree
    level2_ok, level2_reason = run.level2_ok, run.level2_reason
    return {
        "title": "dropswell regime maps: (a) temporal regimes from level-1 runs, (b) geometric cases and shapes",
        "software": "dropswell", "software_version": __version__,
        "options_json": json.dumps(options.to_dict()),
        "thresholds_json": json.dumps(asdict(run.thresholds)),
        "droplet_radius_m": float(run.droplet_radius),
        "temporal_model": "fv1d (reduced.fv1d_batch)",
        "temporal_points": int(temporal.periods.size * temporal.volumes.size),
        "temporal_store": str(temporal.path.name),
        "temporal_base_case_json": json.dumps(temporal.base.to_dict(), default=str),
        "geometric_model": options.geometric_model,
        "geometric_base_case_json": json.dumps(run.g_base.to_dict(), default=str),
        "geometric_store": geometric.path.name if geometric is not None else "",
        "geometric_refinement_rule": REFINEMENT_RULE,
        "geometric_coarse_grid": f"{tree.x.size if tree.levels == 0 else (tree.nx - 1) // tree.step + 1} x "
                                 f"{(tree.ny - 1) // tree.step + 1} nodes",
        "geometric_refine_levels": tree.levels,
        "geometric_refinement_rounds": tree.round,
        "geometric_runs": n_runs,
        "geometric_effective_resolution": tree.effective_resolution(),
        "geometric_resolution": -1.0 if options.geometric_resolution is None else float(options.geometric_resolution),
        "level2_available": int(bool(level2_ok)),
        "level2_note": "" if level2_ok else f"level 2 not available: {level2_reason}; geometric map shows level-0 regions only",
        "level2_validity": validity,
        "temporal_regime_rule": ("simulated (reduced.fv1d.simulated_regime, compiled in reduced.fv1d_batch): flooding "
                                 "when the puddle never empties during the train; quantized when every droplet is "
                                 "absorbed before the next and the layer is then uniform to 0.1 of one droplet's "
                                 "quantum of J; matched otherwise"),
        "absorption_time_note": "absorption_s: level 0's first-droplet absorption time (sorptivity), not simulated",
        "crease_criterion": CRITERION,
        "crease_ratio": float(CREASE_RATIO),
    }


def write_csv(dataset, path: Path) -> Path:
    """One row per temporal point and per level-2 run (the other map's columns empty)."""
    from ..run.safe_io import atomic_path

    columns = ["map", "period_s", "droplet_volume_m3", "absorption_s", "temporal_regime", "temporal_regime_level0",
               "thickness_over_droplet_radius", "width_over_droplet_radius", "geometric_case", "expected_shape",
               "shape", "train_end_max_displacement_m", "crease_onset_s", "crease_max_margin", "status", "error"]
    rows = []
    regime = dataset["temporal_regime"].values
    level0 = dataset["temporal_regime_level0"].values
    t_a = dataset["absorption_s"].values
    status = dataset["temporal_status"].values
    onset, margin = dataset["temporal_crease_onset_s"].values, dataset["temporal_crease_max_margin"].values
    for i, period in enumerate(dataset["period_s"].values):
        for j, volume in enumerate(dataset["droplet_volume_m3"].values):
            rows.append({"map": "temporal", "period_s": period, "droplet_volume_m3": volume, "absorption_s": t_a[i, j],
                         "temporal_regime": regime[i, j], "temporal_regime_level0": level0[i, j],
                         "crease_onset_s": onset[i, j], "crease_max_margin": margin[i, j], "status": status[i, j]})
    for k in range(dataset.sizes.get("run", 0)):
        rows.append({"map": "geometric",
                     "thickness_over_droplet_radius": float(dataset["run_thickness_over_droplet_radius"].values[k]),
                     "width_over_droplet_radius": float(dataset["run_width_over_droplet_radius"].values[k]),
                     "geometric_case": str(dataset["run_case"].values[k]),
                     "expected_shape": str(dataset["run_expected_shape"].values[k]),
                     "shape": str(dataset["run_shape"].values[k]),
                     "train_end_max_displacement_m": float(dataset["run_train_end_max_displacement_m"].values[k]),
                     "crease_onset_s": float(dataset["run_crease_onset_s"].values[k]),
                     "crease_max_margin": float(dataset["run_crease_max_margin"].values[k]),
                     "status": str(dataset["run_status"].values[k]), "error": str(dataset["run_error"].values[k])})
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None or (isinstance(v, float) and math.isnan(v)) else v)
                             for k, v in row.items()})
    return path
