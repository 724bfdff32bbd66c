"""What explains the measurements: each model form calibrated to the paper's observations.

    python -m dropswell.calibrate_explain [--forms hong,exponential,...] [--out docs/parts/what-explains.md]
                                          [--store DIR] [--no-profile]

For each model form (Hong drained; exponential mobility; flux-limited surface; both) the
parameters of :data:`FORMS` are fitted to docs/data/phadnis2018.toml (all observations),
then fitted again without the seed-cylinder centre stretch and that stretch predicted
(linearised 95 % interval, re-run at its ends). The page is written as markdown with the
JSON beside it (docs/data/what-explains.json); `dropswell report` links the page.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data" / "phadnis2018.toml"
HELD_OUT = "seed-cylinder centre stretch at 10 min"
# form -> (varied parameters with bounds, fixed values, what it is). G stays at the case's 75 kPa
# (measured separately, the paper's ref. 57): at a fixed J_eq it moves the constrained swelling only
# weakly (13x in G: 2 % in a saturated film's stretch, docs/parts/calibrate.md), so these data cannot fix it.
FORMS = {
    "hong": ("material.diffusivity=1e-10:1e-7,material.chi=0:1.5", "",
             "Hong drained: the Hong mobility with a constant D, drained wetted surface"),
    "exponential": ("material.diffusivity=1e-11:1e-7,material.chi=0:1.5,material.mobility_exponent=0:15",
                    "", "exponential mobility D exp(beta phi), drained surface, G as in the case (75 kPa)"),
    "surface": ("material.diffusivity=1e-10:1e-7,material.chi=0:1.5,material.surface_permeance=1e-9:1e-3",
                "", "flux-limited surface (permeance k_s), Hong mobility, G as in the case"),
    "both": ("material.diffusivity=1e-11:1e-7,material.chi=0:1.5,material.mobility_exponent=0:15,"
             "material.surface_permeance=1e-9:1e-3", "", "exponential mobility and flux-limited surface"),
}
# plausible ranges (SI) and where they come from
PLAUSIBLE = {
    "material.shear_modulus": (2.5e4, 2.5e5, "the paper's 75 kPa for 33:1 PDMS (its ref. 57, Chen, Auernhammer and "
                               "Bonaccorso, Soft Matter 2011), a factor 3 either way for cure and batch"),
    "material.diffusivity": (1.0e-9, 1.0e-8, "the paper's ATR-FTIR 95 % interval 2.6-7.0e-9 m^2/s and the 4.0e-9 "
                             "m^2/s it quotes for 10:1 PDMS, widened to a decade"),
    "material.chi": (0.3, 0.8, "0.4 quoted by the paper (its ref. 58, Orwoll and Arnold) to the 0.66 that "
                     "reproduces J_eq = 2.71 with G = 75 kPa"),
    "material.mobility_exponent": (0.0, 10.0, "assumed, no source checked here: concentration-dependent "
                                   "diffusivities of alkanes in silicone rise by one to a few decades from dry "
                                   "to swollen"),
    "material.surface_permeance": (1e-7, math.inf, "assumed: a surface limit slower than ~1e-7 m/s would make "
                                   "the first droplet's absorption surface-controlled (t_a ~ h/k_s ~ minutes)"),
}


def calibrate_form(form: str, store_dir: Path, profile: bool = True, workers: int | None = None,
                   numerics=(), check: str | None = None) -> dict:
    from . import calibrate
    from .calibrate_forward import Forward, parse_fix, parse_vary
    from .calibrate_obs import load_observations
    from .sweep import Store, default_workers

    vary, fix, what = FORMS[form]
    observations = load_observations(DATA)
    params = parse_vary(vary)
    fix = parse_fix(fix) + list(numerics)
    store = Store(store_dir)
    workers = workers or default_workers()
    started = time.perf_counter()
    forward = Forward(observations, params, fix, store, workers)
    full = calibrate.fit(forward, do_profile=profile)
    fitted_s = time.perf_counter() - started
    checked = None
    if check:
        # the check model at its own default resolution (not the forward runs' numerics)
        started_check = time.perf_counter()
        checker = Forward(observations, params, parse_fix(FORMS[form][1]), store, workers)
        checked = calibrate.check_model(full, checker, check)
        checked["wall_time_s"] = time.perf_counter() - started_check
    used = [o for o in observations if o.name != HELD_OUT]
    held = [o for o in observations if o.name == HELD_OUT]
    partial = calibrate.fit(Forward(used, params, fix, store, workers), do_profile=False)
    prediction = calibrate.predict_held_out(partial, Forward(held, params, fix, store, workers))
    result = calibrate.public(full)
    result |= {"form": form, "what": what, "vary": vary, "hold_out": prediction,
               "hold_out_fit": {k: v["value"] for k, v in partial["parameters"].items()},
               "wall_time_s": time.perf_counter() - started - (checked or {}).get("wall_time_s", 0.0),
               "fit_wall_time_s": fitted_s}
    if checked:
        result["check_model"] = checked
    result["verdict"] = verdict(result)
    return result


def verdict(result: dict) -> dict:
    within = all(abs(row["residual"]) <= 2.0 for row in result["observations"])
    implausible = [name for name, p in result["parameters"].items()
                   if not PLAUSIBLE[name][0] <= p["value"] <= PLAUSIBLE[name][1]]
    worst = max(result["observations"], key=lambda row: abs(row["residual"]))
    return {"all_within_2_sigma": within, "implausible": implausible, "worst": worst["name"],
            "worst_residual": worst["residual"], "explains": within and not implausible}


def _fmt(v, digits=3):
    if v is None:
        return "-"
    return f"{v:.{digits}g}"


def render(results: list[dict], missing: list[str]) -> str:
    lines = ["# What explains the measurements", "",
             "Generated by `python -m dropswell.calibrate_explain` (do not edit): each model form calibrated by "
             "`dropswell calibrate` to the paper's experimental observations "
             "([docs/data/phadnis2018.toml](../data/phadnis2018.toml); method in [calibrate.md](calibrate.md)), "
             "then re-fitted without the seed-cylinder centre stretch and that stretch predicted. "
             "Stretches from level 2 (fv2d), absorption times from level 1 (fv1d; the puddle's diffusion length "
             "is far below its radius), J_eq in closed form.", ""]
    for r in results:
        lines += [f"## {r['form']}: {r['what']}", "",
                  f"status **{r['status']}**, chi-square {r['chi_square']:.3g} with {r['dof']} dof "
                  f"(p = {_fmt(r['p_value'])}); {r['forward_runs']['computed']} forward runs computed, "
                  f"{r['forward_runs']['reused']} reused, {r['wall_time_s'] / 60:.1f} min"
                  + (f" (forward runs with {', '.join(r['numerics'])})" if r.get("numerics") else "") + ".", "",
                  "| parameter | best | 95 % (Jacobian) | 95 % (profile) | plausible | source of the range |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for name, p in r["parameters"].items():
            lo, hi, source = PLAUSIBLE[name]
            prof = p.get("ci95_profile")
            lines.append(f"| {name} | {_fmt(p['value'])} | {_fmt(p['ci95'][0])} .. {_fmt(p['ci95'][1])} | "
                         + (f"{_fmt(prof[0])} .. {_fmt(prof[1])}" if prof else "-")
                         + f" | {_fmt(lo)} .. {_fmt(hi)} | {source} |")
        lines += ["", "| observation | measured | sigma | fitted | (fitted - measured)/sigma |", "| --- | --- | --- | --- | --- |"]
        for row in r["observations"]:
            lines.append(f"| {row['name']} | {_fmt(row['value'])} | {_fmt(row['sigma'])} | {_fmt(row['fitted'], 4)} | "
                         f"{row['residual']:+.2f} |")
        for h in r["hold_out"]:
            lines += ["", f"Held out **{h['name']}**: fitted to the other observations "
                      f"({', '.join(f'{k.split(chr(46))[-1]} = {_fmt(v)}' for k, v in r['hold_out_fit'].items())}), "
                      f"predicted {h['predicted']:.4g}, 95 % {h['ci95'][0]:.4g} .. {h['ci95'][1]:.4g} "
                      f"(linearised {h['ci95_linear'][0]:.4g} .. {h['ci95_linear'][1]:.4g}, re-run at its ends "
                      f"{h['ci95_rerun'][0]:.4g} .. {h['ci95_rerun'][1]:.4g}: the linearisation {h['linearisation']}); measured "
                      f"{h['value']:.4g} +- {h['sigma']:.3g}: normalised error {h['normalised_error']:+.2f}."]
        if r.get("check_model"):
            c = r["check_model"]
            lines += ["", f"Re-evaluated at this optimum with `{c['model']}` (at its default resolution, "
                      f"{c['wall_time_s'] / 60:.1f} min; `--check-model {c['model']}`):", "",
                      f"| observation | fitted ({', '.join(r.get('numerics') or ['default numerics'])}) | {c['model']} | "
                      "change | change / sigma |", "| --- | --- | --- | --- | --- |"]
            for row in c["observations"]:
                lines.append(f"| {row['name']} | {_fmt(row['fitted'], 4)} | {_fmt(row['checked'], 4)} | "
                             f"{_fmt(row['change'], 3)} | {row['change_in_sigmas']:+.3f} |")
        v = r["verdict"]
        lines += ["", f"Verdict: {'every observation within 2 sigma' if v['all_within_2_sigma'] else 'not every observation within 2 sigma'}"
                  f"; worst: {v['worst']} ({v['worst_residual']:+.2f} sigma)"
                  + (f"; outside the plausible range: {', '.join(v['implausible'])}" if v["implausible"] else "")
                  + (f"; warnings: {'; '.join(r['warnings'])}" if r["warnings"] else "") + ".", ""]
    lines += figures_section()
    if missing:
        lines += ["## Not computed", "", "Forms not in this page: " + ", ".join(missing)
                  + " (see the closing note of the calibration work in calibrate.md).", ""]
    return "\n".join(lines) + "\n"


FIGURE_NUMBERS = ROOT / "docs" / "figures" / "fitted_figures.json"


def figures_section() -> list[str]:
    """The paper's figures with the three materials (benchmarks/calibrate_material_figures.py), if made."""
    import json

    try:
        numbers = json.loads(FIGURE_NUMBERS.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    resolution = numbers.get("resolution")
    lines = ["## The paper's figures with the fitted material", "",
             "Made by `python benchmarks/calibrate_material_figures.py` (level 2, fv2d at "
             + (f"numerics.resolution={resolution}" if resolution else "its default resolution")
             + ", constant contact as the paper's FE model; each material at its own D): `pdms33-hexane` "
             "(published), `pdms33-hexane-calibrated` (chi to J_eq = 2.71), `pdms33-hexane-fitted` (the form "
             "`both` above).", "",
             "![top profiles](../figures/fitted_profiles.png)", "",
             "Top surfaces at the paper's times (seed-cylinder: Fig. 3b, seed-disc: Fig. 4b), with the measured "
             "stretches (black: the cylinder's centre at 10 min, the disc's maximum at 7 min, plotted at half the "
             "radius: the paper does not say where).", "",
             "![side views](../figures/fitted_shapes.png)", "",
             "Side views at the end of each run and the shape rule's class.", "",
             "![temporal regime marks](../figures/fitted_regime_marks.png)", "",
             "Where the two experiments sit on the temporal regime map's axes for each material (level 0's "
             "t_a against the train period), filled with the regime level 1 simulates for the experiment's own "
             "train with puddle contact.", "",
             "| run | shape | max displacement at the end (mm) | centre displacement (mm) | simulated temporal "
             "regime (puddle, level 1) |", "| --- | --- | --- | --- | --- |"]
    for key, run in numbers["runs"].items():
        mark = numbers["regime_marks"].get(key, {})
        lines.append(f"| {key} | {run.get('shape')} | {_fmt((run.get('max_displacement_m') or math.nan) * 1e3)} | "
                     f"{_fmt((run.get('center_displacement_m') or math.nan) * 1e3)} | {mark.get('simulated', '-')} |")
    return lines + [""]


def report_section(json_path: Path | str | None = None) -> list[str]:
    """The report's section: one line per model form from the generated JSON, and the link."""
    import json

    path = Path(json_path) if json_path else ROOT / "docs" / "data" / "what-explains.json"
    lines = ["## What explains the measurements", ""]
    try:
        results = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return lines + ["Not generated yet: `python -m dropswell.calibrate_explain` writes "
                        "[parts/what-explains.md](parts/what-explains.md).", ""]
    lines += ["Each model form calibrated to the paper's experimental observations (docs/data/phadnis2018.toml) "
              "by `dropswell calibrate`; details, intervals and plausible ranges in "
              "[parts/what-explains.md](parts/what-explains.md).", "",
              "| form | status | chi-square (dof) | worst observation (sigma) | held-out cylinder stretch: predicted "
              "(measured 1.1 +- 0.05) | explains all within 2 sigma, plausible |", "| --- | --- | --- | --- | --- | --- |"]
    for r in results:
        v = r["verdict"]
        held = r["hold_out"][0] if r.get("hold_out") else None
        lines.append(f"| {r['form']} | {r['status']} | {r['chi_square']:.3g} ({r['dof']}) | {v['worst']} "
                     f"({v['worst_residual']:+.2f}) | "
                     + (f"{held['predicted']:.3g} ({held['normalised_error']:+.2f})" if held else "-")
                     + f" | {'yes' if v['explains'] else 'no'} |")
    return lines + [""]


def main(argv=None) -> None:
    from .safe_io import write_json, write_text

    parser = argparse.ArgumentParser(prog="python -m dropswell.calibrate_explain")
    parser.add_argument("--forms", default=",".join(FORMS))
    parser.add_argument("--out", default=str(ROOT / "docs" / "parts" / "what-explains.md"))
    parser.add_argument("--store", default="calibrate-explain-store")
    parser.add_argument("--no-profile", dest="profile", action="store_false")
    parser.add_argument("--resolution", type=float, default=None,
                        help="numerics.resolution of every forward run (default: the models' 1)")
    parser.add_argument("--check-model", dest="check_model", default=None, choices=("fe", "fv2d"),
                        help="re-evaluate each form's optimum with this model (at its default resolution)")
    parser.add_argument("--keep", action="store_true",
                        help="keep the forms not computed now from the existing JSON (in FORMS order)")
    parser.add_argument("--render-only", action="store_true",
                        help="re-render the page from the existing JSON, computing nothing (the held-out "
                             "intervals are re-derived from the stored predictions and re-runs)")
    args = parser.parse_args(argv)
    import json

    if args.render_only:
        from . import calibrate

        results = json.loads((ROOT / "docs" / "data" / "what-explains.json").read_text(encoding="utf-8"))
        for result in results:
            result["hold_out"] = [h | calibrate.prediction_interval(h) for h in result["hold_out"]]
        write_json(ROOT / "docs" / "data" / "what-explains.json", results)
        write_text(args.out, render(results, [f for f in FORMS if f not in [r["form"] for r in results]]))
        return

    forms = [f for f in args.forms.split(",") if f]
    json_path = ROOT / "docs" / "data" / "what-explains.json"
    kept = {}
    if args.keep and json_path.is_file():
        kept = {r["form"]: r for r in json.loads(json_path.read_text(encoding="utf-8"))}
    done = {}
    for form in forms:
        numerics = [f"numerics.resolution={args.resolution!r}"] if args.resolution else []
        done[form] = calibrate_form(form, Path(args.store), args.profile, numerics=numerics, check=args.check_model)
        done[form]["numerics"] = numerics
        results = [done.get(f) or kept[f] for f in FORMS if f in done or f in kept]
        print(f"{form}: status {done[form]['status']}, chi-square {done[form]['chi_square']:.3g}, "
              f"{done[form]['wall_time_s']:.0f} s", flush=True)
        missing = [f for f in FORMS if f not in [r["form"] for r in results]]
        write_json(json_path, results)
        write_text(args.out, render(results, missing))


if __name__ == "__main__":  # pragma: no cover
    main()
