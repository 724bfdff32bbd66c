"""Benchmark of the level-2 model (reduced.fv2d) on the case presets.

    python benchmarks/bench_fv2d.py [--repeat N] [--cases seed-disc,case-v] [--contact puddle]
    python benchmarks/bench_fv2d.py --baseline /tmp/oldmain [--cases seed-disc,case-vi] [--repeat 3]
    python benchmarks/bench_fv2d.py --startup [--baseline /tmp/oldmain]

``--baseline DIR`` (a checkout of the code to compare with, e.g. made by
``git worktree add --detach /tmp/oldmain main``): every case x material is
solved by both checkouts, alternating, each in a fresh subprocess with its own
warm numba cache, and the table gives both solve times (median of ``--repeat``;
thread CPU time too, less sensitive to other jobs on a shared machine), their
ratio, the Newton iterations and factorisations, and how far the absorbed
volume, the max and the centre displacement moved (largest relative difference
over the output times). ``--startup``: the whole process ``dropswell run
seed-disc --model fv2d|fv1d --out DIR`` (median of 3, warm caches) and its
parts (imports, numba cache load, influence matrix, solve, files, figures).

For every preset: compile time of a fresh process (numba cache in a new
temporary directory: real compilation) and with the on-disk cache (what a user
sees from the second run on), then the warm solve time (``wall_time_s`` of
``solve``: the compiled time loop, excluding imports and compilation; best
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

import numpy as np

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
    from hierarchy.case import read_case
    from reduced import fv2d

    case = read_case(name, overrides=overrides)
    best = None
    for _ in range(repeat):
        result = fv2d.solve(case)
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


_SOLVE_PROBE = """
import json, sys, time
import numpy as np
from hierarchy import case as hc
from reduced import fv2d, fv2d_kernels as K
read_case = getattr(hc, "read_case", None) or hc.load_case  # (a baseline checkout may predate the names)
solve = getattr(fv2d, "solve", None) or fv2d.simulate
fv2d.compile_kernels()
case = read_case(sys.argv[1], overrides=sys.argv[2:])
problem = fv2d.problem_from_case(case)
fv2d.make_grid(problem)  # the influence matrix: outside the solve (cached in the process)
cpu = time.thread_time()
result = solve(case)
cpu = time.thread_time() - cpu
d = result.diagnostics
times = sorted(set(case.run.output_times) | {case.run.duration})
at = lambda y: [float(v) for v in np.interp(times, result.times, y)]
print(json.dumps({"wall": result.wall_time_s, "cpu": cpu, "steps": result.steps, "newton": d["newton_iterations"],
                  "factor": d.get("jacobian_factorizations", d["newton_iterations"]),
                  "closure_its": d.get("closure_iterations", 0), "stages": d.get("stage_solves", 2 * result.steps),
                  "regime": result.temporal_regime,
                  "absorbed": at(result.absorbed_volume), "max_u": at(result.max_displacement),
                  "center_u": at(result.center_displacement), "shape": result.shape}))
