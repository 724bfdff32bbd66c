"""Parameters and forward runs of ``dropswell calibrate``.

A :class:`Parameter` is a material key with bounds; positive scale parameters
(D, G, k_s) are fitted in ln, the others linearly. :class:`Forward` turns
parameter vectors into every observation's model values: each (case, model)
is run once (``dropswell.run.runner.MODELS``, a batch in forked processes on the
cores) and kept in a sweep store (``dropswell.sweeps.Store``) under the runner's
content hash, so a re-run, a profile or a hold-out reuses every run it has seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hierarchy.case import read_case
from hierarchy.errors import InputError

from .observations import RUN_MODELS, Observation, predict

# key -> (default lower, default upper, fitted in ln?)
PARAMETERS = {
    "material.diffusivity": (1e-11, 1e-6, True),
    "material.shear_modulus": (1e3, 1e7, True),
    "material.surface_permeance": (1e-9, 1e-2, True),
    "material.chi": (0.0, 1.5, False),
    "material.mobility_exponent": (0.0, 20.0, False),
    # the gas around the sample (docs/theory.md, "Ambient vapour and evaporation")
    "environment.vapour_activity": (0.0, 1.0, False),
    "environment.vapour_transfer_coefficient": (1e-8, 1e-3, True),
    "environment.exposure_before_train": (0.0, 3600.0, False),
}
UNITS = {"material.diffusivity": "m^2/s", "material.shear_modulus": "Pa", "material.surface_permeance": "m/s",
         "material.chi": "", "material.mobility_exponent": "", "environment.vapour_activity": "",
         "environment.vapour_transfer_coefficient": "m/s", "environment.exposure_before_train": "s"}
_WARM: set[str] = set()  # models already run in this process
FAILED_RESIDUAL = 30.0  # normalised residual charged for a failed run (bounded, so the optimiser steps back)
# the model-error estimate (docs/parts/calibrate.md, "Model error"): the forward runs again at twice the
# resolution and a 10x tighter time tolerance; the coarse run's error taken as MODEL_ERROR_FACTOR times the
# difference (exact for a first-order scheme, an overestimate for a higher order)
REFINE_RESOLUTION = 2.0
REFINE_TOLERANCE = 0.1
DEFAULT_TIME_TOLERANCE = 2e-4  # the fv models' default (reduced.fv1d / reduced.fv2d DEFAULT_TOLERANCE)
MODEL_ERROR_FACTOR = 2.0


@dataclass
class Parameter:
    name: str
    lower: float
    upper: float
    log: bool

    def to_internal(self, value: float) -> float:
        return math.log(value) if self.log else value

    def to_value(self, x: float) -> float:
        return math.exp(x) if self.log else x

    @property
    def bounds(self) -> tuple[float, float]:
        return self.to_internal(self.lower), self.to_internal(self.upper)


def _si(name: str, text: str, field_name: str) -> float:
    from hierarchy.case import ENVIRONMENT_FIELDS, MATERIAL_FIELDS
    from hierarchy.units import parse_quantity

    section, _, key = name.partition(".")
    fields = MATERIAL_FIELDS if section == "material" else ENVIRONMENT_FIELDS
    return parse_quantity(text.strip(), fields[key], field_name)


def material_limits(name: str) -> tuple[float, float]:
    """The values the material accepts for a fitted key (its hard limits: hierarchy.case.LIMITS,
    hierarchy.material.CHI_RANGE; the open ends of the positive scale parameters)."""
    from hierarchy.case import LIMITS
    from hierarchy.material import CHI_RANGE

    if name in LIMITS:
        return LIMITS[name].hard
    return {"material.chi": CHI_RANGE, "material.mobility_exponent": (0.0, math.inf),
            "material.surface_permeance": (0.0, math.inf)}[name]


def _bounds_text(name: str, lo: float, hi: float) -> str:
    unit = f" {UNITS[name]}" if UNITS.get(name) else ""
    return f"[{lo:g}, {hi:g}]{unit}"


def parse_vary(text: str) -> list[Parameter]:
    """``NAME[=lo:hi],...`` -> parameters (bounds in SI or with units), within the values the
    material accepts (:func:`material_limits`)."""
    parameters = []
    for item in [s for s in (text or "").split(",") if s.strip()]:
        name, _, bounds = item.partition("=")
        name = name.strip()
        if name not in PARAMETERS:
            raise InputError("--vary", name, "one of: " + ", ".join(PARAMETERS))
        lower, upper, log = PARAMETERS[name]
        if bounds:
            lo_text, sep, hi_text = bounds.partition(":")
            if not sep:
                raise InputError(f"--vary {name}", bounds, "bounds as lo:hi")
            lower, upper = _si(name, lo_text, f"--vary {name}"), _si(name, hi_text, f"--vary {name}")
        if not lower < upper:
            raise InputError(f"--vary {name}", bounds, f"lo < hi (here lo = {lower:g} >= hi = {upper:g})")
        if log and not lower > 0:
            raise InputError(f"--vary {name}", bounds, f"lo > 0 ({name} is fitted in ln)")
        lo_ok, hi_ok = material_limits(name)
        if not (lo_ok <= lower and upper <= hi_ok):
            raise InputError(f"--vary {name}", bounds or f"{lower:g}:{upper:g}",
                             f"bounds within the values the material accepts, {_bounds_text(name, lo_ok, hi_ok)}")
        if any(p.name == name for p in parameters):
            raise InputError("--vary", name, "each parameter once")
        parameters.append(Parameter(name, lower, upper, log))
    if not parameters:
        raise InputError("--vary", text, "at least one NAME[=lo:hi]")
    return parameters


def parse_fix(text: str, parameters=()) -> list[str]:
    """``NAME=VALUE,...`` -> ``--set`` overrides applied to every observation's case; a key
    that is also fitted (``parameters``, from --vary) is refused."""
    overrides = []
    fitted = {p.name for p in parameters}
    for item in [s for s in (text or "").split(",") if s.strip()]:
        name, sep, value = item.partition("=")
        if not sep or not name.strip().startswith(("material.", "environment.")):
            raise InputError("--fix", item, "material.KEY=VALUE or environment.KEY=VALUE")
        if name.strip() in fitted:
            raise InputError("--fix", item, f"a key that --vary does not fit ({name.strip()} is fitted)")
        overrides.append(f"{name.strip()}={value.strip()}")
    return overrides


def start_values(parameters, case) -> np.ndarray:
    """The first observation's material values, moved inside the bounds."""
    x = []
    for p in parameters:
        value = _case_value(case, p.name)
        if not math.isfinite(value) or not p.lower <= value <= p.upper:
            value = math.sqrt(p.lower * p.upper) if p.log else 0.5 * (p.lower + p.upper)
        x.append(p.to_internal(value))
    return np.array(x)


