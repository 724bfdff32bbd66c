"""Level 1: the laterally constrained column under the footprint (``--model fv1d``).

What the model is
-----------------
A laterally constrained layer (lateral stretch held at the reference ``l0``)
of reference thickness ``H = sample.thickness`` and reference area ``A``,
wetted on its top face ``Z = 0``, insulated at the bottom. In the reference
thickness coordinate ``Z`` (0 = wetted top, ``H`` = bottom)

    dJ/dt = d/dZ ( l0^2 D_eff(J) dJ/dZ ) = d^2/dZ^2 ( l0^2 Phi(J) ),

``Phi`` the closed-form Kirchhoff potential of :mod:`hierarchy.constitutive`.
While wet, ``J(0, t) = J_s`` = the lateral equilibrium at ``mu = 0``. The top
displacement is ``u = (1/J0) int (J - J0) dZ`` = absorbed volume per area.

With ambient vapour (``[environment]``, docs/theory.md "Ambient vapour and
evaporation") the dry top exchanges ``k_v (a - exp(mu_s/RT))`` per area with
the gas (the column's current area is its reference area: the lateral stretch
is held), the puddle evaporates at ``k_v (1 - a)`` per area, and an exposure
before the train starts the run at ``t = -exposure_before_train`` with the top
dry. The bottom never exchanges. A spreading wetted area and overflow are
outside a column of fixed area (refused; level 2 has them).

For a general case this is the column of sample under the footprint
(``A = pi a^2``), with the polymer beyond the footprint ignored; with
``side = "roller"`` and ``a = R_s`` it is the exact solution of the full
problem. For ``contact = "bath"`` the column is the whole sample top
(``A = pi R_s^2``) wetted on its top face only: the bottom sits on the
substrate, and the free side wall is outside a 1-D model (the free-swelling
bath limit is the free-sheet geometry of the diffusivity fit, not this one).

Numerics: see :mod:`reduced.fv1d_kernels` and docs/parts/fv1d.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hierarchy import crease
from hierarchy.case import Case, Environment
from hierarchy.errors import InputError, SolverError
from hierarchy.regime import droplet_quantum
from hierarchy.regime import simulated_regime as regime_rule
from hierarchy.results import RunOptions, RunResult, StopRequested
from hierarchy.schedule import TrainSchedule, train_schedule
from hierarchy.shape import classify_shape

from . import fv1d_kernels as kernels
from .compiled_law import (
    C_CHI, C_D, C_G, C_RT, N_MATERIAL_CONSTANTS, KernelConstants, model_constants, permeance_coefficient,
)
from .trbdf2 import failure_message

MODEL = "fv1d"
# mesh at resolution 1: BASE_CELLS cells, widths growing geometrically by
# BASE_RATIO from the wetted top (nested refinement: resolution k gives
# k * BASE_CELLS cells with ratio BASE_RATIO**(1/k), each cell split in k)
BASE_CELLS = 40
BASE_RATIO = 1.12
# local error tolerance: max-norm of the TR-BDF2 estimate per step, in units
# of the swelling range (J_s - J0)
DEFAULT_TOLERANCE = 2e-4
# first step after every change of the top boundary condition, in units of the
# diffusion time of the first cell h0^2 / D
FIRST_STEP_FRACTION = 1e-3
GROWTH_MAX = 4.0
TOP_CELLS_PER_DROPLET_LAYER = 20.0
MAX_STEPS = 400_000

MODES = {"puddle": kernels.PUDDLE, "continuous": kernels.CONTINUOUS, "bath": kernels.BATH, "insulated": kernels.INSULATED}


# ---------------------------------------------------------------------------
# mesh
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ColumnMesh:
    widths: np.ndarray  # h_i, reference thickness of cell i (top first)
    centres: np.ndarray  # Z of cell centres
    distances: np.ndarray  # centre-to-centre distances (n - 1)


def graded_mesh(thickness: float, resolution: float = 1.0, base_cells: int = BASE_CELLS,
                base_ratio: float = BASE_RATIO, top_cell: float | None = None) -> ColumnMesh:
    """Cells graded geometrically towards the wetted top ``Z = 0``.

    At resolution 1: ``base_cells`` cells growing by ``base_ratio``, or more
    cells (same ratio) if needed to make the top cell no thicker than
    ``top_cell``. Resolution ``k`` multiplies the cell count by ``k`` and takes
    the ``k``-th root of the ratio, which splits every cell into ``k``
    (nested meshes for the convergence tests).
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise InputError("numerics.resolution", resolution, "a positive refinement factor")
    cells_1 = base_cells
    if top_cell is not None and top_cell > 0:
        needed = math.log1p(thickness * (base_ratio - 1.0) / top_cell) / math.log(base_ratio)
        cells_1 = max(base_cells, int(math.ceil(needed - 1e-9)))
    cells = max(4, int(round(cells_1 * resolution)))
    ratio = base_ratio ** (cells_1 / cells)
    widths = ratio ** np.arange(cells, dtype=np.float64)
    widths *= thickness / widths.sum()
    faces = np.concatenate([[0.0], np.cumsum(widths)])
    faces[-1] = thickness
    centres = 0.5 * (faces[:-1] + faces[1:])
    return ColumnMesh(widths=widths, centres=centres, distances=np.diff(centres))


