"""The store collected into one xarray Dataset (and written atomically as netCDF).

Part of :mod:`dropswell.sweeps` (see its docstring for the sweep file and the store)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError

from ..run.safe_io import atomic_path, json_safe

from .spec import MAX_DATASET_BYTES, MAX_UNION_TIMES, SERIES, Point, Sweep
from .store import Store


def time_grid_limit(points: int) -> int:
    """The most times the series of a sweep of ``points`` points keep: :data:`MAX_UNION_TIMES`, fewer
    when the series of every point at every time would take more than half of :data:`MAX_DATASET_BYTES`."""
    budget = MAX_DATASET_BYTES // 2 // (8 * len(SERIES) * max(points, 1))
    return int(min(MAX_UNION_TIMES, max(budget, 2)))


def _time_grid(records, points: int = 1) -> np.ndarray:
    limit = time_grid_limit(points)
    arrays = [np.asarray(r["series"]["time_s"], float) for r in records if r.get("series")]
    if not arrays:
        return np.zeros(0)
    if all(a.shape == arrays[0].shape and np.array_equal(a, arrays[0]) for a in arrays) and arrays[0].size <= limit:
        return arrays[0]
    union = np.unique(np.concatenate(arrays))
    if union.size <= limit:
        return union
    return np.linspace(0.0, union[-1], limit)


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

    points = sweep.points() if points is None else points
    shape = sweep.shape
    dims = [axis.key for axis in sweep.axes]
    records = {}
    for point in points:
        record = store.load(point.key)
        records[point.index] = record if record is not None else {"status": "missing", "error": "not computed"}
    data_vars = _summary_variables(points, records, shape, dims)
    time_grid = _time_grid([r for r in records.values() if r.get("series")], len(points))
    if time_grid.size:
        data_vars.update(_series_variables(records, time_grid, shape, dims))
    data_vars.update(_profile_variables(records, len(points), shape, dims))
    coords = {}
    for axis in sweep.axes:
        values = list(axis.coords)
        coords[axis.key] = np.asarray(values, dtype=object).astype(str) if any(isinstance(v, str) for v in values) \
            else np.asarray(values)
    if time_grid.size:
        coords["time"] = ("time", time_grid, {"units": "s"})
    dataset = xr.Dataset(data_vars, coords=coords, attrs=_attributes(sweep, dims))
    for name in dataset.data_vars:
        if name.endswith("_m"):
            dataset[name].attrs["units"] = "m"
        elif name.endswith("_m3"):
            dataset[name].attrs["units"] = "m^3"
        elif name.endswith("_s"):
            dataset[name].attrs["units"] = "s"
    return dataset


def _summary_variables(points: list[Point], records: dict, shape, dims) -> dict:
    """Every scalar of the run summaries over the sweep's dimensions (float64 NaN or "" where a point lacks
    it), and each point's status, error, key, overrides and run time."""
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
    return data_vars


def _series_variables(records: dict, time_grid: np.ndarray, shape, dims) -> dict:
    """``series_<quantity>`` on the common time grid (linear interpolation, NaN outside a point's run)."""
    data_vars = {}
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
    return data_vars


def _profile_variables(records: dict, n_points: int, shape, dims) -> dict:
    """The profiles at the output times, NaN-padded to the longest; refused beyond half the dataset limit."""
    n_out = max((len(r.get("profiles") or []) for r in records.values()), default=0)
    n_node = max((len(p["r_m"]) for r in records.values() for p in (r.get("profiles") or [])), default=0)
    needed = 8 * n_points * n_out * (1 + 2 * n_node)
    if needed > MAX_DATASET_BYTES // 2:
        raise InputError("sweep", f"{n_points} points x {n_out} output times x {n_node} profile nodes",
                         f"profiles within {MAX_DATASET_BYTES // 2 // 2 ** 20} MiB (these need {needed / 2 ** 20:.0f} "
                         "MiB; the points are kept in the store: a sweep with fewer points or output times collects "
                         "them)")
    if not (n_out and n_node):
        return {}
    p_time = np.full(shape + (n_out,), np.nan)
    p_r = np.full(shape + (n_out, n_node), np.nan)
    p_z = np.full(shape + (n_out, n_node), np.nan)
    for index, record in records.items():
        for k, profile in enumerate(record.get("profiles") or []):
            p_time[index][k] = profile["time_s"]
            p_r[index][k, : len(profile["r_m"])] = profile["r_m"]
            p_z[index][k, : len(profile["z_m"])] = profile["z_m"]
    return {"profile_time_s": (dims + ["output_index"], p_time),
            "profile_r_m": (dims + ["output_index", "profile_node"], p_r),
            "profile_z_m": (dims + ["output_index", "profile_node"], p_z)}


def _attributes(sweep: Sweep, dims) -> dict:
    from .. import __version__
    from ..run.runner import MODEL_VERSIONS

    return {
        "title": f"dropswell sweep of {sweep.base_name} with model {sweep.model}",
        "software": "dropswell",
        "software_version": __version__,
        "model": sweep.model,
        "model_version": int(MODEL_VERSIONS.get(sweep.model, 0)),
        "base": sweep.base,
        "base_overrides": json.dumps(list(sweep.base_overrides)),
        "base_case_json": json.dumps(json_safe(sweep.base_case.to_dict()), sort_keys=True),
        "sweep_json": json.dumps(json_safe(sweep.to_dict())),
        "description": sweep.description,
        "swept_keys": json.dumps(dims),
        "units_note": "all quantities in SI; coordinates are the resolved case fields (case.to_dict())",
    }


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
