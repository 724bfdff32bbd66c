"""Benchmark of the level-3 FE (fullfe) on the seed cases.

    python benchmarks/bench_fe.py [--resolution 1.0] [--materials published,calibrated]
                                  [--contacts continuous,puddle] [--cases seed-disc,seed-cylinder]
    python benchmarks/bench_fe.py --baseline /tmp/fe-base[,/tmp/fe-other] [--repeat 1] [--refine] [--save DIR]
    python benchmarks/bench_fe.py --refine [--save DIR]

Every row (case x material x contact) is solved in a fresh subprocess
(``PYTHONPATH`` = the checkout), so that two checkouts can be timed side by
side in one invocation: ``--baseline DIR`` (a checkout of the code to compare
with, e.g. ``git worktree add --detach /tmp/fe-base <commit>``; several,
comma-separated: one table against each, from the same runs) runs every row
with both, alternating, ``--repeat`` times each (every checkout first runs a
small case, so that no row carries numba's compilation), and the table gives both wall
times (median; process CPU time too, less sensitive to other jobs), their
ratio, the steps, Newton iterations and LU factorisations of each, and how far
every output moved: absorbed volume, centre and maximum displacement
(largest relative difference over every instant at which both runs have a row
from 10 s on: the arrivals, the output times, the train's end) and the top
profiles at the output times (largest difference of the current height,
relative to the largest displacement then). ``--refine`` compares each row
with the same checkout at twice the resolution in the same way (with
``--baseline``: in the same invocation, after the side-by-side rows, reusing
their runs at the given resolution). ``--save DIR``
keeps every run's JSON (time series, profiles, counters) for later comparisons
(``--compare A.json B.json``).

Prints one JSON line per run and a Markdown table (machine, date, load) for
docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_fv2d import _median, machine  # noqa: E402

MATERIALS = {"published": "pdms33-hexane", "calibrated": "pdms33-hexane-calibrated"}
FROM_S = 10.0  # outputs are compared from this instant on (the wetting ramp and the first droplet before)

_PROBE = """
import json, sys, time
import numpy as np
t0 = time.perf_counter()
c0 = time.process_time()
import fullfe
import hierarchy.case
from hierarchy.errors import SolverError
t_import = time.perf_counter() - t0
# the names of checkouts before the one-name-each renames (load_case, fullfe.simulate) too
read_case = getattr(hierarchy.case, "read_case", None) or hierarchy.case.load_case
solve = getattr(fullfe, "solve", None) or fullfe.simulate
case = read_case(sys.argv[1], overrides=sys.argv[2:])
start, cpu = time.perf_counter(), time.process_time()
try:
    res = solve(case)
    ok, error = True, None
except SolverError as exc:
    res, ok, error = exc.state, False, str(exc)
wall, cpu = time.perf_counter() - start, time.process_time() - cpu
d = res.diagnostics
out = {"ok": ok, "error": error, "wall": wall, "cpu": cpu, "import_s": t_import,
       "times": res.times.tolist(), "absorbed": res.absorbed_volume.tolist(),
       "max_u": res.max_displacement.tolist(), "center_u": res.center_displacement.tolist(),
       "puddle": res.puddle_volume.tolist(),
       "profiles": {repr(float(t)): [np.asarray(p[0]).tolist(), np.asarray(p[1]).tolist()]
                    for t, p in res.profiles.items()},
       "balance": res.mass_balance_error, "shape": res.shape, "regime": res.temporal_regime,
       "instability": res.instability is not None,
       **{k: d.get(k) for k in ("dofs", "steps", "rejected_steps", "newton_cuts", "newton_iterations",
                                "factorizations", "assembly_s", "linear_solve_s", "rest_s", "setup_s",
                                "puddle_emptied_at_s")}}
print(json.dumps(out, default=float))
"""


def probe(repo: Path, case: str, overrides: list[str]) -> dict:
    """One run of ``case`` with ``overrides`` by the checkout ``repo``, in a fresh process."""
    env = dict(os.environ, PYTHONPATH=str(repo))
    res = subprocess.run([sys.executable, "-c", _PROBE, case, *overrides], capture_output=True, text=True, env=env,
                         cwd=str(repo))
    if res.returncode != 0:
        raise RuntimeError(f"probe in {repo} failed: {res.stderr.strip().splitlines()[-3:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def row_overrides(material: str, contact: str, resolution: float) -> list[str]:
    return [f'material.preset="{MATERIALS[material]}"', f'train.contact="{contact}"',
            f"numerics.resolution={resolution}"]


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> float:
    """The largest distance of ``points`` (n, 2) from the polyline ``line`` (m, 2)
    (the top profile, then down the side: not a function of r, so no interpolation)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.einsum("pmk,mk->pm", points[:, None, :] - a[None], ab) / np.maximum(np.einsum("mk,mk->m", ab, ab), 1e-300)
    foot = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return float(np.max(np.min(np.linalg.norm(points[:, None, :] - foot, axis=2), axis=1)))


