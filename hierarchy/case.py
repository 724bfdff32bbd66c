"""Case description: typed, validated objects loaded from TOML or a preset.

A case is a TOML file or a preset name (docs/interface.md, "Case files").
Quantities are strings with units or bare SI numbers. A ``preset`` key inside a
table loads that preset's table first (a material preset name in
``[material]``, a case preset name in the other tables, or at the top level for
the whole case); the other keys override it. ``--set section.key=value``
overrides anything after loading.

Everything here raises :class:`~hierarchy.errors.InputError` on bad input,
naming the field, the value and what was expected. The objects validate
themselves (``__post_init__``), so a case built or changed from Python
(:meth:`Case.replace`) obeys the same rules and limits as a file.

Limits (docs/interface.md, "Limits and warnings"): :data:`LIMITS` holds a hard
range per field (outside it: InputError, exit 2) and a usual range (outside it:
a warning from :func:`case_warnings`, printed on stderr by the commands and kept
in ``summary.json["warnings"]``).

Duration rule: when a case comes from a preset and the user changes a
``train`` key but not ``run.duration``, the duration is the new train's end
(``count * period``) plus the preset's own post-train time (its duration minus
its train's end, at least 0), so the whole train is always dispensed; the
preset's output times beyond that duration are dropped. A train that still
does not fit in the run (an explicit ``run.duration``) is reported by
:func:`case_warnings`.
"""

from __future__ import annotations

import copy
import json
import dataclasses
import math
import tomllib
from dataclasses import asdict, dataclass, field
from typing import NamedTuple
from pathlib import Path

from . import presets
from .errors import InputError
from .material import Material
from .units import parse_quantity

BOTTOMS = ("roller", "bonded")
SIDES = ("free", "roller")
CONTACTS = ("puddle", "continuous", "bath")
WETTED_AREAS = ("footprint", "spreading")
OVERFLOWS = ("none", "side-wall")
TABLES = ("material", "sample", "train", "run", "numerics", "environment")
TOP_LEVEL_KEYS = ("preset", "description") + TABLES


class Limit(NamedTuple):
    """``hard``: outside it the input is refused; ``usual``: outside it a warning."""

    unit: str  # SI unit of the bounds, for messages
    hard: tuple[float, float]
    usual: tuple[float, float]


# Hard limits keep every case computable (memory and time are bounded: at most
# MAX_DROPLETS arrival times, one timeseries row per arrival and output time);
# the usual ranges bracket droplet-on-elastomer experiments. docs/interface.md
# lists both; change them together.
MAX_DROPLETS = 1_000_000
MAX_OUTPUT_TIMES = 10_000
LIMITS: dict[str, Limit] = {
    "sample.radius": Limit("m", (1e-6, 10.0), (1e-4, 0.5)),
    "sample.thickness": Limit("m", (1e-7, 10.0), (1e-5, 0.2)),
    "train.droplet_volume": Limit("m^3", (1e-15, 1e-3), (1e-11, 1e-6)),
    "train.period": Limit("s", (1e-6, 1e9), (1e-2, 86400.0)),
    "train.count": Limit("", (1, MAX_DROPLETS), (1, 10_000)),
    "train.footprint_radius": Limit("m", (1e-7, 10.0), (1e-5, 0.5)),
    "run.duration": Limit("s", (1e-6, 1e12), (1e-1, 3e6)),
    "numerics.resolution": Limit("", (0.05, 8.0), (0.25, 4.0)),
    "numerics.time_tolerance": Limit("", (1e-12, 0.5), (1e-9, 1e-2)),
    "material.shear_modulus": Limit("Pa", (1e-3, 1e12), (1e2, 1e8)),
    "material.diffusivity": Limit("m^2/s", (1e-20, 1e-3), (1e-13, 1e-6)),
    "material.temperature": Limit("K", (1e-3, 1e4), (200.0, 450.0)),
    "train.puddle_thickness": Limit("m", (1e-7, 1.0), (1e-5, 5e-3)),
    "environment.vapour_activity": Limit("", (0.0, 1.0), (0.0, 1.0)),
    # k_v = k_g p_sat Omega / RT: still air over a 5 mm puddle of hexane gives ~2e-6 m/s
    # (docs/theory.md, "Ambient vapour and evaporation"); forced convection a few times more
    "environment.vapour_transfer_coefficient": Limit("m/s", (0.0, 1e-2), (0.0, 1e-4)),
    "environment.exposure_before_train": Limit("s", (0.0, 1e9), (0.0, 86400.0)),
}


