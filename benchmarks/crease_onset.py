"""Crease onset of the seed and experiment cases at every level (docs/theory.md,
"Crease onset of the swollen skin"; docs/validation.md quotes the table).

    python benchmarks/crease_onset.py [--cases seed-disc,...] [--materials published,...]
                                      [--models fv1d,fv2d,fe] [--resolutions 0.5,1,2] [--duration 20]
                                      [--out docs/data/crease_onset.json] [--table]

One record per case, material, model and resolution (levels 1 and 2 at
resolution 1 only; with ``--fe-ramp`` levels 1 and 2 wet with level 3's
ramp instead of a step, a record of their own): the crease's onset and end, the radial extent of the
creased top, the largest margin of the criterion and when it occurs, the
first wetting's ramp (the onset relative to it), wall time and the solver's
instability. ``--duration T`` ends each run at T seconds (``run.duration``, a
record of its own, ``duration_s``): the onset and the first crease's closing
are causal, so a run to 20 s gives those of the whole run at a fraction of the
cost (the finest level-3 meshes). Records already in ``--out`` are kept (the runs resume); the file
is rewritten after every run. ``--table`` prints the Markdown table of the
file and the level-3 refinement changes, and runs nothing.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hierarchy.case import read_case
from hierarchy.crease import CRITERION
from hierarchy.errors import SolverError

from dropswell.report.build import CREASE_CASES as CASES
from dropswell.report.build import CREASE_MODELS as MODELS
from dropswell.report.records import MATERIALS
DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "data" / "crease_onset.json"


def key(record: dict) -> str:
    key = f"{record['case']}|{record['material']}|{record['model']}|{record['resolution']:g}|{record.get('ramp', '')}"
    return key + (f"|{record['duration_s']:g}" if record.get("duration_s") else "")


def first_wetting(case) -> float:
    """The first instant the top is wet (the first arrival; 0 for continuous contact)."""
    return float(case.train.arrival_times[0]) if case.train.contact == "puddle" else 0.0


def run_one(case_name: str, material: str, model: str, resolution: float, ramp: str = "",
            duration: float | None = None) -> dict:
    """One run; ``ramp = "fe"``: levels 1 and 2 with level 3's default wetting ramp (instead of a step);
    ``duration``: the run ends there (seconds; None: the case's own)."""
    from dropswell import simulate
    from fullfe.boundary import ramp_time

    overrides = [f"material.preset={MATERIALS[material]}", f"numerics.resolution={resolution!r}"]
    if ramp == "fe":
        overrides.append(f"numerics.wet_ramp_time={ramp_time(read_case(case_name, overrides))!r} s")
    if duration:  # the output times at half the run and its end (the case's lie beyond it)
        overrides += [f"run.duration={duration!r} s", f"run.output_times=[{duration / 2!r}, {duration!r}]"]
    case = read_case(case_name, overrides)
    started = time.perf_counter()
    record = {"case": case_name, "material": material, "model": model, "resolution": resolution, "ramp": ramp,
              "status": "ok"}
    if duration:
        record["duration_s"] = float(duration)
    try:
        result = simulate(case, model)
    except SolverError as error:
        record.update(status="solver_error", error=str(error), time_reached_s=error.time_reached)
        result = error.state if hasattr(error.state, "crease_events") else None
    record["wall_s"] = time.perf_counter() - started
    if result is None:
        return record
    events = result.crease_events()
    margin = np.asarray(result.crease_margin, dtype=float)
    at = int(np.nanargmax(margin)) if np.any(np.isfinite(margin)) else None
    wet = first_wetting(case)
    ramp = float(result.diagnostics.get("wet_ramp_time_s") or 0.0)
    onset = events["onset_s"]
    record.update({
        "onset_s": onset, "end_s": events["end_s"], "intervals_s": events["intervals_s"][:50],
        "intervals": len(events["intervals_s"]),
        "inner_radius_m": events["inner_radius_m"], "outer_radius_m": events["outer_radius_m"],
        "max_margin": events["max_margin"], "max_margin_at_s": None if at is None else float(result.times[at]),
        "first_wetting_s": wet, "ramp_s": ramp,
        "onset_after_wetting_over_ramp": (None if onset is None or ramp <= 0 else (onset - wet) / ramp),
        "end_time_s": float(result.times[-1]), "completed": bool(result.completed),
        "instability": result.instability, "steps": int(result.steps),
    })
    return record


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--materials", default=",".join(MATERIALS))
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--resolutions", default="1")
    parser.add_argument("--fe-ramp", action="store_true", help="levels 1 and 2 with level 3's wetting ramp")
    parser.add_argument("--duration", type=float, default=None, help="end every run at this time (s)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--table", action="store_true")
    args = parser.parse_args(argv)
    stored = json.loads(args.out.read_text()) if args.out.exists() else {"records": []}
    records = {key(r): r for r in stored["records"]}
    if args.table:
        from dropswell.report.build import crease_onset_table

        print("\n".join(crease_onset_table(list(records.values()))))
        return
    for case in args.cases.split(","):
        for material in args.materials.split(","):
            for model in args.models.split(","):
                for resolution in ([float(x) for x in args.resolutions.split(",")] if model == "fe" else [1.0]):
                    ramp = "fe" if args.fe_ramp and model != "fe" else ""
                    probe = {"case": case, "material": material, "model": model, "resolution": resolution, "ramp": ramp,
                             "duration_s": args.duration}
                    if key(probe) in records:
                        continue
                    record = run_one(case, material, model, resolution, ramp, args.duration)
                    records[key(record)] = record
                    print(json.dumps(record, default=str), flush=True)
                    args.out.parent.mkdir(parents=True, exist_ok=True)
                    args.out.write_text(json.dumps({"criterion": CRITERION, "records": list(records.values())}, indent=1,
                                                   default=str))


if __name__ == "__main__":
    main()