def droplet_top_cell(droplet_height: float, J0: float, J_wet: float,
                     cells_per_layer: float = TOP_CELLS_PER_DROPLET_LAYER) -> float:
    """Top cell at resolution 1 for droplet contact: a ``cells_per_layer``-th
    (level 1: a twentieth) of the reference thickness that holds one droplet at
    the surface swelling, ``(V_d / A) J0 / (J_s - J0) / cells_per_layer`` (2.2 um
    for 10 uL on a 5 mm footprint). Scales like a length, so the invariances stay
    exact. The sizing rule of every droplet-contact mesh (level 2 passes its own
    ``cells_per_layer``)."""
    return droplet_height * J0 / (J_wet - J0) / cells_per_layer


# ---------------------------------------------------------------------------
# the column problem (what the kernel needs), independent of Case
# ---------------------------------------------------------------------------
@dataclass
class ColumnProblem:
    constants: np.ndarray  # the material's, hierarchy.material.CONSTANT_NAMES order (read as c[C_D], ...)
    J0: float
    J_wet: float  # surface value while wet
    thickness: float
    mode: str  # puddle | continuous | bath | insulated
    t_end: float
    arrivals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    droplet_height: float = 0.0  # V_d / A
    contact_end: float = math.inf
    output_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    resolution: float = 1.0
    base_cells: int = BASE_CELLS
    base_ratio: float = BASE_RATIO
    tolerance: float = DEFAULT_TOLERANCE
    ramp_time: float = 0.0
    first_step: float | None = None  # s; default FIRST_STEP_FRACTION h0^2 / D
    max_step: float = math.inf
    fixed_step: float = 0.0  # > 0: constant steps, no error control
    max_steps: int = MAX_STEPS
    initial: np.ndarray | None = None  # J per cell at t = 0 (default J0)
    top_cell: float | None = None  # largest top cell at resolution 1 (m), see graded_mesh
    mobility_exponent: float = 0.0  # beta of the exponential mobility law (0: Hong law), docs/theory.md
    surface_permeance: float = math.inf  # k_s of the wetted top, m/s (inf: drained, J(0) = J_wet)
    period: float = 0.0  # the train's period (s): the event tolerance of schedule(); 0: t_end
    # the gas (hierarchy.case.Environment): activity a, transfer coefficient k_v (m/s; 0: none), the run's start
    vapour_activity: float = 0.0
    vapour_transfer_coefficient: float = 0.0
    t_start: float = 0.0  # -exposure_before_train (s)

    @property
    def diffusivity(self) -> float:
        """``D`` of the material (m^2/s)."""
        return float(self.constants[C_D])

    def kernel_constants(self) -> KernelConstants:
        """The kernels' constants by name: the material's six, ``mobility_exponent``, ``J0 k_s / RT``, ``J0 k_v``,
        ``a`` and the evaporation rate ``k_v (1 - a)`` (none in a bath: no puddle, no dry
        top; :func:`reduced.compiled_law.model_constants`)."""
        c = np.asarray(self.constants, dtype=np.float64)
        k_v, a = float(self.vapour_transfer_coefficient), float(self.vapour_activity)
        evaporation = Environment(a, k_v).evaporation_rate if self.mode != "bath" else 0.0
        return model_constants(c, float(self.mobility_exponent),
                               permeance_coefficient(float(self.J0), float(self.surface_permeance), float(c[C_RT])),
                               float(self.J0) * k_v, a, evaporation)

    def schedule(self) -> TrainSchedule:
        """The problem's events as a :class:`hierarchy.schedule.TrainSchedule`
        (volumes per column area): the arrivals within the run (sorted), the end
        of continuous contact and the output times (sorted, as given: each is one
        profile). :func:`problem_from_case` fills these from
        :func:`hierarchy.schedule.train_schedule`; a problem built by hand (tests)
        gets the same walk."""
        arrivals = np.sort(np.asarray(self.arrivals, dtype=np.float64))
        arrivals = np.ascontiguousarray(arrivals[arrivals <= self.t_end])
        return TrainSchedule(
            mode=self.mode, t_end=float(self.t_end), period=float(self.period or self.t_end), count=int(arrivals.size),
            droplet_volume=float(self.droplet_height), arrivals=arrivals,
            contact_end=float(self.contact_end) if self.mode == "continuous" else math.inf,
            output_times=np.ascontiguousarray(np.sort(np.asarray(self.output_times, dtype=np.float64))),
            t_start=float(self.t_start))


