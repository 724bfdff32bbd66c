"""Compiled kernels of the level-1 column (``reduced.fv1d``).

Everything works on plain float arrays; the geometry (cell widths ``h`` and
centre-to-centre distances ``dist``) is precomputed by the factory in
:mod:`reduced.fv1d`. The whole time loop of a run — droplet arrivals, the
puddle emptying, output times, the end of continuous contact, the
post-train phase — is :func:`run_column`, one compiled call.

Discretisation (see docs/parts/fv1d.md):

* cell-centred finite volumes in the reference thickness coordinate ``Z``
  (``Z = 0`` the wetted top face, ``Z = H`` the bottom), unknown ``J`` per cell;
* downward flux through an interior face ``F = l0^2 w (Phi_i - Phi_{i+1}) / dist_i``
  with ``Phi`` the closed-form Kirchhoff potential of the Hong law (exact for
  steady states, conservative) and ``w`` the face's mobility factor, the mean
  of ``exp(beta phi)`` of the two cells (exactly 1 for the Hong law, beta = 0;
  second order otherwise: docs/theory.md, "Mobility laws"); top face while wet
  and drained ``F_top = l0^2 w (Phi_b - Phi_0) / (h_0 / 2)`` with
  ``Phi_b = Phi(J_b)``, ``J_b`` the wet surface value; with a finite surface
  permeance ``k_s`` a Robin face whose surface state is solved with the cell
  (:func:`reduced.compiled_law.robin_surface`); zero at the bottom, and zero
  when dry unless the gas exchanges solvent (``k_v > 0``): then the dry top
  takes up ``J0 k_v (a - exp(mu_s/RT))`` (per reference area = current area:
  the lateral stretch is held at ``l0``), its surface state solved with the
  cell in the same way (:func:`reduced.compiled_law.vapour_surface`);
* ``h_i dJ_i/dt = F_{i-1/2} - F_{i+1/2} =: R_i(J)``;
* TR-BDF2 (gamma = 2 - sqrt 2), L-stable, second order, with the embedded
  local-error estimate of Bank et al. (1985); Newton on each stage with the
  Thomas algorithm (the Jacobian is tridiagonal and an M-matrix since
  ``dPhi/dJ = D_eff > 0``), step halving whenever an iterate would leave
  ``J > 1``. The stages, the Newton damping, the step control and the
  puddle's emptying are those of :mod:`reduced.trbdf2`, shared with level 2;
  this module supplies the residual, its Jacobian and the linear solve.
* puddle (volume per footprint area ``q``): ``dq/dt = -F_top / J0 - k_v (1 - a)``
  (the evaporation), integrated by the same stages, so ``sum h J + J0 (q + e)``
  (``e`` the evaporated volume per area) is invariant to round-off; the vapour
  uptake through the dry top is integrated the same way.
"""

from __future__ import annotations

from collections import namedtuple
from typing import NamedTuple

import numba
import numpy as np

from . import trbdf2
from .compiled_law import (
    AXIAL, SurfaceFace, face_mobility, invalidate_stale_cache, lateral_effective_diffusivity, lateral_kirchhoff_potential,
    mobility_factor, robin_surface, vapour_surface,
)
from .trbdf2 import (  # noqa: F401  (re-exported: the layout of history, counters and status)
    BATH, CNT_EMPTIED, CNT_LINESEARCH, CNT_NEWTON, CNT_NEWTON_FAIL, CNT_REJECTED, CNT_ROOT, CNT_ROWS, CNT_STEPS,
    CONTINUOUS, FAIL_NEWTON, FAIL_ROWS, FAIL_STEPS, FLAG_ARRIVAL, FLAG_BEFORE_ARRIVAL, FLAG_CONTACT_END,
    FLAG_CONTACT_START, FLAG_EMPTIED, FLAG_END, FLAG_OUTPUT, FLAG_START, FLAG_STEP, NEWTON_CONVERGED, NEWTON_DIVERGED,
    NEWTON_MAX_ITER, OK, PUDDLE, newton_update, ramp_fraction,
)

