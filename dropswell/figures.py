"""Figures of a run (matplotlib, Agg backend, PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hierarchy.results import RunResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(result: RunResult, out_dir: Path) -> list[Path]:
    """timeseries.png (displacements and puddle volume, droplet arrivals
    marked) and profiles.png (top surface at the output times)."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    case = result.case
    written = []

    fig, (ax_u, ax_q) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, constrained_layout=True)
    t_min = np.asarray(result.times) / 60.0
    ax_u.plot(t_min, 1e3 * np.asarray(result.max_displacement), label="max axial displacement of the top")
    ax_u.plot(t_min, 1e3 * np.asarray(result.center_displacement), "--", label="axial displacement on the axis")
    ax_u.set_ylabel("displacement (mm)")
    ax_u.legend(loc="best", fontsize=8)
    puddle_label = "puddle volume" if case.train.contact == "puddle" else "dispensed - absorbed (unlimited reservoir)"
    ax_q.plot(t_min, 1e9 * np.asarray(result.puddle_volume), color="tab:blue", label=puddle_label)
    ax_q.plot(t_min, 1e9 * np.asarray(result.absorbed_volume), color="tab:green", label="absorbed volume")
    ax_q.set_ylabel("volume (uL)")
    ax_q.set_xlabel("time (min)")
    arrivals = [t / 60.0 for t in case.train.arrival_times if t <= result.times[-1]]
    for ax in (ax_u, ax_q):  # one collection per axis: many axvline calls are slow to draw
        ax.vlines(arrivals, 0, 1, transform=ax.get_xaxis_transform(), colors="0.8", lw=0.6, zorder=0,
                  label="droplet arrival" if ax is ax_q else None)
    ax_q.legend(loc="best", fontsize=8)
    fig.suptitle(f"{case.name}: {result.model}, contact = {case.train.contact}, regime: {result.temporal_regime}, "
                 f"shape: {result.shape}", fontsize=9)
    path = out_dir / "timeseries.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    if result.profiles:
        fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
        R, H = case.sample.radius, case.sample.thickness
        ax.plot([0, R * 1e3, R * 1e3], [H * 1e3, H * 1e3, 0], color="0.6", lw=1, ls=":", label="reference state")
        for time in sorted(result.profiles):
            r, z = result.profiles[time]
            ax.plot(np.asarray(r) * 1e3, np.asarray(z) * 1e3, label=f"t = {time / 60:.3g} min")
        ax.set_xlabel("r (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_title(f"{case.name}: top surface and side wall ({result.model})", fontsize=9)
        ax.legend(fontsize=8, loc="best")
        path = out_dir / "profiles.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
