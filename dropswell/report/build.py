"""``dropswell report``: reproduce the paper through the public machinery.

Every number and figure of the validation report is computed here from runs
(through :mod:`dropswell.sweeps`, so the runs are parallel, cached in
``DIR/points`` and resumable) and written as ``DIR/validation.md`` with its
figures in ``DIR/figures``. ``docs/validation.md`` is the output of the full
report (``dropswell report --out docs``).

Contents (issue 7): timescales and regimes of both experiments (level 0 and
simulated); seed-cylinder (case iii) and seed-disc (case v) profiles at the
paper's times with the band for ``D`` in [2.6e-9, 7.0e-9] m^2/s and the line
for each material's own D, and side views; cases ii–vi after 30 droplets (shapes and max
displacement against t*); the regime maps; each for the three material presets
(published, calibrated) and
both contact models; and the table of the paper's quantitative statements next
to the product's numbers.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hierarchy import crease
from hierarchy.case import read_case
from hierarchy.classify import classify
from hierarchy.equilibrium import equilibrium_swelling

from . import claims as report_claims
from ..plot import subplots
from .claims import CASES, PAPER_SHAPES
from .records import MATERIALS, Runs, is_ok, nominal_diffusivity, profile_near, series, summary_value

CONTACTS = ("continuous", "puddle")
# the band over D of the experiments' profiles (the ATR-FTIR interval); each material's own D is the line
BAND_DIFFUSIVITIES = (2.6e-9, 7.0e-9)


def _diffusivities(material: str, band: bool = False) -> list[str]:
    """``material.diffusivity`` values of a material's runs: its own D (and the band's ends)."""
    values = [BAND_DIFFUSIVITIES[0], nominal_diffusivity(material), BAND_DIFFUSIVITIES[1]] if band else [
        nominal_diffusivity(material)]
    return [f"{value!r} m^2/s" for value in values]
# the two experiments, each as the paper's FE model idealised it (seed-*: roller bottom, constant
# contact in the paper) and as it was done (phadnis-*: the film bonded to its glass slide, 0.9 mm,
# pulsed droplets); preset -> geometric case
EXPERIMENTS = {"seed-cylinder": "iii", "seed-disc": "v", "phadnis-cylinder": "iii", "phadnis-film": "v"}
EXPERIMENT_KIND = {"seed-cylinder": "the paper's FE model", "seed-disc": "the paper's FE model",
                   "phadnis-cylinder": "the experiment as done", "phadnis-film": "the experiment as done"}


FE_REPORT_RESOLUTION = 0.5
FE_QUICK_RESOLUTION = 0.35


@dataclass
class ReportOptions:
    quick: bool = False
    model: str = "fe"  # the model behind profiles and shapes (the reference level by default)
    resolution: float | None = None  # numerics.resolution of those runs (see effective_resolution)
    workers: int | None = None
    executor: str = "local"
    scheduler: str | None = None
    progress: bool | None = None
    regime_map: bool = True
    store: Path | None = None  # where the runs are kept (default DIR/report-runs); not part of the report
    reuse_only: bool = False  # render from the finished runs in the store, compute nothing (missing runs are listed)
    materials: tuple = tuple(MATERIALS)
    contacts: tuple = CONTACTS

    def effective_resolution(self) -> float | None:
        """``--resolution``, else quick: 0.35 (fe) / 0.5; full: 0.5 for fe, the model's default otherwise.
        The full FE report at resolution 1.0 would take hours on 2 cores; 0.5 keeps it within the
        hour, and the FE refinement study (docs/parts/fe.md) measured 0.5 -> 1.0 at <= 1.3% in max
        displacement and <= 0.3% in absorbed volume on the seed cases."""
        if self.resolution is not None:
            return self.resolution
        if self.quick:
            return FE_QUICK_RESOLUTION if self.model == "fe" else 0.5
        return FE_REPORT_RESOLUTION if self.model == "fe" else None

    def overrides(self) -> list[str]:
        resolution = self.effective_resolution()
        return [f"numerics.resolution={resolution}"] if resolution is not None else []


def _combos(options):
    return [(m, c) for m in options.materials for c in options.contacts]


def _sweeps(options: ReportOptions):
    """(label, sweep) for every run of the report."""
    from ..sweeps import make_sweep

    sweeps = []
    for material, contact in _combos(options):
        base_set = [f"material.preset={MATERIALS[material]}", f"train.contact={contact}", *options.overrides()]
        for experiment in EXPERIMENTS:
            sweeps.append(((experiment, material, contact), make_sweep(
                experiment, options.model, {"material.diffusivity": _diffusivities(material, band=True)}, base_set)))
        for case in CASES:
            sweeps.append(((case, material, contact), make_sweep(
                case, options.model, {"material.diffusivity": _diffusivities(material)}, base_set)))
    # simulated regimes of the experiments with the supply-limited puddle (level 1) and the
    # first droplet on a fresh sample
    for material in options.materials:
        for experiment in EXPERIMENTS:
            base_set = [f"material.preset={MATERIALS[material]}", "train.contact=puddle"]
            sweeps.append(((experiment, material, "puddle-fv1d"), make_sweep(
                experiment, "fv1d", {"material.diffusivity": _diffusivities(material)}, base_set)))
        first = [f"material.preset={MATERIALS[material]}", "train.contact=puddle", "train.count=1",
                 "run.duration=60 s", "run.output_times=[]", "numerics.resolution=4"]
        sweeps.append((("first-droplet", material, "puddle-fv1d"), make_sweep(
            "phadnis-film", "fv1d", {"material.diffusivity": _diffusivities(material)}, first)))
    return sweeps


def compute_runs(out_dir: Path, options: ReportOptions) -> tuple[Runs, dict]:
    from ..sweeps import Store, compute

    store = Store(out_dir)
    labelled = [(label, sweep, sweep.points()) for label, sweep in _sweeps(options)]
    # the heavy model first so no core idles at the end
    labelled.sort(key=lambda item: item[1].model == "fv1d")
    if options.reuse_only:
        counts = {"computed": 0}
    else:
        counts = compute([(sweep, points) for _, sweep, points in labelled], store, options.executor,
                         options.workers, options.scheduler, options.progress, desc="report runs")
    runs = Runs()
    for (base, material, contact), sweep, points in labelled:
        for point in points:
            record = store.load(point.key)
            runs.records[(base, material, contact, point.case.material.diffusivity)] = record
    return runs, counts


def _top_part(r, z):
    """The top surface: from the axis while r increases (the side wall follows)."""
    stop = len(r)
    for k in range(1, len(r)):
        if r[k] < r[k - 1] - 1e-15 or (z[k] < z[k - 1] and abs(r[k] - r[k - 1]) < 1e-12 * max(r[k], 1e-9)):
            stop = k
            break
    return r[:stop], z[:stop]


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------
def _combo_label(material, contact):
    return f"{material} material, {contact} contact"


def plot_experiment_profiles(runs: Runs, experiment: str, options: ReportOptions, path: Path) -> Path:
    """Paper Fig. 3b / 4b: top profiles at the output times, band over D, line at the material's own D."""
    case = read_case(experiment)
    times = case.run.output_times
    combos = _combos(options)
    # one scale for every panel (they are compared by eye), zoomed on the swollen top
    fig, axes = subplots(len(combos), len(times), figsize=(3.1 * len(times), 2.4 * len(combos)),
                         squeeze=False, constrained_layout=True, sharex=True, sharey=True)
    H, R = case.sample.thickness * 1e3, case.sample.radius * 1e3
    top, right = H, R
    for row, (material, contact) in enumerate(combos):
        for col, t in enumerate(times):
            ax = axes[row, col]
            ax.plot([0, R, R], [H, H, 0], color="0.7", lw=0.8, ls=":")
            curves = []
            for D in BAND_DIFFUSIVITIES:
                record = runs.get(experiment, material, contact, D)
                if is_ok(record):
                    _, r, z = profile_near(record, t)
                    curves.append((r * 1e3, z * 1e3))
                    ax.plot(r * 1e3, z * 1e3, color="c", lw=0.8)
                    top, right = max(top, float(z.max()) * 1e3), max(right, float(r.max()) * 1e3)
            if len(curves) == 2:
                (r1, z1), (r2, z2) = (_top_part(*curves[0]), _top_part(*curves[1]))
                grid = np.linspace(0, min(r1.max(), r2.max()), 200)
                ax.fill_between(grid, np.interp(grid, r1, z1), np.interp(grid, r2, z2), color="c", alpha=0.35,
                                lw=0, label="D = 2.6e-9 ... 7.0e-9 m²/s")
            record = runs.get(experiment, material, contact)
            if is_ok(record):
                t_found, r, z = profile_near(record, t)
                ax.plot(r * 1e3, z * 1e3, color="k", lw=1.2, label=f"D = {nominal_diffusivity(material):.3g} m²/s")
                top, right = max(top, float(z.max()) * 1e3), max(right, float(r.max()) * 1e3)
            if row == 0:
                ax.set_title(f"t = {t / 60:g} min", fontsize=9)
            if col == 0:
                ax.set_ylabel(f"z (mm)\n{material}, {contact}", fontsize=8)
            if row == len(combos) - 1:
                ax.set_xlabel("r (mm)", fontsize=8)
            ax.tick_params(labelsize=7)
    # the swollen top and the upper side wall: from a third of the largest rise below the as-made top
    rise = max(top - H, 1e-3 * H)
    axes[0, 0].set_ylim(max(0.0, H - rise / 3), top + 0.08 * rise)
    axes[0, 0].set_xlim(0, right * 1.03)
    axes[0, 0].legend(fontsize=6, loc="lower left")
    fig.suptitle(f"{experiment} (case {EXPERIMENTS[experiment]}, {EXPERIMENT_KIND[experiment]}): top surface and "
                 f"side wall, model {options.model}; dotted: reference state", fontsize=9)
    fig.savefig(path, dpi=100)
    return path


