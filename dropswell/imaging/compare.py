"""Experimental profiles against a run's ``profiles.csv`` (``dropswell compare``).

Both files have the columns ``time_s,r_m,z_m`` (docs/parts/calibration.md, section 2): at each
time a curve from the axis along the top surface to the edge, then down the
side, ``z`` up from the baseline (the sample's bottom).

Distance. For each experimental point the distance to the model's polyline
(nearest point on any segment). This is shape-agnostic (it works on the top
and on an overhanging side alike) and does not need the two curves to be
sampled alike. Reported per time: RMS and maximum of those distances in
metres, and both divided by the model's *swelling height* at that time,
``max(z_model) - thickness`` (reference thickness from the run's
``summary.json``, ``case.sample.thickness``, or ``reference_thickness``).

Times. An experimental time that equals a run output time (within 1e-6
relative, or 1 ms) is compared with that profile. One strictly between two
output times ``t1 < t < t2`` is compared with the linear interpolation in time
of the two model profiles, point by point at equal arc-length fractions along
each curve (both curves go from the axis to the foot, so the fraction is a
common parameter): ``P(t) = (1-w) P1 + w P2``, ``w = (t - t1)/(t2 - t1)``.
Times outside the run's output times are not extrapolated: they are listed in
``skipped_times_s`` (an error if no time at all can be compared).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError

from ..run.safe_io import atomic_path

COLUMNS = ("time_s", "r_m", "z_m")
RESAMPLE_POINTS = 400


MAX_COORDINATE_M = 10.0


def read_profiles_csv(path, field_name: str = "PROFILES.csv") -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """``time -> (r, z)`` from a ``time_s,r_m,z_m`` CSV, validated."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames or []
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(field_name, str(path), f"a readable CSV file ({type(error).__name__})") from None
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(field_name, str(path), "a CSV with columns time_s,r_m,z_m (missing: " + ", ".join(missing) + ")")
    if not rows:
        raise InputError(field_name, str(path), "at least one profile point")
    try:
        data = np.array([[float(row[c]) for c in COLUMNS] for row in rows])
    except (TypeError, ValueError):
        raise InputError(field_name, str(path), "numbers in columns time_s,r_m,z_m") from None
    if not np.all(np.isfinite(data)):
        raise InputError(field_name, str(path), "finite numbers in columns time_s,r_m,z_m")
    if np.any(data[:, 0] < 0):
        raise InputError(field_name, float(data[:, 0].min()), "non-negative times in column time_s")
    if np.any(data[:, 1] < 0):
        raise InputError(field_name, float(data[:, 1].min()), "r_m >= 0 (radius measured from the axis)")
    if np.any(np.abs(data[:, 1:]) > MAX_COORDINATE_M):  # the hard size limit of a sample (docs/interface.md)
        raise InputError(field_name, float(np.abs(data[:, 1:]).max()), f"|r_m|, |z_m| <= {MAX_COORDINATE_M:g} m")
    profiles = {}
    for time in np.unique(data[:, 0]):
        rows_t = data[data[:, 0] == time]
        profiles[float(time)] = (rows_t[:, 1].copy(), rows_t[:, 2].copy())
    return profiles


def resample_by_arc_length(r, z, n: int = RESAMPLE_POINTS):
    """``n`` points at equal arc-length fractions along the polyline (r, z)."""
    r, z = np.asarray(r, float), np.asarray(z, float)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(r), np.diff(z)))])
    if len(r) < 2 or s[-1] <= 0:
        return np.full(n, r[0]), np.full(n, z[0])
    u = np.linspace(0.0, s[-1], n)
    return np.interp(u, s, r), np.interp(u, s, z)


