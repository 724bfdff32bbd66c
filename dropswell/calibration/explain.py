"""What explains the measurements: named hypotheses compared on the paper's observations.

    python -m dropswell.calibration.explain [--hypotheses H0,H1,...] [--out docs/parts/what-explains.md]
                                          [--store DIR] [--no-profile] [--render-only] [--keep]

Every hypothesis of docs/data/phadnis2018-hypotheses.toml is fitted to docs/data/phadnis2018.toml
by the calibration engine twice: freely (its admissibility then checked against the sourced
bounds of docs/data/pdms-hexane-literature.toml) and within those bounds (the bounds added to the
data as one-sided observations, the same for every hypothesis, so AICc compares them); each is
cross-predicted (fitted on one experiment, predicting the other) and re-fitted with the other
readings of the paper's words. The page is written as markdown with the JSON beside it
(docs/data/what-explains.json); `dropswell report` quotes its table.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the source tree: dropswell/calibration/ is two levels down
DATA = ROOT / "docs" / "data" / "phadnis2018.toml"
HYPOTHESES = ROOT / "docs" / "data" / "phadnis2018-hypotheses.toml"
JSON_PATH = ROOT / "docs" / "data" / "what-explains.json"
PAGE = ROOT / "docs" / "parts" / "what-explains.md"
# the other readings of the paper's words (docs/data/phadnis2018.toml): each fit is repeated with them
READINGS = {
    "radial": ("cylinder top radial stretch at 10 min",),
    "imbibed": ("film imbibed nearly all the solvent by 7 min",),
}


# measurements the paper did not report, predicted by every hypothesis at its optimum within the
# bounds: the spread between hypotheses says which measurement would tell them apart
# (a typical resolution of a backlit profile: 10 um; of a gravimetric uptake: 2 % of the dispensed)
DISCRIMINATORS = [
    {"name": "film far-field rise at r = 10 mm, 7 min", "case": "phadnis-film", "model": "fv2d",
     "quantity": "top_displacement_m", "time": "7 min", "radius": "10 mm", "resolution": 1e-5, "unit": "um",
     "scale": 1e6},
    {"name": "film centre displacement, 1 min", "case": "phadnis-film", "model": "fv2d",
     "quantity": "center_displacement_m", "time": "1 min", "resolution": 1e-5, "unit": "um", "scale": 1e6},
    {"name": "film imbibed fraction, 7 min", "case": "phadnis-film", "model": "fv2d", "quantity": "absorbed_fraction",
     "time": "7 min", "resolution": 0.02, "unit": "", "scale": 1.0},
    {"name": "cylinder top radial stretch, 10 min", "case": "phadnis-cylinder", "model": "fv2d",
     "quantity": "top_radial_stretch", "time": "10 min", "resolution": 0.01, "unit": "", "scale": 1.0},
]


def discriminators(hypothesis, fitted_x, params, store, workers) -> dict:
    """Each discriminating quantity predicted at a hypothesis's optimum ``fitted_x``."""
    from . import hypotheses as hyp
    from .forward import Forward
    from .observations import parse_observations

    raw = [{k: v for k, v in d.items() if k not in ("resolution", "scale")} | {"value": 0.0, "sigma": 1.0,
                                                                              "unit": "m" if d["unit"] == "um" else ""}
           for d in DISCRIMINATORS]
    obs = hyp.observations_for(parse_observations({"observation": raw}), hypothesis)
    values = Forward(obs, params, (), store, workers).values([fitted_x])[0]
    return {d["name"]: float(v[0]) for d, v in zip(DISCRIMINATORS, values)}


def literature_bounds():
    """The sourced bounds as one-sided observations (docs/data/pdms-hexane-literature.toml)."""
    from .admissibility import bound_observations

    return bound_observations()


def admissibility_of(case) -> dict:
    """Each sourced bound evaluated at a fitted case: admissible, and the names of the failing bounds."""
    from .admissibility import evaluate, failing_bounds

    checks = evaluate(case.material, case.environment)
    failing = failing_bounds(checks)
    return {"admissible": not failing, "failing": failing, "checks": [c.to_dict() for c in checks]}