def _silhouette(ax, r, z, color="0.4"):
    r = np.asarray(r)
    z = np.asarray(z)
    polygon_r = np.concatenate([-r[::-1], r, [r[-1], -r[-1]]])
    polygon_z = np.concatenate([z[::-1], z, [0.0, 0.0]])
    ax.fill(polygon_r, polygon_z, color=color, alpha=0.8, lw=0)


def _shape_panel(ax, case, record, time_s, lw):
    """Mirrored silhouette of the run at ``time_s`` over the reference outline; z (m) or None."""
    if not is_ok(record):
        return None
    _, r, z = profile_near(record, time_s)
    _silhouette(ax, r * 1e3, z * 1e3)
    R, H = case.sample.radius * 1e3, case.sample.thickness * 1e3
    ax.plot([-R, -R, R, R], [0, H, H, 0], color="r", lw=lw, ls="--")
    return z


def _label_panel(ax, row, col, title, material, contact):
    """A side-view panel of a (material, contact) x (time or case) grid: column titles on top, row labels left."""
    ax.tick_params(labelsize=6)
    if row == 0:
        ax.set_title(title, fontsize=8)
    if col == 0:
        ax.set_ylabel(f"{material}\n{contact}\nz (mm)", fontsize=7)


def plot_side_views(runs: Runs, experiment: str, options: ReportOptions, path: Path) -> Path:
    """Paper Fig. 3a / 4a: side views (mirrored silhouettes) at the output times, the material's own D."""
    case = read_case(experiment)
    times = case.run.output_times
    combos = _combos(options)
    fig, axes = subplots(len(combos), len(times), figsize=(3.0 * len(times), 2.0 * len(combos)),
                             squeeze=False, constrained_layout=True)
    for row, (material, contact) in enumerate(combos):
        record = runs.get(experiment, material, contact)
        for col, t in enumerate(times):
            ax = axes[row, col]
            _shape_panel(ax, case, record, t, lw=0.6)
            ax.set_aspect("equal")
            _label_panel(ax, row, col, f"t = {t / 60:g} min", material, contact)
    fig.suptitle(f"{experiment}: side views (grey: swollen, red dashed: reference), model {options.model}, "
                 "each material's own D", fontsize=9)
    fig.savefig(path, dpi=100)
    return path