"""

MATERIALS = {"published": "pdms33-hexane", "calibrated": "pdms33-hexane-calibrated"}


def _probe(repo: Path, script: str, args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(repo))
    res = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=env,
                         cwd=str(repo))
    if res.returncode != 0:
        raise RuntimeError(f"probe in {repo} failed: {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _median(values):
    values = sorted(values)
    return values[len(values) // 2] if len(values) % 2 else 0.5 * (values[len(values) // 2 - 1] + values[len(values) // 2])


def _moved(a: dict, b: dict, name: str) -> float:
    x, y = np.asarray(a[name]), np.asarray(b[name])
    return float(np.max(np.abs(x - y) / np.maximum(np.abs(y), 1e-300)))


def compare_with_baseline(baseline: Path, cases: list[str], materials: list[str], repeat: int,
                          overrides: list[str]) -> list[dict]:
    """Both checkouts on every case x material, alternating (one subprocess per solve)."""
    for repo in (baseline, REPO):  # numba caches warm in both checkouts before timing
        _probe(repo, _COMPILE_PROBE, [])
    rows = []
    for name in cases:
        for material in materials:
            args = [name, f'material.preset="{MATERIALS[material]}"', *overrides]
            runs = {"before": [], "after": []}
            for _ in range(repeat):
                runs["before"].append(_probe(baseline, _SOLVE_PROBE, args))
                runs["after"].append(_probe(REPO, _SOLVE_PROBE, args))
            before, after = runs["before"][0], runs["after"][0]
            row = {"case": name, "material": material}
            for label in ("before", "after"):
                row[f"wall_{label}"] = _median([r["wall"] for r in runs[label]])
                row[f"cpu_{label}"] = _median([r["cpu"] for r in runs[label]])
                row[f"newton_{label}"] = runs[label][0]["newton"]
                row[f"factor_{label}"] = runs[label][0]["factor"]
                row[f"steps_{label}"] = runs[label][0]["steps"]
                row[f"closure_{label}"] = runs[label][0]["closure_its"]
                row[f"stages_{label}"] = runs[label][0]["stages"]
            row.update({q: _moved(after, before, q) for q in ("absorbed", "max_u", "center_u")})
            row["shapes"] = f"{before['shape']} / {after['shape']}"
            row["regimes"] = f"{before['regime']} / {after['regime']}"
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def baseline_table(rows: list[dict]) -> str:
    lines = ["| case | material | solve before / after (s), median | ratio | CPU before / after (s) | ratio "
             "| steps | Newton its per stage (factorisations) before / after | closure its before / after "
             "| moved: absorbed, max u, centre u | shape | regime |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['material']} | {r['wall_before']:.2f} / {r['wall_after']:.2f} "
            f"| {r['wall_before'] / r['wall_after']:.1f}x | {r['cpu_before']:.2f} / {r['cpu_after']:.2f} "
            f"| {r['cpu_before'] / r['cpu_after']:.1f}x | {r['steps_before']} / {r['steps_after']} "
            f"| {r['newton_before']} = {r['newton_before'] / r['stages_before']:.1f} ({r['factor_before']}) "
            f"/ {r['newton_after']} = {r['newton_after'] / r['stages_after']:.1f} ({r['factor_after']}) "
            f"| {r['closure_before']} / {r['closure_after']} "
            f"| {100 * r['absorbed']:.2g}%, {100 * r['max_u']:.2g}%, {100 * r['center_u']:.2g}% | {r['shapes']} "
            f"| {r['regimes']} |")
    return "\n".join(lines)


_STARTUP_PROBE = """
import importlib, json, sys, time, tempfile
t0 = time.perf_counter()
from pathlib import Path
from dropswell.run.runner import build_summary
from dropswell.run.outputs import write_fields, write_profiles, write_summary, write_timeseries
from hierarchy.case import read_case
from hierarchy.classify import classify
model = sys.argv[1]
module = importlib.import_module({"fv1d": "reduced.fv1d", "fv2d": "reduced.fv2d"}[model])  # (its compile_kernels too)
t_import = time.perf_counter()
compile_time = module.compile_kernels() if hasattr(module, "compile_kernels") else 0.0
t_compile = time.perf_counter()
case = read_case("seed-disc")
grid_s = 0.0
if model == "fv2d":
    g0 = time.perf_counter()
    module.make_grid(module.problem_from_case(case))
    grid_s = time.perf_counter() - g0