def _limit_text(key: str, bounds) -> str:
    unit = LIMITS[key].unit
    lo, hi = (f"{b:g}" + (f" {unit}" if unit else "") for b in bounds)
    return f"{lo} .. {hi}"


def check_hard_limit(key: str, value: float, shown=None) -> None:
    """InputError when ``value`` (SI) is outside the hard range of ``key``."""
    lo, hi = LIMITS[key].hard
    if not (lo <= value <= hi):
        raise InputError(key, value if shown is None else shown, f"a value within the hard limits {_limit_text(key, (lo, hi))}")


@dataclass(frozen=True)
class Sample:
    """Elastomer cylinder in its reference (as-made) state, SI."""

    radius: float
    thickness: float
    bottom: str = "roller"
    side: str = "free"

    def __post_init__(self):
        check_hard_limit("sample.radius", _number("sample.radius", self.radius))
        check_hard_limit("sample.thickness", _number("sample.thickness", self.thickness))
        _choice("sample.bottom", self.bottom, BOTTOMS)
        _choice("sample.side", self.side, SIDES)

    def replace(self, **changes) -> Sample:
        """A copy with ``changes`` (SI values), validated."""
        return dataclasses.replace(self, **changes)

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
    # the wetted-area law (docs/theory.md, "The wetted area"): "footprint" (fixed radius) or
    # "spreading" (a puddle layer of thickness puddle_thickness: a = min(R_s, max(a_fp, sqrt(q / (pi h)))))
    wetted_area: str = "footprint"
    puddle_thickness: float | None = None  # m; None: droplet_volume / (pi footprint_radius^2)
    overflow: str = "none"  # "side-wall": a puddle pinned at the top edge holds at most a hemisphere

    def __post_init__(self):
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise InputError("train.count", self.count, "a positive whole number")
        if self.count > MAX_DROPLETS:  # bounds the arrival list (8 bytes x count) and the output rows
            raise InputError("train.count", self.count, f"at most {MAX_DROPLETS} droplets (hard limit)")
        for key in ("droplet_volume", "period", "footprint_radius"):
            check_hard_limit(f"train.{key}", _number(f"train.{key}", getattr(self, key)))
        _choice("train.contact", self.contact, CONTACTS)
        _choice("train.wetted_area", self.wetted_area, WETTED_AREAS)
        _choice("train.overflow", self.overflow, OVERFLOWS)
        if self.puddle_thickness is not None:
            check_hard_limit("train.puddle_thickness", _number("train.puddle_thickness", self.puddle_thickness))
        if self.wetted_area == "spreading" and self.contact != "puddle":
            raise InputError("train.wetted_area", self.wetted_area,
                             f"\"footprint\" with train.contact = \"{self.contact}\" (a spreading wetted area "
                             "follows the puddle's volume: train.contact = \"puddle\")")
        if self.overflow != "none" and self.contact != "puddle":
            raise InputError("train.overflow", self.overflow,
                             f"\"none\" with train.contact = \"{self.contact}\" (overflow needs a puddle)")

    def replace(self, **changes) -> Train:
        """A copy with ``changes`` (SI values), validated."""
        return dataclasses.replace(self, **changes)

    @property
    def arrival_times(self) -> list[float]:
        """Arrival times ``k * period``; at most :data:`MAX_DROPLETS` (checked on construction)."""
        return [k * self.period for k in range(self.count)]

    def arrivals_until(self, t_end: float) -> int:
        """How many droplets land at or before ``t_end`` (as the models count them), without the list."""
        if t_end < 0:
            return 0
        return min(self.count, math.floor(t_end / self.period * (1.0 + 1e-12)) + 1)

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
    def spreading_thickness(self) -> float:
        """``h`` of the spreading law: ``puddle_thickness``, or the layer of one droplet on the footprint."""
        if self.puddle_thickness is not None:
            return self.puddle_thickness
        return self.droplet_volume / self.footprint_area

    @property
    def spreads(self) -> bool:
        """True when the spreading law can take the wetted area beyond the footprint: a puddle can
        hold more than one layer of thickness ``h`` on it (more than one droplet, or one droplet
        thicker than the layer); otherwise the law is the fixed footprint exactly."""
        if self.wetted_area != "spreading":
            return False
        return self.count > 1 or self.droplet_volume > self.spreading_thickness * self.footprint_area * (1.0 + 1e-12)

    def wetted_radius(self, puddle_volume: float, sample_radius: float) -> float:
        """Radius of the wetted top for a puddle of ``puddle_volume`` (m^3): the footprint, or with
        the spreading law ``min(R_s, max(a, sqrt(q / (pi h))))``: an impact spreads each droplet to
        the footprint ``a``; a puddle holding more than a layer ``h`` on it spreads further, and
        recedes to the footprint as it is absorbed (0 for an empty puddle)."""
        if puddle_volume <= 0:
            return 0.0
        if self.wetted_area == "footprint":
            return self.footprint_radius
        spread = math.sqrt(puddle_volume / (math.pi * self.spreading_thickness))
        return min(sample_radius, max(self.footprint_radius, spread))

    @property
    def droplet_radius(self) -> float:
        """Radius of a droplet before impact (sphere of ``droplet_volume``): ``R_d``."""
        return (3.0 * self.droplet_volume / (4.0 * math.pi)) ** (1.0 / 3.0)


