"""Benchmark of the level-1 column (fv1d) on the seed-disc train with a puddle.

One run of this script reports, for ``seed-disc`` with ``contact = "puddle"``
(28 droplets of 10 uL on a 1 mm layer, 7 min):

* the default-resolution displacement against a 4x refined run (goal: within 0.5%);
* the warm solve time (kernel only, excluding compilation; median of repeats)
  and the whole ``solve()`` call (goal: <= 20 ms);
* the compile time in a fresh process with an empty numba cache, and the load
  time from the on-disk cache in another fresh process;
* the FiPy twin's time at the same resolution, and the ratio (goal: >= 100x);
* ``dropswell run seed-disc --model fv1d`` from process start to files written,
  warm cache (goal: <= 3 s).

Usage: ``python benchmarks/bench_fv1d.py [--json] [--repeats N] [--skip-fipy]``.
The numba cache of the cold-compile measurement goes to a temporary
directory (``NUMBA_CACHE_DIR``) so the shared cache is left alone.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

PUDDLE = ['train.contact="puddle"']
CHILD = """
import time
t0 = time.perf_counter()
import reduced.fv1d as fv1d
t1 = time.perf_counter()
c = fv1d.compile_kernels()
print(t1 - t0, c)
"""


def machine() -> dict:
    model = ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        model = next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")), "")
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": model, "python": platform.python_version(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def fresh_process_compile(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, check=True)
    import_s, compile_s = (float(x) for x in out.stdout.split())
    return import_s, compile_s


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--skip-fipy", action="store_true")
    args = parser.parse_args(argv)

    from hierarchy.case import read_case
    from reduced import fv1d

    report = {"machine": machine(), "case": "seed-disc, contact = puddle"}
    with tempfile.TemporaryDirectory() as cache:
        _, cold = fresh_process_compile(cache)
        import_s, warm_load = fresh_process_compile(cache)
    report["compile_cold_s"] = cold
    report["compile_cached_load_s"] = warm_load
    report["import_reduced_fv1d_s"] = import_s

    case = read_case("seed-disc", PUDDLE)
    fv1d.compile_kernels()
    solves, calls = [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = fv1d.solve(case)
        calls.append(time.perf_counter() - start)
        solves.append(result.wall_time_s)
    report["solve_warm_ms_median"] = 1e3 * statistics.median(solves)
    report["solve_warm_ms_min"] = 1e3 * min(solves)
    report["simulate_call_ms_median"] = 1e3 * statistics.median(calls)
    report["steps"] = result.steps
    report["cells"] = result.diagnostics["cells"]
    report["newton_iterations"] = result.diagnostics["newton_iterations"]
    report["displacement_m"] = float(result.center_displacement[-1])
    report["mass_balance_error"] = result.mass_balance_error
    report["temporal_regime"] = result.temporal_regime

    fine = fv1d.solve(read_case("seed-disc", PUDDLE + ["numerics.resolution=4", "numerics.time_tolerance=2e-5"]))
    report["displacement_4x_refined_m"] = float(fine.center_displacement[-1])
    report["relative_difference_to_4x"] = float(result.center_displacement[-1] / fine.center_displacement[-1] - 1.0)
    report["train_end_relative_difference_to_4x"] = float(
        result.train_end_max_displacement / fine.train_end_max_displacement - 1.0)

    if not args.skip_fipy:
        from reduced import fipy_twin

        start = time.perf_counter()
        twin = fipy_twin.solve(case)
        report["fipy_s"] = time.perf_counter() - start
        report["fipy_solve_s"] = twin.wall_time_s
        report["fipy_steps"] = twin.steps
        report["fipy_relative_difference"] = float(twin.center_displacement[-1] / result.center_displacement[-1] - 1.0)
        report["speedup_vs_fipy"] = twin.wall_time_s / (1e-3 * report["solve_warm_ms_median"])

    with tempfile.TemporaryDirectory() as out_dir:
        start = time.perf_counter()
        subprocess.run(["dropswell", "run", "seed-disc", "--model", "fv1d", "--set", PUDDLE[0], "--out", out_dir],
                       check=True, capture_output=True)
        report["dropswell_run_s"] = time.perf_counter() - start

    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for key, value in report.items():
            print(f"{key:36s} {value}")
    return report


if __name__ == "__main__":
    main()
