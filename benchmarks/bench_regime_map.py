"""Today's regime map against the new one, side by side in one run.

    python benchmarks/bench_regime_map.py [--old-ref main] [--new-ref HEAD] [--json out.json]

Both versions are checked out as temporary git worktrees (so both start with a cold numba
cache: the first run of each is "cold", the second "warm"), and each run is the default
``dropswell regime-map`` as a fresh process with an empty ``--out``: process start to files.
Reported per run: wall time, CPU time of the process and its workers, and the map's size
(temporal points, geometric runs, effective resolution from ``--json``). The two versions
alternate (old cold, new cold, old warm, new warm) so load changes hit both alike.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def machine() -> dict:
    return {"python": sys.version.split()[0], "platform": platform.platform(), "cpus": os.cpu_count(),
            "load_average": os.getloadavg(), "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def checkout(ref: str, where: Path) -> Path:
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(where), ref], check=True,
                   capture_output=True)
    return where


def run_map(tree: Path, out: Path, extra=()) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), COLUMNS="100")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "dropswell.cli", "regime-map", "--out", str(out), "--json", "--quiet",
                           *extra], env=env, cwd=str(tree), capture_output=True, text=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    record = {"wall_s": round(wall, 2), "cpu_s": round(after.ru_utime + after.ru_stime - before.ru_utime
                                                       - before.ru_stime, 2),
              "exit": done.returncode, "load_average_after": os.getloadavg()}
    if done.returncode != 0:
        record["stderr"] = done.stderr[-2000:]
        return record
    summary = json.loads(done.stdout)
    record["temporal_points"] = summary.get("temporal_points")
    record["geometric_runs"] = summary.get("geometric_runs", summary.get("geometric_points"))
    record["geometric_effective_resolution"] = summary.get("geometric_effective_resolution")
    record["files"] = sorted(p.name for p in out.iterdir() if p.is_file())
    return record


def batch_overhead(points: int = 256, repeats: int = 3) -> dict:
    """Machinery per level-1 point: one batch call (one numba thread) against the sum of the
    single-run kernel calls (``reduced.fv1d._solve``'s ``wall_time_s``, the compiled call alone)
    on the same problems, interleaved ``repeats`` times; the median of the differences."""
    import numba
    import numpy as np

    sys.path.insert(0, str(REPO))
    from dropswell.maps.regime_map import RegimeMapOptions, temporal_base_case
    from reduced import fv1d, fv1d_batch

    numba.set_num_threads(1)
    base = temporal_base_case(RegimeMapOptions())
    side = int(round(points ** 0.5))
    grid = np.meshgrid(np.geomspace(0.3, 3e4, side), np.geomspace(1e-9, 1e-7, side), indexing="ij")
    periods, volumes = grid[0].ravel(), grid[1].ravel()
    fv1d_batch.compile_batch()
    fv1d.compile_kernels()
    rows = []
    for _ in range(repeats):
        started = time.perf_counter()
        fv1d_batch.run_batch(base, periods, volumes)
        batch = time.perf_counter() - started
        kernels = sum(fv1d._solve(p).wall_time_s for p in fv1d_batch.column_problems(base, periods, volumes))
        rows.append((batch, kernels))
    started = time.perf_counter()
    fv1d_batch.column_problems(base, periods, volumes)
    prepare = (time.perf_counter() - started) / periods.size * 1e3
    overhead = sorted((b - k) / periods.size * 1e3 for b, k in rows)
    return {"points": int(periods.size), "batch_s": [round(b, 3) for b, _ in rows],
            "single_kernels_s": [round(k, 3) for _, k in rows],
            "overhead_ms_per_point_median": round(overhead[len(overhead) // 2], 3),
            "overhead_ms_per_point_all": [round(o, 3) for o in overhead],
            "problem_building_ms_per_point": round(prepare, 3),
            "kernel_ms_per_point_median": round(sorted(k for _, k in rows)[len(rows) // 2] / periods.size * 1e3, 3)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old-ref", default="main", help="git ref of today's map (default: %(default)s)")
    parser.add_argument("--new-ref", default="HEAD", help="git ref of the new map (default: %(default)s)")
    parser.add_argument("--json", default=None, help="write the results here too")
    parser.add_argument("--overhead-only", action="store_true", help="only the batch machinery per point")
    args = parser.parse_args(argv)
    results = {"machine": machine(), "old_ref": args.old_ref, "new_ref": args.new_ref, "runs": []}
    results["batch_overhead"] = batch_overhead()
    print(json.dumps(results["batch_overhead"]), flush=True)
    if args.overhead_only:
        print(json.dumps(results, indent=2))
        return 0
    with tempfile.TemporaryDirectory(prefix="bench-regime-map-") as tmp:
        tmp = Path(tmp)
        trees = {"old": checkout(args.old_ref, tmp / "old"), "new": checkout(args.new_ref, tmp / "new")}
        try:
            for cache in ("cold", "warm"):
                for version, tree in trees.items():
                    record = run_map(tree, tmp / f"out-{version}-{cache}")
                    record.update(version=version, cache=cache)
                    print(json.dumps(record), flush=True)
                    results["runs"].append(record)
        finally:
            for tree in trees.values():
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                               capture_output=True)
    results["machine"]["load_average_end"] = os.getloadavg()
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
