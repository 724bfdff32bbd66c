"""Run one case with one model: dispatch, checkpoints, summary, files.

``run_case`` is what ``dropswell run`` does; ``summarize`` is the in-memory
version used by sweeps (no files). Models are the functions of
:data:`MODELS`, by name; each imports its solver only when it runs.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import time
from collections.abc import Callable
from pathlib import Path

from hierarchy.case import Case, case_warnings
from hierarchy.classify import classify
from hierarchy.errors import CheckpointError, InputError, SolverError
from hierarchy.results import RunOptions, RunResult


def _fv1d(case: Case, options: RunOptions | None = None) -> RunResult:
    from reduced.fv1d import solve  # each model's libraries are imported when it runs (start-up time)

    return solve(case, options)


def _fv2d(case: Case, options: RunOptions | None = None) -> RunResult:
    from reduced.fv2d import solve

    return solve(case, options)


def _fe(case: Case, options: RunOptions | None = None) -> RunResult:
    from fullfe import solve

    return solve(case, options)


def _fipy1d(case: Case, options: RunOptions | None = None) -> RunResult:
    from reduced.fipy_twin import solve

    return solve(case, options)


# model name -> solve(case, options=None) -> RunResult (``dropswell run --model``, ``ds.simulate(model=)``)
MODELS: dict[str, Callable[[Case, RunOptions | None], RunResult]] = {
    "fv1d": _fv1d,
    "fv2d": _fv2d,
    "fe": _fe,
    "fipy1d": _fipy1d,
}
# what each model is, for the first line of `dropswell run`
MODEL_TITLES = {
    "fv1d": "level 1: constrained column, finite volumes",
    "fv2d": "level 2: axisymmetric reduced model, finite volumes",
    "fe": "level 3: large-deformation axisymmetric FE (reference)",
    "fipy1d": "FiPy twin of level 1 (teaching)",
}
DEFAULT_MODEL = "fv2d"  # the most accurate model that finishes a preset within seconds
# bump a model's number when its results change, so sweeps and checkpoints recompute (CHANGELOG.md)
MODEL_VERSIONS = {"fv1d": 5, "fv2d": 10, "fe": 9, "fipy1d": 4}
CHECKPOINT = "checkpoint.pkl"
# checkpoints are written from this many seconds into a run on: a shorter run
# loses less than that when interrupted, and a level-2 checkpoint (17 MB on
# seed-disc, at each of 4 output times) cost ~0.2 s of a 1-2 s run
CHECKPOINT_AFTER_S = 5.0


def model_function(name: str) -> Callable[[Case, RunOptions | None], RunResult]:
    """The model behind ``--model name`` (:data:`MODELS`); InputError if unknown."""
    if not isinstance(name, str) or name not in MODELS:
        raise InputError("--model", name, "one of: " + ", ".join(MODELS))
    return MODELS[name]


def case_hash(case: Case, model: str) -> str:
    """Content hash of the fully resolved case and the model's version."""
    payload = json.dumps({"case": case.to_dict(), "model": model, "version": MODEL_VERSIONS.get(model, 0)},
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


NOT_CONVERGED_NOTE = ("after an instability the models follow the smooth, unbifurcated state (on a mesh without a "
                      "length scale a mesh-dependent one): numbers after it are no prediction, not mesh-converged")


def instability_warning(result: RunResult) -> str | None:
    """The warning for the first instability, reported or the crease onset (None when there is none)."""
    from .outputs import first_instability

    first = first_instability(result)
    if first is None:
        return None
    t, kind = first
    return f"{kind} at t = {t:.6g} s; outputs from then on are marked post_instability ({NOT_CONVERGED_NOTE})"


def build_summary(result: RunResult, level0: dict | None = None) -> dict:
    """The summary.json dictionary (docs/interface.md, "Outputs of dropswell run")."""
    from .. import __version__
    from .outputs import instability_time

    case = result.case
    level0 = level0 if level0 is not None else classify(case)
    warnings = case_warnings(case)
    t_unstable = instability_time(result)
    if t_unstable is not None:
        warnings.append(instability_warning(result))
    summary = {
        "model": result.model,
        "model_note": result.model_note,
        "software_version": __version__,
        "completed": result.completed,
        "case": case.to_dict(),
        "temporal_regime_level0": level0["temporal_regime"],
        "geometric_case": level0["geometric_case"],
        "timescales": level0["timescales"],
        **result.final_values(),
        "quantized_final_J": level0["quantized_final_J"],
        "instability": result.instability,
        # the end values above come after the instability (not mesh-converged) when true
        "post_instability": t_unstable is not None and float(result.times[-1]) >= t_unstable,
        "post_instability_from_s": t_unstable,
        "crease_intervals_s": result.crease_events()["intervals_s"],  # [start, end or null] of each creased interval
        "warnings": warnings,
        "run_key": case_hash(case, result.model) if result.model in MODELS else None,
        "diagnostics": result.diagnostics,
    }
    return summary


def summarize(case: Case, model: str) -> dict:
    """Run in memory and return the summary (for sweeps and tests)."""
    return build_summary(model_function(model)(case))


def _other_run(out_dir: Path, key: str) -> bool:
    """Does ``out_dir`` hold the files of another run (another case or model)?"""
    summary = out_dir / "summary.json"
    if not summary.is_file():
        return False
    try:
        stored = json.loads(summary.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return True  # unreadable: not ours to keep beside new files
    return not isinstance(stored, dict) or stored.get("run_key") != key


def run_case(case: Case, model: str, out_dir: Path, resume: bool = False, progress: bool = True,
             warn=None, figures: bool = True, stop=None) -> dict:
    """``dropswell run``: simulate, keep checkpoints, write every output file.

    ``out_dir`` is checked for writing and locked (``DIR/.lock``: a second run or
    sweep into it at the same time is refused, :func:`dropswell.run.locking.directory_lock`)
    before anything is solved; temporary files that a killed run left there are removed.
    On solver failure the last good state is written (``completed: false`` in
    summary.json) before the :class:`SolverError` propagates (exit status 3).
    ``stop()`` returning a reason (a signal's name) stops the model at its next
    report: its last good state is written the same way (``interrupted`` in
    summary.json) with the checkpoint, and :class:`KeyboardInterrupt` propagates.
    Checkpoints (for ``--resume``) are kept from :data:`CHECKPOINT_AFTER_S`
    into the run on, at the model's save points, and always when it is stopped.
    A directory that holds another run's files (its summary.json has another
    ``run_key``) is cleaned of the files a run writes first, so no stale file
    (e.g. another model's fields.xdmf) stays beside the new ones. ``warn``
    receives a list of messages for stderr (the instability warning, the
    cleaned files, a ``--resume`` without a checkpoint). ``figures=False``
    writes no figures (:func:`dropswell.run.outputs.write_outputs`). summary.json is written last and lists the files written.
    """
    from .locking import directory_lock
    from .safe_io import check_output_directory

    warn = warn or (lambda messages: None)
    out_dir = check_output_directory(out_dir)
    simulate = model_function(model)
    with directory_lock(out_dir, what="a directory no other run is using"):
        return _run_locked(case, model, simulate, out_dir, resume, progress, warn, figures, stop)


def _clear_other_run(out_dir: Path, key: str, resume: bool, warn) -> None:
    """Remove the files of another case's or model's run from ``out_dir`` (a checkpoint of this run is kept for
    ``--resume``)."""
    from .outputs import clean_run_directory
    from .safe_io import OutputPathError

    if not _other_run(out_dir, key):
        return
    try:
        removed = clean_run_directory(out_dir, keep=(CHECKPOINT,) if resume else ())
    except OSError as error:
        raise OutputPathError(f"{out_dir}: cannot remove another run's files ({error.strerror or error})") from None
    if removed:
        warn([f"{out_dir} held another run: removed its " + ", ".join(removed)])


class _Checkpoints:
    """The model's ``save_checkpoint`` / ``load_checkpoint``: the last state is kept in memory and written at
    most after :data:`CHECKPOINT_AFTER_S` (or when the run is stopped); a loaded file must be this run's."""

    def __init__(self, path: Path, key: str, warn):
        self.path, self.key, self.warn = path, key, warn
        self.started = time.monotonic()
        self.state, self.written, self.loaded = None, True, False

    def write(self, state) -> None:
        from .safe_io import write_pickle

        write_pickle(self.path, {"key": self.key, "state": state})
        self.state, self.written = state, True

    def save(self, state) -> None:
        self.state, self.written = state, False  # written now or, when the run is stopped, then
        if time.monotonic() - self.started >= CHECKPOINT_AFTER_S:
            self.write(state)

    def load(self):
        from .safe_io import UntrustedPickleError, read_pickle

        self.loaded = True
        if not self.path.is_file():
            return None
        try:
            stored = read_pickle(self.path)
        except UntrustedPickleError as error:
            raise InputError("--resume", str(self.path),
                             f"a checkpoint of dropswell (this file {error}: not loaded, it could run code)") from None
        except (OSError, EOFError, ValueError, pickle.UnpicklingError, AttributeError, ImportError, IndexError):
            self.warn([f"--resume: {self.path} is damaged or of another version: the run starts from t = 0"])
            return None
        if not isinstance(stored, dict) or stored.get("key") != self.key:
            raise InputError("--resume", str(self.path),
                             "a checkpoint of the same case and model (this one belongs to another run)")
        return stored["state"]


def _run_locked(case, model, simulate, out_dir, resume, progress, warn, figures, stop) -> dict:
    from .outputs import remove_stale_temporaries, write_outputs

    remove_stale_temporaries(out_dir)
    key = case_hash(case, model)
    checkpoint_path = out_dir / CHECKPOINT
    _clear_other_run(out_dir, key, resume, warn)
    if resume and not checkpoint_path.is_file():
        warn([f"--resume: no checkpoint in {out_dir} (nothing to continue): the run starts from t = 0"])
    kept = _Checkpoints(checkpoint_path, key, warn)
    if progress:
        from .progress import progress_display

        update, close = progress_display(f"dropswell run {case.name} --model {model}", case.run.duration)
    else:
        update, close = None, lambda: None
    options = RunOptions(resume=resume, save_checkpoint=kept.save, load_checkpoint=kept.load, progress=update, stop=stop)
    level0 = classify(case)
    if stop is not None and stop():  # asked before the model started: nothing to keep
        close()
        raise KeyboardInterrupt(stop())
    try:
        result = simulate(case, options)
    except CheckpointError as error:  # the model knows the versions, the runner the file
        raise error.for_file(checkpoint_path) from None
    except SolverError as error:
        close()
        if isinstance(error.state, RunResult):
            write_outputs(error.state, build_summary(error.state, level0) | {"failure": str(error)}, out_dir, figures,
                          keep=(CHECKPOINT,) if checkpoint_path.is_file() else ())
        raise
    finally:
        close()
    if resume and checkpoint_path.is_file() and not kept.loaded:
        warn([f"--resume: {model} does not continue from checkpoints: the run started from t = 0"])
    reason = stop() if stop is not None else None
    if reason and not result.completed:
        if kept.state is not None and not kept.written:
            kept.write(kept.state)
        summary = build_summary(result, level0) | {"interrupted": reason}
        write_outputs(result, summary, out_dir, figures, keep=(CHECKPOINT,) if checkpoint_path.is_file() else ())
        raise KeyboardInterrupt(reason)
    summary = build_summary(result, level0)
    message = instability_warning(result)
    if message:
        warn([message])
    write_outputs(result, summary, out_dir, figures)
    if checkpoint_path.exists():  # finished: nothing to continue (summary.json does not list it)
        checkpoint_path.unlink()
    return summary
