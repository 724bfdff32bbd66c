"""Level 2: axisymmetric large-strain diffusion with a local kinematic closure (``--model fv2d``).

What the model is
-----------------
Solvent transport on the reference (r, z) section of the sample, conservative
finite volumes, mass balance ``dJ/dt = l0^2 Div_ref((J - 1) D/RT C^-1 Grad_ref mu)``
(docs/theory.md, "Constitutive law" rewritten in the reference coordinates). Instead of the
full mechanics, every cell's deformation is *closed* locally:
``F = diag(a_r, a_theta, lam)`` with ``lam = J/(a_r a_theta)`` and ``P_zz = 0``,
so that ``mu`` is a local function of ``J`` and of the cell's area stretch
``A = a_r a_theta``; the lateral stretches come from the linear elastic
response of the sample (incompressible at fixed ``J``, its real geometry and
supports) to the swelling eigenstrain ``ln(J/J0)/3``, precomputed once per
grid as an influence matrix (:mod:`reduced.fv2d_elastic`), with swollen cells
given the equivalent eigenstrain that reproduces their neo-Hookean lateral
stress (docs/parts/fv2d.md has the derivation, the limits it reproduces and
its domain of validity):

* the laterally constrained column (side = roller, footprint = whole top):
  ``a_r = a_theta = l0`` identically, and the model *is* level 1;
* a uniformly swollen sample with a free side: free isotropic swelling;
* a swollen skin on a wide dry body: laterally constrained, relaxed at a free
  side wall; on a narrow sample the top bends under the skin (mushroom);
* a swollen disc inside a dry annulus of a thin sample: the plane-stress inclusion.

The top surface is the integral of the axial stretch up each column, the side
wall the hoop stretch at ``r = R_s``.

With ambient vapour (``[environment]``, docs/theory.md "Ambient vapour and
evaporation") every dry free face — the top outside the wetted set, all of it
while dry, the side wall when it is free; never the bottom, never a roller
side — exchanges ``k_v (a - exp(mu_s/RT))`` per current area with the gas, a
puddle evaporates at ``k_v (1 - a)`` per current wetted area, and an exposure
before the train starts the run at ``t = -exposure_before_train``. With
``train.wetted_area = "spreading"`` the wetted radius follows the puddle,
``a(t) = min(R_s, max(a_fp, sqrt(q/(pi h))))`` (reference radius), the face
holding the edge wet over its fraction inside ``a(t)``; with ``train.overflow =
"side-wall"`` a puddle above the capacity wets the free side wall while the
excess lasts (docs/theory.md, "The wetted area").

Numerics: :mod:`reduced.fv2d_kernels` (TR-BDF2, Kirchhoff face fluxes, banded
Newton solves, the whole time loop compiled) and :mod:`reduced.fv2d_grid`.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from hierarchy import constitutive as law
from hierarchy import crease
from hierarchy.case import Case, Environment
from hierarchy.errors import InputError, SolverError
from hierarchy.regime import droplet_quantum
from hierarchy.regime import simulated_regime as regime_rule
from hierarchy.results import Field2D, RunOptions, RunResult, StopRequested
from hierarchy.schedule import train_schedule
from hierarchy.shape import classify_shape

from .compiled_law import (
    AXIAL, C_CHI, C_D, C_G, C_L0, C_OMEGA, C_RT, KernelConstants, model_constants, permeance_coefficient,
)
from . import fv2d_kernels as kernels
from .fv1d import droplet_top_cell
from .fv2d_grid import Grid, GridSpacing, build_grid
from .trbdf2 import failure_message

MODEL = "fv2d"
# grid at resolution 1 (nested refinement like level 1)
BASE_AXIAL = 20
AXIAL_RATIO = 1.2
BASE_INNER = 16  # radial cells on [0, a]
BASE_OUTER = 16  # radial cells on [a, R_s]
RADIAL_RATIO = 1.15
# time integration: the level-1 defaults (same meaning). Not loosened: at 5e-4 and 1e-3 the series move by
# <= 0.25 % but seed-cylinder with the calibrated material, whose puddle empties by a hair (-3e-10 m^3)
# at 2e-4, then classifies as "flooding" instead of "matched" (docs/parts/fv2d.md section 6.2)
DEFAULT_TOLERANCE = 2e-4
FIRST_STEP_FRACTION = 1e-3
GROWTH_MAX = 4.0
MAX_STEPS = 200_000
# droplet contact: the top cell at resolution 1 is at most 1/TOP_CELLS_PER_DROPLET_LAYER
# of the reference thickness that holds one droplet at the surface swelling
# (level 1 uses 20; 10 keeps the 2-D Newton systems small, see docs/parts/fv2d.md)
TOP_CELLS_PER_DROPLET_LAYER = 10.0
# and at most 1/TOP_CELLS_PER_WET_SKIN of the wet skin sqrt(D_s t), D_s the effective diffusivity at the
# surface swelling (the Hong law's is ~360x below the dry layer's) and t the shorter of the period and the
# run: a large droplet on a small footprint (5 uL on 1.1 mm) has a thick droplet layer but a skin as thin
# as the presets', and with one top cell across it fv2d was 2.9 % from its resolution 2 (docs/parts/fv2d.md,
# "The top cell and the wet skin"). The presets have 3.0-3.8 top cells across it, so the rule changes none of them.
TOP_CELLS_PER_WET_SKIN = 2.5
MAX_HISTORY_ROWS = 4000  # time-series rows kept in the RunResult (events always kept)

# layout of the pickled run state (checkpoints): a checkpoint of another layout is not resumed
RUN_LAYOUT = 6  # 5: the state array holds ST_CONTACT_PENDING and ST_PAUSE; 6: the history's crease columns
MODES = {"puddle": kernels.PUDDLE, "continuous": kernels.CONTINUOUS, "bath": kernels.BATH}

# one-paragraph validity statement (printed on the regime map by dropswell.maps.regime_map)
VALIDITY = (
    "Level 2 (fv2d, kinematic closure from the linear incompressible response of the sample to the swelling "
    "eigenstrain, with a neo-Hookean equivalent-eigenstrain correction for swollen cells): exact for the "
    "laterally constrained column (equals level 1 step for step, the field to 1e-8) and for the final uniform "
    "state (J_n, free isotropic shape). Against level 3 over whole runs (docs/parts/cross-model-table.md: 7 case "
    "presets x 2 materials x continuous and puddle contact, fe at resolution 0.5): the same shape class in all 28, "
    "absorbed volume within 2.2%, max displacement within 5.6%. On 60 random variants of seed-disc "
    "(docs/data/cross-model-random.jsonl: radius 2-15 mm, thickness 0.3-5 mm, either bottom and side, 1-3 droplets "
    "of 2-20 uL, G and chi drawn too; fe at resolution 0.5): the same shape class in 58, absorbed volume within "
    "3.7%, max displacement within 8.0% (fv2d higher by over 0.1% in 7, by at most 2.3%); on 20 more with an "
    "exponential mobility, a surface permeance or an ambient vapour drawn too (docs/data/cross-model-random-forms.jsonl): "
    "the same shape class in 18, absorbed volume within 2.1%, max displacement within 14.2% (fe's raised rim under a "
    "puddle with beta = 2.7, -8.9% with the Hong law). Not modelled: stress-assisted "
    "diffusion, shear of the top profile (a mushroom's rim does not curl down), the creased state (the crease criterion of the "
    "top predicts where and when the compressed skin creases; the model follows the smooth state after it)."
)


# ---------------------------------------------------------------------------
# problem set-up (independent of Case so tests can drive it directly)
# ---------------------------------------------------------------------------
@dataclass
class AxisymmetricProblem:
    """A level-2 problem in SI units: the sample, its supports, the contact mode and the
    events of the train (:func:`problem_from_case` builds it from a case, tests directly)."""

    constants: np.ndarray  # Material.constants(): read by name, c[C_CHI] ... c[C_D]
    J0: float
    radius: float
    thickness: float
    footprint: float
    side: str  # free | roller
    bottom: str  # roller | bonded
    mode: str
    t_end: float
    arrivals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    droplet_volume: float = 0.0
    contact_end: float = math.inf
    output_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    resolution: float = 1.0
    base_axial: int = BASE_AXIAL
    axial_ratio: float = AXIAL_RATIO
    base_inner: int = BASE_INNER
    base_outer: int = BASE_OUTER
    radial_ratio: float = RADIAL_RATIO
    tolerance: float = DEFAULT_TOLERANCE
    ramp_time: float = 0.0
    first_step: float | None = None
    max_step: float = math.inf
    fixed_step: float = 0.0
    max_steps: int = MAX_STEPS
    J_scale: float | None = None  # error-tolerance unit (default: lateral J_s - J0)
    top_cell: float | None = None  # largest top cell at resolution 1 (m)
    axial_widths: np.ndarray | None = None  # explicit axial cell heights, top first (overrides the above)
    mobility_exponent: float = 0.0  # beta of the exponential mobility law (0: Hong law), docs/theory.md
    surface_permeance: float = math.inf  # k_s of the wetted surface, m/s (inf: drained)
    # the gas (hierarchy.case.Environment) and the wetted area (docs/theory.md): activity, transfer
    # coefficient k_v (m/s; 0: none), the run's start (-exposure_before_train), "footprint" | "spreading"
    # with the puddle's thickness h, the overflow capacity (m^3; inf: none)
    vapour_activity: float = 0.0
    vapour_transfer_coefficient: float = 0.0
    t_start: float = 0.0
    wetted_area: str = "footprint"
    puddle_thickness: float = math.inf
    overflow_capacity: float = math.inf

    @property
    def exposed(self) -> bool:
        """True when the boundary must list every free face: ambient vapour, a spreading
        wetted area or overflow (otherwise the wettable faces only, the old arithmetic)."""
        return (self.vapour_transfer_coefficient > 0 or self.wetted_area == "spreading"
                or math.isfinite(self.overflow_capacity))

    def kernel_constants(self, grid: Grid) -> KernelConstants:
        """The kernels' constants by name (reduced.compiled_law.model_constants: with the gas's
        ``J0 k_v``, ``a`` and the evaporation rate, none in a bath) and, with a finite
        permeance, each boundary face's ``J0 k_s area / RT`` (reference area)."""
        c = np.asarray(self.constants, dtype=np.float64)
        coefficient = permeance_coefficient(float(self.J0), float(self.surface_permeance), float(c[C_RT]))
        k_v, a = float(self.vapour_transfer_coefficient), float(self.vapour_activity)
        evaporation = Environment(a, k_v).evaporation_rate if self.mode != "bath" else 0.0
        constants = model_constants(c, float(self.mobility_exponent), coefficient, float(self.J0) * k_v, a, evaporation)
        if math.isinf(coefficient):
            return constants
        side_wet = grid.boundary_direction != kernels.AXIAL
        if grid.boundary_contact is not None and not math.isfinite(self.overflow_capacity):
            side_wet = side_wet & (grid.boundary_contact > 0)  # a side face in vapour only is never wet
        if np.any(side_wet):
            raise InputError("material.surface_permeance", self.surface_permeance,
                             "inf (drained) when the side wall is wet at level 2 (a bath with a free side, or "
                             "overflow: the Robin face is written for the top; use fv1d, or side = roller)")
        return constants._replace(face_permeance=np.ascontiguousarray(coefficient * grid.boundary_area,
                                                                      dtype=np.float64))

    def exchange_faces(self, grid: Grid) -> dict:
        """The arrays of :data:`reduced.fv2d_kernels.Exchange` that describe the faces (the
        kernel's state arrays aside): which the contact wets, reference areas, the puddle
        volumes between which a spreading puddle wets each top face beyond the footprint, the
        side faces' rows, the puddle's levels (0; when spreading, ``pi h r^2`` at the faces
        beyond the footprint: where the puddle starts to spread and each face's outer radius;
        the overflow capacity) and which of them switch the boundary (the capacity)."""
        nb = grid.boundary_cell.size
        levels, switches = [0.0], [1.0]
        if not self.exposed:
            zeros = np.zeros(nb)
            return dict(contact=zeros, area=zeros, q_lo=zeros, q_hi=zeros, row=np.zeros(nb, dtype=np.int64),
                        levels=np.array(levels), switches=np.array(switches))
        radii = grid.boundary_radii
        top = grid.boundary_direction == AXIAL
        q_lo = np.full(nb, math.inf)
        q_hi = np.full(nb, math.inf)
        row = np.full(nb, -1, dtype=np.int64)
        row[~top] = np.arange(int(np.count_nonzero(~top)))  # side faces listed top row first
        if self.wetted_area == "spreading":
            h = float(self.puddle_thickness)
            q_lo[top] = math.pi * h * radii[top, 0] ** 2
            q_hi[top] = math.pi * h * radii[top, 1] ** 2
            beyond = top & (grid.boundary_contact == 0)
            if np.any(beyond):
                levels += sorted(set([float(q_lo[beyond].min())] + q_hi[beyond].tolist()))
            switches += [0.0] * (len(levels) - 1)
        if math.isfinite(self.overflow_capacity):
            levels.append(float(self.overflow_capacity))
            switches.append(1.0)
        order = np.argsort(levels, kind="stable")
        return dict(contact=np.asarray(grid.boundary_contact, dtype=np.float64),
                    area=np.asarray(grid.boundary_area, dtype=np.float64), q_lo=q_lo, q_hi=q_hi, row=row,
                    levels=np.asarray(levels)[order], switches=np.asarray(switches)[order])

    def closure_code(self) -> int:
        return kernels.SIDE_FREE if self.side == "free" else kernels.SIDE_ROLLER

    def wet_parts(self) -> str:
        if self.mode == "bath":
            return "top+side" if self.side == "free" else "top"
        return "footprint"


