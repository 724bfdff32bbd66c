"""The two figures of ``dropswell regime-map`` (drawn from the map's Dataset only)."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np

from ..plot import new_figure

REGIME_COLOURS = {"flooding": "#4477aa", "matched": "#ee9944", "quantized": "#44aa66"}
FAILED_COLOUR = "#bbbbbb"
SHAPE_COLOURS = {"uniform": "#d9d9d9", "mushroom": "#c2a5cf", "mesa": "#fdb863", "cap": "#7fcdbb",
                 "failed": "#ff4444", "": "#ffffff"}
CASE_WORDS = {
    "i": "R_d >> δ, R_d ~ L", "ii": "R_d ~ δ, R_d ~ L", "iii": "R_d << δ, R_d ~ L",
    "iv": "R_d >> δ, R_d << L", "v": "R_d ~ δ, R_d << L", "vi": "R_d << δ, R_d << L",
}
CASE_COLOURS = {"i": "#f2e6ff", "ii": "#e6f0ff", "iii": "#e6fff0", "iv": "#fff5e6", "v": "#ffe6e6", "vi": "#f5f5dc"}
CREASE_HATCH = "xx"  # where the train creases the skin (hierarchy.crease)


def _crease_patch(dataset, level: str):
    """The legend entry of the crease hatching, naming the criterion (dataset attribute ``crease_ratio``)."""
    from matplotlib.patches import Patch

    ratio = dataset.attrs.get("crease_ratio", float("nan"))
    return Patch(facecolor="white", edgecolor="black", hatch=CREASE_HATCH,
                 label=_wrap(f"cross-hatched: the skin creases ({level}: λ_n / min(λ_r, λ_θ) ≥ {ratio:g}, "
                             "Hong, Zhao & Suo 2009)"))


# legend text per line: a label of one of two columns, and the title across both (7.5 pt on an 8.6 in figure)
LEGEND_LABEL_CHARS = 62
LEGEND_TITLE_CHARS = 130


def _wrap(text: str, width: int = LEGEND_LABEL_CHARS) -> str:
    return "\n".join(textwrap.wrap(text, width))


def _outline():
    from matplotlib import patheffects

    return patheffects.withStroke(linewidth=3.6, foreground="#333333")


def cell_edges(values: np.ndarray) -> np.ndarray:
    """Cell edges of a log-spaced grid (geometric midpoints)."""
    logv = np.log(np.asarray(values, float))
    if logv.size == 1:
        return np.exp(np.array([logv[0] - 0.5, logv[0] + 0.5]))
    mid = 0.5 * (logv[1:] + logv[:-1])
    return np.exp(np.concatenate([[2 * logv[0] - mid[0]], mid, [2 * logv[-1] - mid[-1]]]))


def _plain_log_ticks(ax) -> None:
    """Log axes labelled 0.1, 1, 10 (not 10^-1) with 2 and 5 in between when a decade is wide."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis in (ax.xaxis, ax.yaxis):
        lo, hi = axis.get_view_interval()
        decades = math.log10(hi / lo)
        axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0) if decades < 3 else (1.0,)))
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(NullFormatter())


def _class_edges(classes: np.ndarray, x_edges: np.ndarray, y_edges: np.ndarray) -> list:
    """Segments between neighbouring raster cells (``classes[i, j]`` at x cell i, y cell j) of different class."""
    segments = []
    nx, ny = classes.shape
    for i in range(nx - 1):
        for j in range(ny):
            if classes[i, j] != classes[i + 1, j]:
                segments.append([(x_edges[i + 1], y_edges[j]), (x_edges[i + 1], y_edges[j + 1])])
    for i in range(nx):
        for j in range(ny - 1):
            if classes[i, j] != classes[i, j + 1]:
                segments.append([(x_edges[i], y_edges[j + 1]), (x_edges[i + 1], y_edges[j + 1])])
    return segments


