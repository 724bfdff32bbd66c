"""Run one case with one model: dispatch, checkpoints, summary, files.

``run_case`` is what ``dropswell run`` does; ``summarize`` is the in-memory
version used by sweeps (no files). Models are looked up by name in
:data:`MODELS` and imported only when used.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import pickle
import sys
from pathlib import Path

from hierarchy.case import Case
from hierarchy.classify import classify
from hierarchy.errors import InputError, SolverError
from hierarchy.results import RunOptions, RunResult

# model name -> module exposing simulate(case, options) -> RunResult
MODELS = {
    "fv1d": "reduced.fv1d",
    "fv2d": "reduced.fv2d",
    "fe": "fullfe",
    "fipy1d": "reduced.fipy_twin",
}
# bump a model's number when its results change, so sweeps recompute
MODEL_VERSIONS = {"fv1d": 4, "fv2d": 5, "fe": 6, "fipy1d": 4}  # bumped with every change of results (fe: Q2/Q1, J-linear ramp, radial size cap; fv2d: elastic closure, 2026-12-14; fe 6: mobility law, surface permeance, 0.029 s ramp, 2026-12-18)
CHECKPOINT = "checkpoint.pkl"


def model_module(name: str):
    """The module behind ``--model name``; InputError if unknown or unfinished."""
    if name not in MODELS:
        raise InputError("--model", name, "one of: " + ", ".join(MODELS))
    try:
        module = importlib.import_module(MODELS[name])
    except ModuleNotFoundError as error:
        if error.name and MODELS[name].startswith(error.name):
            raise InputError("--model", name, f"an available model (module {MODELS[name]} is not installed)") from None
        raise
    if not hasattr(module, "simulate"):
        raise InputError("--model", name, "an available model (this one is not implemented yet)")
    return module


def simulate(case: Case, model: str, options: RunOptions | None = None) -> RunResult:
    return model_module(model).simulate(case, options or RunOptions())


def case_hash(case: Case, model: str) -> str:
    """Content hash of the fully resolved case and the model's version."""
    payload = json.dumps({"case": case.to_dict(), "model": model, "version": MODEL_VERSIONS.get(model, 0)},
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def build_summary(result: RunResult, level0: dict | None = None) -> dict:
    """The summary.json dictionary (DESIGN.md section 5)."""
    from . import __version__

    case = result.case
    level0 = level0 if level0 is not None else classify(case)
    summary = {
        "model": result.model,
        "model_note": result.model_note,
        "software_version": __version__,
        "completed": result.completed,
        "case": case.to_dict(),
        "temporal_regime": result.temporal_regime,
        "temporal_regime_level0": level0["temporal_regime"],
        "geometric_case": level0["geometric_case"],
        "timescales": level0["timescales"],
        "shape": result.shape,
        "end_time_s": float(result.times[-1]),
        "center_displacement_m": float(result.center_displacement[-1]),
        "max_displacement_m": float(result.max_displacement[-1]),
        "dispensed_volume_m3": result.dispensed_volume,
        "absorbed_volume_m3": float(result.absorbed_volume[-1]),
        "puddle_volume_m3": float(result.puddle_volume[-1]),
        "mass_balance_error": result.mass_balance_error,
        "final_mean_J": result.final_mean_J,
        "final_min_J": result.final_min_J,
        "final_max_J": result.final_max_J,
        "quantized_final_J": level0["quantized_final_J"],
        "train_end_max_displacement_m": result.train_end_max_displacement,
        "wall_time_s": result.wall_time_s,
        "compile_time_s": result.compile_time_s,
        "steps": result.steps,
        "instability": result.instability,
        "diagnostics": result.diagnostics,
    }
    return summary


def summarize(case: Case, model: str) -> dict:
    """Run in memory and return the summary (for sweeps and tests)."""
    return build_summary(simulate(case, model))


def _progress_bar(case: Case):
    """A tqdm bar on a terminal (simulated seconds), nothing otherwise."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=float(case.run.duration), unit="s(sim)", desc="simulating", leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} s simulated [{elapsed}<{remaining}]")

    def update(t, t_end):
        bar.n = min(float(t), bar.total)
        bar.refresh()

    return update, bar.close


def _atomic_pickle(path: Path, obj) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as handle:
        pickle.dump(obj, handle, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def run_case(case: Case, model: str, out_dir: Path, resume: bool = False, progress: bool = True) -> dict:
    """``dropswell run``: simulate, keep checkpoints, write every output file.

    On solver failure the last good state is written (``completed: false`` in
    summary.json) before the :class:`SolverError` propagates (exit status 3).
    """
    from .outputs import write_outputs

    module = model_module(model)
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError("--out", str(out_dir), f"a writable directory ({error.strerror})") from None
    key = case_hash(case, model)
    checkpoint_path = out_dir / CHECKPOINT

    def save(state):
        _atomic_pickle(checkpoint_path, {"key": key, "state": state})

    def load():
        if not checkpoint_path.exists():
            return None
        try:
            with open(checkpoint_path, "rb") as handle:
                stored = pickle.load(handle)
        except (OSError, pickle.UnpicklingError, EOFError):
            return None
        if stored.get("key") != key:
            raise InputError("--resume", str(checkpoint_path),
                             "a checkpoint of the same case and model (this one belongs to another run)")
        return stored["state"]

    update, close = _progress_bar(case) if progress else (None, lambda: None)
    options = RunOptions(resume=resume, save_checkpoint=save, load_checkpoint=load, progress=update)
    level0 = classify(case)
    try:
        result = module.simulate(case, options)
    except SolverError as error:
        close()
        if isinstance(error.state, RunResult):
            write_outputs(error.state, build_summary(error.state, level0) | {"failure": str(error)}, out_dir)
        raise
    finally:
        close()
    summary = build_summary(result, level0)
    write_outputs(result, summary, out_dir)
    if checkpoint_path.exists():
        checkpoint_path.unlink()
    return summary