def plot_case_shapes(runs: Runs, options: ReportOptions, path: Path) -> Path:
    """Paper Fig. 5a: side views at the end of the train, cases ii-vi."""
    combos = _combos(options)
    fig, axes = subplots(len(combos), len(CASES), figsize=(2.7 * len(CASES), 2.1 * len(combos)),
                             squeeze=False, constrained_layout=True)
    for col, name in enumerate(CASES):
        case = read_case(name)
        for row, (material, contact) in enumerate(combos):
            ax = axes[row, col]
            record = runs.get(name, material, contact)
            z = _shape_panel(ax, case, record, case.train.end_time, lw=0.5)
            if z is not None:
                ax.set_ylim(0, max(z.max() * 1e3 * 1.15, case.sample.thickness * 1e3 * 1.3))
                shape = summary_value(record, "shape", "?")
                ax.text(0.02, 0.95, f"{shape}\nu_max at train end {summary_value(record, 'train_end_max_displacement_m') * 1e3:.2f} mm",
                        transform=ax.transAxes, va="top", fontsize=7)
            _label_panel(ax, row, col, f"{name} (paper: {PAPER_SHAPES[name]})", material, contact)
    fig.suptitle(f"Cases ii–vi at the end of the 30-droplet train (model {options.model}); "
                 "vertical axis stretched for the thin samples", fontsize=9)
    fig.savefig(path, dpi=100)
    return path


def plot_case_growth(runs: Runs, options: ReportOptions, path: Path) -> Path:
    """Paper Fig. 5b: max axial displacement against t* = t / (count * period)."""
    combos = _combos(options)
    fig, axes = subplots(1, len(combos), figsize=(3.6 * len(combos), 3.2), squeeze=False,
                             constrained_layout=True, sharey=True)
    for col, (material, contact) in enumerate(combos):
        ax = axes[0, col]
        for k, name in enumerate(CASES):
            record = runs.get(name, material, contact)
            if not is_ok(record):
                continue
            case = read_case(name)
            growth = series(record)
            ax.plot(growth["time_s"] / case.train.end_time, growth["max_displacement_m"] * 1e3, color=f"C{k}",
                    label=name)
        ax.axvline(1.0, color="0.6", lw=0.8, ls="--")
        ax.set_xlabel("t* = t / (count × period)")
        ax.set_title(_combo_label(material, contact), fontsize=8)
    axes[0, 0].set_ylabel("max axial displacement (mm)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Cases ii–vi: growth during the train (t* < 1) and post-train relaxation (model {options.model})",
                 fontsize=9)
    fig.savefig(path, dpi=100)
    return path


# ---------------------------------------------------------------------------
# the numbers
# ---------------------------------------------------------------------------
def level0_table(options: ReportOptions, runs: Runs) -> list[dict]:
    rows = []
    for material in options.materials:
        for experiment in EXPERIMENTS:
            case = read_case(experiment, [f"material.preset={MATERIALS[material]}"])
            level0 = classify(case)
            record = runs.get(experiment, material, "puddle-fv1d")
            rows.append({
                "experiment": experiment, "material": material,
                # the model forms in force (docs/theory.md): mobility law (beta) and surface permeance k_s
                "mobility": (f"exp({case.material.mobility_exponent:g} phi)" if case.material.mobility_exponent else "hong"),
                "k_s_m_per_s": f"{case.material.surface_permeance:g}",  # "inf": drained (a string: JSON-safe)
                "absorption_s": level0["timescales"]["absorption_s"],
                "absorption_scaling_s": level0["timescales"]["absorption_scaling_s"],
                "spreading_s": level0["timescales"]["spreading_s"],
                "period_s": case.train.period,
                "equilibration_s": level0["timescales"]["equilibration_s"],
                "regime_level0": level0["temporal_regime"],
                "regime_fv1d_puddle": summary_value(record, "temporal_regime", "failed"),
                "geometric_case": level0["geometric_case"],
            })
    return rows


def statements(runs: Runs, options: ReportOptions) -> list[dict]:
    """The paper's quantitative statements next to the product's numbers: the
    table of claims of :mod:`dropswell.report.claims`, for this report's
    materials and contact models."""
    return report_claims.statements(runs, options.materials, options.contacts)