# numba's cache of these kernels embeds the compiled constitutive functions and
# the shared stepping of reduced.trbdf2 but is keyed on this file only: drop it
# when hierarchy/constitutive.py or reduced/trbdf2.py has changed
invalidate_stale_cache(__file__, trbdf2.__file__)

# contact modes beyond the shared PUDDLE, CONTINUOUS, BATH
INSULATED = 3
# history columns (per reference area: the uptake from the vapour, the evaporated volume; COL_JSURF:
# the top face's J, from which the crease criterion is evaluated)
(COL_T, COL_V, COL_Q, COL_WET, COL_INFLOW, COL_JMIN, COL_JMAX, COL_FLAG, COL_UPTAKE, COL_EVAPORATED,
 COL_JSURF) = range(11)
N_COLUMNS = 11
N_COUNTERS = 8
# the run's final state (``RunBuffers.state``)
(ST_T, ST_Q, ST_INFLOW, ST_DT, ST_ERROR, ST_UPTAKE, ST_EVAPORATED) = range(7)
N_STATE = 7
# rows of a Newton stage's (N_WORK, n) work array: potential, D_eff, rate, the
# tridiagonal Jacobian, right-hand side, update, Thomas scratch, mobility factor
# and its derivative; ``[W_SURFACE, 0]`` the last Robin surface state, ``[W_SURFACE, 1]`` the dry top's in vapour
(W_PHI, W_DEFF, W_RATE, W_LOWER, W_DIAG, W_UPPER, W_RHS, W_DX, W_TMP, W_FM, W_DFM, W_SURFACE) = range(12)
N_WORK = 12

# the arguments of run_column, grouped (numba compiles and caches namedtuples of
# scalars and arrays like plain tuples; the kernel unpacks them once)
TrainEvents = namedtuple("TrainEvents", "mode arrivals droplet_height contact_end output_times t_end t_start")
TrainEvents.__doc__ = """The column's contact and droplet train: ``mode`` (PUDDLE / CONTINUOUS /
BATH / INSULATED), the arrival times (sorted, <= ``t_end``), ``V_d`` per column area, the
end of continuous contact, the output times (sorted), the run's end and its start (``<= 0``:
``-exposure_before_train``, the top dry in the vapour until continuous or bath contact begins
at 0); the arrays of a :class:`hierarchy.schedule.TrainSchedule`."""
StepControl = namedtuple("StepControl", "ramp tol_abs dt_first dt_max fixed_dt max_steps growth_max")
StepControl.__doc__ = """The wet ramp (s) and the step control: absolute error tolerance, first,
largest and fixed step (s; ``fixed_dt > 0``: constant steps), the step budget, the largest
growth of a step."""
RunBuffers = namedtuple("RunBuffers", "history profiles counters state")
RunBuffers.__doc__ = """What run_column writes: the history rows (``COL_*``), ``J`` at each
output time, the counters (``CNT_*``) and the final state (``ST_*``: t, q, inflow, dt, last accepted error,
the uptake from the vapour, the evaporated volume)."""


class Wetting(NamedTuple):
    """The wet top's ramp (:func:`boundary_value`): since when it is wet, the top cell's value
    then, the wet surface value and the ramp time (s)."""
    wet_since: float
    J_start: float
    J_wet: float
    ramp: float


class StageWork(NamedTuple):
    """The work arrays of a step (:func:`trbdf2_step`): the TR-BDF2 stage ``Jg``, the local
    error estimate ``est``, the (N_WORK, n) rows ``w`` (``W_*``), the stage right-hand side
    ``B``, the rate at the start ``fn``, and the counters (``CNT_*``)."""
    Jg: np.ndarray
    est: np.ndarray
    w: np.ndarray
    B: np.ndarray
    fn: np.ndarray
    counters: np.ndarray