def model_profile_at(profiles: dict, time: float):
    """Model profile at ``time``: an output time, or linear in time between two.

    Returns ``(r, z, how)`` with ``how`` a dict describing the choice, or
    ``None`` when ``time`` is outside the output times.
    """
    times = np.array(sorted(profiles))
    tol = np.maximum(1e-6 * np.abs(times), 1e-3)
    exact = np.nonzero(np.abs(times - time) <= tol)[0]
    if exact.size:
        t = float(times[exact[0]])
        r, z = profiles[t]
        return np.asarray(r, float), np.asarray(z, float), {"model_time_s": t}
    if time < times[0] or time > times[-1]:
        return None
    k = int(np.searchsorted(times, time)) - 1
    t1, t2 = float(times[k]), float(times[k + 1])
    w = (time - t1) / (t2 - t1)
    r1, z1 = resample_by_arc_length(*profiles[t1])
    r2, z2 = resample_by_arc_length(*profiles[t2])
    return (1 - w) * r1 + w * r2, (1 - w) * z1 + w * z2, {"interpolated_between_s": [t1, t2], "weight": w}


def distance_to_polyline(r_line, z_line, r, z) -> np.ndarray:
    """Distance from each point (r, z) to the polyline (r_line, z_line)."""
    r_line, z_line = np.asarray(r_line, float), np.asarray(z_line, float)
    P = np.column_stack([np.asarray(r, float), np.asarray(z, float)])
    if len(r_line) == 1:
        return np.hypot(P[:, 0] - r_line[0], P[:, 1] - z_line[0])
    A = np.column_stack([r_line[:-1], z_line[:-1]])
    AB = np.column_stack([np.diff(r_line), np.diff(z_line)])
    L2 = np.maximum(np.sum(AB ** 2, axis=1), 1e-300)
    best = np.full(len(P), np.inf)
    for start in range(0, len(P), 512):  # chunks keep the (points x segments) arrays small
        Q = P[start : start + 512]
        t = np.clip(((Q[:, None, :] - A[None]) * AB[None]).sum(2) / L2[None], 0.0, 1.0)
        nearest = A[None] + t[..., None] * AB[None]
        best[start : start + 512] = np.sqrt(((Q[:, None, :] - nearest) ** 2).sum(2)).min(axis=1)
    return best


def _reference_thickness(run_dir: Path, given):
    if given is not None:
        return float(given), "given"
    summary = run_dir / "summary.json"
    if summary.is_file():
        try:
            data = json.loads(summary.read_text(encoding="utf-8"))
            return float(data["case"]["sample"]["thickness"]), "summary.json case.sample.thickness"
        except (ValueError, KeyError, TypeError):
            pass
    return None, "unknown (no summary.json): relative errors not computed"