def discussion(runs: Runs, options: ReportOptions) -> list[str]:
    """Section 7, every number computed."""
    from hierarchy.sorption import similarity_solution

    pub = read_case("seed-disc").material
    cal = read_case("seed-disc", ["material.preset=pdms33-hexane-calibrated"]).material
    lat = {name: equilibrium_swelling(m, "lateral") for name, m in (("published", pub), ("calibrated", cal))}
    free = {name: equilibrium_swelling(m, "free") for name, m in (("published", pub), ("calibrated", cal))}
    collapse = {name: m.lateral_effective_diffusivity(m.reference_swelling) / m.lateral_effective_diffusivity(lat[name])
                for name, m in (("published", pub), ("calibrated", cal))}
    S = {name: similarity_solution(m).sorptivity for name, m in (("published", pub), ("calibrated", cal))}
    margin = {name: crease.crease_margin(crease.constrained_layer_ratio(lat[name], m.reference_stretch))
              for name, m in (("published", pub), ("calibrated", cal))}
    lines = [
        "## 7. Discussion",
        "",
        f"**What the published parameters imply.** With G = {pub.shear_modulus / 1e3:g} kPa and chi = {pub.chi:g} the "
        f"theory's free-swelling equilibrium is J = {free['published']:.2f}, {free['published'] / 2.71:.1f} times the "
        "measured 2.71: the published set cannot reproduce the paper's own free-swelling test. A laterally "
        f"constrained surface layer swells to J = {lat['published']:.3f}: its crease ratio J/J0 is "
        f"{crease.CREASE_RATIO * (1 + margin['published']):.3f}, {margin['published']:+.1%} beyond the crease "
        f"criterion's {crease.CREASE_RATIO:g} (docs/theory.md, \"Crease onset\"), consistent with the crumpling the paper "
        f"saw in case v; the effective diffusivity falls {collapse['published']:.0f}-fold across the swelling range.",
        "",
        f"**What the calibrated set changes.** chi = {cal.chi:.4f} reproduces J_eq = 2.71; the constrained surface "
        f"then swells to J = {lat['calibrated']:.3f}, a crease ratio of "
        f"{crease.CREASE_RATIO * (1 + margin['calibrated']):.3f} ({margin['calibrated']:+.2%}: just below the "
        f"criterion), D_eff falls only {collapse['calibrated']:.0f}-fold, and the sorptivity drops from "
        f"{S['published']:.3f} to "
        f"{S['calibrated']:.3f}, so a droplet takes (S_pub/S_cal)^2 = {(S['published'] / S['calibrated']) ** 2:.2f} "
        "times longer to be absorbed and every displacement is smaller:",
        "",
    ]
    rows = []
    for name in (*EXPERIMENTS, *CASES):
        cells = [name]
        for material in options.materials:
            for contact in options.contacts:
                record = runs.get(name, material, contact)
                cells.append(f"{summary_value(record, 'max_displacement_m') * 1e3:.3f}")
        rows.append("| " + " | ".join(cells) + " |")
    header = "| case | " + " | ".join(f"{m}/{c}" for m in options.materials for c in options.contacts) + " |"
    lines += ["Max axial displacement at the end of each run (mm):", "", header,
              "|" + "---|" * (1 + len(options.materials) * len(options.contacts)), *rows, ""]
    ratios = []
    for name in (*EXPERIMENTS, *CASES):
        for material in options.materials:
            a = summary_value(runs.get(name, material, "puddle"), "absorbed_volume_m3")
            b = summary_value(runs.get(name, material, "continuous"), "absorbed_volume_m3")
            if b and b == b:
                ratios.append((name, material, a / b))
    if ratios:
        low = min(ratios, key=lambda item: item[2])
        high = max(ratios, key=lambda item: item[2])
        lines += [
            "**Supply-limited puddle against constant contact.** The paper's model kept the footprint wet for the whole "
            "train. With the puddle, the footprint dries whenever the dispensed solvent is used up, and it stays wet "
            "after the train while solvent is left. Absorbed volume at the end of the run, puddle over continuous: "
            f"from {low[2]:.3f} ({low[0]}, {low[1]}) to {high[2]:.3f} ({high[0]}, {high[1]}). Where the ratio is near 1 "
            "the puddle never emptied (the matched experiments flood after their first droplets, see section 1), so "
            "constant contact was a fair idealisation during the train; after the train the puddle keeps feeding the "
            "sample, which constant contact (dry after count x period) does not.",
            "",
        ]
    return lines + crease_lines(runs, options)


def crease_lines(runs: Runs, options: ReportOptions) -> list[str]:
    """Whether and when the first droplets crease each experiment's surface, per material
    and contact model, beside the paper's observation (every number from the runs)."""
    def seconds(value):
        return "-" if not value == value else f"{value:.3g}"

    rows = []
    tally = {material: {"runs": 0, "creased": 0, "onsets": [], "margins": []} for material in options.materials}
    for name in EXPERIMENTS:
        for material in options.materials:
            for contact in options.contacts:
                record = runs.get(name, material, contact)
                if not is_ok(record):
                    rows.append(f"| {name} | {material}/{contact} | no result | | | | |")
                    continue
                onset = summary_value(record, "crease_onset_s")
                count = tally[material]
                count["runs"] += 1
                count["margins"].append(summary_value(record, "crease_max_margin"))
                if onset == onset:
                    count["creased"] += 1
                    count["onsets"].append(onset)
                inner, outer = (summary_value(record, k) for k in ("crease_inner_radius_m", "crease_outer_radius_m"))
                region = "-" if not inner == inner else f"{inner * 1e3:.2g}-{outer * 1e3:.2g}"
                rows.append(f"| {name} | {material}/{contact} | {'yes' if onset == onset else 'no'} | {seconds(onset)} | "
                            f"{seconds(summary_value(record, 'crease_first_end_s'))} | {region} | "
                            f"{summary_value(record, 'crease_max_margin'):+.2%} |")
    model = f"{options.model} at {_resolution_text(options)}"
    return [
        "**Does the skin crease?** The paper: \"the absorption of initial few droplets leads to temporary mechanical "
        "instabilities of the surface and its crumpling. This, in turn, results in shedding of a few droplets\" "
        "(case v, the film). The crease criterion (docs/theory.md, \"Crease onset\": the ratio of the normal to the "
        f"most compressed in-plane stretch of the wetted top reaching {crease.CREASE_RATIO:g}) on every run of this "
        f"report ({model}); onset and the end of the first creased interval in s (- : never, or still creased at the "
        "end), the reference radii of the creased top in mm, the largest margin of the criterion over the run:",
        "",
        "| case | material/contact | creases | onset (s) | first crease ends (s) | creased radii (mm) | max margin |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        " ".join(_crease_verdict(material, count) for material, count in tally.items() if count["runs"])
        + " After the onset every output of a run is marked post-instability.",
        "",
    ]


def _crease_verdict(material: str, count: dict) -> str:
    """One sentence per material: how many of its runs crease, when, and how close the others come."""
    if count["creased"]:
        text = (f"{material}: the skin creases in {count['creased']} of {count['runs']} runs, at "
                f"{min(count['onsets']):.3g}-{max(count['onsets']):.3g} s (the first droplet's wetting).")
        if count["creased"] == count["runs"]:
            return text
        return text[:-1] + f"; the others come within {max(m for m in count['margins'] if m < 0):+.2%} of it."
    margins = [m for m in count["margins"] if m == m]
    closest = f" (closest: {max(margins):+.2%})" if margins else ""
    return (f"{material}: no run creases{closest}, so the crumpling the paper saw needs a surface swelling above this "
            "material's, a lower (drained) threshold or a defect-seeded crease (docs/theory.md).")


