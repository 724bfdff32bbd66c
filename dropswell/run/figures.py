"""Figures of a run as PNG files (``dropswell run``), built on :mod:`dropswell.plot`
with figures that need no pyplot backend (nothing global is changed)."""

from __future__ import annotations

from pathlib import Path

from hierarchy.results import RunResult

from .. import plot
from .safe_io import atomic_path


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` atomically (PNG unless the suffix says otherwise).

    A PNG is drawn once: ``Figure.savefig`` with a layout engine draws the
    figure twice (a pass without rendering that places the axes, then the
    rendering); this draws it once on an Agg canvas (a layout engine placing
    the axes in that pass) and writes the pixels the way ``savefig`` does
    (``matplotlib.image.imsave``): the same file, byte for byte (checked on the
    run figures with constrained layout, ~10% faster there; benchmarks/NOTES.md,
    "Start-up of one run").
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        if fmt == "png":
            _write_png(fig, tmp, dpi)
        else:
            fig.savefig(tmp, dpi=dpi, format=fmt)
    return path


def _write_png(fig, target: Path, dpi: float) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.image import imsave

    canvas, old_dpi = fig.canvas, fig.dpi
    try:
        fig.dpi = dpi
        agg = FigureCanvasAgg(fig)  # becomes fig.canvas until the original is put back below
        agg.draw()
        imsave(target, agg.buffer_rgba(), format="png", origin="upper", dpi=dpi)
    finally:
        fig.dpi = old_dpi
        fig.set_canvas(canvas)


def _margins(fig, left: float = 0.8, right: float = 0.15, bottom: float = 0.5, top: float = 0.3) -> None:
    """Fixed margins in inches (room for 6-character tick labels, the axis labels
    and a title) instead of a layout engine: constrained layout measures every
    text twice before the figure is drawn, which cost more than the drawing
    (benchmarks/NOTES.md, "Start-up of one run")."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height)


def plot_run(result: RunResult, out_dir: Path) -> list[Path]:
    """timeseries.png (displacements and puddle volume, droplet arrivals
    marked) and profiles.png (top surface at the output times)."""
    out_dir = Path(out_dir)
    case = result.case
    written = []

    fig = plot.new_figure(figsize=(7, 5.5), layout=None)
    _margins(fig, top=0.35)
    ax_u, ax_q = fig.subplots(2, 1, sharex=True, gridspec_kw={"hspace": 0.08})
    plot.displacement(result, ax=ax_u)
    ax_u.set_xlabel("")
    plot.volumes(result, ax=ax_q)
    fig.suptitle(f"{case.name}: {result.model}, contact = {case.train.contact}, regime: {result.temporal_regime}, "
                 f"shape: {result.shape}", fontsize=9)
    written.append(save_figure(fig, out_dir / "timeseries.png"))

    if result.profiles:
        fig = plot.new_figure(figsize=(7, 4), layout=None)
        _margins(fig, top=0.3)
        plot.profiles(result, ax=fig.add_subplot())
        written.append(save_figure(fig, out_dir / "profiles.png"))
    return written
