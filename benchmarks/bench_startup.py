"""Whole-process time of one run: ``dropswell run seed-disc --model fv2d|fv1d``.

    python benchmarks/bench_startup.py [--repeat 3] [--models fv2d,fv1d]
    python benchmarks/bench_startup.py --baseline /tmp/oldmain   # e.g. git worktree add --detach /tmp/oldmain c9f3b08
    python benchmarks/bench_startup.py --no-figures   # also this checkout with run --no-figures

Each run is a fresh process, from process start to the files on disk (what a
user waits for), with warm caches: one untimed run per checkout and model
first (numba's on-disk cache, the influence-matrix cache, pint's definition
cache). The time is the median of ``--repeat`` runs; the CPU time of the
process (user + system, all its threads) is given beside it, less sensitive to
other jobs on a shared machine. With ``--baseline DIR`` the two checkouts run
alternately (old, new, old, new, ...) so that both see the same load of a
shared machine, and the table gives both medians and their ratio; ``--no-figures``
adds this checkout with ``dropswell run --no-figures`` ("nofig": what the two
figures cost) to the alternation.

Then one more run per checkout and model with a phase timer (the same command,
started through a small driver that wraps a few functions as their modules are
imported) gives where the time goes, in exclusive wall seconds:

* ``startup``: the interpreter before the command's first line (site, venv);
* ``imports``: every module import, wherever it happens;
* ``case``: parsing the case (``hierarchy.case.read_case``), ``units``: building
  the pint registry, ``level0``: ``hierarchy.classify.classify``;
* ``numba_load``: the dispatchers loading compiled kernels from the cache;
* ``influence``: the level-2 influence matrix (from its disk cache when warm);
* ``solve``: the model's ``solve`` without the three above;
* ``csv_json``, ``xdmf``, ``figures``: the files; ``other``: the rest.

The phase timer costs a little (a Python-level ``__import__``): its total is
printed beside the plain median. Only the main thread is timed.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# the console script `dropswell` does exactly this (dropswell.cli.entry; an older checkout: main)
_PLAIN = ("import sys\ntry:\n    from dropswell.cli import entry\nexcept ImportError:\n"
          "    from dropswell.cli import main\n    sys.exit(main())\nelse:\n    entry()")

# phase name -> (module, attribute path) of the functions the phase timer wraps
PHASES = {
    "case": [("hierarchy.case", "read_case")],
    "units": [("hierarchy.units", "registry")],
    "level0": [("hierarchy.classify", "classify")],
    "numba_load": [("numba.core.dispatcher", "Dispatcher.compile")],
    "influence": [("reduced.fv2d_elastic", "influence_matrix")],
    "solve": [("reduced.fv2d", "solve"), ("reduced.fv1d", "solve")],
    "csv_json": [("dropswell.run.outputs", "write_summary"), ("dropswell.run.outputs", "write_timeseries"),
                 ("dropswell.run.outputs", "write_profiles")],
    "xdmf": [("dropswell.run.outputs", "write_fields")],
    "figures": [("dropswell.run.figures", "plot_run")],
}

_DRIVER = r'''
import builtins, functools, importlib, json, os, sys, threading, time
START = time.perf_counter()
MAIN = threading.get_ident()
PHASES = json.loads(os.environ["BENCH_STARTUP_PHASES"])
CLOCK = time.thread_time if os.environ.get("BENCH_STARTUP_CLOCK") == "cpu" else time.perf_counter
totals = {name: 0.0 for name in ["imports", *PHASES]}
stack = []  # [name, start, time spent in timed children]

def timed(name, function):
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        if threading.get_ident() != MAIN:  # a helper thread (imports during the solve): overlapped, not counted
            return function(*args, **kwargs)
        stack.append([name, CLOCK(), 0.0])
        try:
            return function(*args, **kwargs)
        finally:
            entry = stack.pop()
            elapsed = CLOCK() - entry[1]
            totals[entry[0]] += elapsed - entry[2]
            if stack:
                stack[-1][2] += elapsed
    return wrapper

pending = [(name, module, path) for name, targets in PHASES.items() for module, path in targets]

def patch():
    for item in list(pending):
        name, module_name, path = item
        module = sys.modules.get(module_name)
        if module is None:
            continue
        *owner_path, attribute = path.split(".")
        owner = module
        for part in owner_path:
            owner = getattr(owner, part, None)
        if owner is None or not hasattr(owner, attribute):
            continue  # not defined yet (module still executing): next time
        setattr(owner, attribute, timed(name, getattr(owner, attribute)))
        pending.remove(item)

original_import, original_import_module = builtins.__import__, importlib.import_module
imports_timed = timed("imports", original_import)
import_module_timed = timed("imports", original_import_module)

def after(result):
    # a target module may have been only half executed at the import that loaded it: look again every time
    if pending and any(item[1] in sys.modules for item in pending):
        patch()
    return result

builtins.__import__ = lambda *a, **k: after(imports_timed(*a, **k))
importlib.import_module = lambda *a, **k: after(import_module_timed(*a, **k))
patch()
from dropswell.cli import main
try:
    status = main(sys.argv[1:])
finally:
    totals["total_in_process"] = (time.perf_counter() - START) if CLOCK is time.perf_counter else time.thread_time()
    with open(os.environ["BENCH_STARTUP_OUT"], "w") as handle:
        json.dump({"totals": totals, "unpatched": [p[1] + "." + p[2] for p in pending]}, handle)
sys.exit(status)
'''


def machine() -> str:
    from bench_fv2d import machine as described  # the benchmarks' one description of the machine

    info = described()
    return (f"{info['cpus']} CPUs, {info['model']}; {info['date']}; "
            f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def _command(model: str, out: Path) -> list[str]:
    return ["run", "seed-disc", "--model", model, "--out", str(out), "--quiet"]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_once(repo: Path, model: str, out: Path, driver: str = _PLAIN, env_extra: dict | None = None,
             cpu: list | None = None, extra=()) -> float:
    """One fresh process; wall seconds from its start to its exit (the files are
    written before it). Its CPU seconds (user + system, all threads) are appended to ``cpu``."""
    env = dict(os.environ, PYTHONPATH=str(repo), **(env_extra or {}))
    cpu_before = _children_cpu()
    start = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", driver, *_command(model, out), *extra], capture_output=True, text=True,
                         env=env, cwd=str(repo))
    elapsed = time.perf_counter() - start
    if res.returncode != 0:
        raise RuntimeError(f"dropswell run --model {model} failed in {repo}: {res.stderr.strip()[-400:]}")
    if cpu is not None:
        cpu.append(_children_cpu() - cpu_before)
    return elapsed


def phases(repo: Path, model: str, out: Path, clock: str = "wall", extra=()) -> dict:
    """One run under the phase timer: exclusive seconds per phase (``clock``:
    wall, or ``cpu``: the main thread's CPU time; ``startup`` is then the
    process's CPU before the first line and the helper threads' CPU)."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "phases.json"
        cpu = []
        wall = run_once(repo, model, out, _DRIVER, {"BENCH_STARTUP_PHASES": json.dumps(PHASES),
                                                    "BENCH_STARTUP_OUT": str(report), "BENCH_STARTUP_CLOCK": clock},
                        cpu=cpu, extra=extra)
        if clock == "cpu":
            wall = cpu[0]
        data = json.loads(report.read_text())
    totals = data["totals"]
    totals["other"] = totals["total_in_process"] - sum(v for k, v in totals.items() if k != "total_in_process")
    totals["startup"] = wall - totals["total_in_process"]
    totals["wall"] = wall
    totals["unpatched"] = data["unpatched"]
    return totals