@dataclass
class Solution:
    problem: AxisymmetricProblem
    grid: Grid
    J: np.ndarray
    snapshots: dict  # output time -> J
    history: np.ndarray
    counters: np.ndarray
    state: np.ndarray
    status: int
    wall_time_s: float
    Jwet: np.ndarray
    # the boundary faces' wet fractions at the end (reduced.fv2d_kernels.Exchange: with a spreading
    # wetted area, the edge face's part inside a(t)); empty without the exchange faces
    wet_fraction: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def times(self):
        return self.history[:, kernels.COL_T]

    def wetted_radius(self) -> float:
        """The reference radius of the wetted top at the end, ``sqrt(sum f_b A_b / pi)`` over the
        top faces (0 without the exchange faces)."""
        if not self.wet_fraction.size:
            return 0.0
        top = self.grid.boundary_direction == kernels.AXIAL
        return math.sqrt(float(np.sum(self.wet_fraction[top] * self.grid.boundary_area[top])) / math.pi)

    @property
    def flags(self):
        return self.history[:, kernels.COL_FLAG].astype(np.int64)


def make_grid(problem: AxisymmetricProblem) -> Grid:
    return build_grid(
        problem.radius, problem.thickness, problem.footprint, float(problem.constants[C_L0]), problem.wet_parts(),
        spacing=GridSpacing(problem.resolution, problem.base_axial, problem.axial_ratio, problem.base_inner,
                            problem.base_outer, problem.radial_ratio, problem.top_cell, problem.axial_widths),
        side=problem.side, bottom=problem.bottom, exposed=problem.exposed,
    )


