"""Files of a run (docs/interface.md, "Outputs of dropswell run"): summary.json,
timeseries.csv, profiles.csv, thickness_profiles.csv (1-D models),
fields.xdmf (2-D models) and PNG figures. The only place that turns a
RunResult into files; every file goes through :mod:`dropswell.run.safe_io`
(temporary name, renamed on success), so a failure leaves the previous
file as it was.

Post-instability marking: when the result reports an ``instability`` with a
time, or its wetted surface reaches the crease criterion (``crease_onset_s``,
:mod:`hierarchy.crease`), every timeseries row at or after the earlier of the
two has ``post_instability = 1``: after a bifurcation the models follow the
smooth state, which is no prediction (and on a mesh without a length scale
mesh-dependent).
"""

from __future__ import annotations

import contextlib
import csv
import io
from pathlib import Path

import numpy as np

from hierarchy.results import RunResult

from .safe_io import atomic_files, write_json, write_text

# the contract's columns first and in this order; extensions after them
TIMESERIES_COLUMNS = (
    "time_s", "center_displacement_m", "max_displacement_m", "absorbed_volume_m3", "puddle_volume_m3", "wet",
    "post_instability", "evaporated_volume_m3", "vapour_uptake_m3", "crease_margin",
)
FIGURE_FILES = ("timeseries.png", "profiles.png")  # dropswell.run.figures.plot_run
# every file `dropswell run` may write into its directory (a directory holding
# another run's files is cleaned of these before a new run writes there)
RUN_FILES = ("summary.json", "timeseries.csv", "profiles.csv", "thickness_profiles.csv", "fields.xdmf", "fields.h5",
             "timeseries.png", "profiles.png", "checkpoint.pkl")


def first_instability(result: RunResult) -> tuple[float, str] | None:
    """``(time, kind)`` of the first instability: the model's reported
    ``instability`` or the onset of the crease criterion, whichever is earlier
    (None when there is neither)."""
    found = []
    info = result.instability
    if isinstance(info, dict) and info.get("time_s") is not None:
        found.append((float(info["time_s"]), str(info.get("kind", "instability"))))
    onset = result.crease_events()["onset_s"]
    if onset is not None:
        from hierarchy.crease import CRITERION

        found.append((float(onset), f"crease onset of the wetted surface ({CRITERION})"))
    return min(found) if found else None


def instability_time(result: RunResult) -> float | None:
    """Time of the first instability (:func:`first_instability`), None when there is none."""
    first = first_instability(result)
    return None if first is None else first[0]


def write_summary(summary: dict, out_dir: Path) -> None:
    write_json(Path(out_dir) / "summary.json", summary)


def _csv_text(header, rows) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def timeseries_rows(result: RunResult) -> list[list]:
    """Rows of timeseries.csv; a row identical to the one before it (the models
    record a state before and after each arrival, and an output time that
    coincides with an arrival, at the same time) is written once."""
    t_unstable = instability_time(result)
    rows, previous = [], None
    for row in zip(result.times, result.center_displacement, result.max_displacement,
                   result.absorbed_volume, result.puddle_volume, result.wet,
                   result.evaporated_volume, result.vapour_uptake, result.crease_margin):
        *numbers, wet, evaporated, uptake, margin = row
        values = [float(x) for x in numbers] + [int(bool(wet)), float(evaporated), float(uptake)]
        if values == previous:
            continue
        previous = values
        post = int(t_unstable is not None and values[0] >= t_unstable * (1.0 - 1e-12))
        rows.append([repr(x) for x in values[:5]] + [values[5], post, repr(values[6]), repr(values[7]),
                     "" if np.isnan(margin) else repr(float(margin))])
    return rows


def write_timeseries(result: RunResult, out_dir: Path) -> None:
    write_text(Path(out_dir) / "timeseries.csv", _csv_text(TIMESERIES_COLUMNS, timeseries_rows(result)))


def write_profiles(profiles: dict, out_dir: Path, name: str = "profiles.csv", columns=("time_s", "r_m", "z_m")) -> None:
    rows = []
    for time in sorted(profiles):
        first, second = profiles[time]
        rows.extend([repr(float(time)), repr(float(a)), repr(float(b))] for a, b in zip(first, second))
    write_text(Path(out_dir) / name, _csv_text(columns, rows))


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
    # write from inside a temporary directory so the pair stays together (and relative)
    with atomic_files(out_dir) as tmp, contextlib.chdir(tmp), meshio.xdmf.TimeSeriesWriter("fields.xdmf") as writer:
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


def clean_run_directory(out_dir: Path, keep=()) -> list[str]:
    """Remove the files a run writes (:data:`RUN_FILES`, except ``keep``) from ``out_dir``; names removed."""
    removed = []
    for name in RUN_FILES:
        if name in keep:
            continue
        path = Path(out_dir) / name
        if path.is_file():
            path.unlink()
            removed.append(name)
    return removed


def remove_stale_temporaries(out_dir: Path) -> list[str]:
    """Remove what writers killed before they could clean up left in ``out_dir`` (SIGKILL, a power cut):
    the temporary files and directories of :mod:`dropswell.run.safe_io` whose process is gone (and empty
    unnamed ``.tmp-*`` directories of older versions). Names removed."""
    import shutil

    from .safe_io import temporary_owner

    removed = []
    for item in Path(out_dir).iterdir() if Path(out_dir).is_dir() else ():
        owner = temporary_owner(item.name)
        if owner is None:
            continue
        if owner == 0:  # no process named: only an empty directory is known to be nobody's
            if not (item.is_dir() and not any(item.iterdir())):
                continue
        elif _alive(owner):
            continue
        try:
            shutil.rmtree(item) if item.is_dir() and not item.is_symlink() else item.unlink()
        except OSError:
            continue
        removed.append(item.name)
    return removed


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):  # another user's process (or no way to tell): keep its files
        return True
    return True


def write_figures(result: RunResult, out_dir: Path) -> None:
    """timeseries.png and profiles.png (:func:`dropswell.run.figures.plot_run`), each file complete or absent."""
    from .figures import plot_run

    with atomic_files(out_dir) as tmp:
        plot_run(result, tmp)


def write_outputs(result: RunResult, summary: dict, out_dir: Path, figures: bool = True, keep=()) -> list[str]:
    """Every file of a run; summary.json last, with ``files``: the names written
    (and those of ``keep`` present, e.g. the checkpoint of a stopped run), so a
    summary.json never describes files that are not there: the one of an earlier
    run is removed first, and a run stopped while writing leaves none.
    ``figures=False`` (``dropswell run --no-figures``) draws none and removes
    those an earlier run left. Returns ``files``."""
    out_dir = Path(out_dir)
    with contextlib.suppress(FileNotFoundError):
        (out_dir / "summary.json").unlink()
    write_timeseries(result, out_dir)
    write_profiles(result.profiles, out_dir)
    written = ["timeseries.csv", "profiles.csv"]
    if result.thickness_profiles:
        write_profiles(result.thickness_profiles, out_dir, "thickness_profiles.csv", ("time_s", "Z_m", "J"))
        written.append("thickness_profiles.csv")
    if result.fields:
        write_fields(result, out_dir)
        written += ["fields.xdmf", "fields.h5"]
    if figures:
        write_figures(result, out_dir)
    else:
        for name in FIGURE_FILES:
            with contextlib.suppress(FileNotFoundError):
                (out_dir / name).unlink()
    written += [name for name in FIGURE_FILES if (out_dir / name).is_file()]
    written += [name for name in keep if (out_dir / name).is_file()]
    write_summary(summary | {"files": written}, out_dir)
    return written