class Forward:
    """Observations' model values for parameter vectors (internal coordinates)."""

    def __init__(self, observations: list[Observation], parameters: list[Parameter], fixed=(), store=None,
                 workers: int = 1):
        self.observations = observations
        self.parameters = parameters
        self.fixed = list(fixed)
        self.store = store
        self.workers = workers
        self.records: dict[str, dict] = {}
        self._base = None
        self.computed = 0
        self.reused = 0
        self.failed_runs: set[str] = set()
        self.refine = False  # True: every run at the refined numerics (model-error estimate)
        self.model_sigma: list[np.ndarray] | None = None  # model error per observation, added in quadrature

    def refined(self) -> Forward:
        """The same observations with the refined numerics (REFINE_RESOLUTION x the resolution,
        REFINE_TOLERANCE x the time tolerance), sharing the store."""
        other = Forward(self.observations, self.parameters, self.fixed, self.store, self.workers)
        other.refine = True
        return other

    def sigmas(self) -> list[np.ndarray]:
        """Each observation's sigma with the model error (if estimated) added in quadrature."""
        if self.model_sigma is None:
            return [o.sigma for o in self.observations]
        return [np.sqrt(o.sigma ** 2 + m ** 2) for o, m in zip(self.observations, self.model_sigma)]

    def cases(self, x) -> list:
        """Each observation's case at parameters ``x``: its file case (parsed once) with the
        material's fields replaced (the Material validates itself; parsing units again for every
        vector cost more than a level-1 run)."""
        import dataclasses

        if self._base is None:
            self._base = [read_case(o.case_source, list(o.overrides) + self.fixed) for o in self.observations]
            if self.refine:
                self._base = [dataclasses.replace(c, numerics=dataclasses.replace(
                    c.numerics, resolution=min(8.0, REFINE_RESOLUTION * c.numerics.resolution),
                    time_tolerance=REFINE_TOLERANCE * (c.numerics.time_tolerance or DEFAULT_TIME_TOLERANCE)))
                    for c in self._base]
        changes = {"material": {}, "environment": {}}
        for p, v in zip(self.parameters, x):
            section, _, key = p.name.partition(".")
            changes[section][key] = float(p.to_value(v))
        if "mobility_exponent" in changes["material"]:
            changes["material"]["mobility_law"] = "exponential"
        try:
            return [dataclasses.replace(c, material=dataclasses.replace(c.material, **changes["material"]),
                                        environment=dataclasses.replace(c.environment, **changes["environment"]))
                    for c in self._base]
        except (ValueError, TypeError) as error:
            text = ", ".join(f"{section}.{key}={value:g}" if isinstance(value, float) else f"{section}.{key}={value}"
                             for section, part in changes.items() for key, value in part.items())
            raise InputError("--vary", text, f"values the case accepts ({error})") from None

    def _run(self, wanted) -> None:
        """Compute (in parallel) the (case, model) runs not yet in memory or the store."""
        tasks = {}
        for case, model in wanted:
            key = run_key(case, model)
            if key in self.records or key in tasks:
                continue
            if self.store is not None:
                record = self.store.load(key)
                if record is not None and record.get("status") in self.store.FINAL:
                    self.records[key] = record
                    self.reused += 1
                    continue
            tasks[key] = (case, model)
        if not tasks:
            return
        items = list(tasks.items())
        # one run of each model in this process first: forked workers then inherit the compiled
        # kernels instead of each loading the numba cache again (seconds per batch)
        first = {}
        for key, (case, model) in items:
            if model not in _WARM and model not in first.values():
                first[key] = model
        for key in first:
            self._keep(key, evaluate(*tasks[key]))
            _WARM.add(tasks[key][1])
        rest = [(key, task) for key, task in items if key not in first]
        if self.workers > 1 and len(rest) > 1:
            for key, record in zip([k for k, _ in rest], in_pool([t for _, t in rest], self.workers)):
                self._keep(key, record)
        else:
            for key, (case, model) in rest:
                self._keep(key, evaluate(case, model))
        self.computed += len(tasks)

    def _keep(self, key, record):
        self.records[key] = record
        if self.store is not None:
            self.store.save(key, record)

    def values(self, xs) -> list[list[np.ndarray]]:
        """For each parameter vector: each observation's model value (SI arrays)."""
        all_cases = [self.cases(x) for x in xs]
        self._run([(c, o.model) for cases in all_cases for c, o in zip(cases, self.observations)
                   if o.model in RUN_MODELS and o.quantity != "J_eq_free"])
        out = []
        for x, cases in zip(xs, all_cases):
            row = []
            for case, obs in zip(cases, self.observations):
                if obs.model == "prior":
                    row.append(np.array([_case_value(case, obs.quantity)]))
                    continue
                record = None
                if obs.model in RUN_MODELS and obs.quantity != "J_eq_free":
                    key = run_key(case, obs.model)
                    record = self.records.get(key)
                    if record is None or record.get("status") != "ok":
                        self.failed_runs.add(f"{obs.name}: {(record or {}).get('error', 'no record')}")
                row.append(predict(obs, case, record))
            out.append(row)
        return out

    def residuals(self, xs) -> list[np.ndarray]:
        """Normalised residuals (model - value) / sigma, failed runs charged FAILED_RESIDUAL;
        a bound contributes only where the model violates it (:func:`bound_residual`)."""
        result = []
        sigmas = self.sigmas()
        for row in self.values(xs):
            r = np.concatenate([bound_residual(o.kind, m, o.value, s) for m, o, s in zip(row, self.observations, sigmas)])
            result.append(np.where(np.isfinite(r), r, FAILED_RESIDUAL))
        return result


