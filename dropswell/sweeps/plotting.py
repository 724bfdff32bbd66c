"""Uncertainty bands of a sweep over one axis (figures as PNG).

Part of :mod:`dropswell.sweeps` (see its docstring for the sweep file and the store)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError

from ..run.safe_io import atomic_path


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

    from ..plot import subplots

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
