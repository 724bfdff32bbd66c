"""Behaviour check: run the seed cases, the experiment presets and the default
regime map into a directory, and compare two such directories file by file.

    python benchmarks/compare_outputs.py run DIR [--fe] [--workers N]
    python benchmarks/compare_outputs.py compare BEFORE AFTER

Runs (each through the command line, as a user runs them): seed-disc and
seed-cylinder with the published and the calibrated material at fv1d and fv2d
(and fe at numerics.resolution=0.5 with ``--fe``), the experiment presets
(phadnis-film, phadnis-cylinder) at fv2d, and ``dropswell regime-map`` on its
defaults. ``compare`` checks summary.json's numbers, timeseries.csv,
profiles.csv, regime_map.csv and every variable and attribute of regime_map.nc. Tolerance:
exactly 0 for the reduced models and the map (the same arithmetic must give the
same bits), 1e-12 relative for the fe (its sparse direct solver may order
sums differently between library builds). Timings (wall, compile, CPU, the fe run's
assembly/solve/setup timers, a map run's elapsed seconds), paths and dates are not compared. Exit 1 when anything differs.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

SEEDS = ("seed-disc", "seed-cylinder")
MATERIALS = {"published": "pdms33-hexane", "calibrated": "pdms33-hexane-calibrated"}
EXPERIMENTS = ("phadnis-film", "phadnis-cylinder")
FE_TOLERANCE = 1e-12
# run-dependent entries of summary.json: timings, where the files went, when
TIMING_SUFFIXES = ("elapsed_s", "wall_time_s", "compile_time_s")  # the dataset's run times
SKIPPED = ("wall_time_s", "compile_time_s", "cpu_time_s", "out", "created", "date", "files", "elapsed_s", "time_s_wall",
           "assembly_s", "linear_solve_s", "rest_s", "setup_s")  # the fe run's own timers (diagnostics)


def runs(fe: bool):
    """(directory name, dropswell arguments) of every run."""
    models = ("fv1d", "fv2d") + (("fe",) if fe else ())
    for case in SEEDS:
        for label, material in MATERIALS.items():
            for model in models:
                extra = ["--set", "numerics.resolution=0.5"] if model == "fe" else []
                yield f"{case}-{label}-{model}", ["run", case, "--model", model, "--set", f"material.preset={material}"] + extra
    for case in EXPERIMENTS:
        yield f"{case}-fv2d", ["run", case, "--model", "fv2d"]


def command() -> list[str]:
    script = Path(sys.executable).with_name("dropswell")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dropswell"]


def run_all(out: Path, fe: bool, workers: int) -> int:
    out.mkdir(parents=True, exist_ok=True)
    failed = 0
    for name, arguments in runs(fe):
        print(f"run {name}", flush=True)
        failed += subprocess.run(command() + arguments + ["--out", str(out / name), "--quiet"]).returncode != 0
    print("regime-map", flush=True)
    failed += subprocess.run(command() + ["regime-map", "--out", str(out / "regime-map"), "--quiet",
                                           "--workers", str(workers)]).returncode != 0
    return 1 if failed else 0


def close(a, b, rel: float) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if rel == 0 or not (isinstance(a, (int, float)) and isinstance(b, (int, float))):
        return a == b
    return abs(a - b) <= rel * max(abs(a), abs(b))


def number(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def walk(a, b, where: str, rel: float, found: list):
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key in SKIPPED:
                continue
            if key not in a or key not in b:
                found.append(f"{where}.{key}: only in {'after' if key in b else 'before'}")
            else:
                walk(a[key], b[key], f"{where}.{key}", rel, found)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            found.append(f"{where}: {len(a)} against {len(b)} entries")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{where}[{i}]", rel, found)
    elif not close(a, b, rel):
        found.append(f"{where}: {a!r} against {b!r}")


def compare_csv(a: Path, b: Path, rel: float, found: list):
    with open(a, newline="") as fa, open(b, newline="") as fb:
        ra, rb = list(csv.reader(fa)), list(csv.reader(fb))
    if len(ra) != len(rb):
        found.append(f"{a.name}: {len(ra)} against {len(rb)} rows")
    for i, (x, y) in enumerate(zip(ra, rb)):
        walk([number(v) for v in x], [number(v) for v in y], f"{a.name}[{i}]", rel, found)


def compare_dataset(a: Path, b: Path, found: list):
    import numpy as np
    import xarray as xr

    with xr.open_dataset(a) as da, xr.open_dataset(b) as db:
        walk(dict(da.attrs), dict(db.attrs), f"{a.name}.attrs", 0.0, found)
        for name in sorted(set(da.variables) | set(db.variables)):
            if name.endswith(TIMING_SUFFIXES):
                continue
            if name not in da.variables or name not in db.variables:
                found.append(f"{a.name}:{name}: in one only")
                continue
            va, vb = da[name].values, db[name].values
            same = va.shape == vb.shape and (np.array_equal(va, vb, equal_nan=va.dtype.kind == "f")
                                              if va.dtype.kind in "fc" else np.array_equal(va, vb))
            if not same:
                found.append(f"{a.name}:{name}: values differ")


def compare_all(before: Path, after: Path) -> int:
    found: list[str] = []
    compared = 0
    for old in sorted(before.iterdir()):
        new = after / old.name
        if not new.is_dir():
            found.append(f"{old.name}: missing in {after}")
            continue
        rel = FE_TOLERANCE if old.name.endswith("-fe") else 0.0
        for file in ("summary.json", "timeseries.csv", "profiles.csv", "regime_map.csv", "regime_map.nc"):
            if not (old / file).exists():
                continue
            if not (new / file).exists():
                found.append(f"{old.name}/{file}: missing")
                continue
            compared += 1
            here: list[str] = []
            if file.endswith(".json"):
                walk(json.loads((old / file).read_text()), json.loads((new / file).read_text()), file, rel, here)
            elif file.endswith(".csv"):
                compare_csv(old / file, new / file, rel, here)
            else:
                compare_dataset(old / file, new / file, here)
            found.extend(f"{old.name}/{line}" for line in here)
    for line in found[:200]:
        print(line)
    print(f"{compared} files compared, {len(found)} differences")
    return 1 if found else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="verb", required=True)
    r = sub.add_parser("run")
    r.add_argument("out", type=Path)
    r.add_argument("--fe", action="store_true", help="also the fe runs (numerics.resolution=0.5; minutes)")
    r.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="regime-map workers")
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.verb == "run":
        return run_all(args.out, args.fe, args.workers)
    return compare_all(args.before, args.after)


if __name__ == "__main__":
    raise SystemExit(main())