@dataclass(frozen=True)
class Run:
    duration: float
    output_times: tuple[float, ...] = ()
    # a preset's output times the duration rule dropped (for the warning; not part of the case's identity)
    dropped_output_times: tuple[float, ...] = dataclasses.field(default=(), compare=False, repr=False)

    def __post_init__(self):
        check_hard_limit("run.duration", _number("run.duration", self.duration))
        if len(self.output_times) > MAX_OUTPUT_TIMES:
            raise InputError("run.output_times", f"{len(self.output_times)} times", f"at most {MAX_OUTPUT_TIMES} output times")
        for k, t in enumerate(self.output_times):
            if not (_number(f"run.output_times[{k}]", t) > 0 and t <= self.duration * (1.0 + 1e-12)):
                raise InputError(f"run.output_times[{k}]", t, f"a positive time within run.duration ({self.duration:g} s)")

    def replace(self, **changes) -> Run:
        """A copy with ``changes`` (SI values), validated; output times are kept sorted."""
        if "output_times" in changes:
            changes["output_times"] = tuple(sorted(set(changes["output_times"])))
        changes.setdefault("dropped_output_times", ())  # a rule of the files, not of replace
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Numerics:
    """Solver settings; ``None`` means "the model's documented default"."""

    resolution: float = 1.0  # mesh refinement factor (2 = twice as fine)
    time_tolerance: float | None = None  # relative local error per step
    wet_ramp_time: float | None = None  # s, ramp of the boundary mu on wetting
    edge_smoothing_length: float | None = None  # m, smoothing of mu at the wet edge
    max_time_step: float | None = None  # s

    def __post_init__(self):
        check_hard_limit("numerics.resolution", _number("numerics.resolution", self.resolution))
        if self.time_tolerance is not None:
            check_hard_limit("numerics.time_tolerance", _number("numerics.time_tolerance", self.time_tolerance))
        for key in ("wet_ramp_time", "edge_smoothing_length", "max_time_step"):
            value = getattr(self, key)
            if value is not None and not _number(f"numerics.{key}", value) > 0:
                raise InputError(f"numerics.{key}", value, "a positive value")

    def replace(self, **changes) -> Numerics:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Environment:
    """The gas around the sample (docs/theory.md, "Ambient vapour and evaporation").

    ``vapour_activity`` ``a`` (0-1) of the solvent in the gas;
    ``vapour_transfer_coefficient`` ``k_v`` (m/s): the *liquid* solvent volume
    exchanged per unit current area and time per unit activity difference
    (``k_v = k_g p_sat Omega / RT``). A dry free surface takes up
    ``k_v (a - exp(mu_s / RT))``, a puddle evaporates at ``k_v (1 - a)``; with
    ``k_v = 0`` (the default) dry surfaces are insulated and puddles do not
    evaporate. ``exposure_before_train``: seconds in the vapour before the first
    droplet; the run starts at ``t = -exposure_before_train`` from the as-made state.
    """

    vapour_activity: float = 0.0
    vapour_transfer_coefficient: float = 0.0
    exposure_before_train: float = 0.0

    def __post_init__(self):
        for key in ("vapour_activity", "vapour_transfer_coefficient", "exposure_before_train"):
            check_hard_limit(f"environment.{key}", _number(f"environment.{key}", getattr(self, key)))

    def replace(self, **changes) -> Environment:
        return dataclasses.replace(self, **changes)

    @property
    def active(self) -> bool:
        """True when the gas exchanges solvent with the sample (``k_v > 0``)."""
        return self.vapour_transfer_coefficient > 0.0

    @property
    def evaporation_rate(self) -> float:
        """Liquid volume lost by a puddle per unit wetted area and time, ``k_v (1 - a)`` (m/s)."""
        return self.vapour_transfer_coefficient * (1.0 - self.vapour_activity)


