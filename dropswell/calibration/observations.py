"""Observation files for ``dropswell calibrate`` (format in docs/parts/calibrate.md).

An observation names a case (preset or TOML file, relative to the observation
file), optional ``--set`` overrides, a model, a quantity (optionally at a time)
and a measured value with one standard deviation. Everything is checked when
the file is read, so a bad file fails before any forward run (exit 2, the
message names the observation and the field).

:func:`predict` turns one forward run (the sweep store's record) into the
observed quantity; ``prior`` observations compare a material parameter itself.
"""

from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hierarchy.case import Case, read_case
from hierarchy.errors import InputError

RUN_MODELS = ("fv1d", "fv2d", "fe", "fipy1d")
MODELS = RUN_MODELS + ("level0", "prior")
# an observation is a measured value, or a one-sided bound (docs/parts/calibrate.md, "Bounds")
KINDS = ("value", "lower_bound", "upper_bound")
LEVEL0_QUANTITIES = ("J_eq_free", "evaporation_time", "mobility_max")
# derived quantities -> pint dimension of their value
DERIVED = {
    "center_stretch": "dimensionless",
    "max_stretch": "dimensionless",
    "first_absorption_time": "[time]",
    "J_eq_free": "dimensionless",
    "absorbed_fraction": "dimensionless",
    "uptake_curve": "[length] ** 3",
    "evaporation_time": "[time]",
    "top_radial_stretch": "dimensionless",
    "mobility_max": "[length] ** 2 / [time]",
    "top_displacement_m": "[length]",
}
# timeseries.csv columns (read at ``time``) -> dimension
TIMESERIES = {
    "center_displacement_m": "[length]",
    "max_displacement_m": "[length]",
    "absorbed_volume_m3": "[length] ** 3",
    "puddle_volume_m3": "[length] ** 3",
}
# numeric top-level keys of summary.json (the model's own; the level-0 keys are not computed)
SUMMARY = {
    "end_time_s": "[time]", "center_displacement_m": "[length]", "max_displacement_m": "[length]",
    "dispensed_volume_m3": "[length] ** 3", "absorbed_volume_m3": "[length] ** 3",
    "puddle_volume_m3": "[length] ** 3", "mass_balance_error": "dimensionless",
    "final_mean_J": "dimensionless", "final_min_J": "dimensionless", "final_max_J": "dimensionless",
    "train_end_max_displacement_m": "[length]",
}
# material keys a prior may constrain -> dimension
PRIOR_KEYS = {
    "material.diffusivity": "[length] ** 2 / [time]",
    "material.chi": "dimensionless",
    "material.shear_modulus": "[mass] / [length] / [time] ** 2",
    "material.mobility_exponent": "dimensionless",
    "material.surface_permeance": "[length] / [time]",
    "environment.vapour_activity": "dimensionless",
    "environment.vapour_transfer_coefficient": "[length] / [time]",
}
# the SI unit of a dimension above, for tables
_SI_UNITS = {"dimensionless": "", "[time]": "s", "[length]": "m", "[length] ** 3": "m^3",
             "[length] ** 2 / [time]": "m^2/s", "[mass] / [length] / [time] ** 2": "Pa", "[length] / [time]": "m/s"}


def si_unit(quantity: str) -> str:
    """The SI unit in which an observation of ``quantity`` is reported ("" for a number)."""
    dimension = DERIVED.get(quantity) or TIMESERIES.get(quantity) or SUMMARY.get(quantity) or PRIOR_KEYS.get(quantity)
    return _SI_UNITS.get(dimension, "")


