"""Coverage of `dropswell calibrate`'s 95 % intervals on synthetic observations.

The observations are made by an independent, converged solver (level 1 at 4x the mesh and a
time tolerance of 1e-6), the forward model is level 1 at its default resolution, and each
draw adds Gaussian noise of the stated sigmas. For each setup and draw the fit's Jacobian and
profile intervals are checked against the truth.

    python benchmarks/calibrate_coverage.py [--draws 30] [--model-error] [--json OUT.json]
                                            [--doc docs/parts/calibrate.md] [SETUP ...]
                                            (setups: two three beta surface)

Prints, per setup, the coverage rate of each parameter's intervals and their mean and median
widths; ``--doc`` writes the table between the coverage markers of docs/parts/calibrate.md (the
numbers there come from this script), ``--json`` every draw.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import time
from pathlib import Path

import numpy as np

PUDDLE = ["train.contact=puddle", "train.count=1", "run.duration=40 s", 'run.output_times=["40 s"]']
PUDDLE_60 = ["train.contact=puddle", "train.count=1", "run.duration=60 s", 'run.output_times=["60 s"]']
FINE = ["numerics.resolution=4", "numerics.time_tolerance=1e-6"]
TRUTH = {"material.diffusivity": 3.0e-9, "material.chi": 0.62, "material.shear_modulus": 1.2e5,
         "material.mobility_exponent": 2.0, "material.surface_permeance": 3.0e-5}


def _stretch(minutes):
    return [f"run.duration={minutes} min", f'run.output_times=["{minutes} min"]']


# name -> (varied parameters with bounds, observations: (name, set, model, quantity, time, sigma))
SETUPS = {
    "two": ("material.diffusivity=1e-10:1e-7,material.chi=0:1.2", [
        ("J_eq", [], "level0", "J_eq_free", None, 0.05),
        ("absorption", PUDDLE, "fv1d", "first_absorption_time", None, 0.5),
        ("stretch 3 min", _stretch(3), "fv1d", "max_stretch", "3 min", 0.01),
    ]),
    # G moves the laterally constrained swelling at a fixed J_eq only weakly (13x in G: 2 % in
    # the 40-min stretch), so this setup needs tight stretches to determine it
    "three": ("material.diffusivity=1e-10:1e-7,material.chi=0:1.2,material.shear_modulus=1e4:1e6", [
        ("J_eq", [], "level0", "J_eq_free", None, 0.01),
        ("absorption", PUDDLE, "fv1d", "first_absorption_time", None, 0.5),
        ("stretch 3 min", _stretch(3), "fv1d", "max_stretch", "3 min", 0.005),
        ("stretch 40 min", _stretch(40) + ["train.count=200"], "fv1d", "max_stretch", "40 min", 0.002),
    ]),
    # the model forms: D with beta, D with k_s (chi as in the case)
    "beta": ("material.diffusivity=1e-10:1e-7,material.mobility_exponent=0:8", [
        ("absorption", PUDDLE_60, "fv1d", "first_absorption_time", None, 0.5),
        ("stretch 1 min", _stretch(1), "fv1d", "max_stretch", "1 min", 0.01),
        ("stretch 3 min", _stretch(3), "fv1d", "max_stretch", "3 min", 0.01),
    ]),
    "surface": ("material.diffusivity=1e-10:1e-7,material.surface_permeance=1e-6:1e-3", [
        ("absorption", PUDDLE_60, "fv1d", "first_absorption_time", None, 0.5),
        ("stretch 1 min", _stretch(1), "fv1d", "max_stretch", "1 min", 0.01),
        ("stretch 3 min", _stretch(3), "fv1d", "max_stretch", "3 min", 0.01),
    ]),
}


def observations(setup: str):
    """The setup's observations with their noise-free values from the fine solver."""
    from dropswell.calibration.forward import evaluate, parse_vary
    from dropswell.calibration.observations import parse_observations, predict
    from hierarchy.case import read_case

    vary, spec = SETUPS[setup]
    names = [p.name for p in parse_vary(vary)]
    truth = [f"{n}={TRUTH[n]!r}" for n in names]
    if "material.mobility_exponent" in names:
        truth.append('material.mobility_law="exponential"')
    raw = {"observation": [
        {"name": n, "case": "seed-disc", "set": s, "model": m, "quantity": q, "value": 1.0, "sigma": sig}
        | ({"time": t} if t else {}) | ({"unit": "s"} if q == "first_absorption_time" else {})
        for n, s, m, q, t, sig in spec]}
    obs = parse_observations(raw)
    for o in obs:
        case = read_case("seed-disc", list(o.overrides) + FINE + truth)
        o.value = predict(o, case, None if o.model == "level0" else evaluate(case, o.model))
    return vary, obs