@dataclass(frozen=True)
class Case:
    material: Material
    sample: Sample
    train: Train
    run: Run
    numerics: Numerics = field(default_factory=Numerics)
    name: str = "custom"
    description: str = field(default="", compare=False)
    environment: Environment = field(default_factory=Environment)

    def __post_init__(self):
        for name, kind in (("material", Material), ("sample", Sample), ("train", Train), ("run", Run),
                           ("numerics", Numerics), ("environment", Environment)):
            if not isinstance(getattr(self, name), kind):
                raise InputError(name, repr(getattr(self, name)), f"a {kind.__name__}")
        if self.train.footprint_radius > self.sample.radius * (1.0 + 1e-12):
            raise InputError("train.footprint_radius", self.train.footprint_radius,
                             f"at most the sample radius ({self.sample.radius * 1e3:g} mm)")
        if self.train.overflow != "none":
            if self.sample.side != "free":
                raise InputError("train.overflow", self.train.overflow,
                                 "\"none\" with sample.side = \"roller\" (the overflow wets a free side wall)")
            pinned = (self.train.wetted_area == "spreading"
                      or self.train.footprint_radius >= self.sample.radius * (1.0 - 1e-12))
            if not pinned:
                raise InputError("train.overflow", self.train.overflow,
                                 "\"none\" unless the puddle reaches the top edge (train.footprint_radius = "
                                 "sample.radius, or train.wetted_area = \"spreading\")")

    @property
    def overflow_capacity(self) -> float:
        """Largest puddle the top holds before solvent runs down the side (m^3): a hemisphere
        on the top's radius, ``(2/3) pi R_s^3``, with ``train.overflow = "side-wall"``; inf otherwise."""
        if self.train.overflow == "none":
            return math.inf
        return 2.0 / 3.0 * math.pi * self.sample.radius ** 3

    @property
    def droplet_evaporation_time(self) -> float:
        """Level 0: seconds for one droplet's puddle on the footprint to evaporate in the case's
        gas, ``V_d / (pi a^2 k_v (1 - a))`` (pinned footprint, nothing absorbed; inf without
        evaporation). docs/theory.md, "Ambient vapour and evaporation"."""
        rate = self.environment.evaporation_rate
        if not rate > 0:
            return math.inf
        return self.train.droplet_volume / (self.train.footprint_area * rate)

    def require_modelled(self, model: str, *, environment: bool = False, exposure: bool = False,
                         spreading: bool = False, overflow: bool = False) -> None:
        """InputError when the case uses a boundary term ``model`` does not implement.

        A model passes what it supports; a term it does not support is refused,
        never ignored: the ambient vapour (``environment.vapour_transfer_coefficient
        > 0``), the exposure before the train, the spreading wetted area, the overflow.
        """
        env = self.environment
        if env.active and not environment:
            raise InputError("environment.vapour_transfer_coefficient", env.vapour_transfer_coefficient,
                             f"0 with --model {model} (ambient vapour is not modelled there)")
        if env.exposure_before_train > 0 and not exposure:
            raise InputError("environment.exposure_before_train", env.exposure_before_train,
                             f"0 with --model {model} (an exposure before the train is not modelled there)")
        if self.train.spreads and not spreading:
            raise InputError("train.wetted_area", self.train.wetted_area,
                             f"\"footprint\" with --model {model} (a spreading wetted area is not modelled there)")
        if self.train.overflow != "none" and not overflow:
            raise InputError("train.overflow", self.train.overflow,
                             f"\"none\" with --model {model} (overflow is not modelled there)")

    def replace(self, **changes) -> Case:
        """A validated copy with ``changes``.

        Keys are either whole parts (``train=case.train.replace(count=10)``,
        ``material="pdms33-hexane-calibrated"``: a material preset by name, ``name="mine"``) or dotted fields (``**{"train.count": 10}``,
        ``**{"sample.thickness": "2 mm"}``): a dotted field takes an SI number or
        a string with a unit, parsed like a case file. The duration rule of the
        case files does not apply here: ``run.duration`` stays what it is (a
        train that no longer fits is reported by :func:`case_warnings`).
        """
        parts = {}
        for key, value in changes.items():
            if "." not in key:
                if key not in TABLES + ("name", "description"):
                    raise InputError(key, value, "a part of the case (" + ", ".join(TABLES)
                                     + ", name, description) or a dotted field such as 'train.count'")
                if key == "material" and isinstance(value, str):  # a material preset by name
                    value = build_material({"preset": value})
                parts[key] = value
                continue
            section, _, name = key.partition(".")
            if section not in TABLES or not name:
                raise InputError(key, value, "a dotted field 'section.key' with section one of: " + ", ".join(TABLES))
            parts.setdefault(section + ".", {})[name] = value
        for section in TABLES:
            fields = parts.pop(section + ".", None)
            if fields is None:
                continue
            current = parts.get(section, getattr(self, section))
            parts[section] = _replace_fields(section, current, fields)
        return dataclasses.replace(self, **parts)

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
            "environment": asdict(self.environment),
        }


