"""Labelled gallery of level-3 (fe) top-surface profiles for the shape rule.

Runs the full FE model on the paper's case presets, a fully wetted thin film
(case i) and small-footprint thick samples, and stores every output profile
(top surface axis to edge, side wall top to bottom, current coordinates) as a
small CSV under ``tests/data/shapes/`` with a generated ``manifest.json``
(geometry, time, train end and descriptive numbers of each profile). The
labels and their justification are written by hand, after looking at the
profiles, in ``tests/data/shapes/labels.toml``: the label of a profile must
not come from the rule it tests. ``tests/test_shape_gallery.py`` checks that
``hierarchy.shape.classify_shape`` gives every labelled profile its label.

Usage (one FE run at a time, each 30-200 s on a loaded 2-core machine)::

    nice -n 10 python benchmarks/shape_gallery.py            # every run not yet stored
    nice -n 10 python benchmarks/shape_gallery.py case-vi-a2  # one run (recomputed)
    python benchmarks/shape_gallery.py --model fv2d          # level-2 twins -> out/shape_gallery_fv2d/
    python benchmarks/shape_gallery.py --compare             # level 2 against the level-3 labels
    python benchmarks/shape_gallery.py --figure docs/figures/shape_gallery.png

Resolution: the FE default (``numerics.resolution = 1``) except case iv
(0.5, see ``RUNS``); the refinement
study of docs/parts/fe.md moves the max / axis displacement by < 0.01% at
the default, far below the shape thresholds (5% and more, see
hierarchy/shape.py), so a finer mesh cannot change a class.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dropswell.run.safe_io import write_json, write_text  # noqa: E402 (after the path set-up)
from hierarchy.case import read_case  # noqa: E402

DATA = ROOT / "tests" / "data" / "shapes"

# name -> (preset, overrides, output times added to the preset's)
RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    "seed-cylinder": ("seed-cylinder", ()),
    "seed-disc": ("seed-disc", ()),
    "case-ii": ("case-ii", ()),
    "case-iii": ("case-iii", ()),
    # the 0.1 mm film is the slowest FE run (230 s unloaded at the default mesh): half
    # resolution: the cross-model tables at 0.5 and 1 (docs/parts/cross-model-table*.md) give
    # the same class (mesa) and level 2's max-displacement difference 3.6% vs 3.4%
    "case-iv": ("case-iv", ("numerics.resolution=0.5",)),
    "case-v": ("case-v", ()),
    "case-vi": ("case-vi", ()),
    # case i: R_d >> delta, R_d ~ L: a 0.09 mm film, the footprint wets the whole top
    "case-i-film": ("case-ii", ("sample.thickness=0.09 mm", "train.footprint_radius=5 mm")),
    # small-footprint thick samples (case vi geometry, footprint a = 1, 2, 3 mm)
    "case-vi-a1": ("case-vi", ("train.footprint_radius=1 mm",)),
    "case-vi-a2": ("case-vi", ("train.footprint_radius=2 mm",)),
    "case-vi-a3": ("case-vi", ("train.footprint_radius=3 mm",)),
}


def _parts_fe(case):
    """Run the FE and return {time: (top_r, top_z, side_r, side_z)} incl. the train end."""
    from fullfe.problem import FEProblem
    from fullfe.solver import Integrator
    from hierarchy.equilibrium import equilibrium_swelling
    from hierarchy.results import RunOptions
    from hierarchy.sorption import check_positive_diffusivity

    m = case.material
    check_positive_diffusivity(m, m.reference_swelling, equilibrium_swelling(m, "lateral"))
    problem = FEProblem(case)
    integrator = Integrator(problem, RunOptions())
    integrator.fresh_state()
    integrator.run()
    record = integrator.state.record
    n_top = problem.surface.top[0].shape[1]
    out = {}
    for t, (r, z) in record.profiles.items():
        out[float(t)] = (r[:n_top], z[:n_top], r[n_top:], z[n_top:])
    if record.shape_profile is not None:
        (tr, tz), (sr, sz) = record.shape_profile
        out.setdefault(float(min(case.train.end_time, case.run.duration)), (tr, tz, sr, sz))
    return out


def _parts_fv2d(case):
    """Level-2 profiles at the output times and the train end, split as fv2d classifies them."""
    from hierarchy.results import RunOptions
    from reduced import fv2d

    problem = fv2d.problem_from_case(case)
    fv2d.compile_kernels()
    solution = fv2d.run_problem(problem, RunOptions(), None)
    out = {}
    for t, J in solution.snapshots.items():
        kin = fv2d.kinematics(solution.problem, solution.grid, J)
        out[float(t)] = fv2d.surface_profile(solution.problem, solution.grid, kin)
    return out


def describe(top_r, top_z, side_r, side_z, radius, thickness):
    """Descriptive numbers written next to each profile (not the rule)."""
    u = np.asarray(top_z) - thickness
    side_u = np.asarray(side_r) - radius
    return {
        "u_axis_mm": float(u[0] * 1e3),
        "u_max_mm": float(u.max() * 1e3),
        "r_of_u_max_mm": float(top_r[int(np.argmax(u))] * 1e3),
        "u_edge_mm": float(u[-1] * 1e3),
        "u_min_mm": float(u.min() * 1e3),
        "side_top_out_mm": float(side_u[0] * 1e3) if side_u.size else 0.0,
        "side_bottom_out_mm": float(side_u[-1] * 1e3) if side_u.size else 0.0,
        "side_max_out_mm": float(side_u.max() * 1e3) if side_u.size else 0.0,
    }


def write_profile(path: Path, parts) -> None:
    top_r, top_z, side_r, side_z = (np.asarray(p, dtype=float) for p in parts)
    lines = ["part,r_m,z_m"]
    lines += [f"top,{r:.7e},{z:.7e}" for r, z in zip(top_r, top_z)]
    lines += [f"side,{r:.7e},{z:.7e}" for r, z in zip(side_r, side_z)]
    write_text(path, "\n".join(lines) + "\n")


def read_profile(path: Path):
    """(top_r, top_z, side_r, side_z) from a gallery CSV."""
    rows = [line.split(",") for line in Path(path).read_text().splitlines()[1:] if line]
    top = np.array([[float(r), float(z)] for p, r, z in rows if p == "top"]).reshape(-1, 2)
    side = np.array([[float(r), float(z)] for p, r, z in rows if p == "side"]).reshape(-1, 2)
    return top[:, 0], top[:, 1], side[:, 0], side[:, 1]


def run_one(name: str, model: str, out_dir: Path) -> list[dict]:
    preset, overrides = RUNS[name]
    case = read_case(preset, overrides)
    start = time.perf_counter()
    parts = _parts_fe(case) if model == "fe" else _parts_fv2d(case)
    wall = time.perf_counter() - start
    entries = []
    R, H = case.sample.radius, case.sample.thickness
    for t in sorted(parts):
        pid = f"{name}-t{t:g}s"
        write_profile(out_dir / f"{pid}.csv", parts[t])
        entries.append({
            "id": pid, "run": name, "preset": preset, "overrides": list(overrides), "model": model,
            "time_s": t, "train_end_s": float(case.train.end_time),
            "sample_radius_m": R, "thickness_m": H, "footprint_radius_m": float(case.train.footprint_radius),
            "diffusivity_m2_s": float(case.material.diffusivity),
            "file": f"{pid}.csv", "wall_s": round(wall, 1), **describe(*parts[t], R, H),
        })
    return entries


def load_gallery(directory: Path = DATA):
    """[(manifest entry, label table or None, (top_r, top_z, side_r, side_z))] in manifest order."""
    import tomllib

    manifest = json.loads((directory / "manifest.json").read_text())["profiles"]
    labels_path = directory / "labels.toml"
    labels = tomllib.loads(labels_path.read_text())["profile"] if labels_path.exists() else {}
    return [(e, labels.get(e["id"]), read_profile(directory / e["file"])) for e in manifest]


def figure(path: Path, directory: Path = DATA) -> Path:
    """Every gallery profile (top displacement against radius, one panel per run,
    labelled by hand and by the rule) and the cap criterion's scan."""
    import matplotlib

    matplotlib.use("Agg")  # a script, not library code
    import matplotlib.pyplot as plt

    from hierarchy.shape import (
        CAP_FOOTPRINT_RATIO,
        MESA_PLATEAU,
        classify_shape,
        shape_measures,
    )

    gallery = load_gallery(directory)
    runs = list(dict.fromkeys(e["run"] for e, _, _ in gallery))
    ncol = 4
    nrow = -(-(len(runs) + 1) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 2.9 * nrow), squeeze=False)
    colours = {"uniform": "tab:green", "mushroom": "tab:purple", "mesa": "tab:blue", "cap": "tab:red"}
    styles = ["-", "--", "-.", ":", (0, (1, 1))]
    scan = []
    for ax, run in zip(axes.flat, runs):
        entries = [g for g in gallery if g[0]["run"] == run]
        for k, (e, label, parts) in enumerate(entries):
            top_r, top_z = parts[0], parts[1]
            H, R = e["thickness_m"], e["sample_radius_m"]
            rule = classify_shape(*parts, R, H)
            hand = label["label"] if label else "?"
            text = f"{e['time_s']:g} s: {hand}" + ("" if rule == hand else f" (rule: {rule})")
            ax.plot(top_r * 1e3, (top_z - H) * 1e3, color=colours.get(hand, "k"), ls=styles[k % len(styles)],
                    lw=1.2, label=text)
            if e["preset"] == "case-vi":
                m = shape_measures(*parts, R, H)
                scan.append((e["footprint_radius_m"] / np.sqrt(e["diffusivity_m2_s"] * e["time_s"]),
                             m.flatness, hand, e["time_s"] <= e["train_end_s"] * (1 + 1e-9)))
        e0 = entries[0][0]
        ax.set_title(f"{run}: R_s {e0['sample_radius_m'] * 1e3:g}, delta {e0['thickness_m'] * 1e3:g}, "
                     f"a {e0['footprint_radius_m'] * 1e3:g} mm (train end {e0['train_end_s']:g} s)", fontsize=7)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.set_xlabel("r (mm, current)", fontsize=7)
        ax.set_ylabel("u_z of the top (mm)", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=6, loc="best")
    ax = axes.flat[len(runs)]
    for x, flat, hand, during in scan:
        ax.scatter(x, flat, color=colours.get(hand, "k"), marker="o" if during else "s", s=22)
    ax.axhline(MESA_PLATEAU, color="k", lw=0.7, ls="--")
    ax.axvline(CAP_FOOTPRINT_RATIO, color="tab:red", lw=0.7, ls=":")
    ax.set_xscale("log")
    ax.set_xticks([0.5, 1, 2, 5])
    ax.set_xticklabels(["0.5", "1", "2", "5"])
    ax.minorticks_off()
    ax.set_xlabel("footprint / diffusion length  a / sqrt(D t)", fontsize=7)
    ax.set_ylabel("flatness r_plateau / r_half", fontsize=7)
    ax.set_title("case vi, a = 1-5 mm: red cap, blue mesa; circles: wet, squares: after\n"
                 "the train; dashed MESA_PLATEAU, dotted CAP_FOOTPRINT_RATIO", fontsize=7)
    ax.tick_params(labelsize=6)
    for extra in list(axes.flat)[len(runs) + 1:]:
        extra.axis("off")
    fig.suptitle("Level-3 (fe) shape gallery: colour = hand label (green uniform, purple mushroom, "
                 "blue mesa, red cap); '(rule: x)' where hierarchy.shape disagrees", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def compare_levels(fv2d_dir: Path, directory: Path = DATA) -> str:
    """Markdown table: level-2 class of every gallery run/time against the level-3 label."""
    from hierarchy.shape import classify_shape, shape_measures

    fe = {e["id"]: (e, label) for e, label, _ in load_gallery(directory)}
    rows = ["| profile | fe label | fv2d class | agree | fv2d flatness / fe | fv2d bulge/u_max / fe |",
            "|---|---|---|---|---|---|"]
    for e, _, parts in load_gallery(fv2d_dir):
        if e["id"] not in fe:
            continue
        e3, label = fe[e["id"]]
        R, H = e["sample_radius_m"], e["thickness_m"]
        m2 = shape_measures(*parts, R, H)
        m3 = shape_measures(*read_profile(directory / e3["file"]), R, H)
        c2, c3 = classify_shape(*parts, R, H), label["label"] if label else "?"
        rows.append(f"| {e['id']} | {c3} | {c2} | {'yes' if c2 == c3 else '**no**'} | "
                    f"{m2.flatness:.2f} / {m3.flatness:.2f} | {m2.bulge / m2.u_max:.2f} / {m3.bulge / m3.u_max:.2f} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help=f"runs to (re)compute, default all missing: {', '.join(RUNS)}")
    ap.add_argument("--model", choices=("fe", "fv2d"), default="fe")
    ap.add_argument("--figure", type=Path, help="only draw the gallery figure (e.g. docs/figures/shape_gallery.png)")
    ap.add_argument("--compare", action="store_true", help="print level 2 against the level-3 labels")
    args = ap.parse_args(argv)
    if args.compare:
        print(compare_levels(ROOT / "out" / "shape_gallery_fv2d"))
        return 0
    if args.figure:
        print(figure(args.figure))
        return 0
    out_dir = DATA if args.model == "fe" else ROOT / "out" / "shape_gallery_fv2d"
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest_path = out_dir / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {"profiles": []}
    done = {e["run"] for e in manifest["profiles"]}
    todo = args.runs or [n for n in RUNS if n not in done]
    for name in todo:
        print(f"{name}: running {args.model} ...", flush=True)
        entries = run_one(name, args.model, out_dir)
        manifest["profiles"] = [e for e in manifest["profiles"] if e["run"] != name] + entries
        manifest["profiles"].sort(key=lambda e: (list(RUNS).index(e["run"]), e["time_s"]))
        manifest["note"] = ("generated by benchmarks/shape_gallery.py; labels in labels.toml "
                            "(by hand, from the profiles)")
        write_json(manifest_path, manifest)
        print(f"{name}: {len(entries)} profiles, {entries[0]['wall_s']} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