class _Run:
    """Kernel arguments and persistent state of one run (picklable for checkpoints)."""

    layout = RUN_LAYOUT

    def __init__(self, problem: AxisymmetricProblem):
        self.problem = problem
        self.grid = make_grid(problem)
        self.constants = problem.kernel_constants(self.grid)
        n = self.grid.cells
        self.J = np.full(n, float(problem.J0))
        self.closure = kernels.closure_state(n, self.grid.shape[1])
        nb = self.grid.boundary_cell.size
        J_lat = _lateral_wet_value(problem)
        self.Jwet = np.full(nb, J_lat)
        self.Jstart = np.full(nb, float(problem.J0))
        arrivals = np.sort(np.asarray(problem.arrivals, dtype=np.float64))
        self.arrivals = np.ascontiguousarray(arrivals[arrivals <= problem.t_end])
        stops = set(float(t) for t in problem.output_times if 0 < t <= problem.t_end)
        stops.add(float(problem.t_end))
        if problem.t_start < 0:
            stops.add(0.0)  # the first droplet (or the contact's start): a row and a checkpoint there
        self.stops = sorted(stops)
        self.next_stop = 0
        capacity = problem.max_steps + 3 * (self.arrivals.size + len(self.stops)) + 16
        self.hist = np.zeros((capacity, kernels.N_COLUMNS))
        self.counters = np.zeros(kernels.N_COUNTERS, dtype=np.int64)
        self.state = np.zeros(kernels.N_STATE)
        D = float(problem.constants[C_D])
        first = problem.first_step
        if first is None:
            first = FIRST_STEP_FRACTION * min(self.grid.dz[0], np.min(np.diff(self.grid.rf))) ** 2 / D
        self.first = float(first)
        self.state[kernels.ST_DT] = self.first
        self.state[kernels.ST_T] = float(problem.t_start)
        wet0 = problem.mode in ("continuous", "bath")
        pending = wet0 and problem.t_start < 0  # continuous and bath contact begin at t = 0
        self.state[kernels.ST_WET] = 1.0 if (wet0 and not pending) else 0.0
        self.state[kernels.ST_CONTACT_PENDING] = 1.0 if pending else 0.0
        self.state[kernels.ST_CONTACT_OPEN] = 1.0 if problem.mode == "continuous" else 0.0
        self.exchange = problem.exchange_faces(self.grid)
        self.exchange.update(fraction=np.zeros(nb), stretch=np.ones(nb), vapour_state=np.zeros(nb),
                             wet_flux=np.zeros(nb), puddle=np.zeros(kernels.N_PUDDLE))
        scale = problem.J_scale if problem.J_scale is not None else J_lat - problem.J0
        self.tol_abs = float(problem.tolerance) * float(scale)
        self.snapshots: dict[float, np.ndarray] = {}
        self.wall = 0.0
        self.status = kernels.OK

    def kernel_arguments(self, t_stop: float) -> tuple:
        """The arguments of :func:`reduced.fv2d_kernels.run_segment`, grouped by role."""
        p, g = self.problem, self.grid
        faces, boundary = g.faces(), g.boundary_faces()
        nf, nb = faces.inner_cell.size, boundary.cell.size
        model = g.closure_model(p.closure_code(), float(p.J0), float(p.constants[C_L0]))
        face_values = kernels.FaceClosure(np.empty(nf), np.empty(nf), np.empty(nb), np.empty(nb))
        closure = kernels.ClosureContext(model, self.closure, faces, boundary, face_values, self.Jwet)
        train = kernels.Train(int(MODES[p.mode]), self.arrivals, float(p.droplet_volume), float(p.contact_end),
                              float(p.t_end), float(p.ramp_time))
        control = kernels.StepControl(self.tol_abs, self.first, float(p.max_step), float(p.fixed_step),
                                      int(p.max_steps), float(GROWTH_MAX))
        surface = kernels.WetSurface(self.Jwet, self.Jstart, np.empty(nb))
        records = kernels.Records(self.hist, self.counters, self.state)
        e = self.exchange
        exchange = kernels.Exchange(bool(p.exposed), p.wetted_area == "spreading", e["contact"], e["area"], e["q_lo"],
                                    e["q_hi"], e["row"], float(p.overflow_capacity), e["levels"], e["switches"],
                                    e["fraction"], e["stretch"], e["vapour_state"], e["wet_flux"], self.Jwet,
                                    e["puddle"])
        return (self.J, float(t_stop), self.constants, g.geometry(), faces, boundary, closure, train, control,
                surface, records, exchange)

    def advance(self, t_stop: float) -> int:
        arguments = self.kernel_arguments(t_stop)
        self.state[kernels.ST_PAUSE] = 0.0
        start = time.perf_counter()
        status = kernels.run_segment(*arguments)
        self.wall += time.perf_counter() - start
        self.status = int(status)
        return self.status

    def solution(self) -> Solution:
        rows = int(self.counters[kernels.CNT_ROWS])
        return Solution(self.problem, self.grid, self.J.copy(), dict(self.snapshots), self.hist[:rows].copy(),
                        self.counters.copy(), self.state.copy(), self.status, self.wall, self.Jwet.copy(),
                        self.exchange["fraction"].copy() if self.problem.exposed else np.zeros(0))