# ---------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------
def _markdown_table(rows: list[dict], columns: list[str], formats: dict | None = None) -> str:
    formats = formats or {}
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        cells = []
        for column in columns:
            value = row[column]
            cells.append(formats[column].format(value) if column in formats and isinstance(value, float) else str(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def build_report(out_dir: Path | str, options: ReportOptions = ReportOptions()) -> dict:
    from .. import __version__

    started = time.perf_counter()
    from ..run.safe_io import check_output_directory, write_text

    out_dir = check_output_directory(out_dir)
    figures_dir = check_output_directory(out_dir / "figures")
    store = Path(options.store) if options.store else out_dir / "report-runs"
    runs, counts = compute_runs(store / "points-store", options)
    figures = {}
    for experiment in EXPERIMENTS:
        figures[f"{experiment}_profiles"] = plot_experiment_profiles(runs, experiment, options,
                                                                     figures_dir / f"{experiment}_profiles.png")
        figures[f"{experiment}_side_views"] = plot_side_views(runs, experiment, options,
                                                              figures_dir / f"{experiment}_side_views.png")
    figures["cases_shapes"] = plot_case_shapes(runs, options, figures_dir / "cases_shapes.png")
    figures["cases_growth"] = plot_case_growth(runs, options, figures_dir / "cases_growth.png")
    regime_summary = None
    if options.regime_map:
        from ..maps.regime_map import RegimeMapOptions, regime_map

        map_options = RegimeMapOptions(executor=options.executor, workers=options.workers,
                                       scheduler=options.scheduler, progress=options.progress)
        if options.quick:
            map_options = RegimeMapOptions(periods=("0.3 s", "3000 s", 5), volumes=("1 uL", "100 uL", 3),
                                           thickness_ratios=(0.07, 11.0, 3), width_ratios=(3.0, 35.0, 2),
                                           refine_levels=1,
                                           executor=options.executor, workers=options.workers,
                                           scheduler=options.scheduler, progress=options.progress)
        regime_summary = regime_map(store / "regime-map", map_options)
        for path in regime_summary["figures"]:
            target = figures_dir / Path(path).name
            target.write_bytes(Path(path).read_bytes())
            figures[Path(path).stem] = target
    level0 = level0_table(options, runs)
    table = statements(runs, options)
    discussion_lines = discussion(runs, options)
    failed = sorted({f"{k[0]}/{k[1]}/{k[2]}/D={k[3]:.2g}: {r.get('error', 'missing') if r else 'missing'}"
                     for k, r in runs.records.items() if not is_ok(r)})
    result = {
        "software_version": __version__, "options": {k: str(v) for k, v in asdict(options).items()},
        "level0": level0, "statements": table, "discussion": discussion_lines, "figures": {k: str(v) for k, v in figures.items()},
        "failed_runs": failed, "computed_runs": counts["computed"], "regime_map": regime_summary,
        "wall_time_s": time.perf_counter() - started,
    }
    write_text(out_dir / "report.json", json.dumps(result, indent=2, default=str))
    write_text(out_dir / "validation.md", render_markdown(result, options, out_dir))
    return result


def _resolution_text(options: ReportOptions) -> str:
    resolution = options.effective_resolution()
    return "the model's default resolution" if resolution is None else f"resolution {resolution:g}"


def _cross_model_table(out_dir: Path) -> list[str]:
    """The generated level-2/level-3 table (benchmarks/cross_model.py), quoted as it is,
    when it sits next to the report: the hierarchy's validity statement."""
    # the table against level 3 at its default resolution (the reference); the resolution-0.5
    # table with both contacts (parts/cross-model-table.md) predates fe model 6
    path = Path(out_dir) / "parts" / "cross-model-table-fe-res1.md"
    if not path.exists():
        return []
    text = path.read_text().splitlines()
    generated = [line for line in text if line.startswith("Generated ")]
    rows = [line for line in text if line.startswith("|")]
    if not rows:
        return []
    return (["### Level 2 against level 3 (quoted from parts/cross-model-table-fe-res1.md)", ""] + generated
            + ["Absorbed volume and displacements: largest relative difference of fv2d from fe over the output "
               "times; targets: absorbed within 5%, max displacement within 15%, same shape.", ""] + rows + [""])


CREASE_CASES = ("seed-disc", "seed-cylinder", "phadnis-film", "phadnis-cylinder")
CREASE_MODELS = ("fv1d", "fv2d", "fe")


def crease_onset_table(records: list[dict]) -> list[str]:
    """The crease onset of every case, material, level and resolution (the records of
    ``benchmarks/crease_onset.py``), a Markdown table, then the level-3 refinement's changes."""
    def t(value, digits=4):
        return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}g}"

    def intervals(r):
        spans = [f"{t(a, 3)}-{t(b, 3) if b is not None else '...'}" for a, b in r.get("intervals_s", [])[:3]]
        more = r.get("intervals", 0) - len(spans)
        return ", ".join(spans) + (f" (+{more})" if more > 0 else "") if spans else "-"

    order = {name: k for k, name in enumerate(CREASE_CASES)}
    lines = ["| case | material | model | resolution | creases | onset (s) | after wetting / ramp | creased "
             "intervals (s) | creased radii (mm) | max margin | at (s) | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(records, key=lambda r: (order.get(r["case"], 9), r["material"], CREASE_MODELS.index(r["model"]),
                                            r.get("ramp", ""), r["resolution"], r.get("duration_s") or math.inf)):
        model = r["model"] + (" (fe's ramp)" if r.get("ramp") else "") + (
            f" (to {r['duration_s']:g} s)" if r.get("duration_s") else "")
        if "max_margin" not in r:
            lines.append(f"| {r['case']} | {r['material']} | {model} | {r['resolution']:g} | failed "
                         f"({r.get('error', '')[:60]}) | | | | | | | {t(r.get('wall_s'), 3)} |")
            continue
        radii = "-" if r["inner_radius_m"] is None else f"{r['inner_radius_m'] * 1e3:.3g}-{r['outer_radius_m'] * 1e3:.3g}"
        status = "" if r["status"] == "ok" else f" ({r['status']} at {t(r.get('time_reached_s'), 3)} s)"
        lines.append(
            f"| {r['case']} | {r['material']} | {model} | {r['resolution']:g} | "
            f"{'yes' if r['onset_s'] is not None else 'no'} | {t(r['onset_s'])} | "
            f"{t(r['onset_after_wetting_over_ramp'], 3)} | {intervals(r)} | {radii} | {t(r['max_margin'], 3)} | "
            f"{t(r['max_margin_at_s'], 3)} | {t(r['wall_s'], 3)}{status} |")
    return lines + [""] + crease_refinement(records)