@numba.njit(cache=True)
def evaluate(J, c, phi, deff, fm, dfm):
    """Kirchhoff potential and its derivative D_eff per cell (Hong law), and the
    mobility factor ``exp(beta phi)`` with its derivative (1 and 0 for beta = 0)."""
    chi, G, RT, omega, l0, D = c.chi, c.G, c.RT, c.omega, c.l0, c.D
    beta = c.mobility_exponent
    for i in range(J.size):
        phi[i] = lateral_kirchhoff_potential(J[i], chi, G, RT, omega, l0, D)
        deff[i] = lateral_effective_diffusivity(J[i], chi, G, RT, omega, l0, D)
        if beta == 0.0:
            fm[i] = 1.0
            dfm[i] = 0.0
        else:
            fm[i] = mobility_factor(J[i], beta)
            dfm[i] = fm[i] * beta / (J[i] * J[i])  # = mobility_factor_dJ, without a second exp


@numba.njit(cache=True)
def top_inflow(J, phi, deff, fm, dfm, c, h0, wet, Jb, phi_b, surface):
    """Inflow through the top face ``F_top`` and ``dF_top/dJ_0``.

    Drained (``K = inf``): the half-cell Kirchhoff flux from the surface value
    ``Jb`` (potential ``phi_b``), times the face's mobility factor. Finite
    permeance: the Robin face of :func:`reduced.compiled_law.robin_surface`
    with ``mu_ext = mu(Jb)``; the current wetted area of the constrained column
    equals its reference area (lateral stretch ``l0`` held), so ``K = J0 k_s / RT``
    per reference area. ``surface[0]``: the last surface state (Newton's start).
    Dry: 0, or with ambient vapour the dry top of
    :func:`reduced.compiled_law.vapour_surface` (``Jb`` is then the lateral
    equilibrium at ``mu = 0``, the end of its bracket; ``surface[1]`` its last state)."""
    beta, K = c.mobility_exponent, c.permeance
    l0sq = c.l0 * c.l0
    if not wet:
        Kv, activity = c.vapour, c.activity
        if Kv == 0.0:
            return 0.0, 0.0
        Js, top, dtop = vapour_surface(J[0], Jb, SurfaceFace(l0sq / (0.5 * h0), AXIAL, c.l0, c.l0), Kv, activity, c,
                                       surface[1])
        surface[1] = Js
        return top, dtop
    if K == np.inf:
        w, dwc, dwb = face_mobility(J[0], Jb, beta)
        top = l0sq * w * (phi_b - phi[0]) / (0.5 * h0)
        dtop = l0sq * (dwc * (phi_b - phi[0]) - w * deff[0]) / (0.5 * h0)
        return top, dtop
    Js, top, dtop = robin_surface(J[0], Jb, l0sq / (0.5 * h0), K, c.l0, c, surface[0])
    surface[0] = Js
    return top, dtop


@numba.njit(cache=True)
def residual(phi, fm, dist, l0sq, top, R):
    """``R_i = F_{i-1/2} - F_{i+1/2}`` with ``F = l0^2 w (Phi_i - Phi_{i+1}) / dist``
    between cells, ``w = (fm_i + fm_{i+1}) / 2`` the face's mobility factor
    (exactly 1 for the Hong law), and the top inflow ``top`` (:func:`top_inflow`)
    through the first face; returns ``top``."""
    n = phi.size
    upper = top
    for i in range(n - 1):
        lower = l0sq * (0.5 * (fm[i] + fm[i + 1])) * (phi[i] - phi[i + 1]) / dist[i]
        R[i] = upper - lower
        upper = lower
    R[n - 1] = upper
    return top


@numba.njit(cache=True)
def thomas(lower, diag, upper, rhs, work, x):
    """Solve the tridiagonal system (lower[i] couples i to i-1, upper[i] to i+1)."""
    n = diag.size
    beta = diag[0]
    x[0] = rhs[0] / beta
    for i in range(1, n):
        work[i] = upper[i - 1] / beta
        beta = diag[i] - lower[i] * work[i]
        x[i] = (rhs[i] - lower[i] * x[i - 1]) / beta
    for i in range(n - 2, -1, -1):
        x[i] -= work[i + 1] * x[i + 1]