# what a measured value of a quantity can be (SI), and the message when it is not
POSSIBLE = {
    "J_eq_free": (lambda v: v > 1.0, "a swelling ratio J > 1 (the swollen volume over the dry one)"),
    "center_stretch": (lambda v: v > 0.0, "a positive stretch (current over reference thickness)"),
    "max_stretch": (lambda v: v > 0.0, "a positive stretch (current over reference thickness)"),
    "first_absorption_time": (lambda v: v > 0.0, "a positive time"),
    "absorbed_fraction": (lambda v: v >= 0.0, "a fraction >= 0 of the dispensed volume"),
    "absorbed_volume_m3": (lambda v: v >= 0.0, "an absorbed volume >= 0"),
    "dispensed_volume_m3": (lambda v: v >= 0.0, "a dispensed volume >= 0"),
    "end_time_s": (lambda v: v > 0.0, "a positive time"),
    "final_mean_J": (lambda v: v > 0.0, "a positive swelling ratio J"),
    "final_min_J": (lambda v: v > 0.0, "a positive swelling ratio J"),
    "final_max_J": (lambda v: v > 0.0, "a positive swelling ratio J"),
    "material.diffusivity": (lambda v: v > 0.0, "a positive diffusivity"),
    "material.shear_modulus": (lambda v: v > 0.0, "a positive shear modulus"),
    "material.surface_permeance": (lambda v: v > 0.0, "a positive permeance"),
    "material.mobility_exponent": (lambda v: v >= 0.0, "an exponent >= 0"),
}
_KEYS = {"name", "case", "set", "model", "quantity", "time", "value", "sigma", "unit", "source",
         "data", "relative_sigma", "kind", "alternative_of", "optional", "radius"}
_TIMED = set(TIMESERIES) | {"center_stretch", "max_stretch", "absorbed_fraction", "top_radial_stretch",
                            "top_displacement_m"}
_PROFILE_QUANTITIES = ("top_radial_stretch", "top_displacement_m")  # read off the profile at an output time


@dataclass
class Observation:
    name: str
    case_source: str
    overrides: tuple[str, ...]
    model: str
    quantity: str
    value: np.ndarray  # SI; one entry, or one per point of an uptake curve
    sigma: np.ndarray  # SI, same shape
    time: float | None = None  # s
    times: np.ndarray | None = None  # uptake curve: s
    unit: str = ""
    source: str = ""
    case: Case | None = field(default=None, repr=False)
    kind: str = "value"  # "value" | "lower_bound" | "upper_bound"
    alternative_of: str = ""  # another reading of that observation (used instead of it, not beside it)
    optional: bool = False  # a reading of the text that is used only when asked for (see :func:`reading`)
    radius: float | None = None  # m: where on the top ``top_displacement_m`` is read

    @property
    def size(self) -> int:
        return int(self.value.size)

    def field_name(self, key: str) -> str:
        return f"observation '{self.name}'.{key}"


def _error(name, key, value, expected):
    return InputError(f"observation '{name}'.{key}", value, expected)


def _to_si(name, key, number, unit, dimension):
    from hierarchy.units import registry

    if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
        raise _error(name, key, number, "a finite number")
    try:
        quantity = registry().Quantity(float(number), unit or "dimensionless")
        si = quantity.to_base_units()
    except Exception as error:  # noqa: BLE001 (pint raises several types for a bad unit)
        raise _error(name, "unit", unit, f"a unit pint knows ({type(error).__name__})") from None
    matches = si.dimensionless if dimension == "dimensionless" else si.dimensionality == registry().get_dimensionality(dimension)
    if not matches:
        raise _error(name, "unit", unit, f"a unit of dimension {dimension}")
    return float(si.magnitude)


def _time_seconds(name, value):
    from hierarchy.units import parse_quantity

    try:
        return parse_quantity(value, "time", "time")
    except InputError as error:
        raise _error(name, "time", value, error.expected) from None


