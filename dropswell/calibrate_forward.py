"""Parameters and forward runs of ``dropswell calibrate``.

A :class:`Parameter` is a material key with bounds; positive scale parameters
(D, G, k_s) are fitted in ln, the others linearly. :class:`Forward` turns
parameter vectors into every observation's model values: each (case, model)
is run once through the sweep machinery (``dropswell.sweep.compute``, two
processes on two cores) and kept in the sweep store under its content hash,
so a re-run, a profile or a hold-out reuses every run it has seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from hierarchy.case import load_case
from hierarchy.errors import InputError

from .calibrate_obs import RUN_MODELS, Observation, predict

# key -> (default lower, default upper, fitted in ln?)
PARAMETERS = {
    "material.diffusivity": (1e-11, 1e-6, True),
    "material.shear_modulus": (1e3, 1e7, True),
    "material.surface_permeance": (1e-9, 1e-2, True),
    "material.chi": (0.0, 1.5, False),
    "material.mobility_exponent": (0.0, 20.0, False),
}
UNITS = {"material.diffusivity": "m^2/s", "material.shear_modulus": "Pa", "material.surface_permeance": "m/s",
         "material.chi": "", "material.mobility_exponent": ""}
_WARM: set[str] = set()  # models already run in this process
FAILED_RESIDUAL = 30.0  # normalised residual charged for a failed run (bounded, so the optimiser steps back)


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
    from hierarchy.case import _MATERIAL_FIELDS
    from hierarchy.units import parse_quantity

    return parse_quantity(text.strip(), _MATERIAL_FIELDS[name.split(".", 1)[1]], field_name)


def parse_vary(text: str) -> list[Parameter]:
    """``NAME[=lo:hi],...`` -> parameters (bounds in SI or with units)."""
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
        if not lower < upper or (log and not lower > 0):
            raise InputError(f"--vary {name}", bounds, "lo < hi (and lo > 0 for " + name + ")")
        if any(p.name == name for p in parameters):
            raise InputError("--vary", name, "each parameter once")
        parameters.append(Parameter(name, lower, upper, log))
    if not parameters:
        raise InputError("--vary", text, "at least one NAME[=lo:hi]")
    return parameters


def parse_fix(text: str) -> list[str]:
    """``NAME=VALUE,...`` -> ``--set`` overrides applied to every observation's case."""
    overrides = []
    for item in [s for s in (text or "").split(",") if s.strip()]:
        name, sep, value = item.partition("=")
        if not sep or not name.strip().startswith("material."):
            raise InputError("--fix", item, "material.KEY=VALUE")
        overrides.append(f"{name.strip()}={value.strip()}")
    return overrides


def parameter_overrides(parameters, values) -> list[str]:
    overrides = [f"{p.name}={float(v)!r}" for p, v in zip(parameters, values)]
    if any(p.name == "material.mobility_exponent" for p in parameters):
        overrides.append('material.mobility_law="exponential"')
    return overrides


def start_values(parameters, case) -> np.ndarray:
    """The first observation's material values, moved inside the bounds."""
    x = []
    for p in parameters:
        value = float(case.material.to_dict().get(p.name.split(".", 1)[1], math.nan))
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
        self.computed = 0
        self.reused = 0
        self.failed_runs: set[str] = set()

    def cases(self, x) -> list:
        values = [p.to_value(v) for p, v in zip(self.parameters, x)]
        overrides = self.fixed + parameter_overrides(self.parameters, values)
        return [load_case(o.case_source, list(o.overrides) + overrides) for o in self.observations]

    def _run(self, wanted) -> None:
        """Compute (in parallel) the (case, model) runs not yet in memory or the store."""
        from .sweep import Point, compute, point_key

        tasks = {}
        for case, model in wanted:
            key = point_key(case, model)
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
        by_model = {}
        for key, (case, model) in tasks.items():
            by_model.setdefault(model, []).append(Point((), (), case, key))
        if self.store is None:
            from .sweep import evaluate_point

            for key, (case, model) in tasks.items():
                self.records[key] = evaluate_point(case, model)
        else:
            from .sweep import evaluate_point

            # one run of each model in this process first: the pool's forked workers then inherit the
            # compiled kernels instead of each loading the numba cache again (seconds per batch)
            for model, points in by_model.items():
                if model not in _WARM:
                    point = points.pop(0)
                    record = evaluate_point(point.case, model) | {"key": point.key, "case": point.case.to_dict()}
                    self.store.save(point.key, record)
                    _WARM.add(model)
            jobs = [(SimpleNamespace(model=model), points) for model, points in by_model.items() if points]
            compute(jobs, self.store, workers=self.workers, progress=False, desc="calibrate")
            for key in tasks:
                self.records[key] = self.store.load(key)
        self.computed += len(tasks)

    def values(self, xs) -> list[list[np.ndarray]]:
        """For each parameter vector: each observation's model value (SI arrays)."""
        from .sweep import point_key

        all_cases = [self.cases(x) for x in xs]
        self._run([(c, o.model) for cases in all_cases for c, o in zip(cases, self.observations)
                   if o.model in RUN_MODELS and o.quantity != "J_eq_free"])
        out = []
        for x, cases in zip(xs, all_cases):
            row = []
            for case, obs in zip(cases, self.observations):
                if obs.model == "prior":
                    row.append(np.array([_material_value(case, obs.quantity)]))
                    continue
                record = None
                if obs.model in RUN_MODELS and obs.quantity != "J_eq_free":
                    key = point_key(case, obs.model)
                    record = self.records.get(key)
                    if record is None or record.get("status") != "ok":
                        self.failed_runs.add(f"{obs.name}: {(record or {}).get('error', 'no record')}")
                row.append(predict(obs, case, record))
            out.append(row)
        return out

    def residuals(self, xs) -> list[np.ndarray]:
        """Normalised residuals (model - value) / sigma, failed runs charged FAILED_RESIDUAL."""
        result = []
        for row in self.values(xs):
            r = np.concatenate([(m - o.value) / o.sigma for m, o in zip(row, self.observations)])
            result.append(np.where(np.isfinite(r), r, FAILED_RESIDUAL))
        return result


def _material_value(case, key: str) -> float:
    return float(case.material.to_dict()[key.split(".", 1)[1]])