def plot_temporal(dataset, path: Path, thresholds, marks) -> Path:
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    periods = dataset["period_s"].values
    ta_row = dataset["absorption_s"].values[0]  # t_a depends on V_d only
    regime = dataset["temporal_regime"].values  # (period, volume)
    order = ["flooding", "matched", "quantized"]
    codes = np.full(regime.shape, 3.0)
    for k, name in enumerate(order):
        codes[regime == name] = k
    cmap = ListedColormap([REGIME_COLOURS[n] for n in order] + [FAILED_COLOUR])

    fig = new_figure(figsize=(8.6, 7.8), layout="constrained")
    ax = fig.subplots()
    x_edges, y_edges = cell_edges(periods), cell_edges(ta_row)
    ax.pcolormesh(x_edges, y_edges, codes.T, cmap=cmap, vmin=-0.5, vmax=3.5, shading="flat", rasterized=True)
    # the boundaries between regimes along the cells' own edges: a contour through the cell centres
    # cuts across cells of one regime on a coarse grid
    ax.add_collection(LineCollection(_class_edges(codes, x_edges, y_edges), colors="white", linewidths=2.2,
                                     path_effects=[_outline()], zorder=3))
    over = dataset["capacity_fraction"].values > 1.0
    if np.any(over):  # hatched cell by cell, for the same reason
        ax.pcolor(x_edges, y_edges, np.ma.masked_where(~over.T, over.T.astype(float)), facecolor="none",
                  edgecolor="black", linewidth=0.0, hatch="///", zorder=2)
    x_line = np.geomspace(x_edges[0], x_edges[-1], 50)
    ax.plot(x_line, thresholds.flooding_ratio * x_line, color="black", lw=1.6)
    ax.plot(x_line, thresholds.quantized_ratio * x_line, color="black", lw=1.6, ls="--")
    handles = [Patch(color=REGIME_COLOURS[n], label=f"simulated: {n}") for n in order]
    handles.append(Line2D([], [], color="white", lw=2.2, path_effects=[_outline()],
                          label="boundary of the simulated regimes"))
    handles.append(Line2D([], [], color="black", lw=1.6,
                          label=f"level 0: t_a = {thresholds.flooding_ratio:g} t_dt (flooding above)"))
    handles.append(Line2D([], [], color="black", lw=1.6, ls="--",
                          label=f"level 0: t_a = {thresholds.quantized_ratio:g} t_dt (quantized below)"))
    for mark, style in zip(marks, ("*", "P")):
        simulated = dataset.attrs.get(f"experiment_{mark['name']}_temporal_regime", "")
        face = REGIME_COLOURS.get(simulated, "white")
        note = f": simulated {simulated} (its own train, puddle)" if simulated in REGIME_COLOURS else ""
        ax.plot(mark["period_s"], mark["absorption_s"], marker=style, ms=16, color=face, mec="black", mew=1.5,
                ls="none", zorder=5)
        handles.append(Line2D([], [], marker=style, ms=12, color=face, mec="black", mew=1.3, ls="none",
                              label=_wrap(f"paper: {mark['label']}, t_dt = {mark['period_s']:.3g} s, "
                                          f"t_a = {mark['absorption_s']:.3g} s{note}")))
    if np.any(codes == 3):
        handles.append(Patch(color=FAILED_COLOUR, label="run failed (see regime_map.csv)"))
    if np.any(over):
        handles.append(Patch(facecolor="white", edgecolor="black", hatch="///",
                             label="hatched: the train exceeds the layer's equilibrium capacity"))
    creased = dataset["temporal_crease_max_margin"].values >= 0.0 if "temporal_crease_max_margin" in dataset else None
    if creased is not None and np.any(creased):
        _hatch(ax, x_edges, y_edges, creased)
        handles.append(_crease_patch(dataset, "level 1's top face"))
    _temporal_axes(ax, dataset, x_edges, y_edges)
    # every label within half the figure's width (two columns): a wider legend was clipped at both edges
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=7.5, title_fontsize=7.5,
               title=_wrap("flooding = the puddle never empties during the train; quantized = every droplet absorbed "
                           "and the layer uniform (to 0.1 of one droplet's J quantum) before the next lands; matched "
                           "= otherwise. Lines: level 0's estimate from t_a / t_dt", LEGEND_TITLE_CHARS))
    fig.savefig(path, dpi=130)
    return path


def _temporal_axes(ax, dataset, x_edges: np.ndarray, y_edges: np.ndarray) -> None:
    """Map (a)'s log axes, t_a on the left and the droplet volume it stands for on the right, and the title."""
    from matplotlib.ticker import FuncFormatter

    periods = dataset["period_s"].values
    volumes = dataset["droplet_volume_m3"].values
    ta_row = dataset["absorption_s"].values[0]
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
    secondary.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    base = json.loads(dataset.attrs["temporal_base_case_json"])
    ax.set_title(
        f"(a) Temporal regimes simulated by level 1 (fv1d, puddle contact), {periods.size} x {volumes.size} points\n"
        f"{base['train']['count']} droplets on a laterally constrained {base['sample']['thickness'] * 1e3:g} mm layer, "
        f"footprint {base['train']['footprint_radius'] * 1e3:g} mm, material {base['material']['name']}",
        fontsize=10)
    _plain_log_ticks(ax)


def _hatch(ax, x_edges: np.ndarray, y_edges: np.ndarray, mask: np.ndarray) -> None:
    """Cross-hatch the raster cells where ``mask[i, j]`` (x cell i, y cell j), cell by cell like the
    capacity hatching: a contour through the cells' centres cuts across cells on a coarse grid."""
    if not np.any(mask):
        return
    ax.pcolor(x_edges, y_edges, np.ma.masked_where(~mask.T, mask.T.astype(float)), facecolor="none",
              edgecolor="black", linewidth=0.0, hatch=CREASE_HATCH, zorder=2.5)