def crease_refinement(records: list[dict]) -> list[str]:
    """Level 3's onset (or, without a crease, its largest margin) on each refinement of each
    case and material, and level 2 against level 3's finest."""
    lines = []
    fe = {}
    for r in records:
        if r["model"] == "fe" and "max_margin" in r:
            fe.setdefault((r["case"], r["material"]), []).append(r)
    level2 = {(r["case"], r["material"]): r for r in records if r["model"] == "fv2d" and "max_margin" in r
              and not r.get("ramp")}
    level2_ramp = {(r["case"], r["material"]): r for r in records if r["model"] == "fv2d" and "max_margin" in r
                   and r.get("ramp") == "fe"}
    for (case, material), runs in sorted(fe.items()):
        runs.sort(key=lambda r: (r["resolution"], -r["end_time_s"]))
        if all(r["onset_s"] is not None for r in runs):
            values = ", ".join(f"{r['onset_s'] - r['first_wetting_s']:.4g} s at {r['resolution']:g}"
                               + (f" (to {r['duration_s']:g} s)" if r.get("duration_s") else "") for r in runs)
            text = f"onset after the first wetting {values}"
            if len(runs) > 1:
                change = [abs(b["onset_s"] - a["onset_s"]) / max(a["onset_s"] - a["first_wetting_s"], 1e-300)
                          for a, b in zip(runs, runs[1:])]
                text += " (changes " + ", ".join(f"{c:.2%}" for c in change) + ")"
            closes = [r["intervals_s"][0][1] for r in runs if r.get("intervals_s")]
            if len(closes) == len(runs) and None not in closes:
                text += "; the first crease closes at " + ", ".join(f"{c:.4g} s" for c in closes)
                if len(closes) > 1:
                    text += " (changes " + ", ".join(f"{abs(b / a - 1):.2%}" for a, b in zip(closes, closes[1:])) + ")"
        elif all(r["onset_s"] is None for r in runs):
            text = "no crease at " + ", ".join(f"{r['resolution']:g}" for r in runs) + "; largest margin " + ", ".join(
                f"{r['max_margin']:+.4f}" for r in runs)
        else:
            text = "creases at some resolutions only: " + ", ".join(
                f"{r['resolution']:g}: {'onset ' + format(r['onset_s'], '.4g') + ' s' if r['onset_s'] is not None else 'none'}"
                f" (margin {r['max_margin']:+.4f})" for r in runs)
        finest = runs[-1]
        for label, two in (("level 2", level2.get((case, material))),
                           ("level 2 with fe's ramp", level2_ramp.get((case, material)))):
            if two is None:
                continue
            if two["onset_s"] is not None and finest["onset_s"] is not None:
                text += f"; {label}: onset {two['onset_s']:.4g} s"
                if finest["onset_s"] > finest["first_wetting_s"] and two["onset_s"] > two["first_wetting_s"]:
                    text += (f" ({(two['onset_s'] - two['first_wetting_s']) / (finest['onset_s'] - finest['first_wetting_s']) - 1:+.2%}"
                             " of level 3's after the wetting)")
                ends = [r["intervals_s"][0][1] for r in (two, finest) if r.get("intervals_s")]
                if len(ends) == 2 and None not in ends:
                    text += f", first crease closes {ends[0]:.4g} s against {ends[1]:.4g} s ({ends[0] / ends[1] - 1:+.1%})"
            else:
                onset = "onset " + format(two["onset_s"], ".4g") + " s" if two["onset_s"] is not None else "no crease"
                text += f"; {label}: {onset}, largest margin {two['max_margin']:+.4f}"
        lines.append(f"* {case}, {material}: {text}.")
    return lines


def crease_mesh_table(records: list[dict]) -> list[str]:
    """Mesh independence of the crease onset: level 3's onset after the first wetting and the first
    crease's closing on each refinement of each case and material that creases (a run to a shorter
    duration, ``duration_s``, gives the same two instants: they are causal), the change from the next
    coarser mesh, and level 2 with level 3's wetting ramp against level 3's finest mesh."""
    def close(r):
        return r["intervals_s"][0][1] if r.get("intervals_s") else None

    def change(value, ref):
        return "-" if value is None or ref is None or ref <= 0 else f"{value / ref - 1:+.2%}"

    fe, two = {}, {}
    for r in records:
        if "max_margin" not in r or r["onset_s"] is None:
            continue
        if r["model"] == "fe":
            fe.setdefault((r["case"], r["material"]), []).append(r)
        elif r["model"] == "fv2d" and r.get("ramp") == "fe":
            two[(r["case"], r["material"])] = r
    order = {name: k for k, name in enumerate(CREASE_CASES)}
    lines = ["| case | material | level (resolution) | run to (s) | onset after wetting (s) | change | "
             "first crease closes (s) | change |", "|---|---|---|---|---|---|---|---|"]
    for (case, material), runs in sorted(fe.items(), key=lambda item: (order.get(item[0][0], 9), item[0][1])):
        runs.sort(key=lambda r: (r["resolution"], -(r.get("duration_s") or r["end_time_s"])))
        previous = None
        for r in runs:
            onset = r["onset_s"] - r["first_wetting_s"]
            same = previous is not None and previous["resolution"] == r["resolution"]
            label = "same mesh, shorter run" if same else "from the coarser mesh"
            lines.append(
                f"| {case} | {material} | 3 ({r['resolution']:g}) | {r['end_time_s']:g} | {onset:.5g} | "
                + ("-" if previous is None else f"{change(onset, previous['onset_s'] - previous['first_wetting_s'])} "
                   f"({label})")
                + f" | {'-' if close(r) is None else format(close(r), '.5g')} | "
                + ("-" if previous is None else change(close(r), close(previous))) + " |")
            previous = r
        finest = max(runs, key=lambda r: r["resolution"])
        closing = max((r for r in runs if close(r) is not None), key=lambda r: r["resolution"], default=None)
        level2 = two.get((case, material))
        if level2 is not None:
            onset = level2["onset_s"] - level2["first_wetting_s"]
            lines.append(
                f"| {case} | {material} | 2 (fe's ramp) | {level2['end_time_s']:g} | {onset:.5g} | "
                f"{change(onset, finest['onset_s'] - finest['first_wetting_s'])} (from level 3 at "
                f"{finest['resolution']:g}) | {'-' if close(level2) is None else format(close(level2), '.5g')} | "
                + ("-" if closing is None else f"{change(close(level2), close(closing))} (from level 3 at "
                   f"{closing['resolution']:g})") + " |")
    return lines