def case_warnings(case: Case) -> list[str]:
    """Unusual but accepted inputs, and a train that does not fit in the run.

    One sentence per finding; the commands print them on stderr (``warning:``)
    and ``dropswell run`` keeps them in ``summary.json["warnings"]``.
    """
    found = []
    values = {
        "sample.radius": case.sample.radius, "sample.thickness": case.sample.thickness,
        "train.droplet_volume": case.train.droplet_volume, "train.period": case.train.period,
        "train.count": case.train.count, "train.footprint_radius": case.train.footprint_radius,
        "run.duration": case.run.duration, "numerics.resolution": case.numerics.resolution,
        "material.shear_modulus": case.material.shear_modulus, "material.diffusivity": case.material.diffusivity,
        "material.temperature": case.material.temperature,
    }
    if case.numerics.time_tolerance is not None:
        values["numerics.time_tolerance"] = case.numerics.time_tolerance
    if case.train.puddle_thickness is not None:
        values["train.puddle_thickness"] = case.train.puddle_thickness
    env = case.environment
    values["environment.vapour_transfer_coefficient"] = env.vapour_transfer_coefficient
    values["environment.exposure_before_train"] = env.exposure_before_train
    for key, value in values.items():
        lo, hi = LIMITS[key].usual
        if not (lo <= value <= hi):
            unit = f" {LIMITS[key].unit}" if LIMITS[key].unit else ""
            found.append(f"{key} = {value:g}{unit} is outside the usual range {_limit_text(key, (lo, hi))}")
    landed = case.train.arrivals_until(case.run.duration)
    if landed < case.train.count:
        found.append(
            f"only {landed} of {case.train.count} droplets land within run.duration = {case.run.duration:g} s "
            f"(the train ends at {case.train.end_time:g} s): the other {case.train.count - landed} are not dispensed")
    elif case.train.contact == "continuous" and case.run.duration < case.train.end_time * (1.0 - 1e-12):
        found.append(
            f"run.duration = {case.run.duration:g} s ends before the continuous wet period "
            f"(count x period = {case.train.end_time:g} s)")
    if not env.active and (env.exposure_before_train > 0 or env.vapour_activity > 0):
        found.append(
            "environment.vapour_transfer_coefficient = 0: the vapour exchanges nothing with the sample "
            "(vapour_activity and exposure_before_train have no effect)")
    if case.run.dropped_output_times:
        times = ", ".join(f"{t:g} s" for t in case.run.dropped_output_times)
        found.append(f"run.output_times: the preset's {times} lie beyond run.duration = {case.run.duration:g} s and "
                     "were dropped (profiles and fields are written at the remaining output times and at the end)")
    return found


_FIELD_TYPES = {}  # section -> {field: dimension | choices | "count" | "times"}, filled below


def _replace_fields(section: str, current, fields: dict):
    """``current`` (a Sample, Train, ...) with ``fields`` parsed like a case file's values."""
    if section == "material":
        raw = current.to_dict()
        raw.pop("reference_chemical_potential", None)
        raw.pop("solvent_density", None)
        raw.update(fields)
        if "name" not in fields and not current.name.endswith("(modified)"):
            raw["name"] = f"{current.name} (modified)"
        return build_material(raw)
    known = _FIELD_TYPES[section]
    values = {}
    for name, value in fields.items():
        if name not in known:
            raise InputError(f"{section}.{name}", value, "a known key: " + ", ".join(sorted(known)))
        kind = known[name]
        if isinstance(kind, tuple):
            values[name] = _choice(f"{section}.{name}", value, kind)
        elif kind == "count":
            values[name] = _count(value)
        elif kind == "times":
            values[name] = tuple(_times(value, math.inf))  # against the new duration: Run.__post_init__
        else:
            values[name] = parse_quantity(value, kind, f"{section}.{name}")
    return current.replace(**values)