@numba.njit(cache=True)
def newton_stage(J, B, k, h, dist, c, wet, Jb, phi_b, w, counters):
    """Solve ``h J - k R(J) = B`` for ``J`` in place (start: the value in ``J``),
    damped by :func:`reduced.trbdf2.newton_update`.

    ``w`` is the (N_WORK, n) work array (rows ``W_*``; ``w[W_SURFACE, 0]``: the
    surface state of the last Robin solve). Returns ``(converged, F_top)``.
    """
    n = J.size
    phi, deff, R, fm, dfm, surface = w[W_PHI], w[W_DEFF], w[W_RATE], w[W_FM], w[W_DFM], w[W_SURFACE]
    lo, di, up, rhs, dx, tmp = w[W_LOWER], w[W_DIAG], w[W_UPPER], w[W_RHS], w[W_DX], w[W_TMP]
    l0sq = c.l0 * c.l0
    h0 = h[0]
    for it in range(NEWTON_MAX_ITER):
        evaluate(J, c, phi, deff, fm, dfm)
        top, dtop = top_inflow(J, phi, deff, fm, dfm, c, h0, wet, Jb, phi_b, surface)
        residual(phi, fm, dist, l0sq, top, R)
        for i in range(n):
            rhs[i] = -(h[i] * J[i] - k * R[i] - B[i])
        # Jacobian of G = h J - k R; the face between i - 1 and i carries
        # F = l0^2 w (Phi_{i-1} - Phi_i) / dist, w = (fm_{i-1} + fm_i) / 2
        for i in range(n):
            dRdJ = 0.0
            if i > 0:
                wf = 0.5 * (fm[i - 1] + fm[i])
                dphi = phi[i - 1] - phi[i]
                dRdJ += l0sq * (0.5 * dfm[i] * dphi - wf * deff[i]) / dist[i - 1]
                lo[i] = -k * l0sq * (wf * deff[i - 1] + 0.5 * dfm[i - 1] * dphi) / dist[i - 1]
            else:
                lo[i] = 0.0
                dRdJ += dtop
            if i < n - 1:
                wf = 0.5 * (fm[i] + fm[i + 1])
                dphi = phi[i] - phi[i + 1]
                dRdJ -= l0sq * (wf * deff[i] + 0.5 * dfm[i] * dphi) / dist[i]
                up[i] = k * l0sq * (0.5 * dfm[i + 1] * dphi - wf * deff[i + 1]) / dist[i]
            else:
                up[i] = 0.0
            di[i] = h[i] - k * dRdJ
        thomas(lo, di, up, rhs, tmp, dx)
        outcome = newton_update(J, dx, counters)
        if outcome == NEWTON_DIVERGED:
            return False, 0.0
        if outcome == NEWTON_CONVERGED:
            evaluate(J, c, phi, deff, fm, dfm)
            top, _ = top_inflow(J, phi, deff, fm, dfm, c, h0, wet, Jb, phi_b, surface)
            return True, top
    counters[CNT_NEWTON_FAIL] += 1
    return False, 0.0


@numba.njit(cache=True)
def boundary_value(t, wet_since, J_start, J_wet, ramp):
    """Surface value while wet: ``J_wet``, or a linear ramp in ``J`` from the top
    cell's value at wetting to ``J_wet`` over ``ramp`` seconds. With a finite
    surface permeance this is the drained value that sets ``mu_ext``."""
    s = ramp_fraction(t, wet_since, ramp)
    if s >= 1.0:
        return J_wet
    return J_start + (J_wet - J_start) * s


@numba.njit(cache=True)
def _surface_state(t, c, wet, wetting):
    """``(J_b, Phi_b)`` at ``t`` while wet (``wetting`` a :class:`Wetting`); dry, ``(J_wet, 0)``:
    the bracket of the top in vapour."""
    if not wet:
        return wetting.J_wet, 0.0
    Jb = boundary_value(t, wetting.wet_since, wetting.J_start, wetting.J_wet, wetting.ramp)
    return Jb, lateral_kirchhoff_potential(Jb, c.chi, c.G, c.RT, c.omega, c.l0, c.D)