def _lateral_wet_value(problem: AxisymmetricProblem) -> float:
    """Surface value of the constrained closure (``A = l0^2``): the lateral ``J_s``."""
    l0 = float(problem.constants[C_L0])
    return float(kernels.wet_value(l0, model_constants(problem.constants, 0.0, math.inf), 3.0))


def run_problem(problem: AxisymmetricProblem, options: RunOptions | None = None, run: _Run | None = None) -> Solution:
    """March a problem through all its stops; raises SolverError / InputError.

    Python regains control only at the stops (output times, the train end, the
    end): progress is reported and a checkpoint saved there (not every
    ``checkpoint_interval_s``: a segment between two stops is one compiled call,
    seconds long on the presets)."""
    compile_kernels()
    run = run or _Run(problem)
    while run.next_stop < len(run.stops):
        t_stop = run.stops[run.next_stop]
        with _watch(run, options):
            status = run.advance(t_stop)
        if status == kernels.OK and run.state[kernels.ST_T] < t_stop:  # paused by _watch: a stop was asked
            if options is not None:
                if options.save_checkpoint is not None:
                    options.save_checkpoint(run)
                options.report(MODEL, float(run.state[kernels.ST_T]), problem.t_end, _latest_values(run))
            continue
        if status != kernels.OK:
            solution = run.solution()
            if status == kernels.FAIL_MOBILITY:
                raise InputError("material", "D_eff <= 0 reached",
                                 "a material with D_eff > 0 on the swelling range visited (spinodal)")
            raise SolverError(_failure_message(solution), time_reached=float(run.state[kernels.ST_T]),
                              state=solution)
        run.snapshots[t_stop] = run.J.copy()
        run.next_stop += 1
        if options is not None:
            if options.save_checkpoint is not None:
                options.save_checkpoint(run)
            options.report(MODEL, t_stop, problem.t_end, _latest_values(run))
    return run.solution()


