"""Parameter sweeps: a grid of cases, run on local processes or Dask, resumable,
collected into one xarray Dataset.

Sweep file (docs/interface.md, "Sweep stores"; docs/cli.md)::

    base = "seed-disc"          # case preset or path to a case TOML (relative to the sweep file)
    model = "fv1d"              # a name of dropswell.runner.MODELS, or "package.module:function"
    set = ["train.contact=puddle"]   # optional: --set overrides applied to the base first
    description = "..."         # optional
    [sweep]                     # the grid is the product of all axes, in file order
    "material.diffusivity" = ["2.6e-9 m^2/s", "6.1e-9 m^2/s", "7.0e-9 m^2/s"]
    "train.period" = {start = "5 s", stop = "60 s", num = 4}                 # linear
    "train.droplet_volume" = {start = "1 uL", stop = "100 uL", num = 5, spacing = "log"}

Axis values are exactly what a case file or ``--set`` accepts; every grid point
is the base case plus one ``--set`` override per axis, resolved by
:func:`hierarchy.case.apply_overrides` and :func:`hierarchy.case.build_case`
(there is no second case parser here). A range's ``start`` and ``stop`` are
resolved the same way (so their units are checked against the field's
dimension), converted to SI, spaced linearly (``spacing = "linear"``, the
default: ``numpy.linspace``) or geometrically (``"log"``: ``numpy.geomspace``,
positive ends only), and passed on as bare SI numbers. Integer fields
(``train.count``) are rounded; the values of an axis must be distinct.

Each point is keyed by :func:`dropswell.runner.case_hash` (a SHA-256 of the
full resolved ``case.to_dict()`` and the model's version number). The results
store is ``DIR/points/<key>.json``: one file per finished point, written
atomically (temporary file + ``os.replace``) by the coordinating process the
moment the point finishes, so a killed sweep loses at most the points in
flight, and a re-run with the same ``DIR`` skips every point whose file exists
(also points shared with *another* sweep in the same ``DIR``). The final
result is one dataset per sweep file, named by the file's stem:
``DIR/<stem>.nc`` with the sweep's description in ``DIR/<stem>.json``
(``sweep.toml`` -> ``sweep.nc``; programmatic sweeps: ``sweep.nc``), so
several sweep files can share one store (and its points) without one
dataset replacing another; two sweep files of the same stem in one store do
replace each other's dataset. A sweep holds the store's lock file
``DIR/.lock`` (``fcntl.flock``) while it runs: a second sweep into the same
store at the same time is refused (exit 2) instead of racing.

The coordinating process writes all files; workers only compute and return
plain dictionaries, so Dask workers on a cluster need no shared file system.
Models never write files (the core stays free of file formats): no per-point checkpoints are kept, a
point in flight when the sweep dies is recomputed from its start.
"""

from __future__ import annotations

import contextlib
import copy
import fcntl
import hashlib
import importlib
import itertools
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierarchy.case import TABLES, Case, apply_overrides, build_case, raw_case
from hierarchy.errors import InputError, SolverError
from hierarchy.results import SERIES as RESULT_SERIES

from .safe_io import atomic_path, json_safe, write_json

SWEEP_KEYS = ("base", "model", "set", "description", "sweep")
RANGE_KEYS = ("start", "stop", "num", "spacing")
SPACINGS = ("linear", "log")
EXECUTORS = ("local", "dask")
DATASET_NAME = "sweep.nc"  # the dataset of a programmatic sweep (Sweep.name = "sweep")
POINTS_DIR = "points"
LOCK_FILE = ".lock"
MAX_SWEEP_POINTS = 100_000  # hard limit of a grid (each point is resolved and kept in memory)
# variables that differ between two runs of the same point (timings): compare datasets without them
TIMING_VARIABLES = ("wall_time_s", "compile_time_s", "elapsed_s")
# series stored per point (RunResult attribute -> dataset variable)
SERIES = RESULT_SERIES
SCHEDULER_TIMEOUT_S = 20.0  # connecting to --scheduler ADDR
MAX_UNION_TIMES = 4000  # above this many distinct times the series are resampled on a uniform grid


# ---------------------------------------------------------------------------
# sweep description
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    """One swept case field: ``values`` are what goes into the ``--set`` override,
    ``coords`` the resolved SI values (floats, ints or strings) for the Dataset."""

    key: str
    values: tuple
    coords: tuple


@dataclass(frozen=True)
class Point:
    index: tuple[int, ...]
    overrides: tuple[str, ...]
    case: Case
    key: str