def bound_residual(kind: str, model: np.ndarray, value: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``(model - value)/sigma`` for a measured value; for a one-sided bound the same where the
    model violates it and 0 where it satisfies it (a censored Gaussian likelihood: the bound's
    ``sigma`` is how sharply it was observed; docs/parts/calibrate.md, "Bounds"). A model value of
    +-inf on the satisfied side (e.g. no evaporation against a lower bound on its time) is 0."""
    with np.errstate(invalid="ignore"):
        r = (model - value) / sigma
    if kind == "lower_bound":
        return np.where(model >= value, 0.0, r)
    if kind == "upper_bound":
        return np.where(model <= value, 0.0, r)
    return r


def model_error(forward: Forward, x) -> list[np.ndarray]:
    """Each observation's estimated forward-model error at ``x``: MODEL_ERROR_FACTOR times the
    change when every run is repeated with the refined numerics (zero for closed forms and priors)."""
    from .observations import RUN_MODELS

    coarse = forward.values([x])[0]
    fine = forward.refined().values([x])[0]
    return [MODEL_ERROR_FACTOR * np.abs(f - c) if o.model in RUN_MODELS and o.quantity != "J_eq_free"
            else np.zeros(o.size) for o, c, f in zip(forward.observations, coarse, fine)]


def run_key(case, model: str) -> str:
    """The store key of a forward run: the runner's content hash of the case and the model
    version, under its own prefix (these records are lighter than a sweep point's)."""
    from ..run.runner import case_hash

    return "calibrate-" + case_hash(case, model)


def evaluate(case, model: str) -> dict:
    """One forward run -> a JSON-ready record like a sweep point's (status, summary, series),
    without the level-0 part of the summary: its similarity solution costs seconds per new
    material, and no observation needs it. Model failures are recorded, not raised."""
    import time

    from hierarchy.errors import SolverError

    from ..run.runner import build_summary, model_function
    from ..sweeps import flatten_summary, series_record

    started = time.perf_counter()
    record = {"model": model, "status": "ok", "error": ""}
    no_level0 = {"temporal_regime": "", "geometric_case": "", "timescales": {}, "quantized_final_J": math.nan}
    try:
        result = model_function(model)(case)
    except SolverError as error:
        record.update(status="solver_error", error=str(error))
    except InputError as error:
        record.update(status="input_error", error=str(error))
    else:
        record["summary"] = flatten_summary(build_summary(result, no_level0))
        record.update(series_record(result))
    record["elapsed_s"] = time.perf_counter() - started
    return record


def _evaluate_task(task):
    return evaluate(*task)


def in_pool(tasks, workers: int) -> list[dict]:
    """``evaluate`` over ``tasks`` in local worker processes (:func:`dropswell.run.pools.local_pool`)."""
    from ..run.pools import local_pool

    with local_pool(min(workers, len(tasks))) as pool:
        return list(pool.map(_evaluate_task, tasks))


def _case_value(case, key: str) -> float:
    """A material or environment field of ``case`` by its dotted name (SI)."""
    section, _, name = key.partition(".")
    part = case.material.to_dict() if section == "material" else case.to_dict().get(section, {})
    return float(part.get(name, math.nan))