def study(names=None, store_dir: Path | str = "calibrate-explain-store", profile: bool = True,
          workers: int | None = None, check: str | None = None, progress=print) -> list[dict]:
    """Every hypothesis (or those in ``names``): free fit, fit within the bounds, readings."""
    from . import hypotheses as hyp
    from .observations import load_observations
    from ..sweeps import Store, default_workers

    observations = load_observations(DATA)
    hypotheses = [h for h in hyp.load_hypotheses(HYPOTHESES) if names is None or h.name in names]
    store = Store(Path(store_dir))
    workers = workers or default_workers()
    bounds = literature_bounds()
    results = []
    for h in hypotheses:
        started = time.perf_counter()
        free = hyp.assess(h, observations, store, workers, profile, cross=True, admissibility=admissibility_of)
        bounded = hyp.assess(h, observations + bounds, store, workers, profile=False, cross=True,
                             admissibility=admissibility_of)
        from .forward import parse_vary

        params = parse_vary(h.vary)
        x = [p.to_internal(bounded["parameters"][p.name]["value"]) for p in params]
        bounded["discriminators"] = discriminators(h, x, params, store, workers)
        readings = {}
        for label, chosen in READINGS.items():
            variant = hyp.Hypothesis(h.name, h.title, h.vary, h.settings, h.case_settings, chosen)
            readings[label] = hyp.assess(variant, observations + bounds, store, workers, profile=False, cross=False,
                                         admissibility=admissibility_of)
        checked = None
        if check:
            from . import engine as calibrate
            from .forward import Forward, parse_vary

            obs = hyp.observations_for(observations + bounds, h)
            forward = Forward(obs, parse_vary(h.vary), (), store, workers)
            refit = calibrate.fit(forward, do_profile=False)
            checked = calibrate.check_model(refit, forward, check)
        results.append({"name": h.name, "title": h.title, "free": free, "bounded": bounded, "readings": readings,
                        "check_model": checked, "wall_time_s": time.perf_counter() - started})
        if progress is not None:
            progress(f"{h.name}: free chi-square {free['chi_square']:.3g} ({free['dof']} dof), within the bounds "
                     f"{bounded['chi_square']:.3g} ({bounded['dof']}); {results[-1]['wall_time_s']:.0f} s")
    _rank(results)
    return results


def _rank(results: list[dict]) -> None:
    for kind in ("free", "bounded"):
        finite = [r[kind]["aicc"] for r in results if math.isfinite(r[kind]["aicc"])]
        best = min(finite, default=math.nan)
        for r in results:
            r[kind]["delta_aicc"] = r[kind]["aicc"] - best if math.isfinite(r[kind]["aicc"]) else math.inf


P_REJECT = 0.05  # a fit with p below this is rejected by its data


def verdict(results: list[dict]) -> dict:
    """Which hypotheses survive: fitted within the sourced bounds with p >= P_REJECT and every
    observation within 2 sigma (the bounds enter as one-sided data with their sigmas, so a
    survivor may sit a little beyond a bound). The preferred one has the lowest AICc among the
    survivors whose optimum is also admissible (every sourced bound holds exactly,
    dropswell.calibration.admissibility): only such a set can become a material preset."""
    survivors, admissible = [], []
    for r in results:
        b = r["bounded"]
        ok = (b["p_value"] is not None and b["p_value"] >= P_REJECT
              and all(abs(o["residual"]) <= 2.0 for o in b["observations"]))
        r["survives"] = bool(ok)
        r["survives_admissible"] = bool(ok and (b.get("admissibility") or {}).get("admissible", False))
        if ok:
            survivors.append(r)
        if r["survives_admissible"]:
            admissible.append(r)
    preferred = min(admissible, key=lambda r: r["bounded"]["aicc"]) if admissible else None
    return {"survivors": [r["name"] for r in survivors], "admissible_survivors": [r["name"] for r in admissible],
            "preferred": preferred["name"] if preferred else None}


def _fmt(v, digits=3):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def _cross(result: dict) -> str:
    parts = []
    for c in result.get("cross_predictions", []):
        if c.get("note"):
            parts.append(f"on {c['fitted_on']}: {c['note']}")
            continue
        errors = ", ".join(f"{p['name']} {_fmt(p['normalised_error'])}" for p in c.get("predictions", []))
        parts.append(f"fitted on {c['fitted_on']}: {errors}")
    return "; ".join(parts) or "-"


