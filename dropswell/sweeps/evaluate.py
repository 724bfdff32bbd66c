"""One point of a sweep, run in a worker: the case through the runner, a JSON-ready record.

Part of :mod:`dropswell.sweeps` (see its docstring for the sweep file and the store)."""

from __future__ import annotations

import hashlib
import importlib
import json
import time

import numpy as np

from hierarchy.case import Case
from hierarchy.errors import InputError, SolverError
from hierarchy.results import SERIES


# installed packages register custom models here: [project.entry-points."dropswell.models"] name = "pkg.mod:function"
MODEL_ENTRY_POINTS = "dropswell.models"


def registered_models() -> dict:
    """The custom models installed packages register (name -> entry point)."""
    from importlib.metadata import entry_points  # noqa: PLC0415

    return {point.name: point for point in entry_points(group=MODEL_ENTRY_POINTS)}


def check_model(model, allow_models=()) -> str:
    """``model`` if a sweep may run it: a built-in model, a name registered in the
    :data:`MODEL_ENTRY_POINTS` group, or a ``"package.module:function"`` the caller
    allowed (``--allow-model``; a sweep file alone never chooses code to import).
    The custom ones are loaded now: a typo is an input error, not 100 failed points."""
    from ..run.runner import MODELS  # noqa: PLC0415

    expected = ("one of: " + ", ".join(MODELS) + ", a model registered in the '" + MODEL_ENTRY_POINTS
                + "' entry-point group, or a 'package.module:function' allowed on the command line "
                "(--allow-model; a sweep file cannot choose code to run)")
    if not isinstance(model, str):
        raise InputError("model", model, expected)
    if model in MODELS:
        return model
    if model in registered_models() or (":" in model and model in tuple(allow_models)):
        _custom_model(model)
        return model
    raise InputError("model", model, expected)


def _custom_model(spec: str):
    """The ``simulate`` of a custom model: a registered name or an allowed ``package.module:function``
    (:func:`check_model` decides which may be loaded)."""
    registered = registered_models().get(spec)
    if registered is not None:
        try:
            function = registered.load()
        except Exception as error:  # noqa: BLE001 (a broken plug-in: bad input, one line)
            raise InputError("model", spec, f"a loadable registered model ({type(error).__name__}: {error})") from None
        if not callable(function):
            raise InputError("model", spec, f"a callable registered model (entry point {registered.value})")
        return function
    module_name, _, function_name = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise InputError("model", spec, f"an importable 'package.module:function' ({error})") from None
    function = getattr(module, function_name, None)
    if not callable(function):
        raise InputError("model", spec, f"a function {function_name!r} in module {module_name}")
    return function


def point_key(case: Case, model: str) -> str:
    """Content hash of the resolved case and the model (version)."""
    from ..run.runner import MODELS, case_hash

    if model in MODELS:
        return case_hash(case, model)
    payload = json.dumps({"case": case.to_dict(), "model": model}, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def flatten_summary(summary: dict, prefix: str = "") -> dict:
    """Nested summary -> flat {name: number | string}; the case (inputs) and lists are left out."""
    flat = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if prefix == "" and key in ("case", "run_key"):  # inputs; run_key = the point's key
            continue
        if prefix == "" and key == "warnings":  # one string per point ("" = none)
            flat[name] = "; ".join(str(w) for w in value or ())
            continue
        if isinstance(value, dict):
            flat.update(flatten_summary(value, name + "_"))
        elif isinstance(value, bool):
            flat[name] = float(value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            flat[name] = float(value)
        elif isinstance(value, str):
            flat[name] = value
    return flat


def series_record(result) -> dict:
    series = {"time_s": np.asarray(result.times, dtype=float).tolist()}
    for attribute, name in SERIES.items():
        series[name] = np.asarray(getattr(result, attribute), dtype=float).tolist()
    profiles = []
    for t in sorted(result.profiles):
        r, z = result.profiles[t]
        profiles.append({"time_s": float(t), "r_m": np.asarray(r, float).tolist(), "z_m": np.asarray(z, float).tolist()})
    return {"series": series, "profiles": profiles}


def evaluate_point(case: Case, model: str) -> dict:
    """Run one point and return a JSON-ready record (never raises for model failures).

    ``status``: ``ok``; ``solver_error`` (the partial state's summary is kept);
    ``input_error`` (the model rejected the case, e.g. a spinodal). Both failures
    are deterministic, so they count as finished; ``error`` for anything else
    (recomputed on the next run).
    """
    from ..run.runner import MODELS, build_summary

    started = time.perf_counter()
    record = {"model": model, "status": "ok", "error": ""}
    try:
        if model not in MODELS:  # a custom model the sweep was allowed to run (check_model)
            from hierarchy.results import RunOptions

            result = _custom_model(model)(case, RunOptions())
        else:
            result = MODELS[model](case)
        record["summary"] = flatten_summary(build_summary(result))
        record.update(series_record(result))
    except SolverError as error:
        record.update(status="solver_error", error=str(error))
        state = getattr(error, "state", None)
        if state is not None and hasattr(state, "times") and len(state.times):
            try:
                record["summary"] = flatten_summary(build_summary(state))
                record.update(series_record(state))
            except Exception:  # noqa: BLE001 (a partial state may not summarise; the failure is recorded)
                pass
    except InputError as error:
        record.update(status="input_error", error=str(error))
    except Exception as error:  # noqa: BLE001 (one broken point must not kill a sweep; recorded and retried)
        record.update(status="error", error=f"{type(error).__name__}: {error}")
    record["elapsed_s"] = time.perf_counter() - started
    return record
