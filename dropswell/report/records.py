"""Reading the report's stored runs: the records of :mod:`dropswell.sweeps`
looked up by (case, material, contact, D), and the few numbers read off them
(summary values, series, profiles). Shared by the report's figures
(:mod:`dropswell.report.build`) and its table of claims (:mod:`dropswell.report.claims`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

NOMINAL_D = 6.1e-9  # m^2/s: the paper's diffusivity
# the report's materials: the paper's published set and chi calibrated to J_eq = 2.71 (no fitted set is
# admissible: docs/parts/what-explains.md)
MATERIALS = {"published": "pdms33-hexane", "calibrated": "pdms33-hexane-calibrated"}
# puddle volume (m^3) below which a puddle counts as emptied: 1e-12 of a 10 uL droplet
EMPTY_PUDDLE_M3 = 1e-12 * 1e-8


@lru_cache(maxsize=None)
def nominal_diffusivity(material: str) -> float:
    """The diffusivity of a report material's preset (m^2/s): the run each figure's line and
    each claim is read from (6.1e-9 for the paper's sets)."""
    from hierarchy.case import read_case  # noqa: PLC0415 (case parsing only when a record is looked up)

    return float(read_case("seed-disc", [f"material.preset={MATERIALS[material]}"]).material.diffusivity)


@dataclass
class Runs:
    """Records of finished points, looked up by (base, material, contact, D); ``D``
    defaults to the material's own (:func:`nominal_diffusivity`)."""

    records: dict = field(default_factory=dict)

    def get(self, base, material, contact, diffusivity=None):
        if diffusivity is None:
            diffusivity = nominal_diffusivity(material) if material in MATERIALS else NOMINAL_D
        return self.records.get((base, material, contact, float(diffusivity)))


def is_ok(record) -> bool:
    """The run finished (a missing or failed run has no numbers)."""
    return record is not None and record.get("status") == "ok"


def summary_value(record, key, default=float("nan")):
    """``summary.json[key]`` of a record, ``default`` (NaN) when missing."""
    if record is None or "summary" not in record:
        return default
    return record["summary"].get(key, default)


def series(record) -> dict:
    """The record's time series (``timeseries.csv`` columns) as float arrays."""
    return {k: np.asarray(v, dtype=float) for k, v in record["series"].items()}


def value_at(times, values, t) -> float:
    """A series interpolated linearly at ``t``."""
    return float(np.interp(t, times, values))


def profile_near(record, time_s):
    """(time, r, z) of the stored profile nearest to ``time_s``; None without profiles."""
    profiles = record.get("profiles") or []
    if not profiles:
        return None
    best = min(profiles, key=lambda p: abs(p["time_s"] - time_s))
    return best["time_s"], np.asarray(best["r_m"]), np.asarray(best["z_m"])


def first_emptying(record) -> float:
    """The first instant after 0 at which the puddle was empty (s); NaN if never or no run."""
    if not is_ok(record):
        return float("nan")
    s = series(record)
    empty = s["time_s"][(s["time_s"] > 0) & (s["puddle_volume_m3"] <= EMPTY_PUDDLE_M3)]
    return float(empty[0]) if empty.size else float("nan")