@dataclass
class ColumnSolution:
    problem: ColumnProblem
    mesh: ColumnMesh
    J: np.ndarray  # final (or last good) state
    history: np.ndarray  # rows of the kernel history (columns in fv1d_kernels)
    profiles: np.ndarray  # J at problem.output_times
    counters: np.ndarray
    state: np.ndarray
    status: int
    wall_time_s: float

    @property
    def times(self) -> np.ndarray:
        return self.history[:, kernels.COL_T]

    @property
    def displacement(self) -> np.ndarray:
        """Top displacement (m) = absorbed volume per reference area."""
        return self.history[:, kernels.COL_V]

    @property
    def flags(self) -> np.ndarray:
        return self.history[:, kernels.COL_FLAG].astype(np.int64)

    def at_outputs(self, column: int = kernels.COL_V) -> np.ndarray:
        """Values of a history column at the output times (one per output)."""
        rows = self.history[(self.flags & kernels.FLAG_OUTPUT) != 0]
        return rows[:, column]


_COMPILE_TIME: float | None = None


def compile_kernels() -> float:
    """Compile (or load from numba's on-disk cache) the kernels by running a tiny
    problem once per process; returns the time it took (s)."""
    global _COMPILE_TIME
    if _COMPILE_TIME is None:
        start = time.perf_counter()
        problem = ColumnProblem(
            constants=np.array([0.4, 75e3, 2478.957, 1.3157e-4, 1.003 ** (1 / 3), 6.1e-9]),  # CONSTANT_NAMES order
            J0=1.003, J_wet=3.8354782656614637, thickness=1e-3, mode="puddle", t_end=2.0,
            arrivals=np.array([0.0, 1.0]), droplet_height=1e-6, output_times=np.array([0.5]),
            base_cells=5, base_ratio=1.2, resolution=1.0,
        )
        _solve(problem)
        _COMPILE_TIME = time.perf_counter() - start
    return _COMPILE_TIME


def problem_mesh(problem: ColumnProblem) -> ColumnMesh:
    return graded_mesh(problem.thickness, problem.resolution, problem.base_cells, problem.base_ratio,
                       problem.top_cell)


def _solve(problem: ColumnProblem) -> ColumnSolution:
    mesh = problem_mesh(problem)
    n = mesh.widths.size
    if problem.initial is None:
        J = np.full(n, float(problem.J0))
    else:
        J = np.array(problem.initial, dtype=np.float64)
        if J.shape != (n,):
            raise InputError("initial", J.shape, f"one value per cell ({n})")
    first = problem.first_step
    if first is None:
        first = FIRST_STEP_FRACTION * mesh.widths[0] ** 2 / problem.diffusivity
    schedule = problem.schedule()
    outputs, arrivals = schedule.output_times, schedule.arrivals
    fixed = float(problem.fixed_step)
    capacity = ((problem.max_steps if fixed <= 0 else int((problem.t_end - problem.t_start) / fixed) + 10)
                + 3 * (arrivals.size + outputs.size) + 16)
    capacity = min(capacity, problem.max_steps + 3 * (arrivals.size + outputs.size) + 16)
    history = np.empty((capacity, kernels.N_COLUMNS))
    profiles = np.zeros((outputs.size, n))
    counters = np.zeros(kernels.N_COUNTERS, dtype=np.int64)
    state = np.zeros(kernels.N_STATE)
    tol_abs = float(problem.tolerance) * (float(problem.J_wet) - float(problem.J0))
    start = time.perf_counter()
    events = kernels.TrainEvents(int(MODES[problem.mode]), arrivals, float(problem.droplet_height),
                                 float(problem.contact_end), outputs, float(schedule.t_end), float(schedule.t_start))
    control = kernels.StepControl(float(problem.ramp_time), tol_abs, float(first), float(problem.max_step), fixed,
                                  int(problem.max_steps), float(GROWTH_MAX))
    status = kernels.run_column(
        J, mesh.widths, mesh.distances, problem.kernel_constants(),
        float(problem.J0), float(problem.J_wet), events, control,
        kernels.RunBuffers(history, profiles, counters, state),
    )
    wall = time.perf_counter() - start
    rows = int(counters[kernels.CNT_ROWS])
    return ColumnSolution(problem, mesh, J, history[:rows].copy(), profiles, counters, state, int(status), wall)