def moved(a: dict, b: dict) -> dict:
    """Largest relative differences of ``a`` against ``b`` (the reference) from ``FROM_S`` on,
    at the instants both have (and the profiles at the common output times)."""
    ta, tb = np.asarray(a["times"]), np.asarray(b["times"])
    common = [t for t in tb if t >= FROM_S and np.min(np.abs(ta - t)) <= 1e-9 * max(1.0, t)]
    ia = [int(np.argmin(np.abs(ta - t))) for t in common]
    ib = [int(np.argmin(np.abs(tb - t))) for t in common]
    out = {"instants": len(common)}
    for name in ("absorbed", "max_u", "center_u"):
        x, y = np.asarray(a[name])[ia], np.asarray(b[name])[ib]
        rel = np.abs(x - y) / np.maximum(np.abs(y), 1e-300)
        k = int(np.argmax(rel)) if rel.size else 0
        out[name] = float(rel[k]) if rel.size else float("nan")
        out[f"{name}_at"] = float(common[k]) if rel.size else float("nan")
    profile = 0.0
    for key, (rb, zb) in b["profiles"].items():
        if key not in a["profiles"] or float(key) < FROM_S:
            continue
        ra, za = (np.asarray(v) for v in a["profiles"][key])
        rb, zb = np.asarray(rb), np.asarray(zb)
        i = int(np.argmin(np.abs(tb - float(key))))
        scale = max(abs(b["max_u"][i]), 1e-300)
        if ra.shape != rb.shape:  # another mesh: the distance of the reference's points from the other curve
            gap = _distance_to_polyline(np.stack([rb, zb], axis=1), np.stack([ra, za], axis=1))
        else:
            gap = max(float(np.max(np.abs(za - zb))), float(np.max(np.abs(ra - rb))))
        profile = max(profile, gap / scale)
    out["profile"] = profile
    return out


def _save(save: Path | None, name: str, result: dict) -> None:
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        (save / f"{name}.json").write_text(json.dumps(result))


def warm_up(repos: list[Path]) -> None:
    """A small run by every checkout (numba compiles and caches its kernels on the first call)."""
    for repo in repos:
        probe(repo, "seed-cylinder", ["numerics.resolution=0.3", "run.duration=2 s", "run.output_times=[]"])


def side_by_side(baselines: list[Path], rows: list[tuple[str, str, str]], resolution: float, repeat: int,
                 save: Path | None) -> tuple[list[list[dict]], dict]:
    """Every checkout on every row, alternating, one subprocess per run: one
    table row per baseline against this checkout, and this checkout's runs by row."""
    tables: list[list[dict]] = [[] for _ in baselines]
    labels = [f"before{i}" if i else "before" for i in range(len(baselines))]
    ours = {}
    for case, material, contact in rows:
        overrides = row_overrides(material, contact, resolution)
        runs = {label: [] for label in (*labels, "after")}
        for k in range(repeat):
            for label, repo in (*zip(labels, baselines), ("after", REPO)):
                result = probe(repo, case, overrides)
                runs[label].append(result)
                _save(save, f"{label}-{case}-{material}-{contact}-res{resolution:g}-{k}", result)
        ours[(case, material, contact)] = runs["after"][0]
        for table, label, repo in zip(tables, labels, baselines):
            row = {"case": case, "material": material, "contact": contact, "baseline": str(repo)}
            for side, r in (("before", runs[label]), ("after", runs["after"])):
                row[f"wall_{side}"] = _median([x["wall"] for x in r])
                row[f"cpu_{side}"] = _median([x["cpu"] for x in r])
                for key in ("steps", "newton_iterations", "factorizations", "dofs", "ok", "balance", "shape"):
                    row[f"{key}_{side}"] = r[0][key]
            row["moved"] = moved(runs["after"][0], runs[label][0])
            print(json.dumps(row, default=float), flush=True)
            table.append(row)
    return tables, ours