@numba.njit(cache=True)
def _rates(top, wet, c):
    """The boundary rates of a stage point (reduced.trbdf2.NO_RATES) from the top's inflow: the wet
    inflow and the evaporation ``k_v (1 - a)`` while wet (0 for a bath: the Python side sets it),
    the uptake from the vapour while dry."""
    if wet:
        return top, 0.0, c.evaporation
    return 0.0, top, 0.0


@numba.njit(cache=True, inline="always")
def _stage_rate(args, J, t, R):
    h, dist, c, wet, wetting, w, counters = args
    evaluate(J, c, w[W_PHI], w[W_DEFF], w[W_FM], w[W_DFM])
    Jb, phi_b = _surface_state(t, c, wet, wetting)
    top, _ = top_inflow(J, w[W_PHI], w[W_DEFF], w[W_FM], w[W_DFM], c, h[0], wet, Jb, phi_b, w[W_SURFACE])
    return _rates(residual(w[W_PHI], w[W_FM], dist, c.l0 * c.l0, top, R), wet, c)


@numba.njit(cache=True, inline="always")
def _stage_solve(args, J, B, k, t_stage):
    h, dist, c, wet, wetting, w, counters = args
    Jb, phi_b = _surface_state(t_stage, c, wet, wetting)
    ok, top = newton_stage(J, B, k, h, dist, c, wet, Jb, phi_b, w, counters)
    return ok, _rates(top, wet, c)


@numba.njit(cache=True, inline="always")  # into run_column: a level-1 step is short (~15 us)
def trbdf2_step(Jn, t, dt, h, dist, c, wet, wetting, work, J1):
    """One TR-BDF2 step from ``(t, Jn)`` (``wetting`` a :class:`Wetting`, ``work`` a
    :class:`StageWork`). Writes ``work.Jg`` (stage), ``J1`` (end), ``work.est`` (local
    error estimate per cell).

    Returns ``(converged, F_n, F_g, F_1)``: the boundary rates (reduced.trbdf2.NO_RATES)
    at the three stage points, which :func:`reduced.trbdf2.stage_combine` integrates
    like ``J`` itself. The stages are those of :func:`reduced.trbdf2.step`.
    """
    w = work.w
    return trbdf2.step(_stage_rate, _stage_solve, (h, dist, c, wet, wetting, w, work.counters),
                       Jn, t, dt, h, work.Jg, J1, work.est, work.B, work.fn, w[W_RATE])


@numba.njit(cache=True)
def surface_value(t, J, h0, c, wet, wetting, guess):
    """``J`` of the top face: the top cell while dry; while wet the surface value
    (:func:`boundary_value`), or with a finite permeance the Robin surface state
    solved with the top cell (:func:`reduced.compiled_law.robin_surface`)."""
    if not wet:
        return J[0]
    Jb = boundary_value(t, wetting.wet_since, wetting.J_start, wetting.J_wet, wetting.ramp)
    K = c.permeance
    if K == np.inf:
        return Jb
    Js, _, _ = robin_surface(J[0], Jb, c.l0 * c.l0 / (0.5 * h0), K, c.l0, c, guess)
    return Js


@numba.njit(cache=True)
def _record(hist, counters, t, v, q, wet, inflow, exchange, J, flag, js):
    row = counters[CNT_ROWS]
    if row >= hist.shape[0]:
        return False
    jmin = J[0]
    jmax = J[0]
    for i in range(1, J.size):
        if J[i] < jmin:
            jmin = J[i]
        if J[i] > jmax:
            jmax = J[i]
    hist[row, COL_T] = t
    hist[row, COL_V] = v
    hist[row, COL_Q] = q
    hist[row, COL_WET] = 1.0 if wet else 0.0
    hist[row, COL_INFLOW] = inflow
    hist[row, COL_JMIN] = jmin
    hist[row, COL_JMAX] = jmax
    hist[row, COL_FLAG] = flag
    hist[row, COL_UPTAKE] = exchange[0]
    hist[row, COL_EVAPORATED] = exchange[1]
    hist[row, COL_JSURF] = js
    counters[CNT_ROWS] = row + 1
    return True