def _number(field_name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(field_name, value, "a finite number (SI)")
    return float(value)


# ---------------------------------------------------------------------------
# raw tables -> objects
# ---------------------------------------------------------------------------
MATERIAL_FIELDS = {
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
_TRAIN_FIELDS = {"droplet_volume": "volume", "period": "time", "footprint_radius": "length",
                 "puddle_thickness": "length"}
_TRAIN_CHOICES = {"contact": CONTACTS, "wetted_area": WETTED_AREAS, "overflow": OVERFLOWS}
_NUMERICS_FIELDS = {
    "resolution": "dimensionless",
    "time_tolerance": "dimensionless",
    "wet_ramp_time": "time",
    "edge_smoothing_length": "length",
    "max_time_step": "time",
}
ENVIRONMENT_FIELDS = {
    "vapour_activity": "dimensionless",
    "vapour_transfer_coefficient": "velocity",
    "exposure_before_train": "time",
}
# each section's keys a case file may set (anything else is refused, naming these)
KNOWN_KEYS = {
    "material": set(MATERIAL_FIELDS) | set(_MATERIAL_TEXT) | {"preset"},
    "sample": set(_SAMPLE_FIELDS) | set(_SAMPLE_CHOICES) | {"preset"},
    "train": set(_TRAIN_FIELDS) | set(_TRAIN_CHOICES) | {"count", "preset"},
    "run": {"duration", "output_times", "preset"},
    "numerics": set(_NUMERICS_FIELDS) | {"preset"},
    "environment": set(ENVIRONMENT_FIELDS) | {"preset"},
}


_POSITIVE_MATERIAL_FIELDS = ("shear_modulus", "diffusivity", "molar_volume", "molar_mass", "solvent_density",
                             "temperature", "surface_tension")


def _echo(raw_value, si_value: float, dimension: str):
    """The value as the user wrote it, with its SI magnitude when a unit was converted."""
    from .units import DIMENSIONS

    if not isinstance(raw_value, str):
        return raw_value
    unit = DIMENSIONS[dimension][1].replace(" ** ", "^").replace(" ", "")
    if not unit or raw_value.replace(" ", "") == f"{si_value:g}{unit}":
        return raw_value
    return f"{raw_value} (= {si_value:g} {unit})"


def _positive(field_name, value, dimension):
    magnitude = parse_quantity(value, dimension, field_name)
    if not magnitude > 0:
        raise InputError(field_name, _echo(value, magnitude, dimension), "a positive value")
    if field_name in LIMITS:
        check_hard_limit(field_name, magnitude, _echo(value, magnitude, dimension))
    return magnitude


def _choice(field_name, value, choices):
    if not isinstance(value, str) or value not in choices:
        raise InputError(field_name, value, "one of: " + ", ".join(choices))
    return value


def _count(raw_count) -> int:
    count = raw_count
    if isinstance(count, str):
        try:
            count = int(count.strip())
        except ValueError:
            raise InputError("train.count", raw_count, "a positive whole number") from None
    if isinstance(count, float) and count.is_integer():
        count = int(count)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise InputError("train.count", raw_count, "a positive whole number")
    if count > MAX_DROPLETS:  # checked before anything is allocated
        raise InputError("train.count", raw_count, f"at most {MAX_DROPLETS} droplets (hard limit)")
    return count


def _times(times_raw, duration: float) -> list[float]:
    if not isinstance(times_raw, (list, tuple)):
        raise InputError("run.output_times", times_raw, "a list of times such as ['2 min', '5 min']")
    if len(times_raw) > MAX_OUTPUT_TIMES:
        raise InputError("run.output_times", f"{len(times_raw)} times", f"at most {MAX_OUTPUT_TIMES} output times")
    output_times = []
    for k, item in enumerate(times_raw):
        t = parse_quantity(item, "time", f"run.output_times[{k}]")
        if not t > 0:
            raise InputError(f"run.output_times[{k}]", item, "a positive time")
        if t > duration * (1.0 + 1e-12):
            raise InputError(f"run.output_times[{k}]", item, f"a time within run.duration ({duration:g} s)")
        output_times.append(min(t, duration))
    return sorted(set(output_times))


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
    unknown = set(table) - KNOWN_KEYS["material"]
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(f"material.{key}", table[key], "a known key: " + ", ".join(sorted(KNOWN_KEYS["material"])))
    values = {}
    for key, dimension in MATERIAL_FIELDS.items():
        if key == "surface_permeance" and _means_infinity(table.get(key)):
            values[key] = math.inf  # "inf" (or absent) = drained surface
        elif key in table:
            values[key] = parse_quantity(table[key], dimension, f"material.{key}")
            if key in _POSITIVE_MATERIAL_FIELDS and not values[key] > 0:
                raise InputError(f"material.{key}", _echo(table[key], values[key], dimension), "a positive value")
            if f"material.{key}" in LIMITS:
                check_hard_limit(f"material.{key}", values[key], _echo(table[key], values[key], dimension))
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


def _check_unknown(section, table):
    unknown = set(table) - KNOWN_KEYS[section]
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(f"{section}.{key}", table[key], "a known key: " + ", ".join(sorted(KNOWN_KEYS[section])))


def _case_preset(field_name: str, name) -> dict:
    if not isinstance(name, str) or name not in presets.CASE_PRESETS:
        raise InputError(field_name, name, "a case preset: " + ", ".join(presets.CASE_PRESETS))
    return presets.case_preset(name)


def _train_end(train_t: dict) -> float | None:
    """``count * period`` of a raw train table (a preset's), None if it has neither."""
    if "period" not in train_t or "count" not in train_t:
        return None
    return _count(train_t["count"]) * parse_quantity(train_t["period"], "time", "train.period")


def build_case(raw: dict, name: str = "custom") -> Case:
    """Validated :class:`Case` from a raw (TOML-like) dictionary.

    Each table is the preset's table (top-level ``preset``, or the table's own
    ``preset`` key) updated with the user's keys; which keys the user gave
    decides two defaults: the footprint (a preset's footprint is capped at the
    sample radius, a user's must fit) and the duration rule of the module
    docstring.
    """
    if not isinstance(raw, dict):
        raise InputError("case", raw, "a table of tables")
    unknown = set(raw) - set(TOP_LEVEL_KEYS)
    if unknown:  # checked first, whatever the file's form (with or without a top-level preset)
        key = sorted(unknown)[0]
        raise InputError(key, raw[key], "a known top-level key: " + ", ".join(TOP_LEVEL_KEYS)
                         + " (tables [" + "], [".join(TABLES) + "])")
    whole = {}
    if raw.get("preset") is not None:
        whole = _case_preset("preset", raw["preset"])
        name = raw["preset"] if name == "custom" else name
    description = raw.get("description", whole.get("description", ""))
    if not isinstance(description, str):
        raise InputError("description", description, "a string")
    own = {}
    for section in TABLES:
        table = raw.get(section, {})
        if not isinstance(table, dict):
            raise InputError(section, table, "a table")
        _check_unknown(section, table)
        own[section] = dict(table)
    if "preset" not in own["material"] and "material" in whole:
        material = build_material({**whole["material"], **own["material"]})
    else:
        material = build_material(own["material"] if "material" in raw else {"preset": "pdms33-hexane"})
    base, tables = _merged_tables(own, whole)
    sample = _build_sample(tables["sample"])
    train = _build_train(tables["train"], own["train"], sample)
    run = _build_run(tables["run"], own["run"], base["train"], train)
    numerics = Numerics(**{key: _positive(f"numerics.{key}", tables["numerics"][key], dim)
                           for key, dim in _NUMERICS_FIELDS.items() if key in tables["numerics"]})
    return Case(material, sample, train, run, numerics, name=name, description=description,
                environment=_build_environment(tables["environment"]))


def _merged_tables(own: dict, whole: dict) -> tuple[dict, dict]:
    """``(base, tables)`` of every table but the material: the preset's table (the table's own
    ``preset``, else the case preset's) and that table updated with the user's keys."""
    base, tables = {}, {}
    for section in TABLES[1:]:
        table_preset = own[section].pop("preset", None)
        base[section] = (_case_preset(f"{section}.preset", table_preset).get(section, {})
                         if table_preset is not None else dict(whole.get(section, {})))
        tables[section] = {**base[section], **own[section]}
        _check_unknown(section, tables[section])
    return base, tables


def _build_sample(sample_t: dict) -> Sample:
    for key in _SAMPLE_FIELDS:
        if key not in sample_t:
            raise InputError(f"sample.{key}", "(missing)", "a length such as '5 mm'")
    return Sample(
        radius=_positive("sample.radius", sample_t["radius"], "length"),
        thickness=_positive("sample.thickness", sample_t["thickness"], "length"),
        bottom=_choice("sample.bottom", sample_t.get("bottom", "roller"), BOTTOMS),
        side=_choice("sample.side", sample_t.get("side", "free"), SIDES),
    )


def _build_train(train_t: dict, own_train: dict, sample: Sample) -> Train:
    """The train; a footprint the user gave must fit on the sample, the default (5 mm) or a
    preset's is capped at the sample radius."""
    for key in ("period", "count"):
        if key not in train_t:
            raise InputError(f"train.{key}", "(missing)", "a value")
    count = _count(train_t["count"])
    footprint = _positive("train.footprint_radius", train_t.get("footprint_radius", 5e-3), "length")
    if "footprint_radius" in own_train:
        if footprint > sample.radius * (1.0 + 1e-12):
            raise InputError("train.footprint_radius", train_t["footprint_radius"],
                             f"at most the sample radius ({sample.radius * 1e3:g} mm)")
    # the default (5 mm) or a preset's footprint: min(footprint, radius), as documented
    return Train(
        droplet_volume=_positive("train.droplet_volume", train_t.get("droplet_volume", 1e-8), "volume"),
        period=_positive("train.period", train_t["period"], "time"),
        count=count,
        footprint_radius=min(footprint, sample.radius),
        contact=_choice("train.contact", train_t.get("contact", "puddle"), CONTACTS),
        wetted_area=_choice("train.wetted_area", train_t.get("wetted_area", "footprint"), WETTED_AREAS),
        puddle_thickness=(_positive("train.puddle_thickness", train_t["puddle_thickness"], "length")
                          if "puddle_thickness" in train_t else None),
        overflow=_choice("train.overflow", train_t.get("overflow", "none"), OVERFLOWS),
    )


def _build_run(run_t: dict, own_run: dict, base_train: dict, train: Train) -> Run:
    """The run, with the duration rule of the module docstring (a changed train keeps the
    preset's post-train time; output times beyond the new duration are dropped and listed)."""
    times_raw = run_t.get("output_times", [])
    dropped = ()
    if "duration" not in run_t:
        duration = 2.0 * train.end_time
    else:
        duration = _positive("run.duration", run_t["duration"], "time")
        base_end = _train_end(base_train) if "duration" not in own_run else None
        if base_end is not None and abs(train.end_time - base_end) > 1e-12 * base_end:
            # the duration rule: the changed train in full, then the preset's post-train time
            duration = train.end_time + max(0.0, duration - base_end)
            check_hard_limit("run.duration", duration)
            if "output_times" not in own_run and isinstance(times_raw, list):
                parsed = [(t, parse_quantity(t, "time", "run.output_times")) for t in times_raw]
                times_raw = [t for t, value in parsed if value <= duration * (1.0 + 1e-12)]
                dropped = tuple(sorted(value for t, value in parsed if t not in times_raw))
    return Run(duration=duration, output_times=tuple(_times(times_raw, duration)), dropped_output_times=dropped)


def _build_environment(environment_t: dict) -> Environment:
    environment_values = {}
    for key, dimension in ENVIRONMENT_FIELDS.items():
        if key in environment_t:
            value = parse_quantity(environment_t[key], dimension, f"environment.{key}")
            check_hard_limit(f"environment.{key}", value, _echo(environment_t[key], value, dimension))
            environment_values[key] = value
    return Environment(**environment_values)


_FIELD_TYPES.update({
    "sample": {**_SAMPLE_FIELDS, **_SAMPLE_CHOICES},
    "train": {**_TRAIN_FIELDS, **_TRAIN_CHOICES, "count": "count"},
    "run": {"duration": "time", "output_times": "times"},
    "numerics": dict(_NUMERICS_FIELDS),
    "environment": dict(ENVIRONMENT_FIELDS),
})


# ---------------------------------------------------------------------------
# files, presets, overrides
# ---------------------------------------------------------------------------
def toml_value(value) -> str:
    """A Python value as TOML text, so that :func:`parse_override` gives it back
    unchanged (the inverse used by sweeps and the Python API to build ``--set``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # shortest round-trip form
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(item) for item in value) + "]"
    raise InputError("value", repr(value), "numbers, strings or lists of them")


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
        # the preset by reference, so build_case knows which keys the user changed
        return {"preset": source_text}, source_text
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


def override_list(overrides) -> list[str]:
    """``--set`` overrides as a list: None for none, one string for one (not its characters), else
    a list or tuple of strings; anything else is an :class:`InputError`."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, (list, tuple)) and all(isinstance(text, str) for text in overrides):
        return list(overrides)
    raise InputError("overrides", repr(overrides)[:80], "a 'section.key=value' string or a list of them")


def apply_overrides(raw: dict, overrides) -> dict:
    raw = copy.deepcopy(raw)
    for text in override_list(overrides):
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


def read_case(source: str | Path = presets.DEFAULT_CASE, overrides=()) -> Case:
    """Load a case from a preset name or TOML path, then apply ``--set`` overrides."""
    raw, name = raw_case(source)
    return build_case(apply_overrides(raw, overrides), name=name)