def check_diffusivity(problem: ColumnProblem) -> None:
    """:class:`InputError` unless ``D_eff > 0`` on the whole range of ``J`` the
    column can reach (initial values .. surface value): a spinodal there makes
    the diffusion problem ill-posed (the solver would return noise, not a result).

    With the Flory–Huggins law of :mod:`hierarchy.constitutive` a case file
    cannot produce this (the lateral equilibrium at ``mu = 0`` lies below the
    spinodal); a prescribed surface value or initial state can.
    """
    from hierarchy import constitutive as law  # noqa: PLC0415

    values = [float(problem.J0), float(problem.J_wet)]
    if problem.vapour_transfer_coefficient > 0:  # a gas can dry the top towards J = 1
        values.append(1.0 + 1e-9)
    if problem.initial is not None:
        values += [float(np.min(problem.initial)), float(np.max(problem.initial))]
    lo, hi = min(values), max(values)
    J = np.linspace(lo, hi, 4001)
    deff = law.lateral_effective_diffusivity(J, *[float(x) for x in problem.constants[:N_MATERIAL_CONSTANTS]])
    deff = deff * law.mobility_factor(J, float(problem.mobility_exponent))
    bad = np.nonzero(~(deff > 0))[0]
    if bad.size:
        raise InputError(
            "material", f"chi = {problem.constants[C_CHI]:g}, G = {problem.constants[C_G]:g} Pa",
            f"D_eff > 0 on the swelling range J = {lo:.4g} .. {hi:.4g} reached by the model "
            f"(D_eff <= 0 at J = {J[bad[0]]:.4g}: spinodal)",
        )


def solve_column(problem: ColumnProblem) -> ColumnSolution:
    """Run a column problem (compiles on first use); raises InputError for a
    spinodal in the range reached and SolverError on failure."""
    check_diffusivity(problem)
    compile_kernels()
    solution = _solve(problem)
    if solution.status != kernels.OK:
        raise SolverError(_failure_message(solution), time_reached=float(solution.state[kernels.ST_T]), state=solution)
    return solution


def _failure_message(solution: ColumnSolution) -> str:
    return failure_message(MODEL, solution.status, solution.problem.max_steps, float(solution.state[kernels.ST_T]))


# ---------------------------------------------------------------------------
# Case -> column problem -> RunResult
# ---------------------------------------------------------------------------
def column_area(case: Case) -> float:
    """Reference area of the column: the footprint, or the whole top for a bath."""
    if case.train.contact == "bath":
        return math.pi * case.sample.radius ** 2
    return case.train.footprint_area


def column_quantized_swelling(case: Case, n: int | np.ndarray) -> np.ndarray:
    """``J_n`` of the column: ``J0 + n V_d / (A H / J0)`` (equals
    :func:`hierarchy.classify.quantized_swelling` when the column is the whole sample)."""
    J0 = case.material.reference_swelling
    return J0 + np.asarray(n) * case.train.droplet_volume * J0 / (column_area(case) * case.sample.thickness)