def _admissible(result: dict) -> str:
    a = result.get("admissibility")
    if a is None:
        return "-"
    return "yes" if a["admissible"] else "no (" + ", ".join(a["failing"]) + ")"


def render(results: list[dict], final: dict) -> str:
    lines = ["# What explains the measurements", "",
             "Generated by `python -m dropswell.calibration.explain` (do not edit). Each hypothesis of "
             "[docs/data/phadnis2018-hypotheses.toml](../data/phadnis2018-hypotheses.toml) is calibrated by "
             "`dropswell calibrate` to the paper's experimental observations "
             "([docs/data/phadnis2018.toml](../data/phadnis2018.toml), on the experiment presets `phadnis-film` "
             "and `phadnis-cylinder`; method in [calibrate.md](calibrate.md)): once freely, its parameters then "
             "checked against the sourced bounds of "
             "[docs/data/pdms-hexane-literature.toml](../data/pdms-hexane-literature.toml) (admissible or the "
             "failing bound named), and once within those bounds (added to the data as one-sided observations, "
             "the same for every hypothesis, so that AICc compares them). Cross-predictions: fitted to one "
             "experiment's observations (with the material-only ones), the other experiment's predicted "
             "(normalised errors). Stretches from level 2 (fv2d), absorption times from level 1 (fv1d), J_eq "
             "and the evaporation time in closed form.", ""]
    lines += ["## The hypotheses", "", "| | hypothesis |", "| --- | --- |"]
    lines += [f"| {r['name']} | {r['title']} |" for r in results]
    for kind, heading in (("free", "Fitted freely, admissibility checked"),
                          ("bounded", "Fitted within the sourced bounds")):
        lines += ["", f"## {heading}", "",
                  "| | k | chi-square (dof) | p | AICc | dAICc | admissible | worst observation (sigma) | "
                  "cross-predictions (normalised error) |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in results:
            f = r[kind]
            worst = max((o for o in f["observations"]), key=lambda o: abs(o["residual"]))
            lines.append(f"| {r['name']} | {f['n_parameters']} | {f['chi_square']:.3g} ({f['dof']}) | {_fmt(f['p_value'])} | "
                         f"{_fmt(f['aicc'], 4)} | {_fmt(f['delta_aicc'])} | {_admissible(f)} | {worst['name']} "
                         f"({worst['residual']:+.2f}) | {_cross(f)} |")
    lines += ["", "## The other readings of the paper's words", "",
              "Fitted within the bounds with the cylinder's 'stretching ratio of 1.1' read as the top's radial "
              "stretch instead of the axial one (radial), and with the film's imbibed volume as an observation "
              "(imbibed: 0.9 +- 0.07 of the dispensed volume by 7 min).", "",
              "| | reading | chi-square (dof) | p | worst observation (sigma) |", "| --- | --- | --- | --- | --- |"]
    for r in results:
        for label, f in r["readings"].items():
            worst = max(f["observations"], key=lambda o: abs(o["residual"]))
            lines.append(f"| {r['name']} | {label} | {f['chi_square']:.3g} ({f['dof']}) | {_fmt(f['p_value'])} | "
                         f"{worst['name']} ({worst['residual']:+.2f}) |")
    for r in results:
        lines += ["", f"## {r['name']}: {r['title']}", ""]
        for kind in ("free", "bounded"):
            f = r[kind]
            lines += [f"{'Free fit' if kind == 'free' else 'Within the bounds'}: status **{f['status']}**, "
                      f"chi-square {f['chi_square']:.3g} with {f['dof']} dof (p = {_fmt(f['p_value'])}), "
                      f"AICc {_fmt(f['aicc'], 4)}, BIC {_fmt(f['bic'], 4)}; admissible: {_admissible(f)}.", "",
                      "| parameter | best | 95 % (Jacobian) | 95 % (profile) |", "| --- | --- | --- | --- |"]
            for name, p in f["parameters"].items():
                prof = p.get("ci95_profile")
                lines.append(f"| {name} | {_fmt(p['value'])} | {_fmt(p['ci95'][0])} .. {_fmt(p['ci95'][1])} | "
                             + (f"{_fmt(prof[0])} .. {_fmt(prof[1])}" if prof else "-") + " |")
            lines += ["", "| observation | kind | measured | sigma | fitted | (fitted - measured)/sigma |",
                      "| --- | --- | --- | --- | --- | --- |"]
            for o in f["observations"]:
                lines.append(f"| {o['name']} | {o['kind']} | {_fmt(o['value'], 4)} | {_fmt(o['sigma'])} | "
                             f"{_fmt(o['fitted'], 4)} | {o['residual']:+.2f} |")
            lines.append("")
        if r.get("check_model"):
            c = r["check_model"]
            lines += [f"Re-evaluated at the bounded optimum with `{c['model']}`:", "",
                      "| observation | fitted | " + c["model"] + " | change / sigma |", "| --- | --- | --- | --- |"]
            lines += [f"| {o['name']} | {_fmt(o['fitted'], 4)} | {_fmt(o['checked'], 4)} | {o['change_in_sigmas']:+.3f} |"
                      for o in c["observations"]]
            lines.append("")
    lines += ["## Which measurement would tell them apart", "",
              "Quantities the paper did not report, predicted by each hypothesis at its optimum within the bounds "
              "(level 2); the last column is the largest difference between hypotheses in units of a typical "
              "measurement resolution (a backlit profile 10 um, an imbibed fraction 0.02, a stretch 0.01).", "",
              "| quantity | " + " | ".join(r["name"] for r in results) + " | spread / resolution |",
              "| --- | " + " | ".join("---" for _ in results) + " | --- |"]
    for d, values, spread in _discriminator_spreads(results):
        unit = f" ({d['unit']})" if d["unit"] else ""
        lines.append(f"| {d['name']}{unit} | " + " | ".join(_fmt(None if v is None else v * d["scale"])
                                                          for v in values.values()) + f" | {_fmt(spread, 2)} |")
    lines += ["", "## Verdict", ""] + final.get("text", []) + [""]
    return "\n".join(lines) + "\n"


def verdict_text(results: list[dict], final: dict) -> list[str]:
    by = {r["name"]: r for r in results}
    out = []
    if final["preferred"]:
        p = by[final["preferred"]]["bounded"]
        out.append(f"Survivors (within the sourced bounds, p >= {P_REJECT}, every measured value within 2 sigma): "
                   + ", ".join(final["survivors"]) + f". Preferred (lowest AICc): **{final['preferred']}** "
                   f"({by[final['preferred']]['title']}), chi-square {p['chi_square']:.3g} with {p['dof']} dof.")
    elif final["survivors"]:
        names = ", ".join(final["survivors"])
        failing = "; ".join(f"{n} at " + ", ".join(f"{k} = {_fmt(v['value'])}" for k, v in
                                                   by[n]["bounded"]["parameters"].items())
                            + ": " + ", ".join(by[n]["bounded"]["admissibility"]["failing"]) for n in final["survivors"])
        out.append(f"**No hypothesis explains the measurements with admissible parameters.** Within the sourced "
                   f"bounds taken as data (one-sided, with their sigmas) {names} survive(s) statistically (p >= "
                   f"{P_REJECT}, every measured value within 2 sigma), but its optimum breaks a bound exactly "
                   f"({failing}), so no parameter set is offered as a preset.")
    else:
        out.append(f"**No hypothesis explains the measurements with admissible parameters**: within the sourced "
                   f"bounds every one has p < {P_REJECT} or an observation beyond 2 sigma.")
    for r in results:
        f, b = r["free"], r["bounded"]
        out.append(f"* {r['name']}: free fit chi-square {f['chi_square']:.3g} ({f['dof']} dof), admissible "
                   f"{_admissible(f)}; within the bounds chi-square {b['chi_square']:.3g} ({b['dof']} dof), worst "
                   + max(b['observations'], key=lambda o: abs(o['residual']))['name'] + ".")
    decisive = _decisive(results)
    if decisive:
        out.append("What would decide: " + decisive + ".")
    return out


def _discriminator_spreads(results: list[dict]):
    """Each unreported quantity (DISCRIMINATORS) with the hypotheses' values at their bounded optima
    (None where not computed) and their spread in units of its measurement resolution (None with
    fewer than two finite values)."""
    for d in DISCRIMINATORS:
        values = {r["name"]: r["bounded"].get("discriminators", {}).get(d["name"]) for r in results}
        finite = [v for v in values.values() if v is not None and math.isfinite(v)]
        yield d, values, (max(finite) - min(finite)) / d["resolution"] if len(finite) > 1 else None


def _decisive(results: list[dict]) -> str | None:
    """The unreported quantity on which the hypotheses' bounded optima differ most."""
    ranked = [row for row in _discriminator_spreads(results) if row[2] is not None]
    if not ranked:
        return None
    d, values, spread = max(ranked, key=lambda row: row[2])
    unit = f" {d['unit']}" if d["unit"] else ""
    scale = d["scale"]
    shown = ", ".join(f"{n} {v * scale:.3g}{unit}" for n, v in values.items() if v is not None and math.isfinite(v))
    return f"the {d['name']} ({shown}: a spread of {spread:.0f} times a typical resolution)"


def _survives(r: dict) -> str:
    if r.get("survives_admissible"):
        return "yes"
    return "yes, beyond a bound (" + ", ".join(r["bounded"]["admissibility"]["failing"]) + ")" if r.get("survives") else "no"


def report_section(json_path: Path | str | None = None) -> list[str]:
    """The report's section: one line per hypothesis from the generated JSON, and the link."""
    import json

    path = Path(json_path) if json_path else JSON_PATH
    lines = ["## What explains the measurements", ""]
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        results = data["results"]
    except (OSError, ValueError, KeyError, TypeError):
        return lines + ["Not generated yet: `python -m dropswell.calibration.explain` writes "
                        "[parts/what-explains.md](parts/what-explains.md).", ""]
    lines += ["Each hypothesis calibrated to the paper's experimental observations (docs/data/phadnis2018.toml, "
              "the experiment presets) by `dropswell calibrate`, freely and within the sourced bounds of "
              "docs/data/pdms-hexane-literature.toml; details in [parts/what-explains.md](parts/what-explains.md).", "",
              "| hypothesis | free: chi-square (dof), admissible | within the bounds: chi-square (dof), p, dAICc | survives |",
              "| --- | --- | --- | --- |"]
    for r in results:
        f, b = r["free"], r["bounded"]
        lines.append(f"| {r['name']}: {r['title']} | {f['chi_square']:.3g} ({f['dof']}), {_admissible(f)} | "
                     f"{b['chi_square']:.3g} ({b['dof']}), {_fmt(b['p_value'])}, {_fmt(b['delta_aicc'])} | "
                     f"{_survives(r)} |")
    return lines + [""] + data.get("verdict", {}).get("text", [])[:1] + [""]


def main(argv=None) -> None:
    import json

    from hierarchy.safe_io import json_safe

    from ..run.safe_io import write_json, write_text

    parser = argparse.ArgumentParser(prog="python -m dropswell.calibration.explain")
    parser.add_argument("--hypotheses", default=None, help="comma-separated names (default: all in the file)")
    parser.add_argument("--out", default=str(PAGE))
    parser.add_argument("--store", default="calibrate-explain-store")
    parser.add_argument("--no-profile", dest="profile", action="store_false")
    parser.add_argument("--check-model", dest="check_model", default=None, choices=("fe", "fv2d"),
                        help="re-evaluate each hypothesis's bounded optimum with this model")
    parser.add_argument("--keep", action="store_true", help="keep the hypotheses not computed now from the JSON")
    parser.add_argument("--render-only", action="store_true", help="the verdict and the page again from the fits stored in the JSON")
    args = parser.parse_args(argv)
    names = [n for n in (args.hypotheses or "").split(",") if n] or None
    if args.render_only:  # the verdict and the page again from the stored fits
        results = json.loads(JSON_PATH.read_text(encoding="utf-8"))["results"]
    else:
        results = study(names, args.store, args.profile, check=args.check_model)
    if args.keep and not args.render_only and JSON_PATH.is_file():
        kept = {r["name"]: r for r in json.loads(JSON_PATH.read_text(encoding="utf-8")).get("results", [])}
        done = {r["name"] for r in results}
        results = sorted(results + [r for n, r in kept.items() if n not in done], key=lambda r: r["name"])
        _rank(results)
    final = verdict(results)
    final["text"] = verdict_text(results, final)
    data = json_safe({"results": results, "verdict": final})
    write_json(JSON_PATH, data)
    write_text(args.out, render(data["results"], data["verdict"]))


if __name__ == "__main__":  # pragma: no cover
    main()
