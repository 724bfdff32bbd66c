"""Compiled kernels of the level-2 axisymmetric model (``reduced.fv2d``).

Plain arrays only; the geometry (cell volumes, face lists with their
transmissibilities, the closure's window matrix) is precomputed by
:mod:`reduced.fv2d_grid`. The whole time loop between two output times —
droplet arrivals, the puddle emptying, the end of continuous contact, the
post-train phase — is :func:`run_segment`, one compiled call.

Discretisation (docs/parts/fv2d.md):

* cell-centred finite volumes on the reference (r, z) rectangle, unknown ``J``
  per cell; ``V_k dJ_k/dt = R_k(J)`` with ``R_k`` the net inflow through the
  cell's faces;
* flux through an interior face from cell ``p`` to ``q``:
  ``F = T (Phi_f(J_p) - Phi_f(J_q))``, ``T = l0^2 area / distance``, where
  ``Phi_f`` is the closed-form Kirchhoff potential of the face's direction
  (axial: ``lateral_kirchhoff_potential`` with the face's lateral stretch;
  radial: ``radial_kirchhoff_potential``) evaluated with the closure frozen
  on the face. Conservative, and exact for uniform states;
* a wet boundary face: ``F_in = T_b (Phi(J_b) - Phi(J_c))``, ``T_b = l0^2 area
  / half-cell``, ``J_b`` solving ``mu(J_b; closure) = 0``;
* the closure (lateral stretches ``a_r, a_theta`` per cell) is updated after
  every accepted step from the new ``J`` and held fixed during the next
  ("lagged"): the mass balance stays exact, the lag is a first-order error in
  the *kinematics* only, and it vanishes identically for the laterally
  constrained column (``a_r = a_theta = l0``);
* TR-BDF2 (gamma = 2 - sqrt 2) with the embedded error estimate: the
  integrator, constants, Newton damping, step control and puddle emptying of
  :mod:`reduced.trbdf2`, shared with level 1 (:mod:`reduced.fv1d_kernels`),
  and the same event logic, so that the constrained column reproduces level 1
  step for step; each Newton system is banded (5-point stencil,
  half-bandwidth = the shorter grid direction) and solved in place by banded
  Gaussian elimination without pivoting (the Jacobian ``V - k dR/dJ`` is a
  column-diagonally-dominant M-matrix since every ``dPhi/dJ > 0``); the factors
  are reused by the later iterates of a stage and by the step's second stage
  (the same ``k``), the iterates Anderson-mixed (:func:`newton_stage`), since
  the Picard iteration in the closure converges linearly anyway; both stages
  start from extrapolations of the accepted states (order 2), ``J`` and the
  closure's warm start alike.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numba
import numpy as np

from .fv2d_law import (
    c_lateral_nominal_stress as lat_stress,
    c_lateral_nominal_stress_dlna as lat_stress_dlna,
    c_lateral_chemical_potential as lat_mu,
    c_lateral_chemical_potential_dJ as lat_mu_dJ,
    c_lateral_effective_diffusivity as axial_mobility,
    c_lateral_kirchhoff_potential as axial_potential,
    c_radial_kirchhoff_potential as radial_potential,
    c_radial_mobility as radial_mobility,
)
from hierarchy import crease
from . import trbdf2
from .compiled_law import (  # noqa: F401 (AXIAL re-exported: the faces' directions)
    AXIAL, RADIAL, SurfaceFace, face_mobility, invalidate_stale_cache, robin_surface, vapour_surface,
)
from .trbdf2 import (  # noqa: F401  (re-exported: the layout of history, counters and status)
    BATH, CNT_EMPTIED, CNT_LINESEARCH, CNT_NEWTON, CNT_NEWTON_FAIL, CNT_REJECTED, CNT_ROOT, CNT_ROWS, CNT_STEPS,
    CONTINUOUS, FAIL_NEWTON, FAIL_ROWS, FAIL_STEPS, FLAG_ARRIVAL, FLAG_BEFORE_ARRIVAL, FLAG_CONTACT_END,
    FLAG_CONTACT_START, FLAG_EMPTIED, FLAG_END, FLAG_LEVEL, FLAG_OUTPUT, FLAG_START, FLAG_STEP, FLAG_SWITCHED, J_FLOOR,
    NEWTON_CONVERGED, NEWTON_DIVERGED, NEWTON_MAX_ITER, NEWTON_TOL, NO_RATES, OK, PUDDLE, newton_update, ramp_fraction,
)

# kernels inline the law, the shared stepping and the crease criterion: drop them when one changes
invalidate_stale_cache(__file__, trbdf2.__file__, crease.__file__)
# the crease criterion of hierarchy.crease, compiled (its threshold a compile-time constant)
closure_ratio = numba.njit(cache=True)(crease.closure_ratio)
CREASE_RATIO = crease.CREASE_RATIO

# the side wall (``ClosureModel.side_code``): the closure's kernel does not branch on it, a free or roller side
# enters through the influence matrix W
SIDE_ROLLER, SIDE_FREE = 0, 1
# history columns (volumes in m^3: the uptake from the vapour, the evaporated volume); COL_CREASE*: the
# largest crease ratio of the top (hierarchy.crease) and the reference radii of the innermost and outermost
# creased top cells (NaN: none)
(COL_T, COL_V, COL_Q, COL_WET, COL_INFLOW, COL_UC, COL_UMAX, COL_JMIN, COL_JMAX, COL_JMEAN, COL_FLAG, COL_UPTAKE,
 COL_EVAPORATED, COL_CREASE, COL_CREASE_IN, COL_CREASE_OUT) = range(16)
N_COLUMNS = 16
# counters beyond the shared ones of reduced.trbdf2
(CNT_ARRIVAL, CNT_OUTPUT, CNT_BADMOBILITY, CNT_CLOSURE, CNT_CLOSURE_ITER, CNT_FACTOR, CNT_STAGES, CNT_PREDICTED) = range(
    8, 16)
N_COUNTERS = 16
# persistent state (float array); ST_CONTACT_PENDING: continuous or bath contact still to begin at t = 0
# (after an exposure to the vapour)
# ST_PAUSE: set (> 0.5) from another thread while run_segment runs, it returns at the next event (an
# arrival, the end of contact) before t_stop, its state complete: the driver's stop between output times
(ST_T, ST_Q, ST_INFLOW, ST_DT, ST_ERR, ST_WET, ST_WET_SINCE, ST_CONTACT_OPEN, ST_UPTAKE, ST_EVAPORATED,
 ST_CONTACT_PENDING, ST_PAUSE) = range(12)
N_STATE = 12
FAIL_MOBILITY = 4  # beyond the shared status codes

# swelling strains below this are left out of the closure's sum (a dry cell has exactly 0);
# their effect on a strain is below 1e-13 x the largest influence coefficient, O(1)
NEGLIGIBLE_STRAIN = 1e-13
# the large-strain correction of the closure acts on cells swollen by more than this free
# strain (blended in from half of it): below, the correction is second order, < 1e-6
SWOLLEN_STRAIN = 1e-3
CLOSURE_TOL = 1e-12  # max change of the eigenstrain correction at convergence (strain)
MAX_CLOSURE_ITER = 200
# the closure's fixed point falls back to the preconditioner that contracts every part of the field (c = 1)
# when its residual grew on this many iterations in a row, or after this many iterations (a closure takes 2-8)
SAFE_GROWTHS = 2
SAFE_AFTER_ITER = 20
ANDERSON_DEPTH = 3
# Newton: the Jacobian's factors are kept while every correction is at most this fraction of the last
JACOBIAN_REUSE_RATE = 0.5
# the closure inside a Newton iterate is converged to this fraction of the last J correction (never tighter
# than CLOSURE_TOL, never looser than 1e-6): an inexact inner solve, converged to CLOSURE_TOL with J
INNER_TOLERANCE = 1e-2
# the closure at a stage's first iterate (before any correction is known): INNER_TOLERANCE of a typical first
# correction, ~1e-3 (mean over a seed-disc run: 10^-2.9 to 10^-3.9 with the order-2 predictor)
FIRST_CLOSURE_TOLERANCE = 1e-5
# Anderson depth of the Newton iterates (0: plain iterates)
NEWTON_ANDERSON_DEPTH = 2
# the stages' start: extrapolated through the last three accepted states and the first stage (2), the first
# stage from the secant of the last accepted step (1), from J_n (0) (docs/parts/fv2d.md section 6.4)
STAGE_PREDICTOR = 2


# ---------------------------------------------------------------------------
# kernel arguments grouped by role (numba types and caches namedtuples of arrays)
# ---------------------------------------------------------------------------
Geometry = namedtuple("Geometry", "volume kmap rf dz bandwidth")
Geometry.__doc__ = """Grid geometry: cell volumes (2 pi included), ``kmap[i, j]`` the number of cell ``(i, j)``,
radial faces ``rf``, axial cell heights ``dz`` (top first), half-bandwidth of the Jacobian."""
Faces = namedtuple("Faces", "inner_cell outer_cell transmissibility direction")
Faces.__doc__ = """Interior faces: the cells on the axis / top side (``inner_cell``) and on the far side
(``outer_cell``; the flux is counted from inner to outer), ``l0^2 area / distance``, RADIAL | AXIAL."""
BoundaryFaces = namedtuple("BoundaryFaces", "cell transmissibility direction")
BoundaryFaces.__doc__ = """Boundary faces that can be wet: their cell, ``l0^2 area / half-cell``, RADIAL | AXIAL."""
ClosureModel = namedtuple("ClosureModel", "kmap rf W layer_sums side_code J0 l0")
ClosureModel.__doc__ = """What the closure is computed from: the grid map and radial faces, the influence matrix
``W`` (reduced.fv2d_elastic; float32 in a run, see :func:`closure_model`), the sums of its rows over each layer
``layer_sums[j] = sum_i W[kmap[i, j]]`` in float64, SIDE_FREE | SIDE_ROLLER, the reference swelling
and stretch."""
ClosureState = namedtuple("ClosureState", "eps u_out a_r a_theta area wall_hoop delta ratio")
ClosureState.__doc__ = """The closure of a swelling field (arrays updated in place by :func:`update_closure`): free
strain ``ln(J/J0)/3``, radial displacements of the outer cell faces, the stretches ``a_r``, ``a_theta``, the area
stretch ``A``, the side wall's hoop strain per row, and the large-strain state (eigenstrain correction ``delta``
kept as the warm start, the relaxation ratios)."""
FaceClosure = namedtuple("FaceClosure", "a_r a boundary_a_r boundary_a")
FaceClosure.__doc__ = """The closure frozen on the faces: radial stretch and lateral stretch ``a = sqrt(A)`` of
every interior face (:func:`face_closure`), and of every boundary face."""
WetSurface = namedtuple("WetSurface", "Jwet Jstart Jb")
WetSurface.__doc__ = """Boundary values of the wet faces: the closure's equilibrium ``J``, the cell values at
wetting (start of the ramp), the values in use."""
Train = namedtuple("Train", "mode arrivals droplet_volume contact_end t_end ramp")
Train.__doc__ = """The droplet train (hierarchy.schedule): PUDDLE | CONTINUOUS | BATH, sorted arrival times, droplet
volume (m^3), end of continuous contact, end of the run, wet ramp time (s)."""
StepControl = namedtuple("StepControl", "tol_abs dt_first dt_max fixed_dt max_steps growth_max")
StepControl.__doc__ = """Error control of reduced.trbdf2: absolute tolerance in J, first / largest / fixed step,
step budget, largest growth factor."""
Predictor = namedtuple("Predictor", "J_last rate rate_prev delta_last delta_rate clock")
Predictor.__doc__ = """The last accepted steps, for the stage predictors (:func:`_predict`, :func:`_predict_end`,
:func:`_predict_closure`): ``J`` then, the secant ``(J - J_last)/(t - t_last)`` and the one before, the closure's
``delta`` then and its secant, and ``clock = [t_last, valid, h_last, valid before, h before]`` (valid = 0 after an
event that changes the boundary values)."""
Records = namedtuple("Records", "hist counters state")
Records.__doc__ = """What persists between calls: history rows (COL_*), counters (CNT_*), the float state (ST_*)."""
Workspace = namedtuple("Workspace", "AB rhs dx R Jg J1 Jtry est B fn u factor_key")
Workspace.__doc__ = """Integrator work arrays: banded Jacobian / factors, Newton right-hand side and correction,
net inflow, the TR-BDF2 stage arrays, the top displacement of every column, ``factor_key = [k, t]``: the stage
coefficient and the step of the factors in ``AB`` (k = 0: none)."""
StageContext = namedtuple("StageContext", "volume c faces boundary face_closure wet wet_since surface ramp AB bw rhs dx "
                                          "R counters closure predictor Jg factor_key t dt exchange")
StageContext.__doc__ = """What a TR-BDF2 stage needs (the ``args`` of :func:`reduced.trbdf2.step`)."""
ClosureContext = namedtuple("ClosureContext", "model state faces boundary face_closure Jwet")
ClosureContext.__doc__ = """Everything :func:`refresh_closure` updates from an iterate."""
Segment = namedtuple("Segment", "J geometry c closure faces boundary face_closure surface wet_since ramp work records "
                                "predictor exchange totals probe")
CreaseProbe = namedtuple("CreaseProbe", "kmap rc top_face c boundary a_r a_theta Jwet Jstart ramp active "
                                        "fraction")
CreaseProbe.__doc__ = """What the crease criterion reads at a row (:func:`surface_crease`): the grid map, the radial
cell centres, the top boundary face of each column (-1: none), the constants, the boundary faces, the closure's
stretches, the wet surface values and the ramp's start values, the ramp time; with the exchange faces active
(:data:`Exchange`) only a face of positive wet fraction is wet."""
Segment.__doc__ = """The ``args`` of the callbacks of :func:`reduced.trbdf2.advance` in :func:`run_segment`."""
Exchange = namedtuple("Exchange", "active spreading contact area q_lo q_hi row capacity levels switches fraction "
                                  "stretch vapour_state wet_flux jwet puddle")
Exchange.__doc__ = """The boundary's exchange with the gas and the puddle's wetted area (docs/theory.md, "Ambient
vapour and evaporation", "The wetted area"); ``active`` False: the boundary is the wettable faces as they are
(no vapour, a fixed footprint), the old arithmetic. Active, the boundary lists every free face and each has: 1
where the contact wets it (the footprint, a bath's faces), its reference area, the puddle volumes between which
a spreading puddle wets it from none to all of it (``pi h r_in^2``, ``pi h r_out^2``; inf on the side), its row
(side faces; -1 on the top); the overflow capacity (inf: none), the puddle's levels and which of them switch the
boundary (reduced.trbdf2.crossed_level), and the state the kernels write: the wet fraction of every face, its
current over its reference area, the last vapour surface state, the full-wet inflow per face (spreading), the
surface equilibrium values ``J(mu = 0)`` (the closure's, shared), and ``puddle``: the ``P_*`` values of the step."""
# Exchange.puddle: the puddle at the step's start, its drain there and at the first stage (liquid volume per
# time), the stage's right-hand side and solution (spreading), overflowing (1/0), the puddle's tolerance
(P_QN, P_DN, P_DG, P_BQ, P_QS, P_OVER, P_QTOL) = range(7)
N_PUDDLE = 7


def closure_model(kmap, rf, W, side_code, J0, l0, single=True) -> ClosureModel:
    """The :data:`ClosureModel` of a grid (outside numba). ``single``: the kernels read ``W`` in float32
    (sums accumulated in float64): the closure's passes over ``W`` are bound by memory traffic, so half
    the bytes make them ~1.4x faster. The part of a field that is uniform over a layer is summed through
    the float64 ``layer_sums`` (:func:`_influence_sum`), so the exact limits (uniform free swelling, an
    r-independent field on a roller side: ``u = 0``) keep float64 accuracy; the rest carries the float32
    rounding of ``W`` (relative 6e-8, docs/parts/fv2d.md section 6.3)."""
    W = np.ascontiguousarray(W, dtype=np.float64)
    layer_sums = np.ascontiguousarray(W[kmap.T].sum(axis=1))  # (nz, n): row j = sum over i of W[kmap[i, j]]
    stored = np.ascontiguousarray(W, dtype=np.float32) if single else W
    return ClosureModel(kmap, rf, stored, layer_sums, int(side_code), float(J0), float(l0))


def make_workspace(n: int, bandwidth: int, columns: int) -> Workspace:
    """Work arrays for ``n`` cells (outside numba: the tests drive single kernels)."""
    stages = [np.empty(n) for _ in range(6)]
    return Workspace(np.empty((n, 2 * bandwidth + 1)), np.empty(n), np.empty(n), np.empty(n), *stages,
                     np.empty(columns), np.zeros(2))


def closure_state(n: int, nz: int) -> ClosureState:
    """Zeroed closure arrays for ``n`` cells and ``nz`` rows."""
    return ClosureState(*(np.zeros(n) for _ in range(5)), np.zeros(nz), *(np.zeros(n) for _ in range(2)))


# ---------------------------------------------------------------------------
# closure
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def _face_strains(u_out, kmap, rf, l0, a_r, a_t, A, wall_hoop):
    """Cell stretches from the radial displacements of the outer cell faces."""
    nr, nz = kmap.shape
    for j in range(nz):
        u_in = 0.0
        for i in range(nr):
            k = kmap[i, j]
            u = u_out[i * nz + j]
            hoop = (u_in + u) / (rf[i] + rf[i + 1])
            radial = (u - u_in) / (rf[i + 1] - rf[i])
            a_t[k] = l0 * math.exp(hoop)
            a_r[k] = l0 * math.exp(radial)
            A[k] = a_r[k] * a_t[k]
            u_in = u
        wall_hoop[j] = u_in / rf[nr]


@numba.njit(cache=True)
def _log_stretches(u_out, kmap, rf, out):
    """``ln(a/l0) = (hoop + radial)/2`` of every cell (``a = sqrt(A)``, :func:`_face_strains`): what the
    closure's fixed point reads, without the exponentials of the stretches themselves."""
    nr, nz = kmap.shape
    for j in range(nz):
        u_in = 0.0
        for i in range(nr):
            u = u_out[i * nz + j]
            out[kmap[i, j]] = 0.5 * ((u_in + u) / (rf[i] + rf[i + 1]) + (u - u_in) / (rf[i + 1] - rf[i]))
            u_in = u


@numba.njit(cache=True)
def _blend(e):
    """0 below SWOLLEN_STRAIN/2, 1 above SWOLLEN_STRAIN, smooth (C1) between."""
    x = (e - 0.5 * SWOLLEN_STRAIN) / (0.5 * SWOLLEN_STRAIN)
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@numba.njit(cache=True)
def _add_rows(W, rows, used, coef, out):
    """``out += sum_k coef[k] W[k]`` over the first ``used`` entries of ``rows``, eight rows of ``W``
    at a time: one load and store of ``out`` per eight rows read (a row at a time, the loads and
    stores of ``out`` bound the pass as much as the reads of ``W``: 1.15x faster on case-vi's
    1120 x 1120 in float64, 1.55x with the float32 ``W``; docs/parts/fv2d.md section 6.3)."""
    n = out.size
    b = 0
    while b + 8 <= used:
        k0, k1, k2, k3 = rows[b], rows[b + 1], rows[b + 2], rows[b + 3]
        k4, k5, k6, k7 = rows[b + 4], rows[b + 5], rows[b + 6], rows[b + 7]
        c0, c1, c2, c3, c4, c5, c6, c7 = (coef[k0], coef[k1], coef[k2], coef[k3],
                                          coef[k4], coef[k5], coef[k6], coef[k7])
        w0, w1, w2, w3, w4, w5, w6, w7 = W[k0], W[k1], W[k2], W[k3], W[k4], W[k5], W[k6], W[k7]
        for row in range(n):
            out[row] += (((w0[row] * c0 + w1[row] * c1) + (w2[row] * c2 + w3[row] * c3))
                         + ((w4[row] * c4 + w5[row] * c5) + (w6[row] * c6 + w7[row] * c7)))
        b += 8
    while b < used:
        k = rows[b]
        c, w = coef[k], W[k]
        for row in range(n):
            out[row] += w[row] * c
        b += 1


SumWorkspace = namedtuple("SumWorkspace", "rows layers dev mean")


@numba.njit(cache=True)
def _sum_workspace(n, nz):
    return SumWorkspace(np.empty(n, np.int64), np.empty(nz, np.int64), np.empty(n), np.empty(nz))


@numba.njit(cache=True)
def _layer_split(kmap, coef, dev, mean):
    """``coef = mean[j] + dev`` per layer ``j``: the layer's mean where no cell of it is zero (so the
    rows of dry cells stay skipped), else 0."""
    nr, nz = kmap.shape
    for j in range(nz):
        total = 0.0
        full = True
        for i in range(nr):
            x = coef[kmap[i, j]]
            total += x
            if x == 0.0:
                full = False
        m = total / nr if full else 0.0
        mean[j] = m
        for i in range(nr):
            k = kmap[i, j]
            dev[k] = coef[k] - m


@numba.njit(cache=True)
def _rows_and_layers(dev, mean, work):
    """The rows of ``W`` with a deviation and the layers with a mean."""
    used = 0
    for k in range(dev.size):
        if dev[k] != 0.0:
            work.rows[used] = k
            used += 1
    uniform = 0
    for j in range(mean.size):
        if mean[j] != 0.0:
            work.layers[uniform] = j
            uniform += 1
    return used, uniform


@numba.njit(cache=True)
def _influence_sum(W, layer_sums, kmap, coef, out, work):
    """``out += W^T coef``: the part of ``coef`` uniform over a layer (:func:`_layer_split`) through the
    float64 ``layer_sums``, the rest through the rows of ``W`` (float32 in a run) whose deviation is not
    zero. A field uniform over every layer reads no row of ``W`` and is summed in float64."""
    _layer_split(kmap, coef, work.dev, work.mean)
    used, uniform = _rows_and_layers(work.dev, work.mean, work)
    _add_rows(W, work.rows, used, work.dev, out)
    _add_rows(layer_sums, work.layers, uniform, work.mean, out)


@numba.njit(cache=True)
def update_closure(J, model, st, tol=CLOSURE_TOL):
    """Lateral stretches of every cell from the swelling field (docs/parts/fv2d.md);
    ``model`` a :data:`ClosureModel`, ``st`` the :data:`ClosureState` written in place.

    ``eps = ln(J/J0)/3`` is the free (isotropic) swelling strain. ``W`` is the
    influence matrix of :mod:`reduced.fv2d_elastic` (row ``k``: the radial
    displacements of the outer faces of all cells, entry ``i * nz + j`` for
    cell ``(i, j)``, per unit eigenstrain in cell ``k``: the linear
    incompressible response of the sample with its supports); ``st.u_out``
    receives the displacements (in ``(i, j)`` order). A cell's hoop strain is
    ``(u_in + u_out)/(r_in + r_out)``, its radial strain
    ``(u_out - u_in)/(r_out - r_in)``, both log strains relative to ``l0``
    (``a = l0 e^strain``).

    Large strain (the equivalent eigenstrain of Eshelby): a swollen cell's
    lateral nominal stress is the neo-Hookean ``P(a, J)`` of
    :func:`hierarchy.constitutive.lateral_nominal_stress`, not the linear
    ``6 G (e - eps)``. The linear model reproduces it when the cell's
    eigenstrain is ``eps* = e - P(a, J)/(6 G)`` (``e = ln(a/l0)``,
    ``a = sqrt(A)``), so ``eps* = eps + delta`` is found by a fixed-point
    iteration on ``delta`` (``st.delta``, kept between calls as the warm start),
    preconditioned per cell by ``1/(1 + c (kappa - 1))`` (``kappa`` the tangent
    over the linear stiffness, ``c = e/eps*`` at the first iterate how far the
    linear response lets the cell relax), to ``tol`` (``CLOSURE_TOL``; inside
    Newton a looser one while ``J`` is still far from converged). Every iterate
    is one influence sum of the whole ``eps*``; ``st.ratio`` holds the ratios
    ``c``. The free state (``P = 0``) and
    the constrained column are unchanged. Returns the number of iterations.
    """
    kmap, rf, W, layer_sums, side_code, J0, l0 = model
    eps, u_out, a_r, a_t, A, wall_hoop = st.eps, st.u_out, st.a_r, st.a_theta, st.area, st.wall_hoop
    delta, ratio = st.delta, st.ratio
    nr, nz = kmap.shape
    n = J.size
    for k in range(n):
        e = math.log(J[k] / J0) / 3.0
        eps[k] = e
        if _blend(e) == 0.0:
            delta[k] = 0.0
    # every iterate is one pass over the rows of W for the whole eigenstrain eps* = eps + delta (the
    # closure is bound by reading W: 10 MB on case-vi). Dry cells (e = 0 exactly, or below round-off of
    # the strains) contribute nothing; skipping them makes the closure cost proportional to the swollen volume
    star = np.zeros(n)
    log_stretch = np.empty(n)
    work = _sum_workspace(n, nz)
    # fixed point delta = g(delta), accelerated by Anderson mixing (depth ANDERSON_DEPTH, restarted
    # when a residual grows): 7-8 plain iterations per evaluation become ~4 (docs/parts/fv2d.md)
    m = ANDERSON_DEPTH
    f = np.zeros(n)
    f_old = np.zeros(n)
    x_old = np.zeros(n)
    dF = np.zeros((m, n))
    dX = np.zeros((m, n))
    stored = 0
    newest = 0
    last_norm = np.inf
    iterations = 0
    stiffening = np.zeros(n)  # max(kappa - 1, 0) per cell, for a change of the preconditioner
    safe = False
    growths = 0
    for it in range(MAX_CLOSURE_ITER):
        for k in range(n):
            star[k] = (eps[k] if abs(eps[k]) > NEGLIGIBLE_STRAIN else 0.0) + delta[k]
            u_out[k] = 0.0
        _influence_sum(W, layer_sums, kmap, star, u_out, work)
        _log_stretches(u_out, kmap, rf, log_stretch)
        if it == 0:
            # the preconditioner: how far the cell relaxes, e / eps* (docs/parts/fv2d.md section 6.4)
            for k in range(n):
                if _blend(eps[k]) > 0.0:
                    ratio[k] = min(max(log_stretch[k] / star[k], 0.0), 1.0) if star[k] > 0.0 else 0.0
        iterations = it + 1
        biggest = 0.0
        norm = 0.0
        for k in range(n):
            w = _blend(eps[k])
            if w == 0.0:
                f[k] = 0.0
                continue
            e = log_stretch[k]
            a = l0 * math.exp(e)
            target = w * (e - lat_stress(J[k], 1.0, a) / 6.0 - eps[k])
            kappa = lat_stress_dlna(J[k], 1.0, a) / 6.0
            stiffening[k] = max(kappa - 1.0, 0.0)
            f[k] = (target - delta[k]) / (1.0 + ratio[k] * stiffening[k])
            biggest = max(biggest, abs(f[k]))
            norm += f[k] * f[k]
        if biggest < tol:
            break
        growths = growths + 1 if it > 0 and norm > last_norm else 0
        if not safe and (growths >= SAFE_GROWTHS or it + 1 >= SAFE_AFTER_ITER):
            # growing (or not settling): a part of eps* relaxes more than the ratio c of the whole field
            # says, e.g. the round-off of J across a layer-uniform field on a roller side (c ~ 0 there,
            # O(1) for the deviations, which the plain iterate amplifies by (kappa - 1) c > 1). With
            # c = 1 every part contracts, by at most 1 - 1/kappa (docs/parts/fv2d.md section 2)
            safe = True
            biggest = 0.0
            norm = 0.0
            for k in range(n):
                if f[k] != 0.0:
                    f[k] *= (1.0 + ratio[k] * stiffening[k]) / (1.0 + stiffening[k])
                    ratio[k] = 1.0
                    biggest = max(biggest, abs(f[k]))
                    norm += f[k] * f[k]
            stored = 0
        elif it > 0 and norm > 4.0 * last_norm:
            stored = 0  # the mixing made it worse: restart the history
        elif it > 0:
            slot = newest
            for k in range(n):
                dF[slot, k] = f[k] - f_old[k]
                dX[slot, k] = delta[k] - x_old[k]
            newest = (newest + 1) % m
            stored = min(stored + 1, m)
        last_norm = norm
        for k in range(n):
            f_old[k] = f[k]
            x_old[k] = delta[k]
        if stored == 0:
            for k in range(n):
                delta[k] += f[k]
            continue
        gamma = anderson_weights(f, dF, stored)
        for k in range(n):
            if f[k] == 0.0 and delta[k] == 0.0:
                continue
            mixed = delta[k] + f[k]
            for p_ in range(stored):
                mixed -= gamma[p_] * (dX[p_, k] + dF[p_, k])
            delta[k] = mixed
    _face_strains(u_out, kmap, rf, l0, a_r, a_t, A, wall_hoop)  # of the displacements of the last iterate
    return iterations


@numba.njit(cache=True)
def face_closure(a_r, A, faces, boundary, fc):
    """Closure frozen on faces (into the :data:`FaceClosure` ``fc``): arithmetic mean of
    ``a_r``, geometric mean of ``A`` (its square root: the face's lateral stretch)."""
    inner, outer = faces.inner_cell, faces.outer_cell
    fa_r, fa, ba_r, ba = fc  # arrays out of the tuple once, not in every pass of the loops
    for m in range(inner.size):
        p, q = inner[m], outer[m]
        fa_r[m] = 0.5 * (a_r[p] + a_r[q])
        fa[m] = math.sqrt(math.sqrt(A[p] * A[q]))
    cells = boundary.cell
    for b in range(cells.size):
        k = cells[b]
        ba_r[b] = a_r[k]
        ba[b] = math.sqrt(A[k])


@numba.njit(cache=True)
def wet_value(a, c, guess):
    """``J`` with ``mu(J; a) = 0`` (the closure's surface equilibrium), by
    safeguarded Newton; ``mu`` increases with ``J`` on the swelling branch."""
    chi, G, RT, omega = c.chi, c.G, c.RT, c.omega
    lo = J_FLOOR
    hi = 1e8
    J = guess
    if not (J > lo and J < hi):
        J = 2.0
    for _ in range(200):
        f = lat_mu(J, chi, G, RT, omega, a)
        if f > 0.0:
            hi = J
        else:
            lo = J
        d = lat_mu_dJ(J, chi, G, RT, omega, a)
        Jn = J - f / d if d > 0.0 else 0.5 * (lo + hi)
        if not (Jn > lo and Jn < hi):
            Jn = 0.5 * (lo + hi)
        if abs(Jn - J) <= 1e-15 * J:
            return Jn
        J = Jn
    return J


@numba.njit(cache=True)
def column_displacement(J, A, kmap, dz, l0, u):
    """Axial displacement of the top of every column: ``int (J/(A l0) - 1) dz``."""
    nr, nz = kmap.shape
    for i in range(nr):
        s = 0.0
        for j in range(nz):
            k = kmap[i, j]
            s += dz[j] * (J[k] / (A[k] * l0) - 1.0)
        u[i] = s


# ---------------------------------------------------------------------------
# fluxes, Jacobian, banded solve
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def face_kirchhoff(J, direction, a_r, a, c):
    """The Kirchhoff potential ``Phi`` of a cell value on a face of ``direction``. The residual
    needs it alone (the compiler does not drop an unused mobility: the residual took 1.5x as long
    with one, docs/parts/fv2d.md section 6.4)."""
    chi, G, RT, omega, D = c.chi, c.G, c.RT, c.omega, c.D
    if direction == RADIAL:
        return radial_potential(J, chi, G, RT, omega, a_r, a, D)
    return axial_potential(J, chi, G, RT, omega, a, D)


@numba.njit(cache=True)
def face_potential(J, direction, a_r, a, c):
    """``(Phi, dPhi/dJ)``: :func:`face_kirchhoff` and the mobility, for the Jacobian."""
    chi, G, RT, omega, D = c.chi, c.G, c.RT, c.omega, c.D
    if direction == RADIAL:
        mobility = radial_mobility(J, chi, G, RT, omega, a_r, a, D)
    else:
        mobility = axial_mobility(J, chi, G, RT, omega, a, D)
    return face_kirchhoff(J, direction, a_r, a, c), mobility


@numba.njit(cache=True)
def boundary_flux(Jk, Jb, b, boundary, fc, c):
    """Inflow through wet boundary face ``b`` per unit transmissibility, ``g``, with
    ``dg/dJk`` and the two mobilities. Drained: ``w (Phi(J_b) - Phi(J_k))``;
    finite permeance (axial faces): the Robin face of
    :func:`reduced.compiled_law.robin_surface`, current wetted area = reference
    area times ``(a / l0)^2`` (``a^2`` the face's area stretch; 1 for the
    constrained column)."""
    beta, drained = c.mobility_exponent, c.permeance == np.inf
    direction = boundary.direction[b]
    a_r, a = fc.boundary_a_r[b], fc.boundary_a[b]
    phb, mb = face_potential(Jb, direction, a_r, a, c)
    phk, mk = face_potential(Jk, direction, a_r, a, c)
    if drained:
        w, dwk, _ = face_mobility(Jk, Jb, beta)
        return w * (phb - phk), dwk * (phb - phk) - w * mk, mk, mb
    scale = a / c.l0
    K = c.face_permeance[b] * scale * scale
    T = boundary.transmissibility[b]
    _, F, dF = robin_surface(Jk, Jb, T, K, a, c, 0.0)
    return F / T, dF / T, mk, mb


@numba.njit(cache=True)
def net_inflow(J, c, faces, boundary, fc, wet, Jb, R):
    """``R_k`` (net inflow into each cell, J m^3/s) and the boundary inflow total."""
    for k in range(J.size):
        R[k] = 0.0
    beta = c.mobility_exponent
    inner, outer, ftr, fdir = faces
    fa_r, fa = fc.a_r, fc.a
    for m in range(inner.size):
        p, q = inner[m], outer[m]
        php = face_kirchhoff(J[p], fdir[m], fa_r[m], fa[m], c)
        phq = face_kirchhoff(J[q], fdir[m], fa_r[m], fa[m], c)
        w, _, _ = face_mobility(J[p], J[q], beta)  # exp(beta phi) on the face; 1 for the Hong law
        F = ftr[m] * w * (php - phq)
        R[p] -= F
        R[q] += F
    total = 0.0
    if wet:
        cells, btr = boundary.cell, boundary.transmissibility
        for b in range(cells.size):
            k = cells[b]
            g, _, _, _ = boundary_flux(J[k], Jb[b], b, boundary, fc, c)
            F = btr[b] * g
            R[k] += F
            total += F
    return total


@numba.njit(cache=True)
def assemble(J, B, kstage, V, c, faces, boundary, fc, wet, Jb, AB, rhs, bw):
    """Newton system of ``G(J) = V J - k R(J) - B``: ``AB`` (banded ``dG/dJ``,
    ``AB[row, bw + col - row]``) and ``rhs = -G``. Returns the smallest mobility."""
    n = J.size
    for k in range(n):
        for d in range(2 * bw + 1):
            AB[k, d] = 0.0
        AB[k, bw] = V[k]
        rhs[k] = -(V[k] * J[k] - B[k])
    smallest = np.inf
    beta = c.mobility_exponent
    inner, outer, ftr, fdir = faces
    fa_r, fa = fc.a_r, fc.a
    for m in range(inner.size):
        p, q = inner[m], outer[m]
        php, mp = face_potential(J[p], fdir[m], fa_r[m], fa[m], c)
        phq, mq = face_potential(J[q], fdir[m], fa_r[m], fa[m], c)
        # F = T w (Phi_p - Phi_q), w the face's mobility factor (1, dw = 0 for the Hong law)
        w, dwp, dwq = face_mobility(J[p], J[q], beta)
        dphi = php - phq
        T = kstage * ftr[m]
        F = T * w * dphi
        rhs[p] -= F
        rhs[q] += F
        AB[p, bw] += T * (w * mp + dwp * dphi)
        AB[p, bw + q - p] += T * (dwq * dphi - w * mq)
        AB[q, bw] -= T * (dwq * dphi - w * mq)
        AB[q, bw + p - q] -= T * (w * mp + dwp * dphi)
        smallest = min(smallest, mp, mq)
    if wet:
        cells, btr = boundary.cell, boundary.transmissibility
        for b in range(cells.size):
            k = cells[b]
            g, dg, mk, mb = boundary_flux(J[k], Jb[b], b, boundary, fc, c)
            T = kstage * btr[b]
            rhs[k] += T * g
            AB[k, bw] -= T * dg
            smallest = min(smallest, mk, mb)
    return smallest


# ---------------------------------------------------------------------------
# the exchange faces: vapour on the dry free faces, partial and overflow wetting
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def spread_fraction(q, q_lo, q_hi):
    """The wet fraction of a top face beyond the footprint (reference radii ``r_in < r_out``)
    under a spreading puddle of volume ``q``: the part of its area inside the wetted radius
    ``sqrt(q/(pi h))``, ``(q - q_lo)/(q_hi - q_lo)`` clipped to [0, 1] (``q_lo, q_hi = pi h
    r_in^2, pi h r_out^2``): continuous and linear in ``q`` across the face, so the inflow is
    smooth in ``a(t)``. (The footprint's own faces stay wet while the puddle lasts.)"""
    if q <= q_lo:
        return 0.0
    if q >= q_hi:
        return 1.0
    return (q - q_lo) / (q_hi - q_lo)


@numba.njit(cache=True)
def wet_fractions(ex, direction, wet, q):
    """The wet fraction of every boundary face (``ex.fraction``) with the puddle ``q``: none
    while dry; the side while overflowing (or in a bath) and the contact's faces, with a
    spreading puddle the top faces beyond the footprint by :func:`spread_fraction` too."""
    over = ex.puddle[P_OVER] != 0.0
    frac = ex.fraction
    for b in range(frac.size):
        if not wet:
            frac[b] = 0.0
        elif direction[b] == RADIAL:
            frac[b] = 1.0 if (ex.contact[b] != 0.0 or over) else 0.0
        elif ex.spreading and ex.contact[b] == 0.0:
            frac[b] = spread_fraction(q, ex.q_lo[b], ex.q_hi[b])
        else:
            frac[b] = ex.contact[b]


@numba.njit(cache=True)
def exchange_stretch(J, st, boundary, l0, ex):
    """Current over reference area of every boundary face: a top face ``A / l0^2`` (its
    cell's area stretch), a side face its hoop stretch at ``R_s`` times the cell's axial
    stretch ``(J/A) / l0``."""
    cells, direction = boundary.cell, boundary.direction
    l0sq = l0 * l0
    for b in range(cells.size):
        k = cells[b]
        if direction[b] == RADIAL:
            ex.stretch[b] = math.exp(st.wall_hoop[ex.row[b]]) * J[k] / (st.area[k] * l0)
        else:
            ex.stretch[b] = st.area[k] / l0sq


@numba.njit(cache=True)
def face_vapour(Jk, b, boundary, fc, c, ex):
    """The dry face ``b`` in vapour: ``(F, dF/dJk)``, its whole area's uptake
    (reduced.compiled_law.vapour_surface with ``K = J0 k_v`` times its current area)."""
    K = c.vapour * ex.area[b] * ex.stretch[b]
    face = SurfaceFace(boundary.transmissibility[b], boundary.direction[b], fc.boundary_a_r[b], fc.boundary_a[b])
    Js, F, dF = vapour_surface(Jk, ex.jwet[b], face, K, c.activity, c, ex.vapour_state[b])
    ex.vapour_state[b] = Js
    return F, dF


@numba.njit(cache=True)
def exchange_inflow(J, c, boundary, fc, Jb, R, ex):
    """Add the boundary's inflow to ``R``: through the wet part of every face (fraction
    ``ex.fraction``, the wet face's flux of :func:`boundary_flux`) and, with ambient vapour,
    through its dry part (:func:`face_vapour`). Returns the boundary rates
    (reduced.trbdf2.NO_RATES): the wet inflow, the vapour inflow (J m^3/s) and the
    evaporation ``k_v (1 - a)`` times the current wetted area (m^3/s of liquid)."""
    cells, btr = boundary.cell, boundary.transmissibility
    vapour = c.vapour > 0.0
    evaporation = c.evaporation
    wet_in, vapour_in, evaporated = 0.0, 0.0, 0.0
    for b in range(cells.size):
        k = cells[b]
        f = ex.fraction[b]
        if f > 0.0:
            g, _, _, _ = boundary_flux(J[k], Jb[b], b, boundary, fc, c)
            F = btr[b] * g * f
            R[k] += F
            wet_in += F
            evaporated += evaporation * f * ex.area[b] * ex.stretch[b]
        if vapour and f < 1.0:
            F, _ = face_vapour(J[k], b, boundary, fc, c, ex)
            F *= 1.0 - f
            R[k] += F
            vapour_in += F
    return wet_in, vapour_in, evaporated


@numba.njit(cache=True)
def exchange_assemble(J, kstage, c, boundary, fc, Jb, AB, rhs, bw, ex):
    """The boundary's part of :func:`assemble` on the exchange faces (:func:`exchange_inflow`;
    the wet fractions frozen). Returns the smallest mobility of the wet faces."""
    cells, btr = boundary.cell, boundary.transmissibility
    vapour = c.vapour > 0.0
    smallest = np.inf
    for b in range(cells.size):
        k = cells[b]
        f = ex.fraction[b]
        if f > 0.0:
            g, dg, mk, mb = boundary_flux(J[k], Jb[b], b, boundary, fc, c)
            T = kstage * btr[b] * f
            rhs[k] += T * g
            AB[k, bw] -= T * dg
            smallest = min(smallest, mk, mb)
        if vapour and f < 1.0:
            F, dF = face_vapour(J[k], b, boundary, fc, c, ex)
            rhs[k] += kstage * (1.0 - f) * F
            AB[k, bw] -= kstage * (1.0 - f) * dF
    return smallest


@numba.njit(cache=True)
def stage_inflow(J, c, faces, boundary, fc, wet, Jb, R, ex):
    """``R`` and the boundary rates (reduced.trbdf2.NO_RATES): :func:`net_inflow`, with the
    exchange faces when ``ex.active``."""
    if not ex.active:
        return net_inflow(J, c, faces, boundary, fc, wet, Jb, R), 0.0, 0.0
    net_inflow(J, c, faces, boundary, fc, False, Jb, R)
    return exchange_inflow(J, c, boundary, fc, Jb, R, ex)


@numba.njit(cache=True)
def stage_assemble(J, B, kstage, V, c, faces, boundary, fc, wet, Jb, AB, rhs, bw, ex):
    """:func:`assemble`, with the exchange faces when ``ex.active``."""
    if not ex.active:
        return assemble(J, B, kstage, V, c, faces, boundary, fc, wet, Jb, AB, rhs, bw)
    smallest = assemble(J, B, kstage, V, c, faces, boundary, fc, False, Jb, AB, rhs, bw)
    return min(smallest, exchange_assemble(J, kstage, c, boundary, fc, Jb, AB, rhs, bw, ex))


@numba.njit(cache=True)
def spread_stage(J, c, boundary, fc, Jb, ex, kstage, J0):
    """The stage's puddle under a spreading wetted area: ``q + k D(q) = B_q`` (``B_q`` in
    ``ex.puddle[P_BQ]``, the TR-BDF2 stage of ``dq/dt = -D``), ``D`` the puddle's drain with
    the current iterate: the wet faces' inflow over ``J0`` plus the evaporation, each top
    face beyond the footprint weighted by its :func:`spread_fraction` of ``q`` (the
    footprint's faces and the overflowing side by 1). ``D`` is piecewise linear in ``q`` (a
    bend at each such face's ``q_lo``, ``q_hi``), so the root is exact on its segment; the
    top faces' fractions are set from it.

    Called in every Newton iterate of a stage (Picard in ``q``: the fractions are frozen for
    the linear solve, as the closure is)."""
    cells, btr, direction = boundary.cell, boundary.transmissibility, boundary.direction
    evaporation = c.evaporation
    held = 0.0  # the drain of the faces wet whatever q: the footprint, the overflowing side
    for b in range(cells.size):
        k = cells[b]
        spreads = direction[b] != RADIAL and ex.contact[b] == 0.0
        if not (spreads or ex.fraction[b] > 0.0):
            continue
        g, _, _, _ = boundary_flux(J[k], Jb[b], b, boundary, fc, c)
        drain = btr[b] * g / J0 + evaporation * ex.area[b] * ex.stretch[b]
        if spreads:
            ex.wet_flux[b] = drain
        else:
            held += drain
    # phi(q) = q + k D(q) rises with slope 1 from phi(0) = k held up to the first face beyond the
    # footprint, then through that face's segment (q_lo, q_hi), and so on (the faces in order of radius:
    # q_hi of one is q_lo of the next); q solves phi(q) = B_q on the first segment that reaches it
    target = ex.puddle[P_BQ]
    below = kstage * held  # k D of the faces wholly wet
    last_hi = 0.0
    q = target - below  # on a segment of slope 1 (also a stage that empties the puddle: q < 0)
    found = q <= 0.0
    for b in range(cells.size):
        if found:
            break
        if direction[b] == RADIAL or ex.contact[b] != 0.0:
            continue
        lo, hi = ex.q_lo[b], ex.q_hi[b]
        if lo + below >= target:  # in the gap before this face (slope 1)
            q = target - below
            found = True
            break
        phi_lo = lo + below
        phi_hi = hi + below + kstage * ex.wet_flux[b]
        if phi_hi >= target:
            q = lo + (target - phi_lo) * (hi - lo) / (phi_hi - phi_lo) if phi_hi > phi_lo else lo
            found = True
        below += kstage * ex.wet_flux[b]
        last_hi = hi
    if not found:  # beyond the whole top: slope 1
        q = last_hi + (target - (last_hi + below))
    ex.puddle[P_QS] = q
    for b in range(cells.size):
        if direction[b] != RADIAL and ex.contact[b] == 0.0:
            ex.fraction[b] = spread_fraction(q, ex.q_lo[b], ex.q_hi[b])


@numba.njit(cache=True)
def band_factor(AB, bw):
    """LU factors of the banded matrix in place (no pivoting): ``U`` on and above
    the diagonal column ``bw``, the multipliers of ``L`` below it."""
    n = AB.shape[0]
    pivot_row = np.empty(bw)  # the pivot row's part right of the diagonal, copied: the compiler then
    for k in range(n):        # vectorises the row updates (2x faster than reading it in place, section 6.4)
        piv = AB[k, bw]
        last = min(n - 1, k + bw)
        width = last - k
        for s in range(width):
            pivot_row[s] = AB[k, bw + 1 + s]
        for r in range(k + 1, last + 1):
            lik = AB[r, bw + k - r]
            if lik != 0.0:
                lik /= piv
                AB[r, bw + k - r] = lik
                # row[bw + col - r] -= lik pivot_row[col - k - 1] for col in (k, last]: one contiguous run
                first = bw + 1 + k - r
                row = AB[r, first:first + width]
                for s in range(width):
                    row[s] -= lik * pivot_row[s]


@numba.njit(cache=True)
def band_substitute(LU, rhs, bw, x):
    """Solve with the factors of :func:`band_factor` (``LU`` is not changed). Both sweeps run along
    the rows of ``LU`` (the forward one summed per row in the order of the column sweep, so the same
    result; 1.3x faster than the column sweep, section 6.4)."""
    n = rhs.size
    for r in range(n):
        s = rhs[r]
        row = LU[r]
        for k in range(max(0, r - bw), r):
            s -= row[bw + k - r] * x[k]
        x[r] = s
    for k in range(n - 1, -1, -1):
        s = x[k]
        last = min(n - 1, k + bw)
        row = LU[k]
        for col in range(k + 1, last + 1):
            s -= row[bw + col - k] * x[col]
        x[k] = s / row[bw]


@numba.njit(cache=True)
def band_solve(AB, rhs, bw, x):
    """Solve the banded system (LU without pivoting; ``AB`` is overwritten by its factors)."""
    band_factor(AB, bw)
    band_substitute(AB, rhs, bw, x)


@numba.njit(cache=True)
def refresh_closure(J, c, cl, wet, s_ramp, Jstart, Jb, counters, tol, ex):
    """Closure of the iterate ``J`` frozen on the faces, and the wet surface
    values that go with it (``cl`` the :data:`ClosureContext` of run_segment;
    with the exchange faces, ``ex``, their current areas and, wet or dry, the
    surface equilibrium values that bound a dry face's state in vapour)."""
    st = cl.state
    counters[CNT_CLOSURE] += 1
    counters[CNT_CLOSURE_ITER] += update_closure(J, cl.model, st, tol)
    face_closure(st.a_r, st.area, cl.faces, cl.boundary, cl.face_closure)
    if ex.active:
        exchange_stretch(J, st, cl.boundary, cl.model.l0, ex)
    if wet or ex.active:
        Jwet, ba = cl.Jwet, cl.face_closure.boundary_a
        for b in range(Jwet.size):
            Jwet[b] = wet_value(ba[b], c, Jwet[b])
            Jb[b] = Jstart[b] + (Jwet[b] - Jstart[b]) * s_ramp


# reassociation lets the compiler vectorise the dot products (3x faster at n = 672; the weights only steer
# the iteration, the converged state and its tolerances are the same)
@numba.njit(cache=True, fastmath={"reassoc", "nsz", "contract"})
def anderson_weights(f, dF, stored):
    """Anderson mixing weights: ``gamma`` minimising ``|f - dF^T gamma|`` over the ``stored``
    newest rows of ``dF`` (regularised normal equations); the mixed iterate is
    ``x + f - sum gamma (dX + dF)``. Used by the closure's fixed point and by the Newton iterates."""
    n = f.size
    G = np.zeros((stored, stored))
    b = np.zeros(stored)
    for p_ in range(stored):
        for q_ in range(p_, stored):
            acc = 0.0
            for k in range(n):
                acc += dF[p_, k] * dF[q_, k]
            G[p_, q_] = acc
            G[q_, p_] = acc
        acc = 0.0
        for k in range(n):
            acc += dF[p_, k] * f[k]
        b[p_] = acc
    trace = 0.0
    for p_ in range(stored):
        trace += G[p_, p_]
    for p_ in range(stored):
        G[p_, p_] += 1e-10 * trace + 1e-300
    return np.linalg.solve(G, b)


@numba.njit(cache=True)
def newton_stage(J, B, kstage, V, c, faces, boundary, fc, wet, Jb, AB, bw, rhs, dx, R, counters, cl, s_ramp,
                 Jstart, factor_key, t_step, ex):
    """Solve ``V J - k R(J) = B`` in place, damped by
    :func:`reduced.trbdf2.newton_update`. Returns ``(converged, rates)``, the
    boundary rates of reduced.trbdf2.NO_RATES (:func:`stage_inflow`).

    With a spreading puddle (``ex``) every iterate first solves the stage's puddle
    and the top faces' wet fractions from it (:func:`spread_stage`), then freezes
    them for its linear solve, as it does the closure.

    The closure (and the wet surface values) is re-evaluated
    from every iterate and frozen for its linear solve (Picard in the closure,
    Newton in ``J``): the step then sees the closure at its own end, which
    removes the step-to-step jumps of a lagged closure.

    The banded factors of the first iterate's Jacobian are reused by the later
    iterates (only the residual is evaluated) until a correction shrinks by less
    than ``1/JACOBIAN_REUSE_RATE`` per iterate: the Picard iteration in the closure
    converges linearly anyway, so the factorisation (~60 % of an iterate with a
    fresh one, docs/parts/fv2d.md section 6) is mostly saved; the converged
    ``J`` meets the same ``NEWTON_TOL``. The second stage of a step starts with
    the first's factors (``factor_key``: TR-BDF2's two stages have the same
    ``k``, section 6.4)."""
    counters[CNT_STAGES] += 1
    last_correction = 1.0
    # TR-BDF2 with gamma = 2 - sqrt 2 has the same coefficient k in both stages (gamma/2 = (1 - gamma)/(2 - gamma)):
    # the second stage starts with the factors of the first (docs/parts/fv2d.md section 6.4)
    factored = factor_key[1] == t_step and abs(factor_key[0] - kstage) <= 1e-12 * kstage
    n = J.size
    # Anderson mixing of the iterates (the map J -> J + dx with frozen factors and a Picard closure is a
    # linearly converging fixed point); the history restarts with every fresh factorisation
    m = NEWTON_ANDERSON_DEPTH
    dF = np.zeros((m, n))
    dX = np.zeros((m, n))
    f_old = np.zeros(n)
    x_old = np.zeros(n)
    stored = 0
    newest = 0
    for it in range(NEWTON_MAX_ITER):
        # inexact inner solve: the closure's fixed point to INNER_TOLERANCE of the last Newton correction
        # (never looser than 1e-6), so the closure is converged to CLOSURE_TOL by the time J is
        if it == 0:
            tol = FIRST_CLOSURE_TOLERANCE
        else:
            tol = min(1e-6, max(CLOSURE_TOL, INNER_TOLERANCE * last_correction))
        refresh_closure(J, c, cl, wet, s_ramp, Jstart, Jb, counters, tol, ex)
        if ex.active and ex.spreading and wet:
            spread_stage(J, c, boundary, fc, Jb, ex, kstage, cl.model.J0)
        fresh = not factored
        if fresh:
            smallest = stage_assemble(J, B, kstage, V, c, faces, boundary, fc, wet, Jb, AB, rhs, bw, ex)
            if not (smallest > 0.0):
                counters[CNT_BADMOBILITY] += 1
                return False, NO_RATES
            band_factor(AB, bw)
            counters[CNT_FACTOR] += 1
            factor_key[0] = kstage
            factor_key[1] = t_step
            factored = True
        else:
            # residual -G = B + k R(J) - V J with the factors of an earlier iterate
            stage_inflow(J, c, faces, boundary, fc, wet, Jb, R, ex)
            for i in range(n):
                rhs[i] = B[i] + kstage * R[i] - V[i] * J[i]
        band_substitute(AB, rhs, bw, dx)
        correction = 0.0
        for i in range(n):
            correction = max(correction, abs(dx[i]))
        contraction = correction / last_correction if it > 0 else 1.0
        if it > 0 and correction > JACOBIAN_REUSE_RATE * last_correction:
            factored = False  # slow (or growing): a fresh Jacobian at the next iterate
        last_correction = correction
        # the iterate after this update is within NEWTON_TOL of the solution (linear convergence): the error
        # left, estimated from the contraction of the corrections (rho/(1 - rho) |dx|, rho = |dx_k|/|dx_k-1|;
        # Hairer & Wanner IV.8), or the correction itself
        close_enough = correction <= NEWTON_TOL or (
            contraction < 0.5 and correction * contraction / (1.0 - contraction) <= NEWTON_TOL)
        if m > 0 and not close_enough:
            if fresh or it == 0:
                stored = 0
            else:
                for i in range(n):
                    dF[newest, i] = dx[i] - f_old[i]
                    dX[newest, i] = J[i] - x_old[i]
                newest = (newest + 1) % m
                stored = min(stored + 1, m)
            for i in range(n):
                f_old[i] = dx[i]
                x_old[i] = J[i]
            if stored > 0:
                gamma = anderson_weights(dx, dF, stored)
                for i in range(n):
                    mixed = dx[i]
                    for p_ in range(stored):
                        mixed -= gamma[p_] * (dX[p_, i] + dF[p_, i])
                    dx[i] = mixed
        damped = counters[CNT_LINESEARCH]
        outcome = newton_update(J, dx, counters)
        if outcome == NEWTON_DIVERGED:
            return False, NO_RATES
        full_step = counters[CNT_LINESEARCH] == damped
        if (outcome == NEWTON_CONVERGED and correction <= NEWTON_TOL) or (full_step and close_enough):
            # the inflow with the closure of the last solve: the discrete
            # balance of this stage holds to the Newton tolerance
            return True, stage_inflow(J, c, faces, boundary, fc, wet, Jb, R, ex)
    counters[CNT_NEWTON_FAIL] += 1
    return False, NO_RATES


@numba.njit(cache=True)
def boundary_values(t, wet_since, Jstart, Jwet, ramp, out):
    """Surface values while wet: ``Jwet``, or a linear ramp in ``J`` from the
    cell values at wetting over ``ramp`` seconds (as level 1)."""
    s = ramp_fraction(t, wet_since, ramp)
    for b in range(out.size):
        out[b] = Jstart[b] + (Jwet[b] - Jstart[b]) * s


@numba.njit(cache=True)
def _predict(J, predictor, t_stage, order, counters):
    """Start the first stage from the extrapolation of the last accepted steps to ``t_stage``:
    ``order`` 1, ``J_n + h d1`` (``d1`` the secant of the last step, ``h = t_stage - t_n``);
    ``order`` 2, through the last three accepted states, ``J_n + h d1 + h (h + h1) d2``
    (``d2 = (d1 - d0)/(h1 + h0)``, ``d0`` the secant before, ``h1``, ``h0`` the two step sizes),
    where both secants are valid (else order 1). A smooth field: the stage's first
    correction shrinks by the step's third derivative instead of its curvature. Left at
    ``J_n`` without a valid secant or if a value would leave ``J > 1``."""
    clock = predictor.clock
    if clock[1] == 0.0:
        return
    h = t_stage - clock[0]
    rate, before = predictor.rate, predictor.rate_prev
    curve = h * (h + clock[2]) / (clock[2] + clock[4]) if (order >= 2 and clock[3] != 0.0) else 0.0
    for i in range(J.size):
        if not (J[i] + h * rate[i] + curve * (rate[i] - before[i]) > J_FLOOR):
            return
    for i in range(J.size):
        J[i] += h * rate[i] + curve * (rate[i] - before[i])
    counters[CNT_PREDICTED] += 1


@numba.njit(cache=True)
def _predict_end(J, Jg, predictor, t, dt, t_stage):
    """The second stage's start ``J`` (on entry the line through ``J_n`` and the stage ``Jg``, as
    level 1) bent by the curvature through ``J_(n-1)``, ``J_n``, ``Jg``: ``+ dt^2 (1 - gamma)
    (g1 - d1)/(gamma dt + h1)``, ``g1 = (Jg - J_n)/(gamma dt)``, ``d1`` the secant of the last step
    (where it is valid and no value would leave ``J > 1``)."""
    clock = predictor.clock
    if clock[1] == 0.0 or clock[0] != t:
        return
    J_n, rate = predictor.J_last, predictor.rate
    hg = trbdf2.GAMMA * dt
    scale = dt * (t_stage - t - hg) / (hg + clock[2])
    for i in range(J.size):
        if not (J[i] + scale * ((Jg[i] - J_n[i]) / hg - rate[i]) > J_FLOOR):
            return
    for i in range(J.size):
        J[i] += scale * ((Jg[i] - J_n[i]) / hg - rate[i])


@numba.njit(cache=True)
def _remember_step(J, delta, t, predictor, smooth):
    """After an accepted step to ``t``: the secant from the last one (valid if the step did
    not empty the puddle and there was a last one), the one before kept for the order-2
    predictor (clock: ``t_last, valid, h_last, valid before, h before``), and the secant of
    the closure's eigenstrain correction ``delta``."""
    J_last, rate, before, delta_last, delta_rate, clock = predictor
    h = t - clock[0]
    if h > 0.0:
        for i in range(J.size):
            before[i] = rate[i]
            rate[i] = (J[i] - J_last[i]) / h
            delta_rate[i] = (delta[i] - delta_last[i]) / h
        clock[3] = clock[1]
        clock[4] = clock[2]
        clock[2] = h
    clock[1] = 1.0 if (smooth and h > 0.0) else 0.0
    for i in range(J.size):
        J_last[i] = J[i]
        delta_last[i] = delta[i]
    clock[0] = t


@numba.njit(cache=True)
def _predict_closure(delta, predictor, t, dt, t_stage, first):
    """The closure's warm start at a stage's start, extrapolated in time like ``J``: ``delta_n + h
    d_delta`` (the secant of the last step) for the first stage, the line through ``delta_n`` and
    the first stage's ``delta`` (on entry) for the second."""
    clock = predictor.clock
    if clock[1] == 0.0 or clock[0] != t:
        return
    if first:
        h = t_stage - t
        rate = predictor.delta_rate
        for i in range(delta.size):
            delta[i] += h * rate[i]
    else:
        last = predictor.delta_last
        scale = (t_stage - t) / (trbdf2.GAMMA * dt)
        for i in range(delta.size):
            delta[i] = last[i] + scale * (delta[i] - last[i])


@numba.njit(cache=True, inline="always")
def _stage_rate(args, J, t, R):
    surface = args.surface
    boundary_values(t, args.wet_since, surface.Jstart, surface.Jwet, args.ramp, surface.Jb)
    ex = args.exchange
    if not ex.active:
        return stage_inflow(J, args.c, args.faces, args.boundary, args.face_closure, args.wet, surface.Jb, R, ex)
    wet_fractions(ex, args.boundary.direction, args.wet, ex.puddle[P_QN])
    rates = stage_inflow(J, args.c, args.faces, args.boundary, args.face_closure, args.wet, surface.Jb, R, ex)
    ex.puddle[P_DN] = rates[0] / args.closure.model.J0 + rates[2]
    return rates


@numba.njit(cache=True)
def _stage_puddle(ex, direction, wet, k, first):
    """The right-hand side of the stage's puddle, ``B_q`` of ``q + k D = B_q``: TR-BDF2's
    stages of ``dq/dt = -D`` (the first, trapezoidal, from the drain at the step's start; the
    second, BDF2, through the first stage's puddle), and the wet fractions to start from."""
    qn = ex.puddle[P_QN]
    if first:
        ex.puddle[P_BQ] = qn - k * ex.puddle[P_DN]
    else:
        qg = qn - k * (ex.puddle[P_DN] + ex.puddle[P_DG])  # k: the same in both stages
        ex.puddle[P_BQ] = trbdf2.BDF_A * qg + trbdf2.BDF_B * qn
    wet_fractions(ex, direction, wet, qn)


@numba.njit(cache=True, inline="always")
def _stage_solve(args, J, B, k, t_stage):
    order = STAGE_PREDICTOR
    first = t_stage < args.t + 0.9 * args.dt
    if order and first:
        _predict(J, args.predictor, t_stage, order, args.counters)  # the first stage (t + gamma dt)
    elif order >= 2:
        _predict_end(J, args.Jg, args.predictor, args.t, args.dt, t_stage)  # the second (t + dt)
    if order >= 2:
        _predict_closure(args.closure.state.delta, args.predictor, args.t, args.dt, t_stage, first)
    surface = args.surface
    boundary_values(t_stage, args.wet_since, surface.Jstart, surface.Jwet, args.ramp, surface.Jb)
    ex = args.exchange
    if ex.active:
        _stage_puddle(ex, args.boundary.direction, args.wet, k, first)
    ok, rates = newton_stage(J, B, k, args.volume, args.c, args.faces, args.boundary, args.face_closure, args.wet,
                             surface.Jb, args.AB, args.bw, args.rhs, args.dx, args.R, args.counters, args.closure,
                             ramp_fraction(t_stage, args.wet_since, args.ramp), surface.Jstart, args.factor_key,
                             args.t, ex)
    if ex.active and first:
        ex.puddle[P_DG] = rates[0] / args.closure.model.J0 + rates[2]
    return ok, rates


@numba.njit(cache=True)
def trbdf2_step(Jn, t, dt, wet, args, work, Jout):
    """One TR-BDF2 step (:func:`reduced.trbdf2.step`, as level 1) from ``Jn`` into
    ``Jout`` (``args`` the :data:`Segment`, ``work`` its :data:`Workspace`). Returns
    ``(converged, F_n, F_g, F_1)``, the boundary rates at the stage points
    (reduced.trbdf2.NO_RATES). On entry the closure arrays hold the closure of ``Jn``."""
    geometry, records = args.geometry, args.records
    stage = StageContext(geometry.volume, args.c, args.faces, args.boundary, args.face_closure, wet, args.wet_since,
                         args.surface, args.ramp, work.AB, geometry.bandwidth, work.rhs, work.dx, work.R,
                         records.counters, args.closure, args.predictor, work.Jg, work.factor_key, t, dt,
                         args.exchange)
    return trbdf2.step(_stage_rate, _stage_solve, stage, Jn, t, dt, geometry.volume, work.Jg, Jout, work.est,
                       work.B, work.fn, work.R)


@numba.njit(cache=True)
def top_faces(kmap, boundary):
    """The wet top (axial) boundary face of each column, -1 where there is none."""
    nr = kmap.shape[0]
    column = np.full(kmap.size, -1, dtype=np.int64)
    for i in range(nr):
        column[kmap[i, 0]] = i
    out = np.full(nr, -1, dtype=np.int64)
    for b in range(boundary.cell.size):
        i = column[boundary.cell[b]]
        if boundary.direction[b] == AXIAL and i >= 0:
            out[i] = b
    return out


@numba.njit(cache=True)
def surface_crease(J, probe, wet, t, wet_since):
    """``(ratio, r_in, r_out)``: the largest crease ratio of the top cells (the closure's
    ``F = diag(a_r, a_theta, lam)``, ``J`` the wet surface value on a wet face: the ramped
    drained value, or the Robin surface state) and the reference radii of the innermost
    and outermost cells at or above the threshold (NaN when none)."""
    kmap, rc, top_face, c, boundary, a_r, a_t, Jwet, Jstart, ramp, active, fraction = probe
    drained = c.permeance == np.inf
    s = ramp_fraction(t, wet_since, ramp)
    best, r_in, r_out = 0.0, math.nan, math.nan
    for i in range(kmap.shape[0]):
        k = kmap[i, 0]
        Jk = J[k]
        b = top_face[i]
        if wet and b >= 0 and (not active or fraction[b] > 0.0):
            Jb = Jstart[b] + (Jwet[b] - Jstart[b]) * s
            if drained:
                Jk = Jb
            else:
                a = math.sqrt(a_r[k] * a_t[k])
                scale = a / c.l0
                Jk, _, _ = robin_surface(J[k], Jb, boundary.transmissibility[b], c.face_permeance[b] * scale * scale,
                                         a, c, 0.0)
        ratio = closure_ratio(Jk, a_r[k], a_t[k])
        best = max(best, ratio)
        if ratio >= CREASE_RATIO:
            if not r_in <= rc[i]:
                r_in = rc[i]
            r_out = rc[i]
    return best, r_in, r_out


@numba.njit(cache=True)
def _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, flag, probe, wet_since):
    row = counters[CNT_ROWS]
    if row >= hist.shape[0]:
        return False
    jmin = J[0]
    jmax = J[0]
    content = 0.0
    volume = 0.0
    for i in range(J.size):
        jmin = min(jmin, J[i])
        jmax = max(jmax, J[i])
        content += V[i] * J[i]
        volume += V[i]
    umax = u[0]
    for i in range(u.size):
        umax = max(umax, u[i])
    hist[row, COL_T] = t
    hist[row, COL_V] = (content - J0 * volume) / J0
    hist[row, COL_Q] = q
    hist[row, COL_WET] = 1.0 if wet else 0.0
    hist[row, COL_INFLOW] = inflow
    hist[row, COL_UC] = u[0]
    hist[row, COL_UMAX] = umax
    hist[row, COL_JMIN] = jmin
    hist[row, COL_JMAX] = jmax
    hist[row, COL_JMEAN] = content / volume
    hist[row, COL_FLAG] = flag
    hist[row, COL_UPTAKE] = totals[0]
    hist[row, COL_EVAPORATED] = totals[1]
    hist[row, COL_CREASE], hist[row, COL_CREASE_IN], hist[row, COL_CREASE_OUT] = surface_crease(J, probe, wet, t,
                                                                                                wet_since)
    counters[CNT_ROWS] = row + 1
    return True


@numba.njit(cache=True)
def _refresh(J, c, cl, geometry, u, ex):
    """Update the closure, its face values (the exchange faces' areas too), the wet surface
    values and the top displacement."""
    st = cl.state
    update_closure(J, cl.model, st)
    face_closure(st.a_r, st.area, cl.faces, cl.boundary, cl.face_closure)
    if ex.active:
        exchange_stretch(J, st, cl.boundary, cl.model.l0, ex)
    Jwet, ba = cl.Jwet, cl.face_closure.boundary_a
    for b in range(Jwet.size):
        Jwet[b] = wet_value(ba[b], c, Jwet[b])
    column_displacement(J, st.area, geometry.kmap, geometry.dz, cl.model.l0, u)


# the callbacks of reduced.trbdf2.advance, with ``args`` the Segment built in run_segment. Inlined
# (numba IR) like advance itself: as separate functions each would be compiled for the whole Segment
@numba.njit(cache=True, inline="always")
def _refresh_state(args):
    _refresh(args.J, args.c, args.closure, args.geometry, args.work.u, args.exchange)


@numba.njit(cache=True)
def _step_puddle(ex, wet, q):
    """The puddle at the step's start (the exchange faces' wet set follows it): its volume,
    and whether it overflows (above the capacity by more than its tolerance)."""
    if ex.active:
        ex.puddle[P_QN] = q
        ex.puddle[P_OVER] = 1.0 if (wet and q > ex.capacity + ex.puddle[P_QTOL]) else 0.0


@numba.njit(cache=True, inline="always")
def _attempt(args, wet, t, dt, q):
    """A step from the closure of ``J`` (refreshed after every accepted or rejected step)."""
    _step_puddle(args.exchange, wet, q)
    return trbdf2_step(args.J, t, dt, wet, args, args.work, args.work.J1)


@numba.njit(cache=True, inline="always")
def _trial(args, wet, t, s, q):
    """A step of the puddle's emptying or crossing: from the closure of ``J`` again."""
    _refresh_state(args)  # the last trial moved the closure
    _step_puddle(args.exchange, wet, q)
    return trbdf2_step(args.J, t, s, wet, args, args.work, args.work.Jtry)


@numba.njit(cache=True, inline="always")
def _failed(args):
    _refresh_state(args)
    if args.records.counters[CNT_BADMOBILITY] > 0:
        return FAIL_MOBILITY
    return OK


@numba.njit(cache=True, inline="always")
def _rejected(args):
    _refresh_state(args)


@numba.njit(cache=True, inline="always")
def _record_step(args, t, q, wet, inflow, flag):
    _refresh_state(args)
    _remember_step(args.J, args.closure.state.delta, t, args.predictor, (flag & (FLAG_EMPTIED | FLAG_SWITCHED)) == 0)
    records = args.records
    return _record(records.hist, records.counters, t, q, wet, inflow, args.totals, args.J, args.geometry.volume,
                   args.closure.model.J0, args.work.u, flag, args.probe, args.wet_since)


@numba.njit(cache=True)
def _wetting(t, J, cells, Jstart, dt, fixed_dt, dt_first, clock):
    """The boundary becomes wet at ``t``: the ramp's start values (the cells' values), the steps
    afresh, no secant for the predictor. Returns ``(wet, wet_since, dt)``."""
    for b in range(cells.size):
        Jstart[b] = J[cells[b]]
    clock[1] = 0.0
    return True, t, trbdf2.restart_step(dt, fixed_dt, dt_first)


@numba.njit(cache=True, nogil=True)  # nogil: the progress heartbeat (dropswell.progress) speaks during a segment
def run_segment(
J, t_stop, c, geometry, faces, boundary, closure, train, control, surface, records, exchange):
    """March from ``state[ST_T]`` to ``t_stop``; ``J``, the closure state, the wet
    surface values and ``records`` are updated in place, so consecutive calls
    continue the same run (the runner stops at output times, and where ``state[ST_PAUSE]``
    is set by another thread: at the next event, ``state[ST_T] < t_stop``).

    ``c`` the material constants (reduced.compiled_law), ``geometry`` a
    :data:`Geometry`, ``faces`` :data:`Faces`, ``boundary`` :data:`BoundaryFaces`,
    ``closure`` a :data:`ClosureContext` (model, state, face values, ``Jwet``),
    ``train`` :data:`Train`, ``control`` :data:`StepControl`, ``surface``
    :data:`WetSurface`, ``records`` :data:`Records`,
    ``exchange`` :data:`Exchange`. Returns the status code.
    """
    hist, counters, state = records
    mode, arrivals, droplet_volume, contact_end, t_end, ramp = train
    dt_first, fixed_dt = control.dt_first, control.fixed_dt
    V = geometry.volume
    J0 = closure.model.J0
    cells = boundary.cell
    Jstart = surface.Jstart
    n = J.size
    nb = cells.size
    nr = geometry.kmap.shape[0]
    Jg, J1, Jtry, est, B, fn = trbdf2.stage_arrays(n)
    work = Workspace(np.empty((n, 2 * geometry.bandwidth + 1)), np.empty(n), np.empty(n), np.empty(n), Jg, J1, Jtry,
                     est, B, fn, np.empty(nr), np.zeros(2))
    u = work.u
    # the secant of the last accepted step, for the stage predictor: none yet in this segment
    predictor = Predictor(J.copy(), np.zeros(n), np.zeros(n), closure.state.delta.copy(), np.zeros(n), np.zeros(5))
    rc = 0.5 * (geometry.rf[:-1] + geometry.rf[1:])
    probe = CreaseProbe(geometry.kmap, rc, top_faces(geometry.kmap, boundary), c, boundary, closure.state.a_r,
                        closure.state.a_theta, closure.Jwet, Jstart, ramp, exchange.active,
                        exchange.fraction)
    qtol = 1e-10 * droplet_volume
    exchange.puddle[P_QTOL] = qtol
    capacity = exchange.capacity
    t = state[ST_T]
    q = state[ST_Q]
    inflow = state[ST_INFLOW]
    totals = np.array([state[ST_UPTAKE], state[ST_EVAPORATED]])  # uptake from the vapour, evaporated (m^3)
    arrays = trbdf2.StepArrays(J, J1, Jtry, est, counters, totals)
    puddle = trbdf2.Puddle(mode, qtol, exchange.levels, exchange.switches, J0)
    dt = state[ST_DT]
    last_err = state[ST_ERR]
    wet = state[ST_WET] > 0.5
    wet_since = state[ST_WET_SINCE]
    contact_open = state[ST_CONTACT_OPEN] > 0.5
    contact_pending = state[ST_CONTACT_PENDING] > 0.5
    predictor.clock[0] = t
    ka = counters[CNT_ARRIVAL]
    n_arr = arrivals.size
    status = OK
    _refresh(J, c, closure, geometry, u, exchange)
    if counters[CNT_ROWS] == 0:
        _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, FLAG_START, probe, wet_since)
    while True:
        if contact_pending and t >= 0.0:
            contact_pending = False
            wet, wet_since, dt = _wetting(t, J, cells, Jstart, dt, fixed_dt, dt_first, predictor.clock)
            if not _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, FLAG_CONTACT_START, probe, wet_since):
                status = FAIL_ROWS
                break
        while ka < n_arr and arrivals[ka] <= t:
            if mode == PUDDLE:
                _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, FLAG_BEFORE_ARRIVAL, probe, wet_since)
                before = q
                q += droplet_volume
                if not wet:
                    wet, wet_since, dt = _wetting(t, J, cells, Jstart, dt, fixed_dt, dt_first, predictor.clock)
                elif exchange.active and ((exchange.spreading and q > exchange.levels[1] + qtol)
                                          or before <= capacity + qtol < q):
                    # the wetted set jumps (the puddle spreads, or starts to overflow): a new start
                    for b in range(nb):
                        if exchange.fraction[b] == 0.0:
                            Jstart[b] = J[cells[b]]
                    dt = trbdf2.restart_step(dt, fixed_dt, dt_first)
                    predictor.clock[1] = 0.0
            if not _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, FLAG_ARRIVAL, probe, wet_since):
                status = FAIL_ROWS
                break
            ka += 1
        if status != OK:
            break
        if contact_open and contact_end <= t:
            contact_open = False
            wet = False
            dt = trbdf2.restart_step(dt, fixed_dt, dt_first)
            predictor.clock[1] = 0.0
            if not _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, FLAG_CONTACT_END, probe, wet_since):
                status = FAIL_ROWS
                break
        if t >= t_stop or state[ST_PAUSE] > 0.5:
            break
        t_next = t_stop
        if ka < n_arr and arrivals[ka] < t_next:
            t_next = arrivals[ka]
        if contact_open and contact_end < t_next:
            t_next = contact_end
        if contact_pending and 0.0 < t_next:
            t_next = 0.0
        args = Segment(J, geometry, c, closure, faces, boundary, closure.face_closure, surface, wet_since, ramp, work,
                       records, predictor, exchange, totals, probe)
        status, march = trbdf2.advance(_attempt, _trial, _failed, _rejected, _record_step, args, arrays,
                                       trbdf2.March(t, dt, q, wet, inflow, last_err), t_next, puddle, control)
        t, dt, q, wet, inflow, last_err = march
        if status != OK:
            break
    if status == OK and t >= t_stop:
        _record(hist, counters, t, q, wet, inflow, totals, J, V, J0, u, FLAG_END if t >= t_end else FLAG_OUTPUT, probe,
                wet_since)
    if exchange.active:  # the wet set of the state left (an arrival at t_stop changed it after the last step)
        _step_puddle(exchange, wet, q)
        wet_fractions(exchange, boundary.direction, wet, q)
    state[ST_T] = t

    state[ST_Q] = q
    state[ST_INFLOW] = inflow
    state[ST_UPTAKE] = totals[0]
    state[ST_EVAPORATED] = totals[1]
    state[ST_DT] = dt
    state[ST_ERR] = last_err
    state[ST_WET] = 1.0 if wet else 0.0
    state[ST_WET_SINCE] = wet_since
    state[ST_CONTACT_OPEN] = 1.0 if contact_open else 0.0
    state[ST_CONTACT_PENDING] = 1.0 if contact_pending else 0.0
    counters[CNT_ARRIVAL] = ka
    return status
