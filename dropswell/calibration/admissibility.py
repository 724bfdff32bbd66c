"""Admissibility with sources: literature bounds and priors of a parameter set.

The data are in docs/data/pdms-hexane-literature.toml (format and evaluation in
docs/parts/calibrate.md, "Admissibility: sourced bounds"): ``[[literature]]``
entries, bounds and priors from other measurements, each quoting its source. What
the seed paper itself observed (including one-sided statements such as its "> 2
min" evaporation time) is calibration data: docs/data/phadnis2018.toml.

* :func:`load_literature` reads and validates a file (:class:`InputError` naming
  the entry and the field);
* :func:`evaluate` computes each constrained quantity of a material (and, for the
  environment's terms, an :class:`~hierarchy.case.Environment`): material keys
  directly, derived ones (``mobility_max``, ``J_eq_free``, ...) from
  :mod:`hierarchy.constitutive` and :mod:`hierarchy.equilibrium`;
* :func:`admissible` -> ``(ok, [names of failing bounds])``;
* :func:`prior_observations` turns the priors into ``model = "prior"`` observations
  of ``dropswell calibrate`` (:class:`dropswell.calibration.observations.Observation`), and
  :func:`bound_observations` the bounds into one-sided ones (a fit within the bounds);
* :func:`preset_table` is the generated table of docs/parts/calibrate.md.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierarchy.constitutive import GAS_CONSTANT
from hierarchy.equilibrium import mobility_max
from hierarchy.errors import InputError

ROOT = Path(__file__).resolve().parents[2]  # the source tree: dropswell/calibration/ is two levels down
DEFAULT_FILE = ROOT / "docs" / "data" / "pdms-hexane-literature.toml"

KINDS = ("upper_bound", "lower_bound", "range", "prior")
CHECKED = ("read", "partly", "memory")
SECTIONS = ("literature",)
# quantity -> hierarchy.units dimension of its value
QUANTITIES = {
    "material.shear_modulus": "pressure",
    "material.chi": "dimensionless",
    "material.diffusivity": "diffusivity",
    "material.mobility_exponent": "dimensionless",
    "material.surface_permeance": "velocity",
    "mobility_max": "diffusivity",
    "J_eq_free": "dimensionless",
    "environment.vapour_activity": "dimensionless",
    "environment.vapour_transfer_coefficient": "velocity",
    "environment.evaporation_rate": "velocity",
}
# quantities that need a modelled vapour (environment with k_v > 0); otherwise "not applicable"
ENVIRONMENT_QUANTITIES = ("environment.vapour_activity", "environment.vapour_transfer_coefficient",
                          "environment.evaporation_rate")
_COMMON = {"name", "quantity", "kind", "unit", "source", "note", "checked", "temperature", "activation_energy"}
_KIND_KEYS = {"upper_bound": {"value"}, "lower_bound": {"value"}, "range": {"low", "high"},
              "prior": {"value", "sigma"}}
# a material value at a bound's end (75 kPa written as 75 kPa) is inside it
_REL_TOL = 1e-9


@dataclass(frozen=True)
class Entry:
    """One bound or prior of the file, in SI."""

    name: str
    section: str  # "literature"
    quantity: str
    kind: str
    lower: float = -math.inf  # SI, the bound's ends (-inf/inf: open; a prior has neither)
    upper: float = math.inf
    value: float | None = None  # prior mean, or the single number of a one-sided bound
    sigma: float | None = None
    unit: str = ""
    temperature: float | None = None  # K, where the number holds
    activation_energy: float | None = None  # J/mol: the number scales as exp(-Ea/R (1/T - 1/T_ref))
    checked: str = ""
    source: str = ""
    note: str = ""

    @property
    def is_bound(self) -> bool:
        return self.kind != "prior"

    def scale(self, temperature: float | None = None) -> float:
        """The factor on the entry's numbers at ``temperature`` (K): Arrhenius from the entry's
        temperature with its activation energy, 1 without one (or when ``temperature`` is None)."""
        if self.activation_energy is None or temperature is None or self.temperature is None:
            return 1.0
        return math.exp(-self.activation_energy / GAS_CONSTANT * (1.0 / temperature - 1.0 / self.temperature))

    def limits(self, temperature: float | None = None) -> tuple[float, float]:
        """(lower, upper) in SI at ``temperature`` (K)."""
        scale = self.scale(temperature)
        return self.lower * scale, self.upper * scale


@dataclass(frozen=True)
class Literature:
    entries: tuple[Entry, ...]
    description: str = ""
    path: str = ""

    def __getitem__(self, name: str) -> Entry:
        for entry in self.entries:
            if entry.name == name:
                return entry
        raise KeyError(name)

    @property
    def bounds(self) -> tuple[Entry, ...]:
        return tuple(e for e in self.entries if e.section == "literature" and e.is_bound)

    @property
    def priors(self) -> tuple[Entry, ...]:
        return tuple(e for e in self.entries if e.kind == "prior")



@dataclass(frozen=True)
class Check:
    """One entry evaluated for a parameter set.

    ``passed``: True/False for a bound that applies; None for a prior (evidence, not a test)
    and for an entry that does not apply (an environment term of a case without vapour)."""

    name: str
    section: str
    quantity: str
    kind: str
    value: float  # the parameter set's value of the quantity (SI; nan when not applicable)
    lower: float
    upper: float
    passed: bool | None
    applicable: bool
    unit: str
    source: str
    z: float | None = None  # prior: (value - mean)/sigma

    def to_dict(self) -> dict:
        return {"name": self.name, "section": self.section, "quantity": self.quantity, "kind": self.kind,
                "value": self.value, "lower": self.lower, "upper": self.upper, "passed": self.passed,
                "applicable": self.applicable, "unit": self.unit, "z": self.z, "source": self.source}


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
def _error(section, name, key, value, expected):
    return InputError(f"{section} '{name}'.{key}", value, expected)


def _si(section, name, key, raw, dimension):
    from hierarchy.units import parse_quantity

    if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
        raise _error(section, name, key, raw, f"a number or a quantity with a unit of dimension {dimension}")
    try:
        return parse_quantity(raw, dimension, f"{section} '{name}'.{key}")
    except InputError as error:
        raise _error(section, name, key, raw, error.expected) from None


def _text(section, name, key, raw, required=True):
    if raw is None and not required:
        return ""
    if not isinstance(raw, str) or (required and not raw.strip()):
        raise _error(section, name, key, "(missing)" if raw is None else raw, "a non-empty string")
    return raw


def _parse_entry(section: str, index: int, raw) -> Entry:
    if not isinstance(raw, dict):
        raise InputError(f"{section}[{index}]", raw, "a table")
    name = raw.get("name")
    if not isinstance(name, str) or not name.strip():
        raise InputError(f"{section}[{index}].name", name, "a non-empty string")
    quantity = raw.get("quantity")
    if quantity not in QUANTITIES:
        raise _error(section, name, "quantity", quantity, "one of: " + ", ".join(QUANTITIES))
    kind = raw.get("kind")
    if kind not in KINDS:
        raise _error(section, name, "kind", kind, "one of: " + ", ".join(KINDS))
    allowed = _COMMON | _KIND_KEYS[kind]
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise _error(section, name, unknown[0], raw[unknown[0]], "a known key for kind " + kind + ": "
                     + ", ".join(sorted(allowed)))
    for key in sorted(_KIND_KEYS[kind]):
        if key not in raw:
            raise _error(section, name, key, "(missing)", f"a value (kind {kind!r} needs "
                         + ", ".join(sorted(_KIND_KEYS[kind])) + ")")
    dimension = QUANTITIES[quantity]
    numbers = {key: _si(section, name, key, raw[key], dimension) for key in _KIND_KEYS[kind]}
    lower, upper, value, sigma = -math.inf, math.inf, None, None
    if kind == "upper_bound":
        upper = value = numbers["value"]
    elif kind == "lower_bound":
        lower = value = numbers["value"]
    elif kind == "range":
        lower, upper = numbers["low"], numbers["high"]
        if not lower < upper:
            raise _error(section, name, "high", raw["high"], f"a value above low ({raw['low']})")
    else:
        value, sigma = numbers["value"], numbers["sigma"]
        if not sigma > 0:
            raise _error(section, name, "sigma", raw["sigma"], "a positive standard deviation")
    unit = raw.get("unit", "")
    if not isinstance(unit, str):
        raise _error(section, name, "unit", unit, "a unit string ('' = dimensionless)")
    _si(section, name, "unit", f"1 {unit}" if unit else 1, dimension)
    temperature = _si(section, name, "temperature", raw["temperature"], "temperature") if "temperature" in raw else None
    activation = None
    if "activation_energy" in raw:
        if temperature is None:
            raise _error(section, name, "temperature", "(missing)", "the reference temperature of activation_energy")
        activation = _si(section, name, "activation_energy", raw["activation_energy"], "chemical_potential")
    checked = raw.get("checked")
    if checked not in CHECKED:
        raise _error(section, name, "checked", checked, "one of: " + ", ".join(CHECKED)
                     + " (how the quoted number was verified)")
    return Entry(name=name, section=section, quantity=quantity, kind=kind, lower=lower, upper=upper, value=value,
                 sigma=sigma, unit=unit, temperature=temperature, activation_energy=activation,
                 checked=checked,
                 source=_text(section, name, "source", raw.get("source")),
                 note=_text(section, name, "note", raw.get("note")))


def parse_literature(raw: dict, path: str = "") -> Literature:
    """Validate a parsed literature file (the tables of :data:`SECTIONS` and a description)."""
    unknown = sorted(set(raw) - set(SECTIONS) - {"description"})
    if unknown:
        raise InputError(unknown[0], raw[unknown[0]], "only [[literature]] tables (and a description)")
    entries = []
    for section in SECTIONS:
        items = raw.get(section, [])
        if not isinstance(items, list):
            raise InputError(section, items, f"[[{section}]] tables")
        entries += [_parse_entry(section, k, item) for k, item in enumerate(items)]
    if not any(e.section == "literature" for e in entries):
        raise InputError("literature", raw.get("literature"), "at least one [[literature]] table")
    names = [e.name for e in entries]
    for entry in entries:
        if names.count(entry.name) > 1:
            raise _error(entry.section, entry.name, "name", entry.name, "a name used once in the file")
    return Literature(tuple(entries), str(raw.get("description", "")), path)


def load_literature(path: Path | str | None = None) -> Literature:
    """Read and validate a literature file (default: docs/data/pdms-hexane-literature.toml)."""
    path = Path(path) if path is not None else DEFAULT_FILE
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        what = "valid TOML" if isinstance(error, tomllib.TOMLDecodeError) else "a readable UTF-8 file"
        raise InputError("LITERATURE.toml", str(path), f"{what} ({error})") from None
    return parse_literature(raw, str(path))


# ---------------------------------------------------------------------------
# the constrained quantities of a parameter set
# ---------------------------------------------------------------------------
def free_swelling(material) -> float:
    """The free-swelling equilibrium ``J_eq`` in pure solvent (nan if it has none)."""
    from hierarchy.equilibrium import equilibrium_swelling

    try:
        return float(equilibrium_swelling(material, "free"))
    except (ValueError, RuntimeError):
        return math.nan


def quantity_value(quantity: str, material, environment=None, entry: Entry | None = None) -> float | None:
    """The value (SI) of ``quantity`` for the parameter set; None when it does not apply
    (an environment term without a modelled vapour)."""
    if quantity.startswith("material."):
        return float(getattr(material, quantity.split(".", 1)[1]))
    if quantity == "mobility_max":
        return mobility_max(material)
    if quantity == "J_eq_free":
        return free_swelling(material)
    if quantity in ENVIRONMENT_QUANTITIES:
        if environment is None or not environment.active:
            return None
        return float(getattr(environment, quantity.split(".", 1)[1]))
    raise KeyError(quantity)


def _check(entry: Entry, material, environment) -> Check:
    value = quantity_value(entry.quantity, material, environment, entry)
    lower, upper = entry.limits(material.temperature)
    if value is None:
        return Check(entry.name, entry.section, entry.quantity, entry.kind, math.nan, lower, upper, None, False,
                     entry.unit, entry.source)
    if entry.kind == "prior":
        scale = entry.scale(material.temperature)
        return Check(entry.name, entry.section, entry.quantity, entry.kind, value, lower, upper, None, True,
                     entry.unit, entry.source, z=(value - scale * entry.value) / (scale * entry.sigma))
    slack_low = _REL_TOL * abs(lower) if math.isfinite(lower) else 0.0
    slack_high = _REL_TOL * abs(upper) if math.isfinite(upper) else 0.0
    passed = bool(lower - slack_low <= value <= upper + slack_high)  # nan fails
    return Check(entry.name, entry.section, entry.quantity, entry.kind, value, lower, upper, passed, True,
                 entry.unit, entry.source)


def evaluate(material, environment=None, literature: Literature | None = None) -> list[Check]:
    """Every entry of ``literature`` (default file) evaluated for ``material`` (a
    :class:`hierarchy.material.Material`) and ``environment`` (optional
    :class:`hierarchy.case.Environment`)."""
    literature = literature if literature is not None else load_literature()
    return [_check(e, material, environment) for e in literature.entries]


def admissible(material, environment=None, literature: Literature | None = None) -> tuple[bool, list[str]]:
    """``(True, [])`` when every applicable literature bound holds, else ``(False, names of the
    failing bounds)``. Priors are never tests."""
    failing = failing_bounds(evaluate(material, environment, literature))
    return not failing, failing


def failing_bounds(checks: list[Check]) -> list[str]:
    """The names of the bounds that fail (``passed is None``: a prior, or a term the case does not have)."""
    return [c.name for c in checks if c.passed is False]


# a sourced bound imposed on a fit: violating it by this fraction of its value costs 1 in chi-square
BOUND_RELATIVE_SIGMA = 0.05


def bound_observations(literature: Literature | None = None, case: str = "phadnis-film",
                       relative_sigma: float = BOUND_RELATIVE_SIGMA) -> list:
    """The bounds of ``literature`` as one-sided observations of ``dropswell calibrate`` (a fit
    *within* the sourced bounds; docs/parts/calibrate.md, "Bounds"): a material key as a
    ``prior``-model bound, ``mobility_max`` and ``J_eq_free`` as level-0 bounds; a range gives
    two. Each bound's sigma is ``relative_sigma`` of its value (the bound is imposed softly:
    the self-diffusion ceiling, for one, is known to a few percent and the room temperature
    not at all). Bounds on environment terms apply only where the vapour is modelled, so they
    are not imposed here (their admissibility is checked after the fit)."""
    from hierarchy.case import read_case

    from .observations import PRIOR_KEYS, Observation

    literature = literature if literature is not None else load_literature()
    case_obj = read_case(case)
    out = []
    for entry in literature.bounds:
        if entry.quantity in ENVIRONMENT_QUANTITIES:
            continue
        if entry.quantity in PRIOR_KEYS:
            model = "prior"
        elif entry.quantity in ("mobility_max", "J_eq_free"):
            model = "level0"
        else:
            raise _error(entry.section, entry.name, "quantity", entry.quantity, "a quantity a calibration can bound")
        lower, upper = entry.limits(case_obj.material.temperature)
        for kind, value in (("lower_bound", lower), ("upper_bound", upper)):
            if not math.isfinite(value):
                continue
            side = "" if entry.kind != "range" else (" (low)" if kind == "lower_bound" else " (high)")
            out.append(Observation(name=f"bound {entry.name}{side}", case_source=case, overrides=(), model=model,
                                   quantity=entry.quantity, value=np.array([value]),
                                   sigma=np.array([relative_sigma * abs(value)]), unit=entry.unit,
                                   source=entry.source, case=case_obj, kind=kind))
    return out


def prior_observations(literature: Literature | None = None, case=None) -> list:
    """The priors of ``literature`` on calibratable material keys as ``model = "prior"``
    observations of ``dropswell calibrate`` (:class:`dropswell.calibration.observations.Observation`).

    ``case``: the case the prior reads an unvaried parameter from (a preset name, a path or a
    :class:`~hierarchy.case.Case`; default the default case preset): give the case of the
    other observations so that both see the same material. Priors on quantities that are not
    calibration parameters are refused (``InputError`` naming the entry)."""
    from hierarchy import presets
    from hierarchy.case import Case, read_case

    from .observations import PRIOR_KEYS, Observation

    literature = literature if literature is not None else load_literature()
    case_source = presets.DEFAULT_CASE if case is None else case
    case_obj = case_source if isinstance(case_source, Case) else read_case(case_source)
    name = case_obj.name if isinstance(case_source, Case) else str(case_source)
    out = []
    for entry in literature.priors:
        if entry.quantity not in PRIOR_KEYS:
            raise _error(entry.section, entry.name, "quantity", entry.quantity,
                         "for a prior used in calibration, one of: " + ", ".join(PRIOR_KEYS))
        scale = entry.scale(case_obj.material.temperature)
        out.append(Observation(name=f"prior {entry.name}", case_source=name, overrides=(), model="prior",
                               quantity=entry.quantity, value=np.array([scale * entry.value]),
                               sigma=np.array([scale * entry.sigma]), unit=entry.unit,
                               source=entry.source, case=case_obj))
    return out


# ---------------------------------------------------------------------------
# the generated table of docs/parts/calibrate.md
# ---------------------------------------------------------------------------
def _shown(value: float, check: Check) -> str:
    """``value`` (SI) in the entry's display unit, 3 significant digits."""
    from hierarchy.units import parse_quantity

    if math.isnan(value):
        return "-"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    per_unit = parse_quantity(f"1 {check.unit}", QUANTITIES[check.quantity], "unit") if check.unit else 1.0
    return f"{value / per_unit:.4g}"


