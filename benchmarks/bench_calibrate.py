"""Benchmark of `dropswell calibrate`: a 3-parameter fit (D, chi, G; Hong drained) to the
paper's observations (docs/data/phadnis2018.toml, fv2d stretches, fv1d absorption times),
first with an empty run store, then again with the warm store (every run reused).

    python benchmarks/bench_calibrate.py [OUT_DIR]

Prints the two wall times (process start to result), the CPU time of the process tree, the run
counts and the load average (1 min, from os.getloadavg) before and after each run; the figures of
docs/performance.md come from this script.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VARY = "material.diffusivity=1e-10:1e-7,material.chi=0:1.5,material.shear_modulus=1e4:1e6"


def run(out: Path) -> tuple[float, dict]:
    """Wall time and result of one command; the CPU time of the process tree goes in result["cpu_s"]."""
    import resource

    import os

    load_before = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "calibrate", str(ROOT / "docs/data/phadnis2018.toml"),
                           "--vary", VARY, "--workers", "2", "--out", str(out), "--json"],
                          capture_output=True, text=True, cwd=ROOT, check=False)
    elapsed = time.perf_counter() - started
    if proc.returncode not in (0,):
        raise SystemExit(proc.stderr[-2000:])
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = json.loads(proc.stdout)
    result["cpu_s"] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    result["load"] = (load_before, os.getloadavg()[0])
    return elapsed, result


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("bench-calibrate")
    shutil.rmtree(out, ignore_errors=True)
    cold, result = run(out)
    warm, again = run(out)
    print(f"cold store: {cold:.1f} s wall, {result['cpu_s']:.1f} s CPU ({result['forward_runs']['computed']} runs computed), status {result['status']}, "
          f"chi-square {result['chi_square']:.3g}, load average {result['load'][0]:.1f} -> {result['load'][1]:.1f}")
    print(f"warm store: {warm:.1f} s wall, {again['cpu_s']:.1f} s CPU ({again['forward_runs']['computed']} computed, {again['forward_runs']['reused']} reused), load average {again['load'][0]:.1f} -> {again['load'][1]:.1f}")
    for name, p in result["parameters"].items():
        print(f"  {name} = {p['value']:.4g} ci95 {p['ci95']} profile {p.get('ci95_profile')} "
              f"open {p.get('ci95_profile_open')}")
    print("  warnings:", result["warnings"])


if __name__ == "__main__":
    main()