def refine(rows: list[tuple[str, str, str]], resolution: float, save: Path | None,
           done: dict | None = None) -> list[dict]:
    """Every row at ``resolution`` against the same code at twice the resolution
    (``done``: runs at ``resolution`` already made, by row)."""
    table = []
    for case, material, contact in rows:
        a = (done or {}).get((case, material, contact)) or probe(REPO, case, row_overrides(material, contact, resolution))
        b = probe(REPO, case, row_overrides(material, contact, 2 * resolution))
        _save(save, f"res{resolution:g}-{case}-{material}-{contact}", a)
        _save(save, f"res{2 * resolution:g}-{case}-{material}-{contact}", b)
        row = {"case": case, "material": material, "contact": contact, "wall": a["wall"], "wall_fine": b["wall"],
               "dofs": a["dofs"], "dofs_fine": b["dofs"], "moved": moved(a, b)}
        print(json.dumps(row, default=float), flush=True)
        table.append(row)
    return table


def _moved_cells(m: dict) -> str:
    return (f"{100 * m['absorbed']:.3f}% | {100 * m['center_u']:.3f}% | {100 * m['max_u']:.3f}% "
            f"| {100 * m['profile']:.3f}%")


def side_by_side_table(rows: list[dict]) -> str:
    lines = ["| case | material | contact | wall before / after (s) | ratio | CPU before / after (s) | ratio "
             "| steps before / after | Newton its before / after | LU before / after "
             "| moved: absorbed | centre u | max u | profile |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['material']} | {r['contact']} | {r['wall_before']:.1f} / {r['wall_after']:.2f} "
            f"| **{r['wall_before'] / r['wall_after']:.1f}x** | {r['cpu_before']:.1f} / {r['cpu_after']:.2f} "
            f"| {r['cpu_before'] / r['cpu_after']:.1f}x | {r['steps_before']} / {r['steps_after']} "
            f"| {r['newton_iterations_before']} / {r['newton_iterations_after']} "
            f"| {r['factorizations_before']} / {r['factorizations_after']} | {_moved_cells(r['moved'])} |")
    return "\n".join(lines)


def refine_table(rows: list[dict]) -> str:
    lines = ["| case | material | contact | dofs / at x2 | wall / at x2 (s) "
             "| x2 moved: absorbed | centre u | max u | profile |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['material']} | {r['contact']} | {r['dofs']} / {r['dofs_fine']} "
                     f"| {r['wall']:.1f} / {r['wall_fine']:.1f} | {_moved_cells(r['moved'])} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=float, default=1.0)
    parser.add_argument("--cases", default="seed-disc,seed-cylinder")
    parser.add_argument("--materials", default=",".join(MATERIALS))
    parser.add_argument("--contacts", default="continuous,puddle")
    parser.add_argument("--baseline", default=None, metavar="DIR",
                        help="checkouts of the code to compare with, comma-separated (side by side, alternating, in one run)")
    parser.add_argument("--repeat", type=int, default=1, help="with --baseline: runs per row and checkout")
    parser.add_argument("--refine", action="store_true", help="each row against twice the resolution")
    parser.add_argument("--save", default=None, metavar="DIR", help="keep every run's JSON there")
    parser.add_argument("--compare", nargs=2, metavar=("A", "B"), help="outputs of saved run A against run B")
    args = parser.parse_args(argv)
    if args.compare:
        a, b = (json.loads(Path(p).read_text()) for p in args.compare)
        print(json.dumps(moved(a, b)))
        return 0
    info = machine()
    print(f"machine: {info['cpus']} CPUs, {info['model']}; date {info['date']}; load {info['load']:.2f}", flush=True)
    # contact outermost: the continuous rows first (the cheaper ones; a run stopped early has them all)
    rows = [(c, m, k) for k in args.contacts.split(",") for c in args.cases.split(",")
            for m in args.materials.split(",")]
    save = Path(args.save) if args.save else None
    if args.baseline:
        baselines = [Path(p) for p in args.baseline.split(",")]
        warm_up([*baselines, REPO])
        tables, ours = side_by_side(baselines, rows, args.resolution, args.repeat, save)
        for repo, table in zip(baselines, tables):
            print(f"against {repo}:")
            print(side_by_side_table(table))
        if args.refine:
            print(refine_table(refine(rows, args.resolution, save, ours)))
    elif args.refine:
        print(refine_table(refine(rows, args.resolution, save)))
    else:
        for case, material, contact in rows:
            result = probe(REPO, case, row_overrides(material, contact, args.resolution))
            _save(save, f"{case}-{material}-{contact}-res{args.resolution:g}", result)
            print(json.dumps({k: v for k, v in result.items()
                              if k not in ("times", "absorbed", "max_u", "center_u", "puddle", "profiles")},
                             default=float), flush=True)
    print(f"load after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
