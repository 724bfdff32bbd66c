"""Level 2 (fv2d) against level 3 (fe) on random cases inside the documented limits.

The cross-model table (benchmarks/cross_model.py) compares the levels on the named cases; this
draws cases no preset names — sample radius and thickness, bottom and side, droplet volume, period
and count, footprint, contact, shear modulus and chi — and runs both levels on each, short (at most
two minutes of the train). A row is a JSON line: the overrides, each level's end values (or its
error), and the relative differences of fv2d from fe at the end. A crash (any exception other than
bad input or a reported solver failure) is a row too; nothing is asserted here.

    python benchmarks/cross_model_random.py --seed 1 --cases 10 --fe-resolution 0.5 > rows.jsonl
    python benchmarks/cross_model_random.py --fe-from rows.jsonl > new.jsonl   # fv2d again, fe as stored

The rows of seeds 1-6 (fe model 9 at resolution 0.5) are docs/data/cross-model-random.jsonl, those of
seeds 7 and 8 with ``--forms`` docs/data/cross-model-random-forms.jsonl; reduced.fv2d.VALIDITY quotes both.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from dropswell.run.runner import MODELS
from hierarchy.case import read_case
from hierarchy.errors import InputError, SolverError

MATERIALS = ("pdms33-hexane", "pdms33-hexane-calibrated")


def draw_case(rng: np.random.Generator, forms: bool = False) -> list[str]:
    """``--set`` overrides of seed-disc: log-uniform sizes and times, the usual ranges; with ``forms``
    also (each in 40 % of the cases, drawn after the rest so that a seed's cases without them stay
    the same) the exponential mobility (beta 0.5-6), a surface permeance (1e-7-1e-4 m/s) and an
    ambient vapour (activity 0-0.9, k_v 1e-7-1e-5 m/s, 0-600 s of exposure before the train)."""
    def log_uniform(lo: float, hi: float) -> float:
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    radius, period, count = log_uniform(2e-3, 1.5e-2), log_uniform(5.0, 30.0), int(rng.integers(1, 4))
    overrides = [f"material.preset={rng.choice(MATERIALS)}",
                 f"sample.radius={radius!r}", f"sample.thickness={log_uniform(3e-4, 5e-3)!r}",
                 f"sample.bottom={rng.choice(['roller', 'bonded'])}", f"sample.side={rng.choice(['free', 'roller'])}",
                 f"train.droplet_volume={log_uniform(2e-9, 2e-8)!r}", f"train.period={period!r}",
                 f"train.count={count}",
                 f"train.footprint_radius={radius * float(rng.choice([1.0, 0.7, 0.5, 0.3]))!r}",
                 f"train.contact={rng.choice(['puddle', 'continuous'])}",
                 f"run.duration={min(count * period * 1.5, 120.0)!r}", "run.output_times=[]"]
    if rng.random() < 0.4:
        overrides.append(f"material.shear_modulus={log_uniform(2e4, 1e6)!r}")
    if rng.random() < 0.4:
        overrides.append(f"material.chi={float(rng.uniform(0.35, 0.75))!r}")
    if forms:
        if rng.random() < 0.4:
            overrides += ["material.mobility_law=exponential",
                          f"material.mobility_exponent={float(rng.uniform(0.5, 6.0))!r}"]
        if rng.random() < 0.4:
            overrides.append(f"material.surface_permeance={log_uniform(1e-7, 1e-4)!r}")
        if rng.random() < 0.4:
            overrides += [f"environment.vapour_activity={float(rng.uniform(0.0, 0.9))!r}",
                          f"environment.vapour_transfer_coefficient={log_uniform(1e-7, 1e-5)!r}",
                          f"environment.exposure_before_train={float(rng.uniform(0.0, 600.0))!r}"]
    return overrides


def run_level(model: str, overrides: list[str], resolution: float) -> dict:
    """One level's end values, or what stopped it."""
    try:
        case = read_case("seed-disc", overrides=[*overrides, f"numerics.resolution={resolution}"])
    except InputError as error:
        return {"input_error": str(error)}
    start = time.perf_counter()
    try:
        result = MODELS[model](case)
    except SolverError as error:
        return {"ok": False, "error": str(error)[:200], "wall": time.perf_counter() - start}
    except Exception as error:  # noqa: BLE001 - a crash is what this looks for
        return {"crash": repr(error)[:300]}
    return {"ok": True, "wall": time.perf_counter() - start, "shape": result.shape,
            "absorbed": float(result.absorbed_volume[-1]), "max_u": float(result.max_displacement[-1]),
            "center_u": float(result.center_displacement[-1])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--cases", type=int, default=10)
    parser.add_argument("--fe-resolution", type=float, default=0.5)
    parser.add_argument("--fv2d-resolution", type=float, default=1.0)
    parser.add_argument("--forms", action="store_true",
                        help="draw the model forms and the ambient vapour too (see draw_case)")
    parser.add_argument("--fe-from", default=None, metavar="ROWS.jsonl",
                        help="the cases and fe values of stored rows; only fv2d is run")
    args = parser.parse_args()
    if args.fe_from:
        with open(args.fe_from) as stored:
            jobs = [json.loads(line) for line in stored if line.strip()]
    else:
        rng = np.random.default_rng(args.seed)
        jobs = [{"seed": args.seed, "i": i, "overrides": draw_case(rng, args.forms)} for i in range(args.cases)]
    for job in jobs:
        overrides = job["overrides"]
        row = {"seed": job["seed"], "i": job["i"], "overrides": overrides,
               "fv2d": run_level("fv2d", overrides, args.fv2d_resolution),
               "fe": job["fe"] if "fe" in job else run_level("fe", overrides, args.fe_resolution)}
        a, b = row["fv2d"], row["fe"]
        if a.get("ok") and b.get("ok"):
            row.update({f"d_{k}": a[k] / b[k] - 1.0 for k in ("absorbed", "max_u", "center_u")})
            row["same_shape"] = a["shape"] == b["shape"]
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