def _limit_text(check: Check, entry: Entry) -> str:
    if check.kind == "prior":
        text = f"prior {_shown(entry.value, check)} +- {_shown(entry.sigma, check)}"
    else:
        low, high = _shown(check.lower, check), _shown(check.upper, check)
        text = {"upper_bound": f"<= {high}", "lower_bound": f">= {low}", "range": f"{low} .. {high}"}[check.kind]
    return text + (f" {check.unit}" if check.unit else "")


def _cell(check: Check) -> str:
    if not check.applicable:
        return "n/a"
    value = _shown(check.value, check)
    if check.kind == "prior":
        return f"{value} (z = {check.z:+.2f})"
    return f"{value} {'pass' if check.passed else '**FAIL**'}"


def preset_table(columns: dict, literature: Literature | None = None, quantities=None) -> str:
    """A markdown table: one row per entry (those of ``quantities`` if given), one column per
    ``{label: Material or (Material, Environment)}``, each cell the value and pass/FAIL (a
    prior: its z-score; n/a: a vapour term of a case without vapour)."""
    literature = literature if literature is not None else load_literature()
    pairs = {label: (c if isinstance(c, tuple) else (c, None)) for label, c in columns.items()}
    checks = {label: evaluate(m, env, literature) for label, (m, env) in pairs.items()}
    labels = list(pairs)
    lines = ["| entry | from | quantity | bound | " + " | ".join(labels) + " |",
             "| --- | --- | --- | --- | " + " | ".join("---" for _ in labels) + " |"]
    for k, entry in enumerate(literature.entries):
        if quantities is not None and entry.quantity not in quantities:
            continue
        first = checks[labels[0]][k]
        lines.append(f"| {entry.name} | {entry.section} | {entry.quantity} | {_limit_text(first, entry)} | "
                     + " | ".join(_cell(checks[label][k]) for label in labels) + " |")
    return "\n".join(lines)