@numba.njit(cache=True)
def _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, flag):
    """A row of the current state; ``wetting`` a :class:`Wetting`."""
    js = surface_value(t, J, h[0], c, wet, wetting, w[W_SURFACE, 0])
    return _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, exchange, J, flag, js)


@numba.njit(cache=True)
def _content(J, h, J0):
    """Absorbed volume per reference area ``(1/J0) sum h (J - J0)`` (= top displacement)."""
    s = 0.0
    for i in range(J.size):
        s += h[i] * (J[i] - J0)
    return s / J0


# the callbacks of reduced.trbdf2.advance; ``args`` as built in run_column. Inlined
# (numba IR) like advance itself: a level-1 step takes ~15 us, and calls that
# unpack ``args`` are a few per cent of it
_ADVANCE_ARGS = "J h dist c wetting J0 work J1 Jtry hist counters exchange".split()
_A_J1, _A_JTRY = (_ADVANCE_ARGS.index(name) for name in ("J1", "Jtry"))


@numba.njit(cache=True, inline="always")
def _step_into(args, wet, t, dt, Jout):
    J, h, dist, c, wetting, J0, work, J1, Jtry, hist, counters, exchange = args
    return trbdf2_step(J, t, dt, h, dist, c, wet, wetting, work, Jout)


@numba.njit(cache=True, inline="always")
def _attempt(args, wet, t, dt, q):  # the column's fluxes do not depend on the puddle's volume
    return _step_into(args, wet, t, dt, args[_A_J1])


@numba.njit(cache=True, inline="always")
def _trial(args, wet, t, s, q):
    return _step_into(args, wet, t, s, args[_A_JTRY])


@numba.njit(cache=True, inline="always")
def _failed(args):
    return OK


@numba.njit(cache=True, inline="always")
def _rejected(args):
    return None


@numba.njit(cache=True, inline="always")
def _record_step(args, t, q, wet, inflow, flag):
    J, h, dist, c, wetting, J0, work, J1, Jtry, hist, counters, exchange = args
    return _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, work.w, flag)


@numba.njit(cache=True)
def _wetting(t, J, dt, fixed_dt, dt_first):
    """The top becomes wet at ``t``: ``(wet, wet_since, J_start, dt)``, the ramp starting from the
    top cell's value and the steps afresh."""
    return True, t, J[0], trbdf2.restart_step(dt, fixed_dt, dt_first)


