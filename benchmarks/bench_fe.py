"""Benchmark of the level-3 FE (fullfe) on the seed cases, continuous contact.

    python benchmarks/bench_fe.py [--resolution 1.0] [--material published|calibrated|both]
                                  [--cases seed-disc,seed-cylinder] [--refine | --refine-time-only]

Prints one JSON line per run: wall time, dofs, steps, Newton iterations, the
split assembly / linear solve / rest, the outputs, or the SolverError (time
reached, instability) when the run stops. ``--refine`` adds resolution x2 and
default time tolerance / 2 runs and prints the relative changes of the max
displacement and the absorbed volume (the refinement study).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time

import fullfe
from fullfe.solver import DEFAULT_TIME_TOLERANCE
from hierarchy.case import load_case
from hierarchy.errors import SolverError

MATERIALS = {"published": [], "calibrated": ['material.preset="pdms33-hexane-calibrated"']}


def machine():
    try:
        model = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        model = [line.split(":", 1)[1].strip() for line in model.splitlines() if line.startswith("Model name")][0]
    except Exception:  # noqa: BLE001
        model = platform.processor()
    nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    return {"nproc": nproc, "cpu": model, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def run(name, overrides):
    case = load_case(name, overrides)
    start = time.perf_counter()
    try:
        res = fullfe.simulate(case)
        d = res.diagnostics
        out = {
            "ok": True, "max_displacement_m": float(res.max_displacement[-1]),
            "center_displacement_m": float(res.center_displacement[-1]),
            "absorbed_volume_m3": float(res.absorbed_volume[-1]), "mass_balance_error": res.mass_balance_error,
            "shape": res.shape, "instability": res.instability,
        }
    except SolverError as error:
        res = error.state
        d = res.diagnostics if res is not None else {}
        out = {"ok": False, "error": str(error), "time_reached_s": error.time_reached,
               "instability": None if res is None else res.instability}
    out.update({
        "case": name, "overrides": overrides, "wall_s": time.perf_counter() - start,
        **{k: d.get(k) for k in ("dofs", "elements", "steps", "rejected_steps", "newton_cuts", "newton_iterations",
                                 "factorizations", "assembly_s", "linear_solve_s", "rest_s")},
    })
    print(json.dumps(out, default=float), flush=True)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=float, default=1.0)
    parser.add_argument("--material", choices=["published", "calibrated", "both"], default="both")
    parser.add_argument("--cases", default="seed-disc,seed-cylinder")
    parser.add_argument("--refine", action="store_true")
    parser.add_argument("--refine-time-only", action="store_true", help="only the time-tolerance / 2 refinement")
    args = parser.parse_args()
    print(json.dumps({"machine": machine()}), flush=True)
    materials = ["published", "calibrated"] if args.material == "both" else [args.material]
    for name in args.cases.split(","):
        for material in materials:
            base = [*MATERIALS[material], f"numerics.resolution={args.resolution}"]
            a = run(name, base)
            if (args.refine or args.refine_time_only) and a["ok"]:
                half_tolerance = f"numerics.time_tolerance={DEFAULT_TIME_TOLERANCE / 2}"
                refinements = [[half_tolerance]] if args.refine_time_only else \
                    [[f"numerics.resolution={2 * args.resolution}"], [half_tolerance]]
                for extra in refinements:
                    b = run(name, [*MATERIALS[material], *([f"numerics.resolution={args.resolution}"]
                                                           if "resolution" not in extra[0] else []), *extra])
                    if b["ok"]:
                        print(json.dumps({"refinement": extra, "case": name, "material": material,
                                          "max_displacement_change": b["max_displacement_m"] / a["max_displacement_m"] - 1,
                                          "absorbed_volume_change": b["absorbed_volume_m3"] / a["absorbed_volume_m3"] - 1}),
                              flush=True)


if __name__ == "__main__":
    main()