def _read_curve(name, path: Path, relative_sigma):
    """An uptake curve: time_s, absorbed_volume_m3 and optionally sigma_m3."""
    if not path.is_file():
        raise _error(name, "data", str(path), "an existing CSV file (time_s,absorbed_volume_m3[,sigma_m3])")
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.DictReader(handle))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise _error(name, "data", str(path), f"a readable UTF-8 CSV file ({type(error).__name__})") from None
    if not rows or "time_s" not in rows[0] or "absorbed_volume_m3" not in rows[0]:
        raise _error(name, "data", str(path), "columns time_s and absorbed_volume_m3")
    try:
        times = np.array([float(r["time_s"]) for r in rows])
        values = np.array([float(r["absorbed_volume_m3"]) for r in rows])
        sigmas = np.array([float(r["sigma_m3"]) for r in rows]) if "sigma_m3" in rows[0] else None
    except (TypeError, ValueError):
        raise _error(name, "data", str(path), "numbers in every row") from None
    if sigmas is None:
        if relative_sigma is None or not relative_sigma > 0:
            raise _error(name, "relative_sigma", relative_sigma, "a positive relative sigma (or a sigma_m3 column)")
        sigmas = relative_sigma * np.maximum(np.abs(values), 1e-3 * np.max(np.abs(values)))
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values)) and np.all(np.isfinite(sigmas))):
        raise _error(name, "data", str(path), "finite numbers in every row")
    if np.any(sigmas <= 0) or np.any(np.diff(times) <= 0):
        raise _error(name, "data", str(path), "positive sigmas and increasing times")
    if times[0] < 0 or np.any(values < 0):
        raise _error(name, "data", str(path), "times >= 0 and absorbed volumes >= 0 (a measured uptake)")
    return times, values, sigmas


def _parse_one(index: int, raw, base_dir: Path) -> Observation:
    name, model, quantity, dimension = _parse_what(index, raw)
    overrides, case_source, case = _parse_case(name, raw, base_dir)
    unit, obs_time, kind, alternative_of, optional = _parse_reading(name, raw, quantity, case)
    radius = _parse_radius(name, raw, quantity, case)
    if quantity in _PROFILE_QUANTITIES and obs_time is not None and not any(
            abs(obs_time - t) <= 1e-9 * max(t, 1.0) for t in (*case.run.output_times, case.run.duration)):
        raise _error(name, "time", raw["time"], "an output time of the case (profiles are kept at output times)")
    if quantity == "first_absorption_time" and case.train.contact != "puddle":
        raise _error(name, "set", overrides, "train.contact=puddle for first_absorption_time (a puddle must empty)")
    if quantity == "uptake_curve":
        if model not in RUN_MODELS:
            raise _error(name, "model", model, "a run model (fv1d, fv2d, fe) for an uptake curve")
        if not isinstance(raw.get("data"), str):
            raise _error(name, "data", raw.get("data"), "a CSV path (relative to the observation file)")
        times, values, sigmas = _read_curve(name, base_dir / raw["data"], raw.get("relative_sigma"))
        if times[-1] > case.run.duration * (1 + 1e-9):
            raise _error(name, "data", raw["data"], f"times within run.duration ({case.run.duration:g} s)")
        return Observation(name, case_source, tuple(overrides), model, quantity, values, sigmas, None, times,
                           unit, str(raw.get("source", "")), case)
    for key in ("value", "sigma"):
        if key not in raw:
            raise _error(name, key, "(missing)", "a number in the observation's unit")
    value = _to_si(name, "value", raw["value"], unit, dimension)
    sigma = _to_si(name, "sigma", raw["sigma"], unit, dimension)
    if not sigma > 0:
        raise _error(name, "sigma", raw["sigma"], "a positive standard deviation")
    possible = POSSIBLE.get(quantity)
    if possible is not None and not possible[0](value):
        raise _error(name, "value", raw["value"], possible[1])
    source = raw.get("source", "")
    if not isinstance(source, str):
        raise _error(name, "source", source, "a string")
    return Observation(name, case_source, tuple(overrides), model, quantity, np.array([value]), np.array([sigma]),
                       obs_time, None, unit, source, case, kind, alternative_of, optional, radius)