@numba.njit(cache=True, nogil=True)  # nogil: the progress heartbeat (dropswell.progress) speaks during a long run
def run_column(
J, h, dist, c, J0, J_wet, events, control, buffers):
    """March the column (cell widths ``h``, centre distances ``dist``, constants
    ``c``, reference and wet surface values ``J0``, ``J_wet``) from
    ``events.t_start`` (0, or ``-exposure_before_train``) to ``events.t_end``;
    ``J`` is updated in place.

    ``events``: a :data:`TrainEvents` (the puddle ``q`` is a volume per area, so
    ``droplet_height = V_d / A``); ``control``: a :data:`StepControl`
    (``fixed_dt > 0`` switches error control off: constant steps, still landing
    on every event); ``buffers``: a :data:`RunBuffers` (``profiles[k]`` receives
    ``J`` at ``output_times[k]``). Returns the status code.
    """
    mode, arrivals, droplet_height, contact_end, output_times, t_end, t_start = events
    ramp, dt_first, fixed_dt = control.ramp, control.dt_first, control.fixed_dt
    hist, profiles, counters, state = buffers
    n = J.size
    w = np.zeros((N_WORK, n))
    Jg, J1, Jtry, est, B, fn = trbdf2.stage_arrays(n)
    work = StageWork(Jg, est, w, B, fn, counters)
    qtol = 1e-10 * droplet_height
    # the puddle's only level is the emptying (the column is wet over its whole top)
    levels = np.zeros(1)
    switches = np.ones(1)
    exchange = np.zeros(2)  # uptake from the vapour, evaporated volume (per reference area)
    arrays = trbdf2.StepArrays(J, J1, Jtry, est, counters, exchange)
    puddle = trbdf2.Puddle(mode, qtol, levels, switches, J0)
    t = t_start
    q = 0.0  # puddle per area (puddle mode only)
    inflow = 0.0  # time integral of F_top / J0: volume per reference area
    # continuous and bath contact begin at t = 0: after an exposure to the vapour, a contact start
    contact_pending = (mode == CONTINUOUS or mode == BATH) and t_start < 0.0
    wet = (mode == CONTINUOUS or mode == BATH) and not contact_pending
    wet_since = 0.0
    J_start = J[0]
    wetting = Wetting(wet_since, J_start, J_wet, ramp)  # the top's ramp
    dt = dt_first if fixed_dt <= 0.0 else fixed_dt
    ka = 0
    ko = 0
    n_arr = arrivals.size
    n_out = output_times.size
    contact_open = mode == CONTINUOUS
    status = OK
    last_err = 0.0
    if not _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_START):
        return FAIL_ROWS
    while True:
        # ---- events at the current time ------------------------------------
        if contact_pending and t >= 0.0:
            contact_pending = False
            wet, wet_since, J_start, dt = _wetting(t, J, dt, fixed_dt, dt_first)
            wetting = Wetting(wet_since, J_start, J_wet, ramp)
            if not _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_CONTACT_START):
                return FAIL_ROWS
        while ka < n_arr and arrivals[ka] <= t:
            if mode == PUDDLE:
                if t > t_start:  # at the start the start row is that state
                    _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_BEFORE_ARRIVAL)
                q += droplet_height
                if not wet:
                    wet, wet_since, J_start, dt = _wetting(t, J, dt, fixed_dt, dt_first)
                    wetting = Wetting(wet_since, J_start, J_wet, ramp)
            if not _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_ARRIVAL):
                return FAIL_ROWS
            ka += 1
        if contact_open and contact_end <= t:
            contact_open = False
            wet = False
            dt = trbdf2.restart_step(dt, fixed_dt, dt_first)
            if not _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_CONTACT_END):
                return FAIL_ROWS
        while ko < n_out and output_times[ko] <= t:
            for i in range(n):
                profiles[ko, i] = J[i]
            if not _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_OUTPUT):
                return FAIL_ROWS
            ko += 1
        if t >= t_end:
            break
        # ---- next event ----------------------------------------------------
        t_next = t_end
        if ka < n_arr and arrivals[ka] < t_next:
            t_next = arrivals[ka]
        if ko < n_out and output_times[ko] < t_next:
            t_next = output_times[ko]
        if contact_open and contact_end < t_next:
            t_next = contact_end
        if contact_pending and 0.0 < t_next:
            t_next = 0.0
        # ---- steps up to the next event ------------------------------------
        args = (J, h, dist, c, wetting, J0, work, J1, Jtry, hist, counters, exchange)
        status, march = trbdf2.advance(_attempt, _trial, _failed, _rejected, _record_step, args, arrays,
                                       trbdf2.March(t, dt, q, wet, inflow, last_err), t_next, puddle, control)
        t, dt, q, wet, inflow, last_err = march
        if status == FAIL_ROWS:
            return FAIL_ROWS
        if status != OK:
            break
    state[ST_T] = t
    state[ST_Q] = q
    state[ST_INFLOW] = inflow
    state[ST_DT] = dt
    state[ST_ERROR] = last_err
    state[ST_UPTAKE] = exchange[0]
    state[ST_EVAPORATED] = exchange[1]
    if status == OK:
        _record_at(hist, counters, t, q, wet, inflow, exchange, J, h, J0, c, wetting, w, FLAG_END)
    return status