def model_note(case: Case) -> str:
    a, R = case.train.footprint_radius, case.sample.radius
    if case.train.contact == "bath":
        return ("fv1d: laterally constrained layer of the whole sample top (area pi R_s^2) wetted on its top "
                "face for the whole run; side walls are not modelled (bath limit of a layer on a substrate).")
    exact = case.sample.side == "roller" and abs(a - R) <= 1e-12 * R
    note = ("fv1d: laterally constrained column under the footprint (area pi a^2, a = "
            f"{a * 1e3:g} mm), 1-D large-strain diffusion in the thickness; ")
    if exact:
        return note + "side = roller and a = R_s: this is the exact solution of the full problem."
    return note + ("the polymer beyond the footprint and the lateral swelling are ignored "
                   "(exact only for side = roller with a = R_s).")


def problem_from_case(case: Case) -> ColumnProblem:
    from hierarchy.equilibrium import equilibrium_swelling  # noqa: PLC0415 (scipy; keep module import light)
    from hierarchy.sorption import check_positive_diffusivity  # noqa: PLC0415

    m, train, numerics = case.material, case.train, case.numerics
    J0 = m.reference_swelling
    J_wet = equilibrium_swelling(m, "lateral")
    check_positive_diffusivity(m, J0, J_wet)
    schedule = train_schedule(case)  # arrivals, wet period and report instants: hierarchy.schedule
    droplet_height = train.droplet_volume / column_area(case)
    top_cell = None if schedule.mode == "bath" else droplet_top_cell(droplet_height, J0, J_wet)
    return ColumnProblem(
        constants=m.constants(), J0=J0, J_wet=J_wet, thickness=case.sample.thickness, mode=schedule.mode,
        t_end=schedule.t_end, arrivals=schedule.arrivals, droplet_height=droplet_height,
        contact_end=schedule.contact_end, top_cell=top_cell, period=schedule.period,
        output_times=schedule.output_times, resolution=float(numerics.resolution),
        tolerance=float(numerics.time_tolerance or DEFAULT_TOLERANCE),
        ramp_time=float(numerics.wet_ramp_time or 0.0),
        max_step=float(numerics.max_time_step or math.inf),
        mobility_exponent=m.mobility_exponent, surface_permeance=m.surface_permeance,
        vapour_activity=case.environment.vapour_activity,
        vapour_transfer_coefficient=case.environment.vapour_transfer_coefficient, t_start=schedule.t_start,
    )


def simulated_regime(case: Case, solution: ColumnSolution) -> tuple[str, dict]:
    """Temporal regime from the simulation: the rule of :mod:`hierarchy.regime`
    on the column, whose quantum is one droplet spread over the column
    ``V_d J0 / (A H)``. For ``continuous`` and ``bath`` contact the reported
    puddle ``dispensed - absorbed`` plays the role of ``q``."""
    schedule = train_schedule(case)
    times = solution.times
    flags = solution.flags
    area = column_area(case)
    quantum = droplet_quantum(schedule.droplet_volume, case.material.reference_swelling, area * case.sample.thickness)
    if schedule.mode == "puddle":
        empty_times = times[(flags & kernels.FLAG_EMPTIED) != 0]
    else:
        reported = schedule.dispensed_volume(times) - area * solution.displacement
        empty_times = times[reported <= 0.0]
    candidates = np.nonzero((flags & (kernels.FLAG_BEFORE_ARRIVAL | kernels.FLAG_OUTPUT | kernels.FLAG_STEP
                                      | kernels.FLAG_EMPTIED)) != 0)[0]
    spreads = _spreads_at(times, solution.history, candidates, schedule.regime_sample_times())
    return regime_rule(schedule.arrivals.tolist(), schedule.sampled_train_end, empty_times, spreads, quantum)


def _spreads_at(times: np.ndarray, history: np.ndarray, candidates: np.ndarray, instants: np.ndarray) -> np.ndarray:
    """``max J - min J`` of the first candidate row at each instant (within
    1e-12 relative; NaN where there is none). The history's times never decrease,
    so a sorted search finds the rows (a train of 1e5 droplets in milliseconds)."""
    cand_t = times[candidates]
    tol = 1e-12 * np.maximum(instants, 1.0)
    first = np.searchsorted(cand_t, instants - tol, side="left")
    inside = first < cand_t.size
    found = np.zeros(instants.size, dtype=bool)
    found[inside] = np.abs(cand_t[first[inside]] - instants[inside]) <= tol[inside]
    spreads = np.full(instants.size, np.nan)
    rows = history[candidates[first[found]]]
    spreads[found] = rows[:, kernels.COL_JMAX] - rows[:, kernels.COL_JMIN]
    return spreads