def _parse_what(index: int, raw):
    """The observation's name, model, quantity and the quantity's dimension."""
    if not isinstance(raw, dict):
        raise InputError(f"observation[{index}]", raw, "a table")
    name = raw.get("name", f"#{index + 1}")
    if not isinstance(name, str) or not name:
        raise InputError(f"observation[{index}].name", name, "a non-empty string")
    unknown = sorted(set(raw) - _KEYS)
    if unknown:
        raise _error(name, unknown[0], raw[unknown[0]], "a known key: " + ", ".join(sorted(_KEYS)))
    model = raw.get("model")
    if model not in MODELS:
        raise _error(name, "model", model, "one of: " + ", ".join(MODELS))
    quantity = raw.get("quantity")
    if not isinstance(quantity, str):
        raise _error(name, "quantity", quantity, "a quantity name (see docs/parts/calibrate.md)")
    if model == "prior":
        dimension = PRIOR_KEYS.get(quantity)
        if dimension is None:
            raise _error(name, "quantity", quantity, "for model 'prior', one of: " + ", ".join(PRIOR_KEYS))
    else:
        dimension = DERIVED.get(quantity) or TIMESERIES.get(quantity) or SUMMARY.get(quantity)
        if dimension is None:  # (the time series' columns are summary keys too: each name once)
            known = sorted(DERIVED) + sorted(set(TIMESERIES) | set(SUMMARY))
            raise _error(name, "quantity", quantity, "one of: " + ", ".join(known))
        if model == "level0" and quantity not in LEVEL0_QUANTITIES:
            raise _error(name, "quantity", quantity, "for model 'level0', one of: " + ", ".join(LEVEL0_QUANTITIES)
                         + " (other quantities need a run)")
        if model != "level0" and quantity in LEVEL0_QUANTITIES:
            raise _error(name, "model", model, f"level0 for quantity {quantity!r} (a closed form)")
    return name, model, quantity, dimension


def _parse_case(name: str, raw, base_dir: Path):
    """The ``set`` overrides, the case source (a preset, or a path resolved against ``base_dir``) and the case."""
    overrides = raw.get("set", [])
    if not isinstance(overrides, list) or not all(isinstance(s, str) for s in overrides):
        raise _error(name, "set", overrides, "a list of 'section.key=value' strings")
    case_source = raw.get("case", "seed-disc")
    if not isinstance(case_source, str):
        raise _error(name, "case", case_source, "a case preset name or a .toml path")
    from hierarchy import presets

    if case_source not in presets.CASE_PRESETS:
        case_source = str((base_dir / case_source).resolve())
    try:
        case = read_case(case_source, overrides)
    except InputError as error:
        raise _error(name, "case" if error.field == "case" else f"set ({error.field})", error.value,
                     error.expected) from None
    return overrides, case_source, case


def _parse_reading(name: str, raw, quantity: str, case):
    """How the observation is read: unit, time, kind (value or bound), alternative_of, optional."""
    unit = raw.get("unit", "")
    if not isinstance(unit, str):
        raise _error(name, "unit", unit, "a unit string ('' = dimensionless)")
    obs_time = None
    if "time" in raw:
        if quantity not in _TIMED:
            raise _error(name, "time", raw["time"], f"no time for quantity {quantity!r}")
        obs_time = _time_seconds(name, raw["time"])
        if not 0 < obs_time <= case.run.duration * (1 + 1e-9):
            raise _error(name, "time", raw["time"], f"a time within run.duration ({case.run.duration:g} s)")
    kind = raw.get("kind", "value")
    if kind not in KINDS:
        raise _error(name, "kind", kind, "one of: " + ", ".join(KINDS))
    alternative_of = raw.get("alternative_of", "")
    if not isinstance(alternative_of, str):
        raise _error(name, "alternative_of", alternative_of, "the name of the observation this one reads differently")
    optional = raw.get("optional", False)
    if not isinstance(optional, bool):
        raise _error(name, "optional", optional, "true or false")
    if optional and alternative_of:
        raise _error(name, "optional", optional, "false for an alternative_of (an alternative is used only when asked for)")
    if kind != "value" and quantity == "uptake_curve":
        raise _error(name, "kind", kind, "value for an uptake curve")
    return unit, obs_time, kind, alternative_of, optional


def _parse_radius(name: str, raw, quantity: str, case):
    """The radius on the top where ``top_displacement_m`` is read (None for other quantities)."""
    if quantity == "top_displacement_m":
        if "radius" not in raw:
            raise _error(name, "radius", "(missing)", "the radius on the top where the displacement is read ('10 mm')")
        from hierarchy.units import parse_quantity

        try:
            radius = parse_quantity(raw["radius"], "length", "radius")
        except InputError as error:
            raise _error(name, "radius", raw["radius"], error.expected) from None
        if not 0 <= radius <= case.sample.radius:
            raise _error(name, "radius", raw["radius"], f"a radius within the sample ({case.sample.radius * 1e3:g} mm)")
        return radius
    if "radius" in raw:
        raise _error(name, "radius", raw["radius"], "no radius for quantity " + repr(quantity))
    return None