def _cap_note(base: dict) -> str:
    """Where caps form (hierarchy.shape.cap_region, from the level-3 gallery): in case vi when the
    footprint is below ~1.7 sqrt(D t) at the end of the train, with this map's numbers (for the
    legend: a box in case vi hid its runs)."""
    from hierarchy.shape import CAP_FOOTPRINT_RATIO, cap_footprint_limit

    train, material = base["train"], base["material"]
    t_train = float(train["count"]) * float(train["period"])
    limit = float(cap_footprint_limit(float(material["diffusivity"]), t_train))
    footprint = min(5e-3, float(base["sample"]["radius"]))
    verdict = "caps expected" if footprint < limit else "no caps on this map"
    return (f"Case (vi) caps need footprint < {CAP_FOOTPRINT_RATIO:.2g} sqrt(D t_train) = {limit * 1e3:.2g} mm; "
            f"here {footprint * 1e3:.2g} mm: {verdict} (level-3 gallery: docs/parts/shapes.md).")


def _case_bands(ax, thresholds, limits, level2: bool) -> None:
    """Level 0's six geometric cases: filled (when no level-2 shapes are drawn over them), named, bounded."""
    from hierarchy.classify import SHAPES

    x_lo, x_hi, y_lo, y_hi = limits
    names = ("i", "ii", "iii", "iv", "v", "vi")
    x_bands = [(x_lo, thresholds.wide_ratio, 0), (thresholds.wide_ratio, x_hi, 3)]
    y_bands = [(y_lo, thresholds.thin_ratio, 0), (thresholds.thin_ratio, thresholds.thick_ratio, 1),
               (thresholds.thick_ratio, y_hi, 2)]
    for x0, x1, offset in x_bands:
        for y0, y1, k in y_bands:
            name = names[k + offset]
            if not level2:
                ax.fill_between([x0, x1], y0, y1, color=CASE_COLOURS[name], lw=0, zorder=0)
            ax.text(math.sqrt(x0 * x1), y1 / 1.1, f"({name}) {CASE_WORDS[name]}\nlevel 0 expects: {SHAPES[name]}",
                    ha="center", va="top", fontsize=7.5, color="#222222", zorder=6,
                    bbox={"facecolor": "white", "alpha": 0.6, "edgecolor": "none", "pad": 1})
    ax.axvline(thresholds.wide_ratio, color="black", lw=1.0, ls=":", zorder=4)
    for level in (thresholds.thin_ratio, thresholds.thick_ratio):
        ax.axhline(level, color="black", lw=1.0, ls=":", zorder=4)


def _level2_layers(ax, dataset, x_edges: np.ndarray, y_edges: np.ndarray, limits, handles: list) -> tuple[str, str]:
    """Map (b)'s simulated layers: the shape raster and its boundaries, crease hatching, the runs, the
    runs whose shape is not level 0's, the max displacement at the coarse nodes; their legend entries
    go to ``handles``. Returns the subtitle and the legend's note."""
    from matplotlib import patheffects
    from matplotlib.collections import LineCollection
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    x_lo, x_hi, y_lo, y_hi = limits
    shapes = dataset["raster_shape"].values  # (width node, thickness node)
    order = [s for s in SHAPE_COLOURS if np.any(shapes == s)]
    codes = np.vectorize(order.index)(shapes).astype(float)
    cmap = ListedColormap([SHAPE_COLOURS[s] for s in order])
    ax.pcolormesh(x_edges, y_edges, codes.T, cmap=cmap, vmin=-0.5, vmax=len(order) - 0.5, shading="flat",
                  zorder=1, rasterized=True)
    ax.add_collection(LineCollection(_class_edges(shapes, x_edges, y_edges), colors="black", linewidths=1.4,
                                     zorder=3))
    handles += [Patch(color=SHAPE_COLOURS[s], label=f"level 2 shape: {s}" if s != "failed" else "run failed")
                for s in order if s]
    if "raster_crease" in dataset and np.any(dataset["raster_crease"].values == "creased"):
        _hatch(ax, x_edges, y_edges, dataset["raster_crease"].values == "creased")
        handles.append(_crease_patch(dataset, "level 2's top"))
    handles.append(Line2D([], [], color="black", lw=1.4, label="boundary of the simulated shapes"))
    rx = dataset["run_width_over_droplet_radius"].values
    ry = dataset["run_thickness_over_droplet_radius"].values
    ax.plot(rx, ry, ls="none", marker=".", ms=2.5, color="#333333", zorder=7)  # above every label
    handles.append(Line2D([], [], ls="none", marker=".", ms=5, color="#333333",
                          label=f"level-2 run ({dataset.sizes['run']} runs)"))
    wrong = (dataset["run_shape"].values != dataset["run_expected_shape"].values) & (
        dataset["run_status"].values == "ok")
    if np.any(wrong):
        ax.plot(rx[wrong], ry[wrong], ls="none", marker="x", ms=4.5, mew=1.0, color="#b2182b", zorder=7)
        handles.append(Line2D([], [], ls="none", marker="x", ms=6, mew=1.2, color="#b2182b",
                              label="level 2's shape differs from level 0's expected class"))
    coarse = dataset["run_coarse"].values.astype(bool) & (dataset["run_status"].values == "ok")
    u_max = dataset["run_train_end_max_displacement_m"].values
    # outlined text, no box: the markers (drawn above) stay visible; inward at the right and top edges
    halo = [patheffects.withStroke(linewidth=2.4, foreground="white")]
    for k in np.nonzero(coarse)[0]:
        right, top = rx[k] > math.sqrt(x_lo * x_hi), ry[k] > math.sqrt(y_lo * y_hi)
        ax.annotate(f"{u_max[k] * 1e3:.2g} mm", (rx[k], ry[k]), xytext=(-3 if right else 3, -3 if top else 3),
                    textcoords="offset points", ha="right" if right else "left", va="top" if top else "bottom",
                    fontsize=7, zorder=6, color="#000000", path_effects=halo)
    base = json.loads(dataset.attrs["geometric_base_case_json"])
    subtitle = (f"level 2 ({dataset.attrs['geometric_model']}, resolution {dataset.attrs['geometric_resolution']:g}):"
                f" shape at the end of the train, max displacement at the coarse nodes (labels)\n"
                f"{base['train']['count']} droplets of {base['train']['droplet_volume'] * 1e9:.3g} uL every "
                f"{base['train']['period']:g} s, {base['train']['contact']} contact, footprint min(5 mm, R_s), "
                f"material {base['material']['name']}; {dataset.attrs['geometric_runs']} runs, effective "
                f"{dataset.attrs['geometric_effective_resolution']} cells per axis")
    note = dataset.attrs.get("level2_validity", "") + " " + _cap_note(base)
    return subtitle, note


