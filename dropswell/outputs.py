"""Files of a run (DESIGN.md section 5): summary.json, timeseries.csv,
profiles.csv, thickness_profiles.csv (1-D models), fields.xdmf (2-D models)
and PNG figures. The only place that turns a RunResult into files."""

from __future__ import annotations

import contextlib
import csv
import json
import math
from pathlib import Path

import numpy as np

from hierarchy.results import RunResult

TIMESERIES_COLUMNS = (
    "time_s", "center_displacement_m", "max_displacement_m", "absorbed_volume_m3", "puddle_volume_m3", "wet",
)


def _json_default(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def _clean(value):
    """NaN/inf -> None so summary.json stays valid JSON."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_summary(summary: dict, out_dir: Path) -> None:
    (out_dir / "summary.json").write_text(json.dumps(_clean(summary), indent=2, default=_json_default) + "\n")


def write_timeseries(result: RunResult, out_dir: Path) -> None:
    with open(out_dir / "timeseries.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(TIMESERIES_COLUMNS)
        for row in zip(result.times, result.center_displacement, result.max_displacement,
                       result.absorbed_volume, result.puddle_volume, result.wet):
            *numbers, wet = row
            writer.writerow([repr(float(x)) for x in numbers] + [int(bool(wet))])


def write_profiles(profiles: dict, out_dir: Path, name: str = "profiles.csv", columns=("time_s", "r_m", "z_m")) -> None:
    with open(out_dir / name, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for time in sorted(profiles):
            first, second = profiles[time]
            for a, b in zip(first, second):
                writer.writerow([repr(float(time)), repr(float(a)), repr(float(b))])


def write_fields(result: RunResult, out_dir: Path) -> None:
    """XDMF time series (meshio) that ParaView opens: fields.xdmf + fields.h5."""
    if not result.fields:
        return
    import meshio

    first = result.fields[0]
    points = np.asarray(first.points, dtype=float)
    if points.shape[1] == 2:  # ParaView wants 3-D points; (r, z) -> (x=r, y=z, 0)
        points = np.column_stack([points, np.zeros(len(points))])
    cells = [(kind, np.asarray(conn)) for kind, conn in first.cells.items()]
    # meshio writes the .h5 beside the current directory, not beside the .xdmf:
    # write from inside out_dir so the pair stays together (and relative)
    with contextlib.chdir(out_dir), meshio.xdmf.TimeSeriesWriter("fields.xdmf") as writer:
        writer.write_points_cells(points, cells)
        for snapshot in result.fields:
            point_data = {}
            for key, values in snapshot.point_data.items():
                values = np.asarray(values, dtype=float)
                if values.ndim == 2 and values.shape[1] == 2:
                    values = np.column_stack([values, np.zeros(len(values))])
                point_data[key] = values
            # meshio wants one array per cell block; accept a bare array for a single block
            cell_data = {
                k: [np.asarray(b, dtype=float) for b in v] if isinstance(v, (list, tuple)) else [np.asarray(v, dtype=float)]
                for k, v in snapshot.cell_data.items()
            }
            writer.write_data(float(snapshot.time), point_data=point_data, cell_data=cell_data or None)


def write_outputs(result: RunResult, summary: dict, out_dir: Path) -> None:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_summary(summary, out_dir)
    write_timeseries(result, out_dir)
    write_profiles(result.profiles, out_dir)
    if result.thickness_profiles:
        write_profiles(result.thickness_profiles, out_dir, "thickness_profiles.csv", ("time_s", "Z_m", "J"))
    write_fields(result, out_dir)
    from .figures import plot_run

    plot_run(result, out_dir)