def files_of(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per checkout and model (median)")
    parser.add_argument("--models", default="fv2d,fv1d")
    parser.add_argument("--baseline", default=None, metavar="DIR", help="a checkout to compare with, side by side")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="what the phase timer measures: wall seconds or the main thread's CPU seconds")
    parser.add_argument("--no-figures", action="store_true",
                        help="also run this checkout with `run --no-figures`, side by side")
    args = parser.parse_args(argv)
    # (label, checkout, extra run arguments): the "old" and "nofig" rows are compared with "new"
    checkouts = [("new", REPO, ())]
    if args.no_figures:
        checkouts.append(("nofig", REPO, ("--no-figures",)))
    if args.baseline:
        checkouts.append(("old", Path(args.baseline).resolve(), ()))
    print(f"machine: {machine()}")
    models = args.models.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for label, repo, extra in checkouts:  # warm-up: numba cache, influence matrix, unit definitions
            for model in models:
                run_once(repo, model, tmp / f"{label}-{model}", extra=extra)
        times = {(label, model): [] for label, _, _ in checkouts for model in models}
        cpu = {key: [] for key in times}
        for _ in range(args.repeat):
            for model in models:
                for label, repo, extra in reversed(checkouts):  # old first when there is one, then new
                    times[label, model].append(run_once(repo, model, tmp / f"{label}-{model}", extra=extra,
                                                        cpu=cpu[label, model]))
        parts = {(label, model): phases(repo, model, tmp / f"{label}-{model}", args.clock, extra)
                 for model in models for label, repo, extra in reversed(checkouts)}
        outputs = {key: files_of(tmp / f"{key[0]}-{key[1]}") for key in parts}
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print("| model | checkout | process start to files, median (s) | runs (s) | this / new | CPU s (median) "
          "| this / new (CPU) |")
    print("|---|---|---|---|---|---|---|")
    for model in models:
        new = statistics.median(times["new", model])
        new_cpu = statistics.median(cpu["new", model])
        for label, _, _ in reversed(checkouts):
            median = statistics.median(times[label, model])
            median_cpu = statistics.median(cpu[label, model])
            ratio = f"{median / new:.2f}" if label != "new" else ""
            ratio_cpu = f"{median_cpu / new_cpu:.2f}" if label != "new" else ""
            runs = ", ".join(f"{t:.2f}" for t in times[label, model])
            print(f"| {model} | {label} | {median:.2f} | {runs} | {ratio} | {median_cpu:.2f} | {ratio_cpu} |")
    keys = ["startup", "imports", "case", "units", "level0", "numba_load", "influence", "solve", "csv_json", "xdmf",
            "figures", "other"]
    print(f"\nphases (exclusive {args.clock} s, one run each under the phase timer):\n")
    print("| model | checkout | " + " | ".join(keys) + " | timed run |")
    print("|---|---|" + "---|" * (len(keys) + 1))
    for (label, model), p in parts.items():
        print(f"| {model} | {label} | " + " | ".join(f"{p[k]:.2f}" for k in keys) + f" | {p['wall']:.2f} |")
    for (label, model), names in outputs.items():
        print(f"files {label} {model}: {', '.join(names)}")
        if parts[label, model]["unpatched"]:
            print(f"  (not timed, never imported: {', '.join(parts[label, model]['unpatched'])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
