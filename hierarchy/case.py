"""Case description: typed, validated objects loaded from TOML or a preset.

A case is a TOML file or a preset name (DESIGN.md section 5). Quantities are
strings with units or bare SI numbers. A ``preset`` key inside a table loads
that preset's table first (a material preset name in ``[material]``, a case
preset name in the other tables, or at the top level for the whole case); the
other keys override it. ``--set section.key=value`` overrides anything after
loading.

Everything here raises :class:`~hierarchy.errors.InputError` on bad input,
naming the field, the value and what was expected.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from . import presets
from .errors import InputError
from .material import Material
from .units import parse_quantity

BOTTOMS = ("roller", "bonded")
SIDES = ("free", "roller")
CONTACTS = ("puddle", "continuous", "bath")
TABLES = ("material", "sample", "train", "run", "numerics")


@dataclass(frozen=True)
class Sample:
    """Elastomer cylinder in its reference (as-made) state, SI."""

    radius: float
    thickness: float
    bottom: str = "roller"
    side: str = "free"

    @property
    def width(self) -> float:
        """``L = 2 R_s``."""
        return 2.0 * self.radius

    @property
    def reference_volume(self) -> float:
        return math.pi * self.radius ** 2 * self.thickness


@dataclass(frozen=True)
class Train:
    """The droplet train. Droplet ``k`` lands at ``t = k * period``."""

    droplet_volume: float
    period: float
    count: int
    footprint_radius: float
    contact: str = "puddle"

    @property
    def arrival_times(self) -> list[float]:
        return [k * self.period for k in range(self.count)]

    @property
    def dispensed_volume(self) -> float:
        return self.count * self.droplet_volume

    @property
    def end_time(self) -> float:
        """End of the wet period of ``contact = "continuous"``: ``count * period``."""
        return self.count * self.period

    @property
    def footprint_area(self) -> float:
        return math.pi * self.footprint_radius ** 2

    @property
    def droplet_radius(self) -> float:
        """Radius of a droplet before impact (sphere of ``droplet_volume``): ``R_d``."""
        return (3.0 * self.droplet_volume / (4.0 * math.pi)) ** (1.0 / 3.0)


@dataclass(frozen=True)
class Run:
    duration: float
    output_times: tuple[float, ...] = ()


@dataclass(frozen=True)
class Numerics:
    """Solver settings; ``None`` means "the model's documented default"."""

    resolution: float = 1.0  # mesh refinement factor (2 = twice as fine)
    time_tolerance: float | None = None  # relative local error per step
    wet_ramp_time: float | None = None  # s, ramp of the boundary mu on wetting
    edge_smoothing_length: float | None = None  # m, smoothing of mu at the wet edge
    max_time_step: float | None = None  # s


@dataclass(frozen=True)
class Case:
    material: Material
    sample: Sample
    train: Train
    run: Run
    numerics: Numerics = field(default_factory=Numerics)
    name: str = "custom"
    description: str = field(default="", compare=False)

    @property
    def dry_polymer_volume(self) -> float:
        """``V_p``: the dry volume of the sample, reference volume / J0."""
        return self.sample.reference_volume / self.material.reference_swelling

    def to_dict(self) -> dict:
        """All inputs in SI (for summary.json and content hashing)."""
        return {
            "name": self.name,
            "material": self.material.to_dict(),
            "sample": asdict(self.sample),
            "train": asdict(self.train),
            "run": {"duration": self.run.duration, "output_times": list(self.run.output_times)},
            "numerics": asdict(self.numerics),
        }


# ---------------------------------------------------------------------------
# raw tables -> objects
# ---------------------------------------------------------------------------
_MATERIAL_FIELDS = {
    "shear_modulus": "pressure",
    "chi": "dimensionless",
    "diffusivity": "diffusivity",
    "molar_volume": "molar_volume",
    "molar_mass": "molar_mass",
    "solvent_density": "density",
    "temperature": "temperature",
    "reference_swelling": "dimensionless",
    "surface_tension": "surface_tension",
    "calibrate_chi_to_free_swelling": "dimensionless",
    "mobility_exponent": "dimensionless",
    "surface_permeance": "velocity",
}
_MATERIAL_TEXT = ("description", "name", "mobility_law")
_SAMPLE_FIELDS = {"radius": "length", "thickness": "length"}
_SAMPLE_CHOICES = {"bottom": BOTTOMS, "side": SIDES}
_TRAIN_FIELDS = {"droplet_volume": "volume", "period": "time", "footprint_radius": "length"}
_TRAIN_CHOICES = {"contact": CONTACTS}
_NUMERICS_FIELDS = {
    "resolution": "dimensionless",
    "time_tolerance": "dimensionless",
    "wet_ramp_time": "time",
    "edge_smoothing_length": "length",
    "max_time_step": "time",
}
_KNOWN_KEYS = {
    "material": set(_MATERIAL_FIELDS) | set(_MATERIAL_TEXT) | {"preset"},
    "sample": set(_SAMPLE_FIELDS) | set(_SAMPLE_CHOICES) | {"preset"},
    "train": set(_TRAIN_FIELDS) | set(_TRAIN_CHOICES) | {"count", "preset"},
    "run": {"duration", "output_times", "preset"},
    "numerics": set(_NUMERICS_FIELDS) | {"preset"},
}


def _positive(field_name, value, dimension):
    magnitude = parse_quantity(value, dimension, field_name)
    if not magnitude > 0:
        raise InputError(field_name, value, "a positive value")
    return magnitude


def _choice(field_name, value, choices):
    if not isinstance(value, str) or value not in choices:
        raise InputError(field_name, value, "one of: " + ", ".join(choices))
    return value


def _expand_material(raw: dict, seen=()) -> dict:
    """Resolve ``preset`` keys of a material table (recursively)."""
    if not isinstance(raw, dict):
        raise InputError("material", raw, "a table")
    raw = dict(raw)
    name = raw.pop("preset", None)
    if name is None:
        return raw
    if not isinstance(name, str) or name not in presets.MATERIAL_PRESETS:
        raise InputError("material.preset", name, "one of: " + ", ".join(presets.MATERIAL_PRESETS))
    if name in seen:
        raise InputError("material.preset", name, "a preset chain without cycles")
    base = _expand_material(presets.material_preset(name), seen + (name,))
    base["name"] = name
    if "molar_volume" in raw and "solvent_density" not in raw:
        base.pop("solvent_density", None)
    if "solvent_density" in raw and "molar_volume" not in raw:
        base.pop("molar_volume", None)
    if "chi" in raw:
        base.pop("calibrate_chi_to_free_swelling", None)
    if "calibrate_chi_to_free_swelling" in raw:
        base.pop("chi", None)
    base.pop("description", None) if "description" in raw else None
    if set(raw) - {"description", "name"}:
        base["name"] = raw.get("name", f"{name} (modified)")
    base.update(raw)
    return base


def _means_infinity(value) -> bool:
    return isinstance(value, str) and value.strip().lower() in ("inf", "infinity", "drained") or (
        isinstance(value, float) and math.isinf(value) and value > 0)


def build_material(raw: dict) -> Material:
    table = _expand_material(raw)
    unknown = set(table) - _KNOWN_KEYS["material"]
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(f"material.{key}", table[key], "a known key: " + ", ".join(sorted(_KNOWN_KEYS["material"])))
    values = {}
    for key, dimension in _MATERIAL_FIELDS.items():
        if key == "surface_permeance" and _means_infinity(table.get(key)):
            values[key] = math.inf  # "inf" (or absent) = drained surface
        elif key in table:
            values[key] = parse_quantity(table[key], dimension, f"material.{key}")
    for key in ("shear_modulus", "diffusivity", "molar_mass", "temperature"):
        if key not in values:
            raise InputError(f"material.{key}", "(missing)", "a value (or a material preset)")
    if "molar_volume" not in values:
        if "solvent_density" not in values:
            raise InputError("material.molar_volume", "(missing)", "a molar volume, or solvent_density to derive it")
        if not values["solvent_density"] > 0:
            raise InputError("material.solvent_density", table["solvent_density"], "a positive value")
        if not values["molar_mass"] > 0:
            raise InputError("material.molar_mass", table["molar_mass"], "a positive value")
        values["molar_volume"] = values["molar_mass"] / values["solvent_density"]
    values.pop("solvent_density", None)
    target = values.pop("calibrate_chi_to_free_swelling", None)
    values.setdefault("reference_swelling", 1.003)
    for text_key in _MATERIAL_TEXT:
        if text_key in table and not isinstance(table[text_key], str):
            raise InputError(f"material.{text_key}", table[text_key], "a string")
    if "mobility_law" in table:
        values["mobility_law"] = table["mobility_law"]
    name = table.get("name", "custom")
    description = table.get("description", "")
    if target is not None:
        from .equilibrium import fit_chi  # noqa: PLC0415 (avoid an import cycle)

        values.pop("chi", None)
        provisional = Material(chi=0.0, name=name, **values)
        values["chi"] = fit_chi(provisional, target, "free")
    if "chi" not in values:
        raise InputError("material.chi", "(missing)", "a value (or a material preset)")
    return Material(name=name, description=description, **values)


def _expand_table(section: str, raw, seen=()) -> dict:
    if not isinstance(raw, dict):
        raise InputError(section, raw, "a table")
    raw = dict(raw)
    name = raw.pop("preset", None)
    if name is None:
        return raw
    if not isinstance(name, str) or name not in presets.CASE_PRESETS:
        raise InputError(f"{section}.preset", name, "a case preset: " + ", ".join(presets.CASE_PRESETS))
    base = presets.case_preset(name).get(section, {})
    base.update(raw)
    return base


def _check_unknown(section, table):
    unknown = set(table) - _KNOWN_KEYS[section]
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(f"{section}.{key}", table[key], "a known key: " + ", ".join(sorted(_KNOWN_KEYS[section])))


def build_case(raw: dict, name: str = "custom") -> Case:
    """Validated :class:`Case` from a raw (TOML-like) dictionary."""
    if not isinstance(raw, dict):
        raise InputError("case", raw, "a table of tables")
    raw = dict(raw)
    top_preset = raw.pop("preset", None)
    if top_preset is not None:
        if not isinstance(top_preset, str) or top_preset not in presets.CASE_PRESETS:
            raise InputError("preset", top_preset, "a case preset: " + ", ".join(presets.CASE_PRESETS))
        base = presets.case_preset(top_preset)
        for section in TABLES:
            if section in raw:
                if not isinstance(raw[section], dict):
                    raise InputError(section, raw[section], "a table")
                if section == "material" and "preset" in raw[section]:
                    base[section] = raw[section]
                else:
                    base.setdefault(section, {}).update(raw[section])
        base["description"] = raw.get("description", base.get("description", ""))
        raw = base
        name = top_preset if name == "custom" else name
    description = raw.pop("description", "")
    if not isinstance(description, str):
        raise InputError("description", description, "a string")
    unknown = set(raw) - set(TABLES)
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(key, raw[key], "a table among: " + ", ".join(TABLES))

    material = build_material(raw.get("material", {"preset": "pdms33-hexane"}))

    sample_t = _expand_table("sample", raw.get("sample", {}))
    _check_unknown("sample", sample_t)
    for key in _SAMPLE_FIELDS:
        if key not in sample_t:
            raise InputError(f"sample.{key}", "(missing)", "a length such as '5 mm'")
    sample = Sample(
        radius=_positive("sample.radius", sample_t["radius"], "length"),
        thickness=_positive("sample.thickness", sample_t["thickness"], "length"),
        bottom=_choice("sample.bottom", sample_t.get("bottom", "roller"), BOTTOMS),
        side=_choice("sample.side", sample_t.get("side", "free"), SIDES),
    )

    train_t = _expand_table("train", raw.get("train", {}))
    _check_unknown("train", train_t)
    for key in ("period", "count"):
        if key not in train_t:
            raise InputError(f"train.{key}", "(missing)", "a value")
    count = train_t["count"]
    if isinstance(count, str):
        try:
            count = int(count.strip())
        except ValueError:
            raise InputError("train.count", train_t["count"], "a positive whole number") from None
    if isinstance(count, float) and count.is_integer():
        count = int(count)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise InputError("train.count", train_t["count"], "a positive whole number")
    footprint = _positive(
        "train.footprint_radius", train_t.get("footprint_radius", min(5e-3, sample.radius)), "length"
    )
    if footprint > sample.radius * (1.0 + 1e-12):
        raise InputError(
            "train.footprint_radius", train_t.get("footprint_radius"),
            f"at most the sample radius ({sample.radius * 1e3:g} mm)",
        )
    train = Train(
        droplet_volume=_positive("train.droplet_volume", train_t.get("droplet_volume", 1e-8), "volume"),
        period=_positive("train.period", train_t["period"], "time"),
        count=count,
        footprint_radius=min(footprint, sample.radius),
        contact=_choice("train.contact", train_t.get("contact", "puddle"), CONTACTS),
    )

    run_t = _expand_table("run", raw.get("run", {}))
    _check_unknown("run", run_t)
    default_duration = 2.0 * train.end_time
    duration = _positive("run.duration", run_t.get("duration", default_duration), "time")
    times_raw = run_t.get("output_times", [])
    if not isinstance(times_raw, (list, tuple)):
        raise InputError("run.output_times", times_raw, "a list of times such as ['2 min', '5 min']")
    output_times = []
    for k, item in enumerate(times_raw):
        t = parse_quantity(item, "time", f"run.output_times[{k}]")
        if not t > 0:
            raise InputError(f"run.output_times[{k}]", item, "a positive time")
        if t > duration * (1.0 + 1e-12):
            raise InputError(f"run.output_times[{k}]", item, f"a time within run.duration ({duration:g} s)")
        output_times.append(min(t, duration))
    run = Run(duration=duration, output_times=tuple(sorted(set(output_times))))

    numerics_t = _expand_table("numerics", raw.get("numerics", {}))
    _check_unknown("numerics", numerics_t)
    numerics_values = {
        key: _positive(f"numerics.{key}", numerics_t[key], dim)
        for key, dim in _NUMERICS_FIELDS.items() if key in numerics_t
    }
    numerics = Numerics(**numerics_values)
    return Case(material, sample, train, run, numerics, name=name, description=description)


# ---------------------------------------------------------------------------
# files, presets, overrides
# ---------------------------------------------------------------------------
def parse_override(text: str) -> tuple[list[str], object]:
    """``"section.key=value"`` -> (``["section", "key"]``, value parsed like TOML,
    or the bare string when it is not a TOML value, e.g. ``2 mm``)."""
    if not isinstance(text, str) or "=" not in text:
        raise InputError("--set", text, "section.key=value")
    path, value_text = text.split("=", 1)
    keys = [part.strip() for part in path.strip().split(".")]
    if len(keys) != 2 or not all(keys):
        raise InputError("--set", text, "section.key=value with exactly one dot in the key")
    try:
        value = tomllib.loads(f"v = {value_text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text.strip()
    return keys, value


def raw_case(source: str | Path) -> tuple[dict, str]:
    """Raw table and name for a preset name or a TOML path."""
    source_text = str(source)
    if source_text in presets.CASE_PRESETS:
        return presets.case_preset(source_text), source_text
    path = Path(source_text)
    if path.suffix.lower() != ".toml" and not path.exists():
        raise InputError(
            "case", source_text, "a case preset (" + ", ".join(presets.CASE_PRESETS) + ") or a path to a .toml file"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError("case", source_text, f"a readable UTF-8 TOML file ({type(error).__name__})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise InputError("case", source_text, f"valid TOML ({error})") from None
    return raw, path.stem


def apply_overrides(raw: dict, overrides) -> dict:
    raw = copy.deepcopy(raw)
    for text in overrides or ():
        (section, key), value = parse_override(text)
        if section not in TABLES:
            raise InputError(f"--set {section}.{key}", value, "a section among: " + ", ".join(TABLES))
        table = raw.setdefault(section, {})
        if not isinstance(table, dict):
            raise InputError(section, table, "a table")
        if section == "material" and key in ("chi",):
            table.pop("calibrate_chi_to_free_swelling", None)
        table[key] = value
    return raw


def load_case(source: str | Path = presets.DEFAULT_CASE, overrides=()) -> Case:
    """Load a case from a preset name or TOML path, then apply ``--set`` overrides."""
    raw, name = raw_case(source)
    return build_case(apply_overrides(raw, overrides), name=name)
