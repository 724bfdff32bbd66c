"""Sweep files and grids: parsing, axes, points (the sweep description).

Part of :mod:`dropswell.sweeps` (see its docstring for the sweep file and the store)."""

from __future__ import annotations

import copy
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierarchy.case import TABLES, Case, apply_overrides, build_case, raw_case, toml_value
from hierarchy.errors import InputError
from hierarchy.results import SERIES as RESULT_SERIES

from .evaluate import check_model, point_key

SWEEP_KEYS = ("base", "model", "set", "description", "sweep")
RANGE_KEYS = ("start", "stop", "num", "spacing")
SPACINGS = ("linear", "log")
EXECUTORS = ("local", "dask")
DATASET_NAME = "sweep.nc"  # the dataset of a programmatic sweep (Sweep.name = "sweep")
POINTS_DIR = "points"
LOCK_FILE = ".lock"  # dropswell.run.locking.LOCK_FILE
MAX_SWEEP_POINTS = 100_000  # hard limit of a grid (each point is resolved and kept in memory)
# variables that differ between two runs of the same point (timings): compare datasets without them
TIMING_VARIABLES = ("wall_time_s", "compile_time_s", "elapsed_s")
# series stored per point (RunResult attribute -> dataset variable)
SERIES = RESULT_SERIES
SCHEDULER_TIMEOUT_S = 20.0  # connecting to --scheduler ADDR
MAX_UNION_TIMES = 4000  # above this many distinct times the series are resampled on a uniform grid
# the collected dataset's arrays: the series' time grid is shortened to keep them within half of it
# (a large sweep gets fewer times per point), the profiles are checked before they are allocated
MAX_DATASET_BYTES = 2 * 2 ** 30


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


def _override_text(key: str, value) -> str:
    return f"{key}={toml_value(value)}"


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


def _axis_length(key: str, spec) -> int:
    """How many values an axis will have (its list, or its range's ``num``; 1 for what the axis
    parser then refuses), read before anything is resolved."""
    if isinstance(spec, list):
        return max(len(spec), 1)
    if isinstance(spec, dict):
        num = spec.get("num")
        if isinstance(num, int) and not isinstance(num, bool) and num > 1:
            return num
    return 1


def parse_sweep(raw: dict, base_dir: Path | str = ".", name: str = "sweep", allow_models=()) -> Sweep:
    """A validated :class:`Sweep` from a raw (TOML) dictionary; paths relative to ``base_dir``;
    ``name`` names its dataset (``DIR/<name>.nc``). ``allow_models``: the custom
    ``"package.module:function"`` models the caller allows the file to name
    (:func:`dropswell.sweeps.evaluate.check_model`)."""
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
    model = check_model(raw.get("model", "fv1d"), allow_models)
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
    lengths = {key: _axis_length(key, spec) for key, spec in table.items()}
    if math.prod(lengths.values()) > MAX_SWEEP_POINTS:  # before any value is resolved (each builds a case)
        raise InputError("sweep", " x ".join(str(n) for n in lengths.values()) + f" = {math.prod(lengths.values())} grid points",
                         f"at most {MAX_SWEEP_POINTS} points in a sweep (hard limit)")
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


def load_sweep(path: Path | str, allow_models=()) -> Sweep:
    """Read and validate a SWEEP.toml file (``allow_models``: as :func:`parse_sweep`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError("sweep file", str(path), f"a readable UTF-8 TOML file ({type(error).__name__})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError("sweep file", str(path), f"valid TOML ({error})") from None
    return parse_sweep(raw, base_dir=path.parent, name=path.stem or "sweep", allow_models=allow_models)


def make_sweep(base, model: str, axes: dict, base_overrides=(), description: str = "") -> Sweep:
    """Programmatic sweeps (the regime map): ``axes`` as in a file's [sweep] table; ``base`` a
    preset name, a case TOML path or a raw case table (whose ``name`` key names the case). The
    caller's code names ``model``, so a ``"package.module:function"`` is allowed here."""
    raw = {"base": base, "model": model, "set": list(base_overrides), "sweep": axes}
    if description:
        raw["description"] = description
    return parse_sweep(raw, allow_models=(model,) if isinstance(model, str) else ())