def surface_crease(case: Case, J_surface: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The crease criterion on the column's top face (:mod:`hierarchy.crease`): the
    laterally constrained layer's ratio ``J / l0^3`` of the surface ``J`` of every
    row, its margin, and the creased region: the whole column top ``0 <= r <= a``
    (the footprint, the sample top for a bath) when the margin is >= 0."""
    ratio = crease.constrained_layer_ratio(np.asarray(J_surface, dtype=float), case.material.reference_stretch)
    margin = crease.crease_margin(ratio)
    radius = case.sample.radius if case.train.contact == "bath" else min(case.train.footprint_radius, case.sample.radius)
    region = np.full((margin.size, 2), np.nan)
    region[margin >= 0.0] = (0.0, radius)
    return margin, region


def _surface_parts(case: Case, u: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Top surface (axis to edge) and side wall (top to bottom) in current
    coordinates: the column ``r <= a`` at ``z = H + u``, the unswollen top
    beyond ``a`` at ``z = H``, the side wall at ``r = R_s``."""
    a, R, H = case.train.footprint_radius, case.sample.radius, case.sample.thickness
    if case.train.contact == "bath":
        a = R
    r_col = np.linspace(0.0, a, 21)
    z_col = np.full_like(r_col, H + u)
    if a < R * (1.0 - 1e-12):
        r_dry = np.linspace(a, R, 21)
        top_r, top_z = np.concatenate([r_col, r_dry]), np.concatenate([z_col, np.full_like(r_dry, H)])
    else:
        top_r, top_z = r_col, z_col
    side_z = np.linspace(top_z[-1], 0.0, 11)
    return top_r, top_z, np.full_like(side_z, R), side_z


def _surface_profile(case: Case, u: float) -> tuple[np.ndarray, np.ndarray]:
    top_r, top_z, side_r, side_z = _surface_parts(case, u)
    return np.concatenate([top_r, side_r[1:]]), np.concatenate([top_z, side_z[1:]])


def run_result(case: Case, solution: ColumnSolution, compile_time: float, completed: bool) -> RunResult:
    """The :class:`RunResult` of a column solution of ``case`` (complete, or the partial state of a failed run);
    the FiPy twin builds its result here too, so that both models report alike."""
    problem = solution.problem
    schedule = train_schedule(case)
    area = column_area(case)
    hist = solution.history
    times = hist[:, kernels.COL_T].copy()
    u = hist[:, kernels.COL_V].copy()
    absorbed = area * u
    wet = hist[:, kernels.COL_WET] > 0.5
    if schedule.mode == "puddle":
        puddle = area * hist[:, kernels.COL_Q]
    else:
        puddle = schedule.dispensed_volume(times) - absorbed
    mesh = solution.mesh
    H = case.sample.thickness
    profiles, thickness_profiles = {}, {}
    user_outputs = set(float(t) for t in case.run.output_times) | {float(case.run.duration)}
    flags = solution.flags
    output_rows = hist[(flags & kernels.FLAG_OUTPUT) != 0]
    for k, t_out in enumerate(problem.output_times[: len(output_rows)]):
        if float(t_out) not in user_outputs:
            continue
        profiles[float(t_out)] = _surface_profile(case, float(output_rows[k, kernels.COL_V]))
        thickness_profiles[float(t_out)] = (mesh.centres.copy(), solution.profiles[k].copy())
    J = solution.J
    train_end = schedule.sampled_train_end
    at_train_end = np.nonzero(np.isclose(times, train_end, rtol=0, atol=1e-12 * max(train_end, 1.0)))[0]
    train_end_u = float(u[at_train_end[-1]]) if at_train_end.size else float(np.interp(train_end, times, u))
    # the shape that forms: the class at the end of the train (as levels 2 and 3)
    shape = classify_shape(*_surface_parts(case, train_end_u), case.sample.radius, H)
    regime, regime_details = simulated_regime(case, solution)
    counters = solution.counters
    inflow = float(hist[-1, kernels.COL_INFLOW]) * area
    emptied = times[(flags & kernels.FLAG_EMPTIED) != 0]
    diagnostics = {
        "cells": int(mesh.widths.size),
        "grading_ratio": float(mesh.widths[1] / mesh.widths[0]) if mesh.widths.size > 1 else 1.0,
        "top_cell_m": float(mesh.widths[0]),
        "time_tolerance": float(problem.tolerance),
        "wet_ramp_time_s": float(problem.ramp_time),
        "column_area_m2": area,
        "surface_swelling_J": float(problem.J_wet),
        "quantized_final_J_column": float(column_quantized_swelling(case, schedule.arrivals.size)),
        "newton_iterations": int(counters[kernels.CNT_NEWTON]),
        "newton_failures": int(counters[kernels.CNT_NEWTON_FAIL]),
        "rejected_steps": int(counters[kernels.CNT_REJECTED]),
        "line_search_halvings": int(counters[kernels.CNT_LINESEARCH]),
        "root_iterations": int(counters[kernels.CNT_ROOT]),
        "puddle_emptied_times_s": [float(t) for t in emptied],
        "inflow_volume_m3": inflow,
        "regime": regime_details,
        "time_scheme": "TR-BDF2 (order 2, L-stable), embedded error estimate",
        "space_scheme": "cell-centred FV on a geometrically graded mesh, Kirchhoff-potential fluxes (order 2)",
    }
    # the FiPy twin's history (this function builds its result too) has no surface column: no criterion
    surface = hist[:, kernels.COL_JSURF] if hist.shape[1] > kernels.COL_JSURF else np.full(hist.shape[0], np.nan)
    margin, region = surface_crease(case, surface)
    return RunResult(
        model=MODEL, model_note=model_note(case), case=case,
        crease_margin=margin, crease_region=region,
        times=times, center_displacement=u.copy(), max_displacement=np.maximum(u, 0.0),
        absorbed_volume=absorbed, puddle_volume=puddle, wet=wet,
        evaporated_volume=area * hist[:, kernels.COL_EVAPORATED], vapour_uptake=area * hist[:, kernels.COL_UPTAKE],
        profiles=profiles,
        final_mean_J=float(np.sum(mesh.widths * J) / H), final_min_J=float(J.min()), final_max_J=float(J.max()),
        train_end_max_displacement=max(train_end_u, 0.0),
        temporal_regime=regime, shape=shape,
        wall_time_s=solution.wall_time_s, compile_time_s=compile_time,
        steps=int(counters[kernels.CNT_STEPS]),
        thickness_profiles=thickness_profiles, diagnostics=diagnostics, completed=completed,
    )


def solve(case: Case, options: RunOptions | None = None) -> RunResult:
    """Run the column model for ``case`` (see the module docstring).

    Retries once with a ten times tighter tolerance and a hundred times smaller
    first step before raising :class:`SolverError` (whose ``state`` is the
    partial :class:`RunResult`). ``options.resume``: a finished result stored
    by an earlier call (the whole run takes milliseconds, so the model
    checkpoints once, at the end) is returned when it belongs to the same case.
    """
    options = options if options is not None else RunOptions()
    case.require_modelled(MODEL, environment=True, exposure=True)
    if options.resume and options.load_checkpoint is not None:
        stored = options.load_checkpoint()
        if isinstance(stored, RunResult) and stored.model == MODEL and stored.case == case and stored.completed:
            return stored
    problem = problem_from_case(case)
    check_diffusivity(problem)
    compile_time = compile_kernels()
    solution = _solve(problem)
    if solution.status != kernels.OK:
        problem.tolerance /= 10.0
        problem.first_step = FIRST_STEP_FRACTION * 1e-2 * problem_mesh(problem).widths[0] ** 2 / problem.diffusivity
        problem.max_steps *= 4
        retry = _solve(problem)
        if retry.status != kernels.OK:
            partial = run_result(case, retry, compile_time, completed=False)
            raise SolverError(_failure_message(retry), time_reached=float(retry.state[kernels.ST_T]), state=partial)
        solution = retry
    result = run_result(case, solution, compile_time, completed=True)
    if options.save_checkpoint is not None:
        options.save_checkpoint(result)
    final = {"center_displacement_m": float(result.center_displacement[-1]),
             "max_displacement_m": float(result.max_displacement[-1]),
             "absorbed_volume_m3": float(result.absorbed_volume[-1]), "puddle_volume_m3": float(result.puddle_volume[-1]),
             "evaporated_volume_m3": float(result.evaporated_volume[-1]),
             "vapour_uptake_m3": float(result.vapour_uptake[-1])}
    try:  # the whole run is one compiled call: the callback sees its end only
        options.report(MODEL, case.run.duration, case.run.duration, final)
    except StopRequested:
        pass
    return result