@dataclass
class Sweep:
    base: str
    model: str
    axes: tuple[Axis, ...]
    base_overrides: tuple[str, ...] = ()
    description: str = ""
    base_raw: dict = field(default_factory=dict, repr=False)
    name: str = "sweep"  # the sweep file's stem: names its dataset DIR/<name>.nc

    @property
    def dataset_name(self) -> str:
        return f"{self.name}.nc"

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(axis.values) for axis in self.axes)

    @property
    def base_case(self) -> Case:
        return build_case(apply_overrides(self.base_raw, self.base_overrides), name=self.base_name)

    @property
    def base_name(self) -> str:
        return Path(self.base).stem if self.base.endswith(".toml") else self.base

    def points(self) -> list[Point]:
        """Every grid point (C order over the axes), each with its resolved case and key."""
        points = []
        for index in itertools.product(*(range(n) for n in self.shape)):
            overrides = tuple(_override_text(axis.key, axis.values[i]) for axis, i in zip(self.axes, index))
            case = _resolve(self.base_raw, self.base_overrides + overrides, self.base_name)
            points.append(Point(index, overrides, case, point_key(case, self.model)))
        return points

    def to_dict(self) -> dict:
        return {
            "base": self.base, "model": self.model, "set": list(self.base_overrides),
            "description": self.description,
            "sweep": {axis.key: list(axis.values) for axis in self.axes},
        }