def compare_profiles(experiment_csv, run_dir, *, figure_dir=None, reference_thickness=None, figures: bool = True,
                     defer_figures=None) -> dict:
    """Compare every experimental time with the run; see the module docstring.

    The overlay figures are written after every distance is computed, or handed
    to ``defer_figures(callable)`` (the CLI writes them after printing the result)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("RUN_DIR", str(run_dir), "a directory written by 'dropswell run'")
    model_csv = run_dir / "profiles.csv"
    if not model_csv.is_file():
        raise InputError("RUN_DIR", str(run_dir), "a run directory containing profiles.csv")
    experiment = read_profiles_csv(experiment_csv, "PROFILES.csv")
    model = read_profiles_csv(model_csv, "RUN_DIR/profiles.csv")
    thickness, thickness_source = _reference_thickness(run_dir, reference_thickness)
    if figure_dir is None:
        figure_dir = Path(experiment_csv).with_name(Path(experiment_csv).stem + "_compare")
    figure_dir = Path(figure_dir)

    per_time, skipped, all_distances, all_relative_ok, overlays = [], [], [], True, []
    for time in sorted(experiment):
        found = model_profile_at(model, time)
        if found is None:
            skipped.append(time)
            continue
        r_model, z_model, how = found
        r_exp, z_exp = experiment[time]
        d = distance_to_polyline(r_model, z_model, r_exp, z_exp)
        entry = {"time_s": time, **how, "points": int(len(d)), "rms_m": float(np.sqrt(np.mean(d ** 2))), "max_m": float(d.max())}
        if thickness is not None:
            swelling = float(np.max(z_model) - thickness)
            entry["swelling_height_m"] = swelling
            if swelling > 0:
                entry["rms_relative"] = entry["rms_m"] / swelling
                entry["max_relative"] = entry["max_m"] / swelling
            else:
                all_relative_ok = False
                entry["rms_relative"] = entry["max_relative"] = None
        if figures:
            path = figure_dir / f"compare_t{time:g}s.png"
            overlays.append((r_exp, z_exp, r_model, z_model, entry, path))
            entry["figure"] = str(path)
        per_time.append(entry)
        all_distances.append(d)
    if not per_time:
        model_times = sorted(model)
        raise InputError(
            "PROFILES.csv", sorted(experiment),
            f"times within the run's output times {model_times[0]:g} .. {model_times[-1]:g} s (no extrapolation)",
        )
    d = np.concatenate(all_distances)
    overall = {"rms_m": float(np.sqrt(np.mean(d ** 2))), "max_m": float(d.max())}
    heights = [e.get("swelling_height_m") for e in per_time]
    if thickness is not None and all_relative_ok and all(h is not None for h in heights):
        overall["rms_relative"] = max(e["rms_relative"] for e in per_time)
        overall["max_relative"] = max(e["max_relative"] for e in per_time)

    def write_figures():
        for overlay in overlays:
            _overlay(*overlay)

    if defer_figures is None:
        write_figures()
    else:
        defer_figures(write_figures)
    return {
        "experiment": str(experiment_csv), "run_dir": str(run_dir), "reference_thickness_m": thickness,
        "reference_thickness_source": thickness_source, "distance": "experimental point to model polyline",
        "times": per_time, "skipped_times_s": skipped, "overall": overall,
        "model_output_times_s": sorted(model),
    }


def _overlay(r_exp, z_exp, r_model, z_model, entry, path) -> None:
    from ..plot import subplots

    fig, ax = subplots(figsize=(6.4, 4.2))
    ax.plot(np.asarray(r_model) * 1e3, np.asarray(z_model) * 1e3, "-", color="tab:blue", lw=1.6, label="model")
    ax.plot(np.asarray(r_exp) * 1e3, np.asarray(z_exp) * 1e3, ".", color="tab:red", ms=2.5, label="experiment")
    ax.set_xlabel("r (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    note = f"RMS {entry['rms_m'] * 1e6:.1f} um, max {entry['max_m'] * 1e6:.1f} um"
    if entry.get("rms_relative") is not None and "rms_relative" in entry:
        note += f" ({100 * entry['rms_relative']:.1f} % / {100 * entry['max_relative']:.1f} % of swelling height)"
    ax.set_title(f"t = {entry['time_s']:g} s: {note}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def render(result: dict) -> str:
    lines = [f"{result['experiment']} against {result['run_dir']} (distance: {result['distance']})"]
    for e in result["times"]:
        where = f"model t = {e['model_time_s']:g} s" if "model_time_s" in e else \
            "interpolated between {:g} and {:g} s".format(*e["interpolated_between_s"])
        rel = ""
        if e.get("rms_relative") is not None:
            rel = f" = {100 * e['rms_relative']:.2f} % / {100 * e['max_relative']:.2f} % of the swelling height"
        lines.append(f"  t = {e['time_s']:g} s ({where}): RMS {e['rms_m']:.4g} m, max {e['max_m']:.4g} m{rel}")
    if result["skipped_times_s"]:
        lines.append("  skipped (outside the run's output times): " + ", ".join(f"{t:g}" for t in result["skipped_times_s"]))
    o = result["overall"]
    lines.append(f"overall: RMS {o['rms_m']:.4g} m, max {o['max_m']:.4g} m")
    return "\n".join(lines)