# the driver's watcher: how often it reads the running segment's time (progress) and asks options.stop
WATCH_INTERVAL_S = 0.5


@contextlib.contextmanager
def _watch(run: _Run, options: RunOptions | None):
    """While a segment runs (one compiled call without the GIL, seconds to minutes between two output
    times), a thread reports its progress from the last history row and, when ``options.stop()``
    asks, sets ``ST_PAUSE``: the segment returns at its next event with a complete state."""
    if options is None or (options.progress is None and options.stop is None):
        yield
        return
    done = threading.Event()

    def watch():
        while not done.wait(WATCH_INTERVAL_S):
            rows = int(run.counters[kernels.CNT_ROWS])
            if rows > 0 and options.progress is not None:
                options.progress(float(run.hist[rows - 1, kernels.COL_T]), run.problem.t_end)
            if options.stop is not None and options.stop():
                run.state[kernels.ST_PAUSE] = 1.0

    thread = threading.Thread(target=watch, name="dropswell-fv2d-watch", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def _latest_values(run: _Run) -> dict:
    """The last history row under the names of timeseries.csv (for callbacks)."""
    row = run.hist[int(run.counters[kernels.CNT_ROWS]) - 1]
    absorbed = float(row[kernels.COL_V])
    if run.problem.mode == "puddle":
        puddle = float(row[kernels.COL_Q])
    else:  # an unlimited reservoir: dispensed minus absorbed, as in the result (docs/interface.md)
        landed = int(np.searchsorted(run.arrivals, float(row[kernels.COL_T]) * (1.0 + 1e-12), side="right"))
        puddle = landed * float(run.problem.droplet_volume) - absorbed
    return {"center_displacement_m": float(row[kernels.COL_UC]), "max_displacement_m": float(row[kernels.COL_UMAX]),
            "absorbed_volume_m3": absorbed, "puddle_volume_m3": puddle,
            "evaporated_volume_m3": float(row[kernels.COL_EVAPORATED]), "vapour_uptake_m3": float(row[kernels.COL_UPTAKE])}


def _failure_message(solution: Solution) -> str:
    return failure_message("fv2d", solution.status, solution.problem.max_steps, float(solution.state[kernels.ST_T]))


_COMPILE_TIME: float | None = None


def compile_kernels() -> float:
    """Compile (or load from numba's cache) by running a tiny problem once per process."""
    global _COMPILE_TIME
    if _COMPILE_TIME is None:
        start = time.perf_counter()
        tiny = AxisymmetricProblem(
            constants=np.array([0.4, 75e3, 2478.957, 1.3157e-4, 1.003 ** (1 / 3), 6.1e-9]), J0=1.003,
            radius=2e-3, thickness=1e-3, footprint=1e-3, side="free", bottom="roller", mode="puddle", t_end=2.0,
            arrivals=np.array([0.0, 1.0]), droplet_volume=1e-12, output_times=np.array([0.5]),
            base_axial=3, base_inner=2, base_outer=2,
        )
        _COMPILE_TIME = 0.0  # guard against recursion
        _Run(tiny).advance(2.0)
        _COMPILE_TIME = time.perf_counter() - start
    return _COMPILE_TIME


# ---------------------------------------------------------------------------
# reconstruction: closure, kinematics, fields
# ---------------------------------------------------------------------------
@dataclass
class Kinematics:
    a_r: np.ndarray  # (nr, nz) radial stretch (dry-referenced)
    a_theta: np.ndarray
    area: np.ndarray  # A = a_r a_theta
    wall_hoop: np.ndarray  # (nz,) log hoop strain at r = R_s, relative to l0
    mu: np.ndarray  # (nr, nz)
    top_u: np.ndarray  # (nr,) axial displacement of the top of each column
    u_faces: np.ndarray  # (nr, nz + 1) axial displacement at the axial faces (Z order), relative to the reference


def kinematics(problem: AxisymmetricProblem, grid: Grid, J: np.ndarray) -> Kinematics:
    nr, nz = grid.shape
    J = np.ascontiguousarray(J, dtype=np.float64)
    l0 = float(problem.constants[C_L0])
    closure = kernels.closure_state(grid.cells, nz)
    model = grid.closure_model(problem.closure_code(), float(problem.J0), l0)
    kernels.update_closure(J, model, closure)
    wall = closure.wall_hoop
    a_r = closure.a_r[grid.kmap]
    a_t = closure.a_theta[grid.kmap]
    A = closure.area[grid.kmap]
    Jc = J[grid.kmap]
    chi, G, RT, omega = (float(problem.constants[k]) for k in (C_CHI, C_G, C_RT, C_OMEGA))
    mu = law.lateral_chemical_potential(Jc, chi, G, RT, omega, np.sqrt(A))
    stretch_excess = Jc / (A * l0) - 1.0  # axial stretch relative to the reference, minus one
    # integrate from the bottom (Z = H) upwards; faces in Z order (top first)
    u_faces = np.zeros((nr, nz + 1))
    u_faces[:, :nz] = np.cumsum((stretch_excess * grid.dz[None, :])[:, ::-1], axis=1)[:, ::-1]
    return Kinematics(a_r=a_r, a_theta=a_t, area=A, wall_hoop=wall, mu=mu, top_u=u_faces[:, 0], u_faces=u_faces)


def surface_profile(problem: AxisymmetricProblem, grid: Grid, kin: Kinematics):
    """Top surface (axis to edge) and side wall (top to bottom), current coordinates,
    ``z`` from the bottom. Returns ``(top_r, top_z, side_r, side_z)``."""
    l0 = float(problem.constants[C_L0])
    H, R = problem.thickness, problem.radius
    top_r = np.concatenate([[0.0], grid.rc * kin.a_theta[:, 0] / l0, [R * math.exp(kin.wall_hoop[0])]])
    u = kin.top_u
    u_edge = u[-1] + (u[-1] - u[-2]) * (R - grid.rc[-1]) / (grid.rc[-1] - grid.rc[-2]) if u.size > 1 else u[-1]
    top_z = np.concatenate([[u[0]], u, [u_edge]]) + H
    # side wall: cell-centre rows of the last column, then the bottom corner
    z_ref = H - grid.Zc
    u_side_faces = kin.u_faces[-1]
    u_side = 0.5 * (u_side_faces[:-1] + u_side_faces[1:])
    side_r = np.concatenate([R * np.exp(kin.wall_hoop), [R * math.exp(kin.wall_hoop[-1])]])
    side_z = np.concatenate([z_ref + u_side, [0.0]])
    return top_r, top_z, side_r, side_z


def field_snapshot(problem: AxisymmetricProblem, grid: Grid, J: np.ndarray, t: float, kin: Kinematics | None = None) -> Field2D:
    """Reference-mesh field for ParaView: vertices, quads, point and cell data."""
    kin = kin or kinematics(problem, grid, J)
    nr, nz = grid.shape
    l0 = float(problem.constants[C_L0])
    H = problem.thickness
    rv = grid.rf
    zv = H - grid.Zf  # vertex heights, top first
    R, Z = np.meshgrid(rv, zv, indexing="ij")
    points = np.column_stack([R.ravel(), Z.ravel()])
    vid = np.arange((nr + 1) * (nz + 1)).reshape(nr + 1, nz + 1)
    quads = np.column_stack([vid[:-1, 1:].ravel(), vid[1:, 1:].ravel(), vid[1:, :-1].ravel(), vid[:-1, :-1].ravel()])

    def to_vertices(cell_values):
        padded = np.pad(cell_values, 1, mode="edge")
        return 0.25 * (padded[:-1, :-1] + padded[1:, :-1] + padded[:-1, 1:] + padded[1:, 1:])

    Jc = J[grid.kmap]
    hoop = np.log(kin.a_theta / l0)
    hoop_v = to_vertices(hoop)
    hoop_v[-1, :] = np.pad(kin.wall_hoop, 1, mode="edge")[:-1] * 0.5 + np.pad(kin.wall_hoop, 1, mode="edge")[1:] * 0.5
    ur = R * (np.exp(hoop_v) - 1.0)
    uf = np.pad(kin.u_faces, ((1, 1), (0, 0)), mode="edge")
    uz = 0.5 * (uf[:-1, :] + uf[1:, :])
    displacement = np.column_stack([ur.ravel(), uz.ravel()])
    Jv = to_vertices(Jc)
    return Field2D(
        time=float(t), points=points, cells={"quad": quads},
        point_data={
            "displacement": displacement,
            "J": Jv.ravel(),
            "mu": to_vertices(kin.mu).ravel(),
            "solvent_fraction": ((Jv - 1.0) / Jv).ravel(),
        },
        cell_data={"J": [Jc.ravel()], "mu": [kin.mu.ravel()], "area_stretch": [kin.area.ravel()]},
    )


# ---------------------------------------------------------------------------
# Case -> AxisymmetricProblem -> RunResult
# ---------------------------------------------------------------------------
def wet_skin_depth(material, J_wet: float, time: float) -> float:
    """``sqrt(D_s t)``: the reference depth the wet surface's swelling reaches in ``time`` at the
    effective diffusivity of the wet state (with its mobility factor). Scales like a length when
    lengths double and times quadruple, so the invariances stay exact."""
    D_s = float(material.lateral_effective_diffusivity(J_wet) * material.mobility_factor(J_wet))
    return math.sqrt(D_s * time)


def problem_from_case(case: Case) -> AxisymmetricProblem:
    from hierarchy.equilibrium import equilibrium_swelling  # noqa: PLC0415
    from hierarchy.sorption import check_positive_diffusivity  # noqa: PLC0415

    m, s, train, numerics = case.material, case.sample, case.train, case.numerics
    schedule = train_schedule(case)
    J0 = m.reference_swelling
    J_lat = equilibrium_swelling(m, "lateral")
    check_positive_diffusivity(m, J0, J_lat)
    top_cell = None
    if train.contact != "bath":
        droplet_height = train.droplet_volume / train.footprint_area
        top_cell = min(droplet_top_cell(droplet_height, J0, J_lat, TOP_CELLS_PER_DROPLET_LAYER),
                       wet_skin_depth(m, J_lat, min(train.period, case.run.duration)) / TOP_CELLS_PER_WET_SKIN)
    return AxisymmetricProblem(
        constants=m.constants(), J0=J0, radius=s.radius, thickness=s.thickness,
        footprint=min(train.footprint_radius, s.radius), side=s.side, bottom=s.bottom, mode=train.contact,
        t_end=schedule.t_end, arrivals=schedule.arrivals, droplet_volume=schedule.droplet_volume,
        contact_end=schedule.contact_end,
        output_times=schedule.output_times, resolution=float(numerics.resolution),
        tolerance=float(numerics.time_tolerance or DEFAULT_TOLERANCE),
        ramp_time=float(numerics.wet_ramp_time or 0.0),
        max_step=float(numerics.max_time_step or math.inf), top_cell=top_cell,
        mobility_exponent=m.mobility_exponent, surface_permeance=m.surface_permeance,
        vapour_activity=case.environment.vapour_activity,
        vapour_transfer_coefficient=case.environment.vapour_transfer_coefficient, t_start=schedule.t_start,
        wetted_area=train.wetted_area, puddle_thickness=train.spreading_thickness,
        overflow_capacity=case.overflow_capacity,
    )


def model_note(case: Case) -> str:
    note = ("fv2d: axisymmetric finite-volume large-strain diffusion on the reference (r, z) section with a local "
            "kinematic closure (lateral stretches from the linear incompressible response of the sample to the "
            "swelling eigenstrain, neo-Hookean equivalent eigenstrain in swollen cells; P_zz = 0 in every cell); ")
    if case.sample.side == "roller" and abs(case.train.footprint_radius - case.sample.radius) <= 1e-12 * case.sample.radius:
        return note + "side = roller and a = R_s: the closure is exact (a laterally constrained column = level 1)."
    return note + "shapes from the closure, not from full mechanics (see docs: domain of validity)."


def simulated_regime(case: Case, solution: Solution) -> tuple[str, dict]:
    """The rule of :mod:`hierarchy.regime` on the whole sample (quantum
    ``V_d J0 / V_ref``). For continuous and bath contact the reported puddle
    ``dispensed - absorbed`` plays ``q``."""
    schedule = train_schedule(case)
    times = solution.times
    flags = solution.flags
    hist = solution.history
    quantum = droplet_quantum(schedule.droplet_volume, case.material.reference_swelling,
                              case.sample.reference_volume)
    train_end = schedule.sampled_train_end
    arrivals = schedule.arrivals.tolist()
    if schedule.mode == "puddle":
        empty_times = times[(flags & kernels.FLAG_EMPTIED) != 0]
    else:
        empty_times = times[(schedule.dispensed_volume(times) - hist[:, kernels.COL_V]) <= 0.0]
    instants = schedule.regime_sample_times()
    tol = 1e-12 * np.maximum(instants, 1.0)
    first = np.searchsorted(times, instants - tol, side="left")  # the history's times never decrease
    inside = first < times.size
    found = np.zeros(instants.size, dtype=bool)
    found[inside] = np.abs(times[first[inside]] - instants[inside]) <= tol[inside]
    spreads = np.full(instants.size, np.nan)
    spreads[found] = hist[first[found], kernels.COL_JMAX] - hist[first[found], kernels.COL_JMIN]
    return regime_rule(arrivals, train_end, empty_times, spreads, quantum)


def _timeseries_rows(solution: Solution) -> np.ndarray:
    """Indices of the rows reported: every event row, thinned step rows, one row per time."""
    flags = solution.flags
    times = solution.times
    keep_flags = kernels.FLAG_ARRIVAL | kernels.FLAG_OUTPUT | kernels.FLAG_EMPTIED | kernels.FLAG_CONTACT_END \
        | kernels.FLAG_START | kernels.FLAG_END
    events = (flags & keep_flags) != 0
    steps = np.nonzero(~events & ((flags & kernels.FLAG_BEFORE_ARRIVAL) == 0))[0]
    stride = max(1, int(math.ceil(steps.size / MAX_HISTORY_ROWS)))
    chosen = np.zeros(times.size, dtype=bool)
    chosen[events] = True
    chosen[steps[::stride]] = True
    idx = np.nonzero(chosen)[0]
    # one row per time: the last one (e.g. after a droplet has been added)
    last = np.ones(idx.size, dtype=bool)
    last[:-1] = times[idx[1:]] > times[idx[:-1]]
    return idx[last]


def run_result(case: Case, solution: Solution, compile_time: float, completed: bool) -> RunResult:
    """The :class:`RunResult` of a level-2 solution of ``case`` (complete, or the partial state of a failed run)."""
    problem, grid, hist = solution.problem, solution.grid, solution.history
    rows = _timeseries_rows(solution)
    times = hist[rows, kernels.COL_T]
    absorbed = hist[rows, kernels.COL_V]
    schedule = train_schedule(case)
    if schedule.mode == "puddle":
        puddle = hist[rows, kernels.COL_Q]
    else:
        puddle = schedule.dispensed_volume(times) - absorbed
    profiles = {}
    fields = []
    requested = set(float(t) for t in case.run.output_times) | {float(case.run.duration)}
    for t, J in sorted(solution.snapshots.items()):
        if not any(abs(t - r) <= 1e-9 * max(r, 1.0) for r in requested):
            continue  # internal stops (the train end) are not output times
        kin = kinematics(problem, grid, J)
        top_r, top_z, side_r, side_z = surface_profile(problem, grid, kin)
        profiles[float(t)] = (np.concatenate([top_r, side_r]), np.concatenate([top_z, side_z]))
        fields.append(field_snapshot(problem, grid, J, t, kin))
    train_end = min(schedule.sampled_train_end, float(hist[-1, kernels.COL_T]))
    # the shape that forms: the class at the end of the train (as levels 1 and 3)
    shape_J = solution.J
    for t, J_snapshot in solution.snapshots.items():
        if abs(t - train_end) <= 1e-9 * max(train_end, 1.0):
            shape_J = J_snapshot
    kin = kinematics(problem, grid, shape_J)
    top_r, top_z, side_r, side_z = surface_profile(problem, grid, kin)
    shape = classify_shape(top_r, top_z, side_r, side_z, problem.radius, problem.thickness)
    kin = kinematics(problem, grid, solution.J)  # the final state, for the diagnostics below
    at_end = np.nonzero(hist[:, kernels.COL_T] <= train_end * (1 + 1e-12))[0]
    train_end_umax = float(hist[at_end[-1], kernels.COL_UMAX]) if at_end.size else float("nan")
    V = grid.V
    J = solution.J
    regime, regime_details = simulated_regime(case, solution)
    c = solution.counters
    diagnostics = {
        "inflow_volume_m3": float(solution.state[kernels.ST_INFLOW]),
        "grid": {"nr": int(grid.shape[0]), "nz": int(grid.shape[1]), "cells": grid.cells,
                 "bandwidth": int(grid.bandwidth), "resolution": problem.resolution},
        "rejected_steps": int(c[kernels.CNT_REJECTED]),
        "newton_iterations": int(c[kernels.CNT_NEWTON]),
        "closure_evaluations": int(c[kernels.CNT_CLOSURE]),
        "closure_iterations": int(c[kernels.CNT_CLOSURE_ITER]),
        "jacobian_factorizations": int(c[kernels.CNT_FACTOR]),
        "stage_solves": int(c[kernels.CNT_STAGES]),
        "predicted_stages": int(c[kernels.CNT_PREDICTED]),
        "puddle_emptied": int(c[kernels.CNT_EMPTIED]),
        "root_iterations": int(c[kernels.CNT_ROOT]),
        "line_search_halvings": int(c[kernels.CNT_LINESEARCH]),
        "time_tolerance": problem.tolerance,
        "wet_ramp_time_s": problem.ramp_time,
        "first_step_s": float(FIRST_STEP_FRACTION * min(grid.dz[0], np.min(np.diff(grid.rf))) ** 2
                              / problem.constants[C_D]) if problem.first_step is None else problem.first_step,
        "regime": regime_details,
        "closure": "elastic",  # the level-2 closure (the only one)
        "final_wet_surface_J": [float(solution.Jwet.min()), float(solution.Jwet.max())] if solution.Jwet.size else [],
        "final_side_hoop_strain_top": float(math.exp(kin.wall_hoop[0]) - 1.0),
        "linear_solver": "banded LU without pivoting inside numba, factors reused across Newton iterates",
        "crease_threshold": crease.CREASE_RATIO,
    }
    # the crease criterion at every recorded step (the kernel's columns), its events from the full history
    margin = crease.crease_margin(hist[:, kernels.COL_CREASE])
    region = hist[:, [kernels.COL_CREASE_IN, kernels.COL_CREASE_OUT]]
    if problem.exposed:
        diagnostics.update(_exchange_diagnostics(solution))
    return RunResult(
        model=MODEL, model_note=model_note(case), case=case,
        crease_margin=margin[rows], crease_region=region[rows],
        crease=crease.crease_events(hist[:, kernels.COL_T], margin, region[:, 0], region[:, 1]),
        times=times, center_displacement=hist[rows, kernels.COL_UC], max_displacement=hist[rows, kernels.COL_UMAX],
        absorbed_volume=absorbed, puddle_volume=puddle, wet=hist[rows, kernels.COL_WET] > 0.5,
        evaporated_volume=hist[rows, kernels.COL_EVAPORATED], vapour_uptake=hist[rows, kernels.COL_UPTAKE],
        profiles=profiles,
        final_mean_J=float(np.sum(V * J) / np.sum(V)), final_min_J=float(J.min()), final_max_J=float(J.max()),
        train_end_max_displacement=train_end_umax, temporal_regime=regime, shape=shape,
        wall_time_s=float(solution.wall_time_s), compile_time_s=float(compile_time),
        steps=int(c[kernels.CNT_STEPS]), fields=fields, diagnostics=diagnostics, completed=completed,
    )


def _exchange_diagnostics(solution: Solution) -> dict:
    """What the exchange faces did (docs/theory.md, "The wetted area"): the reference wetted
    radius at the end, the crossings of the spreading puddle's face radii (located steps) and
    the instants an overflow ended (the puddle back at the capacity)."""
    flags, times = solution.flags, solution.times
    crossed = (flags & kernels.FLAG_LEVEL) != 0
    switched = (flags & kernels.FLAG_SWITCHED) != 0
    return {
        "final_wetted_radius_m": solution.wetted_radius(),
        "level_crossings": int(np.count_nonzero(crossed & ~switched)),
        "overflow_end_times_s": [float(t) for t in times[switched]],
    }


def solve(case: Case, options: RunOptions | None = None) -> RunResult:
    """Run the level-2 model on a case (see the module docstring)."""
    options = options if options is not None else RunOptions()
    case.require_modelled(MODEL, environment=True, exposure=True, spreading=True, overflow=True)

    problem = problem_from_case(case)
    compile_time = compile_kernels()
    run = None
    if options.resume and options.load_checkpoint is not None:
        stored = options.load_checkpoint()
        # a checkpoint of another kernel layout (counters) is not resumed: the run starts afresh
        if (isinstance(stored, _Run) and getattr(stored, "layout", None) == RUN_LAYOUT
                and stored.problem.t_end == problem.t_end and stored.counters.size == kernels.N_COUNTERS):
            run = stored
    run = run or _Run(problem)
    try:
        solution = run_problem(problem, options, run)
    except StopRequested:
        result = run_result(case, run.solution(), compile_time, completed=False)
        result.diagnostics["stopped_by_callback_s"] = float(run.state[kernels.ST_T])
        return result
    except SolverError as error:
        if isinstance(error.state, Solution):
            error.state = run_result(case, error.state, compile_time, completed=False)
        raise
    return run_result(case, solution, compile_time, completed=True)
