"""Benchmark of the level-2 model (reduced.fv2d) on the case presets.

    python benchmarks/bench_fv2d.py [--repeat N] [--cases seed-disc,case-v] [--contact puddle]

For every preset: compile time of a fresh process (numba cache in a new
temporary directory: real compilation) and with the on-disk cache (what a user
sees from the second run on), then the warm solve time (``wall_time_s`` of
``simulate``: the compiled time loop, excluding imports and compilation; best
of ``--repeat``), steps, Newton iterations, cells and the per-step cost.

Prints a Markdown table (machine, date, load) for docs/performance.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

CASES = ["seed-disc", "seed-cylinder", "case-ii", "case-iii", "case-iv", "case-v", "case-vi"]

_COMPILE_PROBE = """
import time, json
t = time.perf_counter()
from reduced import fv2d
imported = time.perf_counter() - t
print(json.dumps({"import_s": imported, "compile_s": fv2d.compile_kernels()}))
"""


def machine() -> dict:
    model = ""
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {"cpus": os.cpu_count(), "model": model, "load": os.getloadavg()[0],
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def compile_times() -> dict:
    """Cold (fresh cache directory) and cached compile times in subprocesses."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for label, env_extra in (("cold", {"NUMBA_CACHE_DIR": cache}), ("cold-then-cached", {"NUMBA_CACHE_DIR": cache})):
            env = dict(os.environ, PYTHONPATH=str(REPO), **env_extra)
            res = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], capture_output=True, text=True, env=env,
                                 cwd=str(REPO))
            out[label] = json.loads(res.stdout.strip().splitlines()[-1])
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], capture_output=True, text=True, env=env, cwd=str(REPO))
    out["default-cache"] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def bench_case(name: str, repeat: int, overrides: list[str]) -> dict:
    from hierarchy.case import load_case
    from reduced import fv2d

    case = load_case(name, overrides=overrides)
    best = None
    for _ in range(repeat):
        result = fv2d.simulate(case)
        if best is None or result.wall_time_s < best.wall_time_s:
            best = result
    d = best.diagnostics
    return {
        "case": name, "contact": case.train.contact, "wall_s": best.wall_time_s, "steps": best.steps,
        "newton": d["newton_iterations"], "rejected": d["rejected_steps"], "cells": d["grid"]["cells"],
        "nr": d["grid"]["nr"], "nz": d["grid"]["nz"], "bandwidth": d["grid"]["bandwidth"],
        "ms_per_step": 1e3 * best.wall_time_s / max(best.steps, 1), "shape": best.shape,
        "regime": best.temporal_regime, "absorbed_uL": best.absorbed_volume[-1] * 1e9,
        "max_u_um": best.max_displacement[-1] * 1e6, "balance": best.mass_balance_error,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--contact", choices=["preset", "puddle", "continuous", "bath"], default="preset")
    parser.add_argument("--no-compile", action="store_true", help="skip the cold-compile subprocesses")
    args = parser.parse_args(argv)
    info = machine()
    print(f"machine: {info['cpus']} CPUs, {info['model']}; date {info['date']}; load {info['load']:.2f}")
    if not args.no_compile:
        ct = compile_times()
        print(f"compile: cold {ct['cold']['compile_s']:.1f} s, from cache {ct['cold-then-cached']['compile_s']:.2f} s, "
              f"default cache {ct['default-cache']['compile_s']:.2f} s (import {ct['default-cache']['import_s']:.2f} s)")
    overrides = [] if args.contact == "preset" else [f'train.contact="{args.contact}"']
    from reduced import fv2d

    fv2d.compile_kernels()
    rows = [bench_case(name, args.repeat, overrides) for name in args.cases.split(",")]
    print()
    print("| case | contact | cells (nr x nz) | steps | Newton its | warm solve (s) | ms/step | shape | regime "
          "| absorbed (uL) | max u (um) | balance |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['contact']} | {r['cells']} ({r['nr']} x {r['nz']}) | {r['steps']} | {r['newton']} "
              f"| {r['wall_s']:.2f} | {r['ms_per_step']:.1f} | {r['shape']} | {r['regime']} | {r['absorbed_uL']:.1f} "
              f"| {r['max_u_um']:.0f} | {r['balance']:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