def _toml_value(value) -> str:
    """A Python value as TOML text, so that ``parse_override`` gives it back unchanged."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # shortest round-trip form
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    raise InputError("sweep", repr(value), "values that are numbers, strings or lists of them")


def _override_text(key: str, value) -> str:
    return f"{key}={_toml_value(value)}"


def _resolve(base_raw: dict, overrides, name: str) -> Case:
    return build_case(apply_overrides(base_raw, overrides), name=name)


def _resolved_value(case: Case, key: str):
    section, name = key.split(".")
    return case.to_dict().get(section, {}).get(name)


def _check_key(key) -> tuple[str, str]:
    parts = key.split(".") if isinstance(key, str) else []
    if len(parts) != 2 or not all(parts) or parts[0] not in TABLES:
        raise InputError(f"sweep.{key}", key, "a case field 'section.key' with section one of: " + ", ".join(TABLES))
    return parts[0], parts[1]


def _axis_error(field_name: str, value, error: InputError) -> InputError:
    return InputError(field_name, value, f"a valid value for the case field ({error})")


def _coordinate(case: Case, key: str, raw_value):
    resolved = _resolved_value(case, key)
    if isinstance(resolved, bool) or resolved is None or isinstance(resolved, (list, tuple, dict)):
        return raw_value if isinstance(raw_value, (str, int, float)) and not isinstance(raw_value, bool) \
            else json.dumps(raw_value)
    return resolved


def _list_axis(key: str, items, base_raw, base_overrides, name) -> Axis:
    if len(items) == 0:
        raise InputError(f"sweep.{key}", "[]", "a non-empty list of values")
    if len(items) > MAX_SWEEP_POINTS:
        raise InputError(f"sweep.{key}", f"{len(items)} values", f"at most {MAX_SWEEP_POINTS} (hard limit of a sweep)")
    coords = []
    for k, item in enumerate(items):
        try:
            case = _resolve(base_raw, base_overrides + (_override_text(key, item),), name)
        except InputError as error:
            raise _axis_error(f"sweep.{key}[{k}]", item, error) from None
        coords.append(_coordinate(case, key, item))
    return Axis(key, tuple(items), tuple(coords))


def _range_axis(key: str, spec: dict, base_raw, base_overrides, name) -> Axis:
    unknown = set(spec) - set(RANGE_KEYS)
    if unknown:
        bad = sorted(unknown)[0]
        raise InputError(f"sweep.{key}.{bad}", spec[bad], "a range with keys start, stop, num and optional spacing")
    for needed in ("start", "stop", "num"):
        if needed not in spec:
            raise InputError(f"sweep.{key}.{needed}", "(missing)", "a range {start = ..., stop = ..., num = N}")
    num = spec["num"]
    if isinstance(num, bool) or not isinstance(num, int):
        raise InputError(f"sweep.{key}.num", num, "a whole number of points")
    if num < 1:
        raise InputError(f"sweep.{key}.num", num, "at least 1 point (this range is empty)")
    if num > MAX_SWEEP_POINTS:
        raise InputError(f"sweep.{key}.num", num, f"at most {MAX_SWEEP_POINTS} points (hard limit of a sweep)")
    spacing = spec.get("spacing", "linear")
    if spacing not in SPACINGS:
        raise InputError(f"sweep.{key}.spacing", spacing, "one of: " + ", ".join(SPACINGS))
    ends = {}
    for end in ("start", "stop"):
        try:
            case = _resolve(base_raw, base_overrides + (_override_text(key, spec[end]),), name)
        except InputError as error:
            raise _axis_error(f"sweep.{key}.{end}", spec[end], error) from None
        resolved = _resolved_value(case, key)
        if isinstance(resolved, bool) or not isinstance(resolved, (int, float)):
            raise InputError(f"sweep.{key}", spec[end], "a numeric case field for a range (use a list for this field)")
        ends[end] = resolved
    start, stop = ends["start"], ends["stop"]
    if stop < start:
        raise InputError(f"sweep.{key}", f"start {spec['start']} > stop {spec['stop']}",
                         "a range with start <= stop (this one is reversed)")
    if num == 1 and stop != start:
        raise InputError(f"sweep.{key}.num", num, "at least 2 points when start != stop (or start == stop)")
    if num > 1 and stop == start:
        raise InputError(f"sweep.{key}", f"start = stop = {spec['start']}", "start < stop for a range of several points")
    if spacing == "log":
        if not start > 0:
            raise InputError(f"sweep.{key}.start", spec["start"], "a positive start for spacing = 'log'")
        values = np.geomspace(start, stop, num)
    else:
        values = np.linspace(start, stop, num)
    if isinstance(start, int) and isinstance(stop, int):
        values = [int(round(v)) for v in values]
    else:
        values = [float(v) for v in values]
    if len(set(values)) != len(values):
        raise InputError(f"sweep.{key}", spec, "a range whose points stay distinct after rounding to whole numbers")
    axis = _list_axis(key, values, base_raw, base_overrides, name)
    return axis


def parse_sweep(raw: dict, base_dir: Path | str = ".", name: str = "sweep") -> Sweep:
    """A validated :class:`Sweep` from a raw (TOML) dictionary; paths relative to ``base_dir``;
    ``name`` names its dataset (``DIR/<name>.nc``)."""
    from .runner import MODELS

    if not isinstance(raw, dict):
        raise InputError("sweep file", raw, "a TOML table")
    dataset_stem = name
    unknown = set(raw) - set(SWEEP_KEYS)
    if unknown:
        bad = sorted(unknown)[0]
        raise InputError(bad, raw[bad], "a sweep-file key among: " + ", ".join(SWEEP_KEYS))
    base = raw.get("base")
    if isinstance(base, dict):  # an inline case table (programmatic sweeps, e.g. the regime map)
        base_raw = copy.deepcopy(base)
        base_source = base = str(base_raw.pop("name", "custom"))
    elif not isinstance(base, str) or not base:
        raise InputError("base", base if base is not None else "(missing)", "a case preset name or a case TOML path")
    else:
        base_source = base
        if base.endswith(".toml") and not Path(base).is_absolute():
            base_source = str(Path(base_dir) / base)
        base_raw, _ = raw_case(base_source)
    model = raw.get("model", "fv1d")
    if not isinstance(model, str) or (model not in MODELS and ":" not in model):
        raise InputError("model", model, "one of: " + ", ".join(MODELS) + " (or 'package.module:function')")
    if ":" in model:
        _custom_model(model)  # import now: a typo is an input error, not 100 failed points
    base_overrides = raw.get("set", [])
    if isinstance(base_overrides, str):
        base_overrides = [base_overrides]
    if not isinstance(base_overrides, list) or not all(isinstance(s, str) for s in base_overrides):
        raise InputError("set", base_overrides, "a list of 'section.key=value' strings")
    base_overrides = tuple(base_overrides)
    name = Path(base).stem if base.endswith(".toml") else base
    _resolve(base_raw, base_overrides, name)  # the base itself must be valid
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise InputError("description", description, "a string")
    table = raw.get("sweep")
    if not isinstance(table, dict) or not table:
        raise InputError("sweep", table if table is not None else "(missing)",
                         "a [sweep] table with at least one axis, e.g. \"train.period\" = [\"10 s\", \"20 s\"]")
    axes = []
    for key, spec in table.items():
        _check_key(key)
        if isinstance(spec, list):
            axis = _list_axis(key, spec, base_raw, base_overrides, name)
        elif isinstance(spec, dict):
            axis = _range_axis(key, spec, base_raw, base_overrides, name)
        else:
            raise InputError(f"sweep.{key}", spec, "a list of values or a range {start, stop, num[, spacing]}")
        if len(set(axis.coords)) != len(axis.coords):
            raise InputError(f"sweep.{key}", spec, "distinct values (two of them resolve to the same case)")
        axes.append(axis)
        if math.prod(len(a.values) for a in axes) > MAX_SWEEP_POINTS:
            raise InputError(f"sweep.{key}", f"{math.prod(len(a.values) for a in axes)} grid points",
                             f"at most {MAX_SWEEP_POINTS} points in a sweep (hard limit)")
    return Sweep(base=base_source, model=model, axes=tuple(axes), base_overrides=base_overrides,
                 description=description, base_raw=base_raw, name=dataset_stem)


def load_sweep(path: Path | str) -> Sweep:
    """Read and validate a SWEEP.toml file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError("sweep file", str(path), f"a readable UTF-8 TOML file ({type(error).__name__})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError("sweep file", str(path), f"valid TOML ({error})") from None
    return parse_sweep(raw, base_dir=path.parent, name=path.stem or "sweep")


def make_sweep(base, model: str, axes: dict, base_overrides=(), description: str = "") -> Sweep:
    """Programmatic sweeps (the regime map): ``axes`` as in a file's [sweep] table; ``base`` a
    preset name, a case TOML path or a raw case table (whose ``name`` key names the case)."""
    raw = {"base": base, "model": model, "set": list(base_overrides), "sweep": axes}
    if description:
        raw["description"] = description
    return parse_sweep(raw)


# ---------------------------------------------------------------------------
# one point (runs in a worker)
# ---------------------------------------------------------------------------
def _custom_model(spec: str):
    module_name, _, function_name = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise InputError("model", spec, f"an importable 'package.module:function' ({error})") from None
    function = getattr(module, function_name, None)
    if not callable(function):
        raise InputError("model", spec, f"a function {function_name!r} in module {module_name}")
    return function


def point_key(case: Case, model: str) -> str:
    """Content hash of the resolved case and the model (version)."""
    from .runner import MODELS, case_hash

    if model in MODELS:
        return case_hash(case, model)
    payload = json.dumps({"case": case.to_dict(), "model": model}, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _flatten(summary: dict, prefix: str = "") -> dict:
    """Nested summary -> flat {name: number | string}; the case (inputs) and lists are left out."""
    flat = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if prefix == "" and key in ("case", "run_key"):  # inputs; run_key = the point's key
            continue
        if prefix == "" and key == "warnings":  # one string per point ("" = none)
            flat[name] = "; ".join(str(w) for w in value or ())
            continue
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "_"))
        elif isinstance(value, bool):
            flat[name] = float(value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            flat[name] = float(value)
        elif isinstance(value, str):
            flat[name] = value
    return flat


def _series(result) -> dict:
    series = {"time_s": np.asarray(result.times, dtype=float).tolist()}
    for attribute, name in SERIES.items():
        series[name] = np.asarray(getattr(result, attribute), dtype=float).tolist()
    profiles = []
    for t in sorted(result.profiles):
        r, z = result.profiles[t]
        profiles.append({"time_s": float(t), "r_m": np.asarray(r, float).tolist(), "z_m": np.asarray(z, float).tolist()})
    return {"series": series, "profiles": profiles}


def evaluate_point(case: Case, model: str) -> dict:
    """Run one point and return a JSON-ready record (never raises for model failures).

    ``status``: ``ok``; ``solver_error`` (the partial state's summary is kept);
    ``input_error`` (the model rejected the case, e.g. a spinodal). Both failures
    are deterministic, so they count as finished; ``error`` for anything else
    (recomputed on the next run).
    """
    from .runner import build_summary
    from .runner import simulate as run_model

    started = time.perf_counter()
    record = {"model": model, "status": "ok", "error": ""}
    try:
        if ":" in model:
            from hierarchy.results import RunOptions

            result = _custom_model(model)(case, RunOptions())
        else:
            result = run_model(case, model)
        record["summary"] = _flatten(build_summary(result))
        record.update(_series(result))
    except SolverError as error:
        record.update(status="solver_error", error=str(error))
        state = getattr(error, "state", None)
        if state is not None and hasattr(state, "times") and len(state.times):
            try:
                record["summary"] = _flatten(build_summary(state))
                record.update(_series(state))
            except Exception:  # noqa: BLE001 (a partial state may not summarise; the failure is recorded)
                pass
    except InputError as error:
        record.update(status="input_error", error=str(error))
    except Exception as error:  # noqa: BLE001 (one broken point must not kill a sweep; recorded and retried)
        record.update(status="error", error=f"{type(error).__name__}: {error}")
    record["elapsed_s"] = time.perf_counter() - started
    return record


# ---------------------------------------------------------------------------
# the store
# ---------------------------------------------------------------------------
class Store:
    """``DIR/points/<key>.json`` per finished point."""

    FINAL = ("ok", "solver_error", "input_error")

    def __init__(self, out_dir: Path | str):
        self.root = Path(out_dir)
        self.points_dir = self.root / POINTS_DIR
        try:
            self.points_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise InputError("--out", str(self.root), f"a writable directory ({error.strerror})") from None

    def path(self, key: str) -> Path:
        return self.points_dir / f"{key}.json"

    def load(self, key: str) -> dict | None:
        try:
            with open(self.path(key), encoding="utf-8") as handle:
                return json.load(handle)
        except (OSError, json.JSONDecodeError):
            return None

    def finished(self, key: str, retry_failed: bool = False) -> bool:
        record = self.load(key)
        if record is None:
            return False
        final = ("ok",) if retry_failed else self.FINAL
        return record.get("status") in final

    def save(self, key: str, record: dict) -> None:
        write_json(self.path(key), record, indent=None)

    def write_json(self, name: str, content: dict) -> None:
        write_json(self.root / name, content)

    @contextlib.contextmanager
    def lock(self):
        """Hold ``DIR/.lock`` (exclusive ``flock``) for the block; InputError if another sweep holds it."""
        handle = open(self.root / LOCK_FILE, "a+")  # noqa: SIM115 (held open for the block)
        try:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.seek(0)
                holder = handle.read().strip() or "another process"
                raise InputError("--out", str(self.root),
                                 f"a store no other sweep is using (locked by {holder}; wait for it or use another --out)") from None
            handle.seek(0)
            handle.truncate()
            handle.write(f"pid {os.getpid()}\n")
            handle.flush()
            yield self
        finally:
            handle.close()  # releases the lock


# ---------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------
def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _progress(total: int, show: bool | None, desc: str):
    """A tqdm bar on stderr when it is a terminal (or when ``show`` is True)."""
    if show is None:
        show = sys.stderr.isatty()
    if not show or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="point", file=sys.stderr, leave=False)