def crease_answers(records: list[dict]) -> list[str]:
    """One line per case and material: does the skin crease, when, where, at which levels (level 3 on its
    finest mesh), against the paper's observation of the film."""
    by = {}
    for r in records:
        if "max_margin" in r and not r.get("ramp"):
            by.setdefault((r["case"], r["material"]), {}).setdefault(r["model"], []).append(r)
    lines = []
    order = {name: k for k, name in enumerate(CREASE_CASES)}
    for (case, material), models in sorted(by.items(), key=lambda item: (order.get(item[0][0], 9), item[0][1])):
        # the longest run (the whole case, or the runs to 20 s of the finest meshes), on its finest mesh
        best = {model: max(runs, key=lambda r: (r["end_time_s"], r["resolution"])) for model, runs in models.items()}
        creased = [m for m in CREASE_MODELS if m in best and best[m]["onset_s"] is not None]
        levels = ", ".join(m for m in CREASE_MODELS if m in best)
        if not creased:
            margins = ", ".join(f"{m} {best[m]['max_margin']:+.2%}" for m in CREASE_MODELS if m in best)
            lines.append(f"* **{case}, {material}**: does not crease ({levels}); the closest the top comes to the "
                         f"threshold: {margins}.")
            continue
        parts = []
        for m in creased:
            r = best[m]
            first = r["intervals_s"][0] if r.get("intervals_s") else [r["onset_s"], None]
            after = ("" if r.get("onset_after_wetting_over_ramp") is None else
                     f" ({r['onset_after_wetting_over_ramp']:.2f} of the {r['ramp_s'] * 1e3:.0f} ms wetting ramp)")
            span = (f"still creased at the end ({r['end_time_s']:g} s)" if first[1] is None
                    else f"the first crease closes at {first[1]:.3g} s")
            later = r.get("intervals", 1) - 1
            run_to = "" if not r.get("duration_s") else f" (run to {r['duration_s']:g} s)"
            parts.append(f"{m}{'' if m != 'fe' else ' at resolution ' + format(r['resolution'], 'g')}{run_to}: onset "
                         f"{r['onset_s']:.3g} s{after}, {span}"
                         f"{'' if later <= 0 else f', {later} more creased interval' + ('s' if later > 1 else '')}, "
                         f"radii {r['inner_radius_m'] * 1e3:.2g}-{r['outer_radius_m'] * 1e3:.2g} mm")
        missing = [m for m in CREASE_MODELS if m in best and m not in creased]
        at_wetting = all(best[m]["onset_s"] - best[m]["first_wetting_s"] <= 2.0 * best[m]["ramp_s"] for m in creased)
        lines.append(f"* **{case}, {material}**: creases "
                     + ("at the first droplet's wetting; " if at_wetting else "; ") + "; ".join(parts)
                     + ("" if not missing else f"; not at {', '.join(missing)}") + ".")
    return lines


def _crease_onset_section(out_dir: Path) -> list[str]:
    """The crease onset table (benchmarks/crease_onset.py into data/crease_onset.json), quoted when it sits
    next to the report."""
    path = Path(out_dir) / "data" / "crease_onset.json"
    if not path.exists():
        return []
    stored = json.loads(path.read_text())
    return (["### Crease onset of the seed and experiment cases at every level (quoted from data/crease_onset.json)",
             "", f"Criterion: {stored.get('criterion', '')}; `python benchmarks/crease_onset.py` computes the records "
             "(fe at several resolutions: the refinement study below), `--table` prints this table. \"after wetting / "
             "ramp\": the onset after the first wetting in units of the wetting ramp (fe's 0.029 s; levels 1 and 2 "
             "wet by a step). Derivation and check of the criterion: [theory.md](theory.md), "
             "[parts/crease.md](parts/crease.md).", "",
             "The paper (case v, the film): \"the absorption of initial few droplets leads to temporary mechanical "
             "instabilities of the surface and its crumpling\". Each case and material, level 3's longest run on "
             "its finest mesh:", ""]
            + crease_answers(stored["records"])
            + ["", "Mesh independence at level 3: the onset after the first wetting and the first crease's closing on "
               "each refinement, and level 2 (wet with level 3's ramp) against level 3's finest mesh. The records "
               "come from `python benchmarks/crease_onset.py --models fe --cases seed-disc --resolutions 0.5,1,2`, "
               "`python benchmarks/crease_onset.py --models fe --materials published --resolutions 1,2 --duration 20` "
               "(runs to 20 s: the onset and the first crease's closing are causal, so a shorter run gives those of "
               "the whole run) and `python benchmarks/crease_onset.py --models fv1d,fv2d --fe-ramp`. Every onset "
               "falls inside level 3's wetting ramp, where the surface value crosses the threshold: the onset is "
               "set by the ramp and the local closed form, the closing by the transport under the skin.", ""]
            + crease_mesh_table(stored["records"]) + ["", "Every record (\"max margin\" of a run that creased includes "
                                                   "the states after its onset, which are no prediction):", ""]
            + crease_onset_table(stored["records"]) + [""])