def table_array(raw: dict, key: str) -> list:
    """The ``[[key]]`` tables of a parsed file: at least one, and nothing else beside a description."""
    items = raw.get(key)
    if not isinstance(items, list) or not items:
        raise InputError(key, items, f"at least one [[{key}]] table")
    unknown = sorted(set(raw) - {key, "description"})
    if unknown:
        raise InputError(unknown[0], raw[unknown[0]], f"only [[{key}]] tables (and a description)")
    return items


def parse_observations(raw: dict, base_dir: Path | str = ".") -> list[Observation]:
    items = table_array(raw, "observation")
    observations = [_parse_one(k, item, Path(base_dir)) for k, item in enumerate(items)]
    names = [o.name for o in observations]
    for name in names:
        if names.count(name) > 1:
            raise InputError(f"observation '{name}'.name", name, "a name used once")
    for obs in observations:
        if obs.alternative_of and obs.alternative_of not in names:
            raise obs_error(obs, "alternative_of", obs.alternative_of, "the name of another observation in the file")
    return observations


def obs_error(obs: Observation, key: str, value, expected: str) -> InputError:
    return _error(obs.name, key, value, expected)


def reading(observations: list[Observation], alternatives=()) -> list[Observation]:
    """The observations of one reading of the data: each observation named in ``alternatives``
    is used, replacing the one it is an ``alternative_of``; alternatives and ``optional``
    observations not named are left out."""
    chosen = {o.name for o in observations if o.name in set(alternatives)}
    replaced = {o.alternative_of for o in observations if o.name in chosen}
    return [o for o in observations
            if o.name in chosen or (not o.alternative_of and not o.optional and o.name not in replaced)]


def load_observations(path: Path | str) -> list[Observation]:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError("OBS.toml", str(path), f"a readable file ({error.strerror})") from None
    except UnicodeDecodeError as error:
        raise InputError("OBS.toml", str(path), f"a UTF-8 text file ({error.reason} at byte {error.start})") from None
    except tomllib.TOMLDecodeError as error:
        raise InputError("OBS.toml", str(path), f"valid TOML ({error})") from None
    return parse_observations(raw, path.parent)


# ---------------------------------------------------------------------------
# a forward run -> the observed quantity
# ---------------------------------------------------------------------------
def _at(series: dict, column: str, t: float | None) -> float:
    times = np.asarray(series["time_s"], float)
    values = np.asarray(series[column], float)
    if t is None:
        return float(values[-1])
    return float(np.interp(t, times, values))


def first_absorption_time(series: dict, case: Case) -> float:
    """The time the first droplet's puddle has gone (linear between the rows; the
    models keep a row at each emptying event); ``nan`` if it never empties."""
    times = np.asarray(series["time_s"], float)
    puddle = np.asarray(series["puddle"], float)
    first = case.train.arrival_times[0]
    tiny = 1e-6 * case.train.droplet_volume
    after = np.nonzero((times > first) & (puddle <= tiny))[0]
    if after.size == 0:
        return math.nan
    k = int(after[0])
    if k == 0 or puddle[k - 1] <= tiny:
        return float(times[k])
    # linear crossing of the tiny threshold between the last wet row and the first empty one
    w = (puddle[k - 1] - tiny) / (puddle[k - 1] - puddle[k])
    return float(times[k - 1] + w * (times[k] - times[k - 1]))


_SERIES_COLUMN = {"center_displacement_m": "center", "max_displacement_m": "max",
                  "absorbed_volume_m3": "absorbed", "puddle_volume_m3": "puddle"}


