"""What every model returns, and how the runner talks to a model.

Models (``reduced.fv1d``, ``reduced.fv2d``, ``fullfe``) expose

    simulate(case: Case, options: RunOptions = RunOptions()) -> RunResult

and raise :class:`~hierarchy.errors.SolverError` (with ``state`` set to a
partial :class:`RunResult` holding the last good state) when they give up.
The orchestration layer (``dropswell.runner``) turns a ``RunResult`` into the
files of DESIGN.md section 5; models never write files themselves, except
through the checkpoint callables handed to them in :class:`RunOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .case import Case


@dataclass
class RunOptions:
    """How the runner wants a model to behave.

    ``save_checkpoint(state)`` stores any picklable object; ``load_checkpoint()``
    returns the last stored object or ``None``. A model calls ``save`` every
    ``checkpoint_interval_s`` of wall time (and at output times) and, when
    ``resume`` is set, starts from ``load_checkpoint()`` if it is not ``None``.
    ``progress(t, t_end)`` is called as simulated time advances.
    """

    resume: bool = False
    save_checkpoint: Callable[[Any], None] | None = None
    load_checkpoint: Callable[[], Any] | None = None
    checkpoint_interval_s: float = 30.0
    progress: Callable[[float, float], None] | None = None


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

    @property
    def dispensed_volume(self) -> float:
        """Volume of the droplets that have landed by the end of the simulated time."""
        t_end = float(self.times[-1]) if len(self.times) else 0.0
        arrivals = [t for t in self.case.train.arrival_times if t <= t_end + 1e-12]
        return len(arrivals) * self.case.train.droplet_volume

    @property
    def mass_balance_error(self) -> float:
        """Relative solvent balance error at the end of the run.

        ``puddle``: ``|absorbed + puddle - dispensed| / dispensed``.
        ``continuous`` and ``bath`` draw on an unlimited reservoir, so the
        balance is the absorbed volume (from the swelling field) against the
        time integral of the boundary inflow, which the model reports as
        ``diagnostics["inflow_volume_m3"]``. For these modes models report
        ``puddle_volume = dispensed - absorbed`` (negative when the
        constant-contact idealisation absorbs more than was dispensed).
        """
        if self.case.train.contact == "puddle":
            dispensed = self.dispensed_volume
            if dispensed <= 0:
                return 0.0
            return abs(self.absorbed_volume[-1] + self.puddle_volume[-1] - dispensed) / dispensed
        inflow = self.diagnostics.get("inflow_volume_m3")
        if inflow is None:
            return float("nan")
        scale = max(abs(inflow), abs(self.absorbed_volume[-1]), 1e-300)
        return abs(self.absorbed_volume[-1] - inflow) / scale