def render_markdown(result: dict, options: ReportOptions, out_dir: Path) -> str:
    def figure(key, caption):
        return f"![{caption}](figures/{Path(result['figures'][key]).name})\n\n*{caption}*\n"

    lines = _opening_lines(result, options, out_dir) + _experiment_lines(figure, options)
    if result.get("regime_map"):
        lines += ["## 5. Regime maps", "", figure("temporal_map", "Temporal regime map (paper Fig. 1a)"),
                  figure("geometric_map", "Geometric regime map (paper Fig. 1b)")]
    lines += [
        "## 6. The paper's statements and the product's numbers",
        "",
        "Each row for the material presets (" + ", ".join(options.materials) + ") and contact models ("
        + ", ".join(options.contacts) + ") of this run; continuous is the paper's model, puddle the supply-limited one.",
        "",
        _markdown_table(result["statements"], ["statement", "paper", "agreement", "product", "verdict", "reason"]),
        "",
    ]
    lines += result["discussion"]
    lines += VERIFICATION_LINES
    lines += _cross_model_table(out_dir)
    lines += _crease_onset_section(out_dir)
    from ..calibration.explain import report_section  # "What explains the measurements" (docs/parts/what-explains.md)

    lines += report_section()
    if result["failed_runs"]:
        lines += ["## Runs that failed", ""] + [f"* {line}" for line in result["failed_runs"]] + [""]
    return "\n".join(lines) + "\n"


def _opening_lines(result: dict, options: ReportOptions, out_dir: Path) -> list[str]:
    """The command that made the page, and section 1 (level 0's timescales and regimes of the experiments)."""
    return [
        "# Validation report",
        "",
        f"Generated by `dropswell report{' --quick' if options.quick else ''} --model {options.model}"
        f"{'' if options.resolution is None else f' --resolution {options.resolution:g}'} --out {out_dir}` "
        f"(dropswell {result['software_version']}, model `{options.model}` for profiles and shapes, "
        f"{'coarse settings, ' if options.quick else ''}{_resolution_text(options)}; "
        f"{result['wall_time_s'] / 60:.1f} min{', from finished runs' if options.reuse_only else ''}). "
        "Every number below is computed by that command from runs; nothing is typed.",
        "",
        "## 1. Timescales and regimes of the two experiments",
        "",
        _markdown_table(result["level0"], ["experiment", "material", "mobility", "k_s_m_per_s", "absorption_s",
                                           "absorption_scaling_s",
                                           "spreading_s", "period_s", "regime_level0", "regime_fv1d_puddle",
                                           "geometric_case"],
                        {"absorption_s": "{:.1f}", "absorption_scaling_s": "{:.0f}", "spreading_s": "{:.3f}",
                         "period_s": "{:.1f}"}),
        "",
        "`absorption_s`: first droplet on a fresh sample from the sorptivity (level 0); `absorption_scaling_s`: "
        "`R_d^2/D`; `regime_fv1d_puddle`: the regime the level-1 simulation shows with the supply-limited puddle.",
        "",
    ]


def _experiment_lines(figure, options: ReportOptions) -> list[str]:
    """Sections 2-4: the cylinder (case iii), the film (case v), cases ii-vi after 30 droplets."""
    return [
        "## 2. Case iii: the cylinder",
        "",
        "`seed-cylinder` is the paper's FE model of the experiment (roller bottom); `phadnis-cylinder` the "
        "experiment as the paper's methods describe it (docs/interface.md, \"Presets\"). The contact model of "
        "each row is the row's label (continuous: the paper's model; puddle: the pulsed droplets as dispensed).",
        "",
        figure("seed-cylinder_profiles", "The paper's model: top surface and side wall at 2, 5, 7, 10 min; band: D from "
               f"{BAND_DIFFUSIVITIES[0]:.2g} to {BAND_DIFFUSIVITIES[1]:.2g} m²/s, line: the material's own D ("
               + ", ".join(f"{m} {nominal_diffusivity(m):.3g}" for m in options.materials) + ") (paper Fig. 3b)"),
        figure("seed-cylinder_side_views", "The paper's model: side views at the same times (paper Fig. 3a)"),
        figure("phadnis-cylinder_profiles", "The experiment as done (bonded support): top surface and side wall"),
        figure("phadnis-cylinder_side_views", "The experiment as done: side views"),
        "## 3. Case v: the film",
        "",
        "`seed-disc` is the paper's FE model (a 1 mm disc on a roller); `phadnis-film` the film as made, 0.9 mm "
        "coated on a glass slide (bonded).",
        "",
        figure("seed-disc_profiles", "The paper's model: top surface at 1, 3, 5, 7 min; band over D (paper Fig. 4b)"),
        figure("seed-disc_side_views", "The paper's model: side views (paper Fig. 4a)"),
        figure("phadnis-film_profiles", "The film as done (bonded, 0.9 mm): top surface at 1, 3, 5, 7 min; band over D"),
        figure("phadnis-film_side_views", "The film as done: side views"),
        "## 4. Cases ii–vi after 30 droplets",
        "",
        figure("cases_shapes", "Shapes at the end of the train (paper Fig. 5a)"),
        figure("cases_growth", "Max axial displacement against t* including the post-train relaxation (paper Fig. 5b)"),
    ]


VERIFICATION_LINES = (  # section 8: where each level's checks are
    "## 8. Verification of each level and the hierarchy's validity",
    "",
    "The closed-form, conservation, convergence, invariance and cross-level checks of each model are "
    "listed with their measured numbers in the level documents: "
    "[level 0](theory.md#level-0-timescales-and-classification-hierarchysorptionpy-hierarchyclassifypy), "
    "[level 1 (fv1d, FiPy twin)](parts/fv1d.md#validation-measured-on-the-machine-below-test-names-in-brackets), "
    "[level 2 (fv2d)](parts/fv2d.md), [level 3 (fe)](parts/fe.md#verification-commands-and-measured-numbers), "
    "[bath uptake and calibration](parts/calibration.md). The level-2 against level-3 table is generated by "
    "`python benchmarks/cross_model.py` into [parts/cross-model-table-fe-res1.md](parts/cross-model-table-fe-res1.md) "
    "(fe at its default resolution, constant contact; both contacts against fe at resolution 0.5, an older "
    "table with its own generation date: [parts/cross-model-table.md](parts/cross-model-table.md)).",
    "",
)