def one_draw(args):
    setup, seed, model_error = args
    import copy

    from dropswell.calibration import engine as calibrate
    from dropswell.calibration.forward import Forward, parse_vary

    vary, clean = observations(setup)
    rng = np.random.default_rng(seed)
    obs = copy.deepcopy(clean)
    for o in obs:
        o.value = o.value + o.sigma * rng.standard_normal(o.size)
    params = parse_vary(vary)
    result = calibrate.fit(Forward(obs, params), model_error=model_error)
    out = {"seed": seed, "status": result["status"], "chi_square": result["chi_square"],
           "model_error": {row["name"]: row.get("model_error", 0.0) for row in result["observations"]}}
    for p in params:
        entry = result["parameters"][p.name]
        truth = TRUTH[p.name]
        out[p.name] = {
            "value": entry["value"], "ci95": entry["ci95"], "ci95_profile": entry["ci95_profile"],
            "ci95_profile_open": entry["ci95_profile_open"],
            "covered": entry["ci95"][0] <= truth <= entry["ci95"][1],
            "covered_profile": entry["ci95_profile"][0] <= truth <= entry["ci95_profile"][1],
        }
    return out


def coverage(setup: str, draws: int = 30, workers: int = 2, model_error: bool = False) -> dict:
    tasks = [(setup, 1000 + k, model_error) for k in range(draws)]
    started = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(one_draw, tasks))
    vary = SETUPS[setup][0]
    summary = {"setup": setup, "draws": draws, "model_error": model_error, "truth": {}, "statuses": {},
               "wall_time_s": time.perf_counter() - started, "draw_results": results}
    for r in results:
        summary["statuses"][r["status"]] = summary["statuses"].get(r["status"], 0) + 1
    summary["mean_model_error_in_sigmas"] = {
        name: float(np.mean([r["model_error"][name] for r in results])) / sigma
        for name, _, _, _, _, sigma in SETUPS[setup][1]}
    for name in [item.split("=")[0] for item in vary.split(",")]:
        rows = [r[name] for r in results]
        log = name not in ("material.chi", "material.mobility_exponent")

        def width(ci, log=log):
            return math.log(ci[1] / ci[0]) if log else ci[1] - ci[0]

        summary["truth"][name] = {
            "truth": TRUTH[name],
            "covered_jacobian": int(sum(r["covered"] for r in rows)),
            "covered_profile": int(sum(r["covered_profile"] for r in rows)),
            "coverage_jacobian": float(np.mean([r["covered"] for r in rows])),
            "coverage_profile": float(np.mean([r["covered_profile"] for r in rows])),
            "mean_width_jacobian": float(np.mean([width(r["ci95"]) for r in rows])),
            "mean_width_profile": float(np.mean([width(r["ci95_profile"]) for r in rows])),
            "median_width_jacobian": float(np.median([width(r["ci95"]) for r in rows])),
            "median_width_profile": float(np.median([width(r["ci95_profile"]) for r in rows])),
            "width_unit": "ln (ratio hi/lo)" if log else "absolute",
        }
    return summary


START, END = "<!-- coverage-table:start (benchmarks/calibrate_coverage.py --doc) -->", "<!-- coverage-table:end -->"


def table(summaries: list[dict]) -> str:
    """The markdown table of docs/parts/calibrate.md."""
    lines = ["| setup | model error | parameter | covered, Jacobian | covered, profile | mean 95 % width "
             "(Jacobian / profile) | model error / sigma (mean) | fits ok |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in summaries:
        first = True
        for name, row in s["truth"].items():
            n = s["draws"]
            unit = " in ln" if row["width_unit"].startswith("ln") else ""
            errors = ", ".join(f"{k} {v:.2f}" for k, v in s["mean_model_error_in_sigmas"].items() if v > 0) or "-"
            lines.append(
                f"| {s['setup'] if first else ''} | {('added' if s['model_error'] else 'none') if first else ''} | "
                f"{name} | {row['covered_jacobian']}/{n} = {100 * row['coverage_jacobian']:.1f} % | "
                f"{row['covered_profile']}/{n} = {100 * row['coverage_profile']:.1f} % | "
                f"{row['mean_width_jacobian']:.3g} / {row['mean_width_profile']:.3g}{unit} | "
                f"{errors if first else ''} | {s['statuses'].get('ok', 0) if first else ''}/{n if first else ''} |"
                .replace("| /", "| "))
            first = False
    return "\n".join(lines)


def write_doc(path: Path, summaries: list[dict]) -> None:
    from dropswell.run.safe_io import write_text

    text = path.read_text(encoding="utf-8")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    write_text(path, head + START + f"\n\nGenerated {stamp} by `python benchmarks/calibrate_coverage.py --doc` "
               "(do not edit):\n\n" + table(summaries) + "\n\n" + END + tail)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("setups", nargs="*", default=None)
    parser.add_argument("--draws", type=int, default=30)
    parser.add_argument("--model-error", choices=("off", "on", "both"), default="on")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--doc", type=Path, default=None)
    args = parser.parse_args()
    summaries = []
    for setup in args.setups or list(SETUPS):
        for flag in {"off": [False], "on": [True], "both": [False, True]}[args.model_error]:
            summary = coverage(setup, args.draws, model_error=flag)
            summaries.append(summary)
            print(json.dumps({k: v for k, v in summary.items() if k != "draw_results"}, indent=1), flush=True)
            if args.json:
                from dropswell.run.safe_io import write_json

                write_json(args.json, summaries)
    if args.doc:
        write_doc(args.doc, summaries)


if __name__ == "__main__":
    main()
