"""What every model returns, and how the runner talks to a model.

Models (``reduced.fv1d``, ``reduced.fv2d``, ``fullfe``) expose

    simulate(case: Case, options: RunOptions | None = None) -> RunResult

and raise :class:`~hierarchy.errors.SolverError` (with ``state`` set to a
partial :class:`RunResult` holding the last good state) when they give up.
The orchestration layer (``dropswell.run.runner``) turns a ``RunResult`` into the
files of docs/interface.md; models never write files themselves, except
through the checkpoint callables handed to them in :class:`RunOptions`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .case import Case


# time series: RunResult attribute -> variable name (the names of
# timeseries.csv and of the sweep datasets' ``series_<name>`` variables)
SERIES = MappingProxyType({
    "center_displacement": "center_displacement_m",
    "max_displacement": "max_displacement_m",
    "absorbed_volume": "absorbed_volume_m3",
    "puddle_volume": "puddle_volume_m3",
    "wet": "wet",
    "evaporated_volume": "evaporated_volume_m3",
    "vapour_uptake": "vapour_uptake_m3",
    "crease_margin": "crease_margin",
})


class StopRequested(Exception):
    """Raised inside a model when a callback asked the run to stop; the model
    returns what it has computed so far (``completed = False``,
    ``diagnostics["stopped_by_callback_s"]``)."""


@dataclass(frozen=True)
class RunState:
    """What a callback sees while a model runs (py-pde's trackers are the model).

    ``time`` and ``end_time`` in simulated seconds; ``values`` holds the latest
    observables under the names of ``timeseries.csv`` (``center_displacement_m``,
    ``max_displacement_m``, ``absorbed_volume_m3``, ``puddle_volume_m3``,
    ``evaporated_volume_m3``, ``vapour_uptake_m3``; SI) where the model has
    them at that instant.
    """

    model: str
    time: float
    end_time: float
    values: Mapping[str, float] = field(default_factory=dict)

    @property
    def fraction(self) -> float:
        """Share of the simulated time done, 0..1."""
        return min(1.0, self.time / self.end_time) if self.end_time > 0 else 1.0


@dataclass
class RunOptions:
    """How the runner wants a model to behave.

    ``save_checkpoint(state)`` stores any picklable object; ``load_checkpoint()``
    returns the last stored object or ``None``; with ``resume`` set, a model
    that checkpoints starts from ``load_checkpoint()`` if it is not ``None``.
    Which models checkpoint, and when: the FE (``fe``) every
    ``checkpoint_interval_s`` of wall time, at each output time and when
    stopped; level 2 (``fv2d``) at its stops (output times, the train end, the
    end) and when stopped (a segment between stops is one compiled call, so
    ``checkpoint_interval_s`` is not used); level 1 (``fv1d``) once, its
    finished result (its whole run takes milliseconds); the FiPy twin
    (``fipy1d``) never (``resume`` starts it from t = 0).
    Models call :meth:`report` as simulated time advances (the FE after every
    step, level 2 at its stops, level 1 once at the end: its whole run is one
    compiled call); it calls ``progress(t, t_end)`` and ``callback(state)``, and
    a callback that returns ``False`` stops the run (:class:`StopRequested`), as
    does ``stop()`` returning a true value (``dropswell run``: a SIGINT or
    SIGTERM). A model that stops offers its state to ``save_checkpoint`` first.
    """

    resume: bool = False
    save_checkpoint: Callable[[Any], None] | None = None
    load_checkpoint: Callable[[], Any] | None = None
    checkpoint_interval_s: float = 30.0
    progress: Callable[[float, float], None] | None = None
    callback: Callable[[RunState], bool | None] | None = None
    stop: Callable[[], Any] | None = None

    def report(self, model: str, time: float, end_time: float, values: Mapping[str, float] | None = None) -> None:
        """Tell the progress display and the callback where the run is;
        raises :class:`StopRequested` when the callback returns ``False``."""
        if self.progress is not None:
            self.progress(time, end_time)
        if self.callback is not None:
            state = RunState(model, float(time), float(end_time), dict(values or {}))
            if self.callback(state) is False:
                raise StopRequested(f"stopped by the callback at t = {time:g} s")
        if self.stop is not None:
            reason = self.stop()
            if reason:
                raise StopRequested(f"stopped ({reason}) at t = {time:g} s")


@dataclass
class Field2D:
    """A 2-D field snapshot for ParaView: reference-mesh points (r, z),
    triangle (or quad) cells, and point data (``displacement`` as (n, 2) or
    (n, 3) array; ``mu``, ``J``, ``solvent_fraction`` as (n,) arrays)."""

    time: float
    points: np.ndarray
    cells: dict[str, np.ndarray]
    point_data: dict[str, np.ndarray]
    cell_data: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class RunResult:
    model: str
    model_note: str
    case: Case
    # time series: a row at every output time and every droplet arrival (more allowed)
    times: np.ndarray
    center_displacement: np.ndarray
    max_displacement: np.ndarray
    absorbed_volume: np.ndarray
    puddle_volume: np.ndarray
    wet: np.ndarray
    # top-surface profile in current coordinates, axis to edge then down the side:
    # output time -> (r, z) arrays (z measured from the sample's bottom)
    profiles: dict[float, tuple[np.ndarray, np.ndarray]]
    final_mean_J: float
    final_min_J: float
    final_max_J: float
    train_end_max_displacement: float
    temporal_regime: str  # from the simulation (flooding|matched|quantized)
    shape: str  # mushroom|mesa|cap|uniform
    wall_time_s: float
    compile_time_s: float
    steps: int
    # optional extras
    thickness_profiles: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # 1-D: t -> (Z, J)
    fields: list[Field2D] = field(default_factory=list)
    instability: dict | None = None
    diagnostics: dict = field(default_factory=dict)  # model-specific numbers (Newton iterations, dofs, ...)
    completed: bool = True  # False for the partial state attached to a SolverError
    # ambient vapour (docs/theory.md, "Ambient vapour and evaporation"), cumulative since the run's
    # start, m^3: evaporated from the puddle, and the net uptake through dry surfaces (negative:
    # drying). None (a model without the vapour terms) means zeros.
    evaporated_volume: np.ndarray | None = None
    vapour_uptake: np.ndarray | None = None
    # crease criterion of the wetted surface (hierarchy.crease), per row of ``times``: the margin
    # (>= 0 creased; NaN where the model does not evaluate it) and the reference radii (inner, outer)
    # bounding the creased part of the top (NaN when none); ``crease`` the events of the model's
    # full record (hierarchy.crease.crease_events), None: computed from these rows
    crease_margin: np.ndarray | None = None
    crease_region: np.ndarray | None = None
    crease: dict | None = None

    def __post_init__(self):
        n = len(self.times)
        for name in ("evaporated_volume", "vapour_uptake"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n))
        if self.crease_margin is None:
            self.crease_margin = np.full(n, np.nan)
        if self.crease_region is None:
            self.crease_region = np.full((n, 2), np.nan)

    def crease_events(self) -> dict:
        """Onset, end, region and largest margin of the creased state
        (:func:`hierarchy.crease.crease_events`)."""
        if self.crease is not None:
            return self.crease
        from .crease import crease_events

        region = np.asarray(self.crease_region, dtype=float).reshape(-1, 2)
        return crease_events(self.times, self.crease_margin, region[:, 0], region[:, 1])

    @property
    def dispensed_volume(self) -> float:
        """Volume of the droplets that have landed by the end of the simulated time."""
        t_end = float(self.times[-1]) if len(self.times) else 0.0
        arrivals = [t for t in self.case.train.arrival_times if t <= t_end + 1e-12]
        return len(arrivals) * self.case.train.droplet_volume

    @property
    def mass_balance_error(self) -> float:
        """Relative solvent balance error at the end of the run.

        ``puddle``: ``|absorbed + puddle + evaporated - dispensed - vapour uptake|
        / (dispensed + |vapour uptake|)`` (without ambient vapour the last two are 0).
        ``continuous`` and ``bath`` draw on an unlimited reservoir, so the
        balance is the absorbed volume (from the swelling field) against the
        time integral of the boundary inflow, which the model reports as
        ``diagnostics["inflow_volume_m3"]``, plus the vapour uptake. For these
        modes models report ``puddle_volume = dispensed - absorbed`` (negative
        when the constant-contact idealisation absorbs more than was dispensed).
        """
        uptake = float(self.vapour_uptake[-1]) if len(self.vapour_uptake) else 0.0
        if self.case.train.contact == "puddle":
            dispensed = self.dispensed_volume
            scale = dispensed + abs(uptake)
            if scale <= 0:
                return 0.0
            evaporated = float(self.evaporated_volume[-1]) if len(self.evaporated_volume) else 0.0
            return abs(self.absorbed_volume[-1] + self.puddle_volume[-1] + evaporated - dispensed - uptake) / scale
        inflow = self.diagnostics.get("inflow_volume_m3")
        if inflow is None:
            return float("nan")
        scale = max(abs(inflow) + abs(uptake), abs(self.absorbed_volume[-1]), 1e-300)
        return abs(self.absorbed_volume[-1] - inflow - uptake) / scale

    # ---- what the result says, by name --------------------------------------
    def final_values(self) -> dict:
        """The model's end-of-run numbers under their ``summary.json`` names
        (SI units, given by the suffix: ``_m``, ``_m3``, ``_s``)."""
        return {
            "shape": self.shape,
            "temporal_regime": self.temporal_regime,
            "end_time_s": float(self.times[-1]),
            "center_displacement_m": float(self.center_displacement[-1]),
            "max_displacement_m": float(self.max_displacement[-1]),
            "dispensed_volume_m3": self.dispensed_volume,
            "absorbed_volume_m3": float(self.absorbed_volume[-1]),
            "puddle_volume_m3": float(self.puddle_volume[-1]),
            "evaporated_volume_m3": float(self.evaporated_volume[-1]) if len(self.evaporated_volume) else 0.0,
            "vapour_uptake_m3": float(self.vapour_uptake[-1]) if len(self.vapour_uptake) else 0.0,
            "mass_balance_error": self.mass_balance_error,
            "final_mean_J": self.final_mean_J,
            "final_min_J": self.final_min_J,
            "final_max_J": self.final_max_J,
            "train_end_max_displacement_m": self.train_end_max_displacement,
            "wall_time_s": self.wall_time_s,
            "compile_time_s": self.compile_time_s,
            "steps": self.steps,
            **self.crease_values(),
        }

    def crease_values(self) -> dict:
        """The crease's summary.json numbers: onset, the end of the first creased
        interval and of the last (s; None while still creased), the reference radii
        bounding the creased top (m), all None when the skin does not crease, and
        the largest margin of the run (None when not evaluated)."""
        events = self.crease_events()
        intervals = events["intervals_s"]
        return {
            "crease_onset_s": events["onset_s"],
            "crease_first_end_s": intervals[0][1] if intervals else None,
            "crease_end_s": events["end_s"],
            "crease_inner_radius_m": events["inner_radius_m"],
            "crease_outer_radius_m": events["outer_radius_m"],
            "crease_max_margin": events["max_margin"],
        }

    def to_xarray(self):
        """The result as an :class:`xarray.Dataset`.

        Variables carry the names a sweep dataset uses (``dropswell sweep``):
        the end-of-run numbers of :meth:`final_values` as scalars,
        ``series_<name>`` over ``time`` (s), and the top-surface profiles as
        ``profile_r_m`` / ``profile_z_m`` over (``output_time``,
        ``profile_node``), NaN-padded. Every variable has a ``units``
        attribute (SI; "1" for dimensionless). The case is in the attributes
        (``case_json``, SI).
        """
        import json

        import xarray as xr

        data_vars = {}
        for name, value in self.final_values().items():
            data_vars[name] = ((), np.nan if value is None else value)
        times = np.asarray(self.times, dtype=float)
        for attribute, name in SERIES.items():
            values = np.asarray(getattr(self, attribute), dtype=float)
            data_vars[f"series_{name}"] = (("time",), values)
        coords = {"time": ("time", times, {"units": "s", "long_name": "simulated time"})}
        if self.profiles:
            out_times = sorted(self.profiles)
            nodes = max(len(self.profiles[t][0]) for t in out_times)
            r = np.full((len(out_times), nodes), np.nan)
            z = np.full((len(out_times), nodes), np.nan)
            for k, t in enumerate(out_times):
                rk, zk = (np.asarray(v, dtype=float) for v in self.profiles[t])
                r[k, : rk.size], z[k, : zk.size] = rk, zk
            data_vars["profile_r_m"] = (("output_time", "profile_node"), r)
            data_vars["profile_z_m"] = (("output_time", "profile_node"), z)
            coords["output_time"] = ("output_time", np.asarray(out_times, float), {"units": "s"})
        dataset = xr.Dataset(data_vars, coords=coords, attrs={
            "model": self.model,
            "model_note": self.model_note,
            "case_name": self.case.name,
            "case_json": json.dumps(self.case.to_dict(), sort_keys=True, default=str),
            "completed": int(self.completed),
            "instability": json.dumps(self.instability, default=str) if self.instability else "",
        })
        for name in dataset.data_vars:
            dataset[name].attrs["units"] = _unit_of(name)
        return dataset


def _unit_of(name: str) -> str:
    """SI unit from the variable's name suffix ("1" for numbers without one)."""
    for suffix, unit in (("_m3", "m^3"), ("_m", "m"), ("_s", "s")):
        if name.endswith(suffix):
            return unit
    return "1"