def _exit_with_parent(parent_pid: int) -> None:
    """Pool-worker initializer: leave when the coordinating process is gone (killed with
    SIGKILL it cannot stop its pool, and the workers would wait on the task queue forever)."""
    import threading

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="dropswell-parent-watch", daemon=True).start()


def _run_local(tasks, workers, on_done):
    """``tasks``: list of (point, model)."""
    if workers <= 1 or len(tasks) <= 1:
        for point, model in tasks:
            on_done(point, evaluate_point(point.case, model))
        return
    import concurrent.futures
    import multiprocessing

    # fork (Linux): workers start in milliseconds and inherit sys.path and imported modules;
    # elsewhere the platform's default (spawn) re-imports the model once per worker.
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods and sys.platform.startswith("linux") else None)
    with concurrent.futures.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=context,
                                                initializer=_exit_with_parent, initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(evaluate_point, point.case, model): point for point, model in tasks}
        try:
            for future in concurrent.futures.as_completed(futures):
                on_done(futures[future], future.result())
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def _run_dask(tasks, workers, scheduler, on_done, processes=True):
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError) as error:
            raise InputError("--scheduler", scheduler, f"the address of a running Dask scheduler ({error})") from None
    else:
        # CRITICAL: the workers' heartbeats log "stream closed" errors while the cluster shuts down
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                               dashboard_address=None, silence_logs=logging.CRITICAL)
        client = Client(cluster)
    try:
        futures = {client.submit(evaluate_point, point.case, model, key=f"dropswell-point-{point.key}", pure=False): point
                   for point, model in tasks}
        for future in as_completed(list(futures)):
            on_done(futures[future], future.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@dataclass
class SweepStats:
    points: int
    computed: int
    reused: int
    failed: int
    wall_time_s: float
    executor: str
    workers: int


def _check_executor(executor, workers, scheduler):
    if scheduler:
        executor = "dask"
    if executor not in EXECUTORS:
        raise InputError("--executor", executor, "one of: " + ", ".join(EXECUTORS))
    workers = default_workers() if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError("--workers", workers, "a positive whole number")
    return executor, workers


def compute(jobs, store: Store, executor: str = "local", workers: int | None = None, scheduler: str | None = None,
            progress: bool | None = None, retry_failed: bool = False, dask_processes: bool = True,
            desc: str = "sweep") -> dict:
    """Compute the unfinished points of several sweeps in one pool (so every core stays busy).

    ``jobs``: list of (sweep, points). Each finished point is saved in ``store`` at once.
    Returns counts ``{"computed", "failed", "executor", "workers"}``.
    """
    executor, workers = _check_executor(executor, workers, scheduler)
    tasks, seen = [], set()
    for sweep, points in jobs:
        for point in points:
            if point.key in seen or store.finished(point.key, retry_failed):
                continue
            seen.add(point.key)
            tasks.append((point, sweep.model))
    bar = _progress(len(tasks), progress, desc)
    counts = {"computed": 0, "failed": 0, "executor": executor, "workers": workers}

    def on_done(point, record):
        record = record | {"key": point.key, "overrides": list(point.overrides), "case": point.case.to_dict()}
        store.save(point.key, record)
        counts["computed"] += 1
        counts["failed"] += record["status"] != "ok"
        if bar is not None:
            bar.update(1)

    try:
        if tasks:
            if executor == "dask":
                _run_dask(tasks, workers, scheduler, on_done, processes=dask_processes)
            else:
                _run_local(tasks, workers, on_done)
    finally:
        if bar is not None:
            bar.close()
    return counts


def run_sweep(sweep: Sweep, out_dir: Path | str, executor: str = "local", workers: int | None = None,
              scheduler: str | None = None, progress: bool | None = None, retry_failed: bool = False,
              dask_processes: bool = True, write_dataset: bool = True):
    """Compute every unfinished point of ``sweep`` into the store in ``out_dir``;
    return ``(dataset, stats)`` (the dataset is also written to ``DIR/sweep.nc``).

    ``workers``: processes (default: the cores available); 1 runs in this process.
    ``executor="dask"`` starts a LocalCluster of ``workers`` single-threaded worker
    processes (threads with ``dask_processes=False``) unless ``scheduler`` names a
    running scheduler, whose workers are then used as they are.
    """
    started = time.perf_counter()
    executor, workers = _check_executor(executor, workers, scheduler)
    store = Store(out_dir)
    points = sweep.points()
    with store.lock():
        store.write_json(f"{sweep.name}.json", sweep.to_dict() | {"points": [
            {"index": list(p.index), "key": p.key, "overrides": list(p.overrides)} for p in points]})
        counts = compute([(sweep, points)], store, executor, workers, scheduler, progress, retry_failed,
                         dask_processes)
        dataset = collect(sweep, store, points)
        if write_dataset:
            write_netcdf(dataset, Path(out_dir) / sweep.dataset_name)
    failed_total = int(np.sum(dataset["status"].values != "ok"))
    stats = SweepStats(points=len(points), computed=counts["computed"], reused=len(points) - counts["computed"],
                       failed=failed_total, wall_time_s=time.perf_counter() - started,
                       executor=executor, workers=workers)
    return dataset, stats


# ---------------------------------------------------------------------------
# the Dataset
# ---------------------------------------------------------------------------
def _time_grid(records) -> np.ndarray:
    arrays = [np.asarray(r["series"]["time_s"], float) for r in records if r.get("series")]
    if not arrays:
        return np.zeros(0)
    if all(a.shape == arrays[0].shape and np.array_equal(a, arrays[0]) for a in arrays):
        return arrays[0]
    union = np.unique(np.concatenate(arrays))
    if union.size <= MAX_UNION_TIMES:
        return union
    return np.linspace(0.0, union[-1], MAX_UNION_TIMES)


def collect(sweep: Sweep, store: Store, points: list[Point] | None = None):
    """One xarray Dataset of the sweep, from the store.

    * one dimension per swept key (named exactly like the key, e.g.
      ``material.diffusivity``), coordinates in SI (strings for text fields);
    * every scalar of the run summary as a variable over those dimensions:
      numbers as float64 (NaN where a point failed), text (``temporal_regime``,
      ``geometric_case``, ``shape``, ...) as strings ("" where missing); nested
      summary entries are flattened with ``_`` (``timescales_absorption_s``);
    * ``status`` / ``error`` / ``point_key`` / ``overrides`` per point;
    * ``series_<quantity>`` over the sweep dimensions and ``time`` (the points'
      own output rows when they all share them, else their union, else a
      uniform grid; values interpolated linearly, NaN outside a point's run);
    * ``profile_time_s`` (..., ``output_index``) and ``profile_r_m``,
      ``profile_z_m`` (..., ``output_index``, ``profile_node``), NaN-padded;
    * attributes: sweep file content, base case (JSON, SI), model and its
      version, software version.
    """
    import xarray as xr

    from . import __version__
    from .runner import MODEL_VERSIONS

    points = sweep.points() if points is None else points
    shape = sweep.shape
    dims = [axis.key for axis in sweep.axes]
    records = {}
    for point in points:
        record = store.load(point.key)
        records[point.index] = record if record is not None else {"status": "missing", "error": "not computed"}

    def empty(kind):
        return np.full(shape, np.nan) if kind == "float" else np.full(shape, "", dtype=object)

    names = {}
    for record in records.values():
        for name, value in (record.get("summary") or {}).items():
            names.setdefault(name, "str" if isinstance(value, str) else "float")
    variables = {name: empty(kind) for name, kind in names.items()}
    meta = {name: empty("str") for name in ("status", "error", "point_key", "overrides")}
    meta_float = {"elapsed_s": empty("float")}
    for point in points:
        record = records[point.index]
        for name, value in (record.get("summary") or {}).items():
            if value is None:
                continue
            if names[name] == "str":
                variables[name][point.index] = str(value)
            elif isinstance(value, (int, float)):  # a text value where others are numbers stays NaN
                variables[name][point.index] = float(value)
        meta["status"][point.index] = record.get("status", "missing")
        meta["error"][point.index] = record.get("error", "")
        meta["point_key"][point.index] = point.key
        meta["overrides"][point.index] = "; ".join(point.overrides)
        if record.get("elapsed_s") is not None:
            meta_float["elapsed_s"][point.index] = record["elapsed_s"]

    data_vars = {name: (dims, values if names[name] == "float" else values.astype(str))
                 for name, values in variables.items()}
    data_vars.update({name: (dims, values.astype(str)) for name, values in meta.items()})
    data_vars.update({name: (dims, values) for name, values in meta_float.items()})

    with_series = [r for r in records.values() if r.get("series")]
    time_grid = _time_grid(with_series)
    if time_grid.size:
        for name in SERIES.values():
            values = np.full(shape + (time_grid.size,), np.nan)
            for index, record in records.items():
                if not record.get("series"):
                    continue
                t = np.asarray(record["series"]["time_s"], float)
                y = np.asarray([np.nan if v is None else v for v in record["series"][name]], float)
                inside = (time_grid >= t[0] - 1e-12) & (time_grid <= t[-1] + 1e-12)
                values[index][inside] = np.interp(time_grid[inside], t, y)
            data_vars[f"series_{name}"] = (dims + ["time"], values)
    n_out = max((len(r.get("profiles") or []) for r in records.values()), default=0)
    n_node = max((len(p["r_m"]) for r in records.values() for p in (r.get("profiles") or [])), default=0)
    if n_out and n_node:
        p_time = np.full(shape + (n_out,), np.nan)
        p_r = np.full(shape + (n_out, n_node), np.nan)
        p_z = np.full(shape + (n_out, n_node), np.nan)
        for index, record in records.items():
            for k, profile in enumerate(record.get("profiles") or []):
                p_time[index][k] = profile["time_s"]
                p_r[index][k, : len(profile["r_m"])] = profile["r_m"]
                p_z[index][k, : len(profile["z_m"])] = profile["z_m"]
        data_vars["profile_time_s"] = (dims + ["output_index"], p_time)
        data_vars["profile_r_m"] = (dims + ["output_index", "profile_node"], p_r)
        data_vars["profile_z_m"] = (dims + ["output_index", "profile_node"], p_z)

    coords = {}
    for axis in sweep.axes:
        values = list(axis.coords)
        coords[axis.key] = np.asarray(values, dtype=object).astype(str) if any(isinstance(v, str) for v in values) \
            else np.asarray(values)
    if time_grid.size:
        coords["time"] = ("time", time_grid, {"units": "s"})
    base_case = sweep.base_case
    attrs = {
        "title": f"dropswell sweep of {sweep.base_name} with model {sweep.model}",
        "software": "dropswell",
        "software_version": __version__,
        "model": sweep.model,
        "model_version": int(MODEL_VERSIONS.get(sweep.model, 0)),
        "base": sweep.base,
        "base_overrides": json.dumps(list(sweep.base_overrides)),
        "base_case_json": json.dumps(json_safe(base_case.to_dict()), sort_keys=True),
        "sweep_json": json.dumps(json_safe(sweep.to_dict())),
        "description": sweep.description,
        "swept_keys": json.dumps(dims),
        "units_note": "all quantities in SI; coordinates are the resolved case fields (case.to_dict())",
    }
    dataset = xr.Dataset(data_vars, coords=coords, attrs=attrs)
    for name in dataset.data_vars:
        if name.endswith("_m"):
            dataset[name].attrs["units"] = "m"
        elif name.endswith("_m3"):
            dataset[name].attrs["units"] = "m^3"
        elif name.endswith("_s"):
            dataset[name].attrs["units"] = "s"
    return dataset


def write_netcdf(dataset, path: Path | str) -> Path:
    """Write atomically (a reader never sees half a file)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        dataset.to_netcdf(tmp, engine="netcdf4")
    return path


def open_dataset(path: Path | str):
    import xarray as xr

    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()


# ---------------------------------------------------------------------------
# uncertainty bands (paper Fig. 3b / 4b style)
# ---------------------------------------------------------------------------
def _band_axis(dataset, axis: str | None) -> str:
    keys = json.loads(dataset.attrs.get("swept_keys", "[]"))
    if axis is None:
        if len(keys) != 1:
            raise InputError("--band-axis", "(not given)",
                             f"the swept key to draw bands over (this sweep has {len(keys)} axes: {', '.join(keys)}); "
                             "the other axes must then have one value each")
        return keys[0]
    if axis not in keys:
        raise InputError("--band-axis", axis, "one of the swept keys: " + ", ".join(keys))
    others = [k for k in keys if k != axis and dataset.sizes[k] > 1]
    if others:
        raise InputError("--band-axis", axis, f"the only axis with more than one value (also swept: {', '.join(others)})")
    return axis


def _nominal_index(dataset, axis: str) -> int:
    """The point with the base case's value of the swept field (else the middle one)."""
    base = json.loads(dataset.attrs["base_case_json"])
    section, name = axis.split(".")
    value = base.get(section, {}).get(name)
    coords = dataset[axis].values
    if isinstance(value, (int, float)) and coords.dtype.kind in "fi":
        close = np.nonzero(np.isclose(coords.astype(float), float(value), rtol=1e-9, atol=0))[0]
        if close.size:
            return int(close[0])
    return len(coords) // 2


def _axis_label(axis: str, values) -> str:
    units = {"material.diffusivity": "m²/s", "train.period": "s", "train.droplet_volume": "m³",
             "sample.thickness": "m", "sample.radius": "m", "train.footprint_radius": "m",
             "material.shear_modulus": "Pa"}
    unit = units.get(axis, "")
    shown = ", ".join(f"{v:.3g}" if isinstance(v, (float, np.floating)) else str(v) for v in values)
    return f"{axis} = {shown} {unit}".strip()


def plot_bands(dataset, out_dir: Path | str, axis: str | None = None) -> list[Path]:
    """Band plots over one swept key (e.g. D over its 95% CI): displacement against
    time and top-surface profiles at the output times. The band is the envelope
    (min..max) over the axis' values at each time / radius; the line is the point
    with the base case's value (the nominal one). Returns the PNG paths."""
    import matplotlib

    from .plot import subplots

    axis = _band_axis(dataset, axis)
    squeeze = {k: 0 for k in json.loads(dataset.attrs["swept_keys"]) if k != axis}
    ds = dataset.isel(squeeze) if squeeze else dataset
    if "series_max_displacement_m" not in ds:
        raise InputError("--plot", axis, "a sweep whose points finished (no time series in this dataset)")
    nominal = _nominal_index(ds, axis)
    values = list(ds[axis].values)
    out_dir = Path(out_dir)
    title = f"{dataset.attrs.get('model', '')} runs of {dataset.attrs.get('base', '')}"
    band_label = "band: " + _axis_label(axis, values)
    nominal_label = "line: " + _axis_label(axis, [values[nominal]])
    paths = []

    fig, ax = subplots(figsize=(7.5, 4.8), constrained_layout=True)
    t_min = ds["time"].values / 60.0
    curves = [("series_max_displacement_m", "tab:blue", "-", "max displacement of the top"),
              ("series_center_displacement_m", "tab:orange", "--", "displacement on the axis")]
    top, centre = (ds[c[0]].values for c in curves)
    if np.allclose(top, centre, rtol=1e-9, atol=0, equal_nan=True):  # e.g. a flat top: one curve, say so
        curves = [("series_max_displacement_m", "tab:blue", "-", "displacement of the top (max = on the axis)")]
    for name, colour, style, label in curves:
        y = ds[name].transpose(axis, "time").values * 1e3
        ax.fill_between(t_min, np.nanmin(y, axis=0), np.nanmax(y, axis=0), color=colour, alpha=0.25, lw=0)
        ax.plot(t_min, y[nominal], color=colour, lw=1.8, ls=style, label=label)
    ax.set_xlabel("time (min)")
    ax.set_ylabel("axial displacement of the top surface (mm)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    ax.legend(handles, labels, title=f"{band_label}\n{nominal_label}", fontsize=8, title_fontsize=8, loc="best")
    path = out_dir / "bands_displacement.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, format="png")
    paths.append(path)

    if "profile_r_m" in ds:
        fig, ax = subplots(figsize=(7.5, 4.8), constrained_layout=True)
        colours = matplotlib.colormaps["viridis"]
        n_out = ds.sizes["output_index"]
        thickness = json.loads(dataset.attrs["base_case_json"])["sample"]["thickness"]
        for k in range(n_out):
            colour = colours(k / max(1, n_out - 1))
            r = ds["profile_r_m"].isel(output_index=k).transpose(axis, "profile_node").values
            z = ds["profile_z_m"].isel(output_index=k).transpose(axis, "profile_node").values
            t_k = float(ds["profile_time_s"].isel(output_index=k).values[nominal])
            tops = []
            for j in range(r.shape[0]):
                ok = np.isfinite(r[j]) & np.isfinite(z[j])
                rj, zj = r[j][ok], z[j][ok]
                # the top surface is the part ordered from the axis outwards (then the side goes down)
                stop = int(np.argmax(np.diff(rj) <= 0)) + 1 if np.any(np.diff(rj) <= 0) else rj.size
                tops.append((rj[:stop], zj[:stop]))
            r_common = np.linspace(0.0, min(t[0][-1] for t in tops if t[0].size), 200)
            zs = np.array([np.interp(r_common, rj, zj) for rj, zj in tops if rj.size])
            ax.fill_between(r_common * 1e3, (zs.min(axis=0) - thickness) * 1e3, (zs.max(axis=0) - thickness) * 1e3,
                            color=colour, alpha=0.25, lw=0)
            rn, zn = tops[nominal]
            ax.plot(rn * 1e3, (zn - thickness) * 1e3, color=colour, lw=1.8, label=f"t = {t_k / 60:.3g} min")
        ax.set_xlabel("radial position r, current (mm)")
        ax.set_ylabel("height of the top above its reference level (mm)")
        ax.set_title(title + ": top-surface profiles", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(title=f"{band_label}\n{nominal_label}", fontsize=8, title_fontsize=8, loc="best")
        path = out_dir / "bands_profiles.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=130, format="png")
        paths.append(path)
    return paths