# example gases of the second table: (label, vapour_activity, vapour_transfer_coefficient in m/s)
DOC_ENVIRONMENTS = (("no vapour (k_v = 0)", 0.0, 0.0), ("dry air, k_v = 2.0e-6", 0.0, 2.0e-6),
                    ("a = 0.5, k_v = 2.0e-6", 0.5, 2.0e-6), ("a = 0.9, k_v = 1.0e-5", 0.9, 1.0e-5),
                    ("a = 0.5, k_v = 3.0e-5", 0.5, 3.0e-5))


def doc_tables(literature: Literature | None = None) -> str:
    """The generated tables of docs/parts/calibrate.md: the material presets against every
    entry (no vapour), then the vapour entries for example gases (any material)."""
    from hierarchy import presets
    from hierarchy.case import Environment, build_material

    literature = literature if literature is not None else load_literature()
    materials = {name: build_material({"preset": name}) for name in presets.MATERIAL_PRESETS}
    gases = {label: (materials["pdms33-hexane-calibrated"], Environment(vapour_activity=a, vapour_transfer_coefficient=k))
             for label, a, k in DOC_ENVIRONMENTS}
    vapour = set(ENVIRONMENT_QUANTITIES)
    return ("The material presets (no vapour modelled):\n\n" + preset_table(materials, literature)
            + "\n\nThe vapour entries for example gases (they do not depend on the material):\n\n"
            + preset_table(gases, literature, quantities=vapour))
