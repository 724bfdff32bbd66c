"""Figures of ``dropswell calibrate``: observations against the fit, and the
profile-likelihood curves (PNG, written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..run.safe_io import atomic_path


def plot(result: dict, out_dir: Path | str) -> list[Path]:
    from ..plot import subplots

    out_dir = Path(out_dir)
    written = []
    rows = result["observations"] + [dict(r, fitted=r["predicted"], residual=r["normalised_error"], held=True)
                                     for r in result.get("hold_out", [])]
    fig, ax = subplots(figsize=(7, 0.45 * len(rows) + 1.6), constrained_layout=True)
    for k, row in enumerate(rows):
        held = row.get("held", False)
        if isinstance(row["value"], list):  # a curve: its RMS residual
            ax.plot([row["residual"]], [k], "s", color="tab:purple")
            continue
        ax.errorbar([0.0], [k], xerr=[[1.0]], fmt="o", color="black", capsize=3)
        ax.plot([row["residual"]], [k], "D" if held else "x", color="tab:red" if held else "tab:blue", ms=8)
    ax.axvspan(-2, 2, color="0.92", zorder=0)
    ax.set_yticks(range(len(rows)), [("held out: " if r.get("held") else "") + r["name"] for r in rows], fontsize=8)
    ax.set_xlabel("(model - measured) / sigma  (bar: +-1 sigma, grey: +-2 sigma)")
    ax.set_title(f"status {result['status']}, chi-square {result['chi_square']:.3g} ({result['dof']} dof)", fontsize=9)
    path = out_dir / "calibrate_fit.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    written.append(path)
    profiles = result.get("profiles") or {}
    if profiles:
        fig, axes = subplots(1, len(profiles), figsize=(3.6 * len(profiles), 3.2), constrained_layout=True,
                                 squeeze=False)
        for ax, (name, curve) in zip(axes[0], profiles.items()):
            entry = result["parameters"][name]
            ax.plot(curve["values"], curve["delta_chi_square"], "o-")
            ax.axhline(3.84, color="tab:red", lw=0.8, label="3.84 (95 %)")
            ax.axvline(entry["value"], color="0.5", lw=0.8)
            for end in entry["ci95"]:
                ax.axvline(end, color="tab:green", lw=0.8, ls="--")
            values = np.asarray(curve["values"], float)
            if entry["scale"] == "log" and values.min() > 0 and values.max() / values.min() > 10:
                ax.set_xscale("log")  # only a wide (e.g. undetermined) profile needs decades
            else:
                from matplotlib.ticker import MaxNLocator

                ax.xaxis.set_major_locator(MaxNLocator(4))
                ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
            ax.set_ylim(0, max(6.0, min(20.0, np.nanmax(curve["delta_chi_square"]) * 1.05)))
            ax.set_xlabel(name)
            ax.set_ylabel("chi-square - minimum")
        axes[0][0].legend(fontsize=7)
        path = out_dir / "calibrate_profiles.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        written.append(path)
    return written