t_grid = time.perf_counter()
result = module.solve(case)
summary = build_summary(result, classify(case))
t_solve = time.perf_counter()
out = Path(tempfile.mkdtemp())
write_summary(summary, out); write_timeseries(result, out); write_profiles(result.profiles, out)
t_csv = time.perf_counter()
write_fields(result, out)
t_xdmf = time.perf_counter()
from dropswell.run.figures import plot_run
plot_run(result, out)
t_fig = time.perf_counter()
print(json.dumps({"imports": t_import - t0, "numba_cache_load": t_compile - t_import, "influence_matrix": grid_s,
                  "solve": t_solve - t_grid, "wall_time_s": result.wall_time_s, "csv_json": t_csv - t_solve,
                  "xdmf": t_xdmf - t_csv, "figures": t_fig - t_xdmf, "total_in_process": t_fig - t0}))
"""


def whole_process(repo: Path, model: str, repeat: int = 3) -> dict:
    """``dropswell run seed-disc --model MODEL --out DIR``: process start to files, median of ``repeat``."""
    env = dict(os.environ, PYTHONPATH=str(repo))
    exe = [sys.executable, "-m", "dropswell.cli", "run", "seed-disc", "--model", model, "--quiet"]
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat + 1):  # the first one warms the caches (numba, influence matrix)
            start = time.perf_counter()
            res = subprocess.run([*exe, "--out", str(Path(tmp) / f"run{i}")], capture_output=True, text=True,
                                 env=env, cwd=str(repo))
            elapsed = time.perf_counter() - start
            if res.returncode != 0:
                raise RuntimeError(f"dropswell run failed in {repo}: {res.stderr.strip()[-300:]}")
            if i:
                times.append(elapsed)
    parts = _probe(repo, _STARTUP_PROBE, [model])
    return {"model": model, "median_s": _median(times), "runs_s": times, "parts": parts}


def startup_table(results: list[tuple[str, dict]]) -> str:
    keys = ("imports", "numba_cache_load", "influence_matrix", "solve", "csv_json", "xdmf", "figures")
    lines = ["| checkout | model | process start to files (s), median of 3 | " + " | ".join(keys) + " |",
             "|---|---|---|" + "---|" * len(keys)]
    for label, r in results:
        lines.append(f"| {label} | {r['model']} | {r['median_s']:.2f} ({', '.join(f'{t:.2f}' for t in r['runs_s'])}) | "
                     + " | ".join(f"{r['parts'].get(k, 0.0):.2f}" for k in keys) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--contact", choices=["preset", "puddle", "continuous", "bath"], default="preset")
    parser.add_argument("--no-compile", action="store_true", help="skip the cold-compile subprocesses")
    parser.add_argument("--baseline", default=None, metavar="DIR",
                        help="a checkout of the code to compare with (before/after table, side by side in one run)")
    parser.add_argument("--materials", default=",".join(MATERIALS), help="with --baseline: published,calibrated")
    parser.add_argument("--startup", action="store_true",
                        help="whole-process time of `dropswell run seed-disc` (fv2d and fv1d) and its parts")
    args = parser.parse_args(argv)
    info = machine()
    print(f"machine: {info['cpus']} CPUs, {info['model']}; date {info['date']}; load {info['load']:.2f}")
    overrides = [] if args.contact == "preset" else [f'train.contact="{args.contact}"']
    if args.startup:
        results = []
        for model in ("fv2d", "fv1d"):
            if args.baseline:
                results.append(("before", whole_process(Path(args.baseline), model)))
            results.append(("after" if args.baseline else "this", whole_process(REPO, model)))
        print(startup_table(results))
        print(f"load after: {os.getloadavg()[0]:.2f}")
        return 0
    if args.baseline:
        rows = compare_with_baseline(Path(args.baseline), args.cases.split(","), args.materials.split(","),
                                     args.repeat, overrides)
        print(baseline_table(rows))
        print(f"load after: {os.getloadavg()[0]:.2f}")
        return 0
    if not args.no_compile:
        ct = compile_times()
        print(f"compile: cold {ct['cold']['compile_s']:.1f} s, from cache {ct['cold-then-cached']['compile_s']:.2f} s, "
              f"default cache {ct['default-cache']['compile_s']:.2f} s (import {ct['default-cache']['import_s']:.2f} s)")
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