def plot_geometric(dataset, path: Path, thresholds, marks) -> Path:
    from matplotlib.lines import Line2D

    x = dataset["width_over_droplet_radius"].values
    y = dataset["thickness_over_droplet_radius"].values
    x_edges, y_edges = cell_edges(x), cell_edges(y)
    x_lo = min(x_edges[0], *(m["width_ratio"] / 1.3 for m in marks))
    x_hi = max(x_edges[-1], *(m["width_ratio"] * 1.3 for m in marks))
    y_lo, y_hi = min(y_edges[0], thresholds.thin_ratio / 2), max(y_edges[-1], thresholds.thick_ratio * 2)
    fig = new_figure(figsize=(8.8, 8.2), layout="constrained")
    ax = fig.subplots()
    level2 = bool(dataset.attrs.get("level2_available", 0)) and "raster_shape" in dataset
    handles = []
    _case_bands(ax, thresholds, (x_lo, x_hi, y_lo, y_hi), level2)
    handles.append(Line2D([], [], color="black", lw=1.0, ls=":", label="level 0's case boundaries"))
    if level2:
        subtitle, note = _level2_layers(ax, dataset, x_edges, y_edges, (x_lo, x_hi, y_lo, y_hi), handles)
    else:
        subtitle = "LEVEL 2 NOT AVAILABLE: level-0 case regions only, no simulated shapes"
        note = dataset.attrs.get("level2_note", "")
        ax.text(math.sqrt(x_lo * x_hi), math.sqrt(y_lo * y_hi), "level-2 model not available:\nno simulated shapes",
                ha="center", va="center", fontsize=14, color="#aa0000", alpha=0.8, zorder=5,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "#aa0000"})
    for mark, style in zip(marks, ("*", "P")):
        handles.append(Line2D([], [], marker=style, color="white", mec="black", mew=1.3, ms=12, ls="none",
                              label=f"paper: {mark['label']}"))
        ax.plot(mark["width_ratio"], mark["thickness_ratio"], marker=style, ms=14, color="white", mec="black",
                mew=1.3, zorder=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    ax.set_xlabel("sample width over droplet radius  L / R_d  (L = 2 R_s)")
    ax.set_ylabel("sample thickness over droplet radius  δ / R_d")
    r_d = dataset.attrs["droplet_radius_m"]
    ax.set_title(f"(b) Geometric cases (level 0, R_d = {r_d * 1e3:.3g} mm) and shapes (level 2, adaptive)\n{subtitle}",
                 fontsize=8.5)
    _plain_log_ticks(ax)
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=7.5, title_fontsize=7,
               title="\n".join(textwrap.wrap(note, 140)) if note else None)
    fig.savefig(path, dpi=130)
    return path
