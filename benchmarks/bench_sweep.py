"""Benchmark of the sweep machinery and the default regime map.

    python benchmarks/bench_sweep.py [--quick]

1. ``dropswell regime-map`` on defaults, process start to files, with 1 and 2
   workers (fresh output directories, warm numba caches): wall time and points
   per second.
2. Sweep throughput, local process pool against Dask (LocalCluster of worker
   processes), for (a) a no-op stand-in model (pure per-task overhead: case
   resolution, summary with level 0's classification, store write) and (b) a
   level-1 (fv1d) sweep of the seed-disc layer with puddle contact.

Prints a Markdown table (machine, date, load) for docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

NOOP = '''
import numpy as np
from hierarchy.results import RunResult

def simulate(case, options=None):
    times = np.array([0.0, case.run.duration])
    zero = np.zeros(2)
    return RunResult(model="noop", model_note="no-op", case=case, times=times, center_displacement=zero,
                     max_displacement=zero, absorbed_volume=zero, puddle_volume=zero, wet=zero, profiles={},
                     final_mean_J=1.0, final_min_J=1.0, final_max_J=1.0, train_end_max_displacement=0.0,
                     temporal_regime="quantized", shape="uniform", wall_time_s=0.0, compile_time_s=0.0, steps=1)
'''


def machine() -> dict:
    model = ""
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": model, "python": platform.python_version(),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_before": os.getloadavg()[0]}


def regime_map_run(workers: int, extra=()) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "regime-map", "--out", tmp, "--workers",
                               str(workers), "--json", *extra], capture_output=True, text=True, cwd=REPO)
        wall = time.perf_counter() - started
        if proc.returncode:
            raise RuntimeError(proc.stderr)
        result = json.loads(proc.stdout)
    points = result["temporal_points"] + result["geometric_points"] + 2  # + the two experiments
    return {"workers": workers, "wall_s": wall, "points": points, "points_per_s": points / wall}


def sweep_throughput(model: str, axes: dict, executor: str, workers: int, base="seed-disc", overrides=()) -> dict:
    from dropswell.sweeps import make_sweep, run_sweep

    sweep = make_sweep(base, model, axes, base_overrides=overrides)
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        ds, stats = run_sweep(sweep, tmp, executor=executor, workers=workers, progress=False)
        wall = time.perf_counter() - started
    n = stats.points
    solve = float(ds["wall_time_s"].sum()) if "wall_time_s" in ds else 0.0
    return {"model": model, "executor": executor, "workers": workers, "points": n, "wall_s": wall,
            "points_per_s": n / wall, "solver_s_total": solve,
            "overhead_ms_per_point": 1e3 * (wall * workers - solve) / n}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer points (for a smoke run)")
    args = parser.parse_args(argv)
    info = machine()
    # warm the numba caches of both models (a first run on a fresh checkout compiles)
    regime_map_run(2, ["--periods", "1 s", "10 s", "2", "--volumes", "1 uL", "10 uL", "2",
                       "--thickness-ratios", "1", "1", "1", "--width-ratios", "20", "20", "1"])
    maps = [] if args.quick else [regime_map_run(1), regime_map_run(2)]

    with tempfile.TemporaryDirectory() as module_dir:
        Path(module_dir, "bench_noop_model.py").write_text(NOOP)
        sys.path.insert(0, module_dir)
        os.environ["PYTHONPATH"] = os.pathsep.join([module_dir, str(REPO), os.environ.get("PYTHONPATH", "")])
        n_noop = 24 if args.quick else 96
        noop_axes = {"train.period": {"start": "1 s", "stop": "100 s", "num": n_noop, "spacing": "log"}}
        n_fv1d = 8 if args.quick else 48
        fv1d_axes = {"train.period": {"start": "1 s", "stop": "1000 s", "num": n_fv1d, "spacing": "log"}}
        fv1d_set = ("train.contact=\"puddle\"", "train.count=6", "run.output_times=[]", "run.duration=\"1 h\"")
        sweeps = []
        for executor, workers in (("local", 1), ("local", 2), ("dask", 2)):
            sweeps.append(sweep_throughput("bench_noop_model:simulate", noop_axes, executor, workers))
        for executor, workers in (("local", 1), ("local", 2), ("dask", 2)):
            sweeps.append(sweep_throughput("fv1d", fv1d_axes, executor, workers, overrides=fv1d_set))

    info["load_after"] = os.getloadavg()[0]
    print(f"machine: {info['nproc']} cores, {info['cpu']}, Python {info['python']}; {info['date']}; "
          f"load average before {info['load_before']:.1f}, after {info['load_after']:.1f}\n")
    if maps:
        print("| regime map (defaults) | workers | wall, process start to files (s) | points | points/s |")
        print("|---|---|---|---|---|")
        for m in maps:
            print(f"| default | {m['workers']} | {m['wall_s']:.1f} | {m['points']} | {m['points_per_s']:.2f} |")
        print(f"\nspeed-up 1 -> 2 workers: {maps[0]['wall_s'] / maps[1]['wall_s']:.2f}x\n")
    print("| sweep | executor | workers | points | wall (s) | points/s | solver time, all points (s) | "
          "overhead per point (ms, worker-time - solver) |")
    print("|---|---|---|---|---|---|---|---|")
    for s in sweeps:
        print(f"| {s['model'].split(':')[0]} | {s['executor']} | {s['workers']} | {s['points']} | {s['wall_s']:.2f} | "
              f"{s['points_per_s']:.1f} | {s['solver_s_total']:.2f} | {s['overhead_ms_per_point']:.0f} |")
    return {"machine": info, "regime_map": maps, "sweeps": sweeps}


if __name__ == "__main__":
    main()