def predict(obs: Observation, case: Case, record: dict | None) -> np.ndarray:
    """The model's value of ``obs`` for the run ``record`` of ``case`` (SI);
    ``nan`` entries when the run failed or the quantity is undefined."""
    from hierarchy.equilibrium import equilibrium_swelling

    if obs.quantity == "J_eq_free":
        try:
            return np.array([equilibrium_swelling(case.material, "free")])
        except (ValueError, RuntimeError, InputError):
            return np.array([math.nan])
    if obs.quantity == "evaporation_time":
        return np.array([case.droplet_evaporation_time])
    if obs.quantity == "mobility_max":
        from hierarchy.equilibrium import mobility_max

        return np.array([mobility_max(case.material)])
    if record is None or record.get("status") != "ok" or not record.get("series"):
        return np.full(obs.size, math.nan)
    series = {_SERIES_COLUMN.get(k, k): v for k, v in record["series"].items()}
    thickness = case.sample.thickness
    if obs.quantity == "center_stretch":
        return np.array([1.0 + _at(series, "center", obs.time) / thickness])
    if obs.quantity == "max_stretch":
        return np.array([1.0 + _at(series, "max", obs.time) / thickness])
    if obs.quantity == "first_absorption_time":
        return np.array([first_absorption_time(series, case)])
    if obs.quantity == "absorbed_fraction":
        t = obs.time if obs.time is not None else float(series["time_s"][-1])
        landed = sum(1 for a in case.train.arrival_times if a <= t + 1e-12) * case.train.droplet_volume
        return np.array([_at(series, "absorbed", t) / landed if landed > 0 else math.nan])
    if obs.quantity == "top_radial_stretch":
        return np.array([top_radial_stretch(record, case, obs.time)])
    if obs.quantity == "top_displacement_m":
        return np.array([top_displacement(record, case, obs.time, obs.radius)])
    if obs.quantity == "uptake_curve":
        times = np.asarray(series["time_s"], float)
        return np.interp(obs.times, times, np.asarray(series["absorbed"], float))
    if obs.quantity in TIMESERIES:
        return np.array([_at(series, _SERIES_COLUMN[obs.quantity], obs.time)])
    summary = record.get("summary", {})
    if obs.quantity not in summary:
        raise _error(obs.name, "quantity", obs.quantity, "a numeric key of this model's summary.json")
    return np.array([float(summary[obs.quantity])])


def _profile_at(record: dict, t: float | None):
    """(r, z) of the profile at output time ``t`` (the run's last if None), or None."""
    profiles = record.get("profiles") or []
    if not profiles:
        return None
    target = t if t is not None else max(p["time_s"] for p in profiles)
    best = min(profiles, key=lambda p: abs(p["time_s"] - target))
    if abs(best["time_s"] - target) > 1e-6 * max(target, 1.0):
        return None
    return np.asarray(best["r_m"], float), np.asarray(best["z_m"], float)


def top_radial_stretch(record: dict, case: Case, t: float | None) -> float:
    """``R_top / R_s``: the current radius of the top's edge over the reference radius, from the
    profile at output time ``t`` (the run's end if None; :func:`edge_index` finds the edge)."""
    profile = _profile_at(record, t)
    if profile is None:
        return math.nan
    r, z = profile
    return float(r[edge_index(r, z)] / case.sample.radius)


def top_displacement(record: dict, case: Case, t: float | None, radius: float) -> float:
    """Axial displacement of the top at current radius ``radius`` (m), from the profile at output
    time ``t``: the top part (axis to edge) interpolated, minus the as-made thickness."""
    profile = _profile_at(record, t)
    if profile is None:
        return math.nan
    r, z = profile
    k = edge_index(r, z)
    return float(np.interp(radius, r[:k + 1], z[:k + 1]) - case.sample.thickness)


def edge_index(r: np.ndarray, z: np.ndarray) -> int:
    """Index of the top's edge in a profile that runs from the axis along the top to the edge,
    then down the side: the end of the last segment that descends by less than it moves sideways
    (steeper than 45 degrees downwards is the side wall, which never rises back to the top)."""
    dr, dz = np.diff(r), np.diff(z)
    along_top = np.nonzero(dz > -np.abs(dr))[0]
    return int(along_top[-1] + 1) if along_top.size else 0
