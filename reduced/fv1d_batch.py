"""Many level-1 trains in one compiled call (the dense temporal regime map).

A map point differs from the map's base case only in its train (period,
droplet volume): the material, the wet surface value ``J_s`` and the layer
are shared. :func:`column_problems` derives each point's
:class:`reduced.fv1d.ColumnProblem` from the base problem exactly as
:func:`reduced.fv1d.problem_from_case` would from the point's own case (the
test checks this), without the ~25 ms per point that recomputing ``J_s`` and
the diffusivity check costs.

:func:`run_batch` packs the problems into flat arrays and runs them all in
one numba call (``prange`` over points): each point is the single-run kernel
:func:`reduced.fv1d_kernels.run_column` itself (same mesh, same steps, so the
same numbers to round-off), followed by the simulated-regime rule of
:mod:`hierarchy.regime` applied to its history in compiled code.
Only one value per quantity and point comes back (regime, displacements,
``J`` range, step count, status); histories live in per-point scratch buffers
inside the compiled call. A point the kernel cannot finish (solver failure,
or more history rows than the scratch buffer holds) is reported with its
status; :func:`run_batch` then re-runs it through :func:`reduced.fv1d.solve`
(with its retry), so a batch never returns less than single runs would.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types

import numba
import numpy as np

from hierarchy import crease
from hierarchy.case import Case
from hierarchy.errors import InputError, SolverError
from hierarchy.regime import UNIFORM_FRACTION
from hierarchy.schedule import train_schedule

from . import fv1d, trbdf2
from . import fv1d_kernels as kernels
from .compiled_law import invalidate_stale_cache

# the batch kernel inlines the column kernel, the shared stepping and the crease criterion: drop its
# cache when one of them changes (numba keys it on this file only)
invalidate_stale_cache(__file__, kernels.__file__, trbdf2.__file__, crease.__file__)

# regime codes of the result array (REGIME_NAMES[code])
FLOODING, MATCHED, QUANTIZED = 0, 1, 2
REGIME_NAMES = ("flooding", "matched", "quantized")
# history rows a point may use inside the compiled call (a 6-droplet puddle train
# needs ~400; more than this sends the point to the single-run fallback)
SCRATCH_ROWS = 20_000
# result columns of the float array (R_CREASE_*: the crease criterion of the top face, hierarchy.crease)
(R_TRAIN_END_U, R_FINAL_U, R_MAX_U, R_JMIN, R_JMAX, R_JMEAN, R_SPREAD, R_CREASE_ONSET, R_CREASE_MARGIN) = range(9)
N_RESULTS = 9
# the criterion, compiled from hierarchy.crease
_layer_ratio = numba.njit(cache=True)(crease.constrained_layer_ratio)
_margin = numba.njit(cache=True)(crease.crease_margin)
# per-point scalars of the compiled call (columns of its ``scalars`` array)
(S_DROPLET_HEIGHT, S_T_END, S_FIRST_STEP, S_MAX_STEP, S_MAX_STEPS, S_TRAIN_END, S_QUANTUM, S_RAMP) = range(8)
N_SCALARS = 8

_SPREAD_FLAGS = kernels.FLAG_BEFORE_ARRIVAL | kernels.FLAG_OUTPUT | kernels.FLAG_STEP | kernels.FLAG_EMPTIED


@dataclasses.dataclass
class BatchResult:
    """One array per quantity, one entry per point (in the order of the problems)."""

    regime: np.ndarray  # int codes, REGIME_NAMES
    train_end_displacement: np.ndarray  # m, top displacement at the end of the train
    final_displacement: np.ndarray  # m, at the end of the run
    max_displacement: np.ndarray  # m, max over the run (>= 0)
    final_min_J: np.ndarray
    final_max_J: np.ndarray
    final_mean_J: np.ndarray
    max_spread_over_quantum: np.ndarray  # max (J_max - J_min) / quantum before the next droplet
    crease_onset: np.ndarray  # s, first instant the top face reaches the crease criterion (NaN: never)
    crease_max_margin: np.ndarray  # largest margin of the criterion over the run (>= 0: creased)
    steps: np.ndarray
    status: np.ndarray  # fv1d_kernels status codes of the compiled call (OK = 0)
    fallback: np.ndarray  # bool: re-run through reduced.fv1d.solve

    @property
    def regime_names(self) -> np.ndarray:
        return np.array([REGIME_NAMES[k] for k in self.regime])


# ---------------------------------------------------------------------------
# problems
# ---------------------------------------------------------------------------
def point_case(base: Case, period: float, droplet_volume: float, fixed_duration: float | None = None) -> Case:
    """The base case with this point's train (duration: the case default ``2 count period``
    unless the base fixes one)."""
    train = dataclasses.replace(base.train, period=float(period), droplet_volume=float(droplet_volume))
    duration = 2.0 * train.end_time if fixed_duration is None else float(fixed_duration)
    return dataclasses.replace(base, train=train, run=dataclasses.replace(base.run, duration=duration))


def column_problems(base: Case, periods, volumes, fixed_duration: float | None = None) -> list[fv1d.ColumnProblem]:
    """``ColumnProblem`` of every (period, volume) pair (the two sequences zipped): those
    :func:`reduced.fv1d.problem_from_case` gives for :func:`point_case`, with ``J_s`` and the
    material checks computed once. Puddle contact only (the temporal map's)."""
    if base.train.contact != "puddle":
        raise ValueError("fv1d_batch runs puddle trains only (the temporal map's contact)")
    if base.run.output_times:
        raise ValueError("fv1d_batch: the base case must not set run.output_times")
    # the compiled points carry the base's kernel constants (the model forms, no ambient vapour or exposure)
    base.require_modelled("fv1d_batch")
    template = fv1d.problem_from_case(base)
    fv1d.check_diffusivity(template)
    area = fv1d.column_area(base)
    problems = []
    for period, volume in zip(periods, volumes):
        schedule = train_schedule(point_case(base, period, volume, fixed_duration))
        height = schedule.droplet_volume / area
        problems.append(dataclasses.replace(
            template, t_end=schedule.t_end, arrivals=schedule.arrivals, droplet_height=height,
            top_cell=fv1d.droplet_top_cell(height, template.J0, template.J_wet), period=schedule.period,
            output_times=schedule.output_times))
    return problems


# ---------------------------------------------------------------------------
# compiled part
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def regime_from_history(hist, rows, arrivals, train_end, quantum, uniform_fraction):
    """The rule of :func:`hierarchy.regime.simulated_regime` (puddle contact) on a kernel
    history, transcribed for numba (the batch-equals-single-runs test holds the two equal).

    Returns ``(regime code, max spread before the next droplet / quantum)``."""
    n_arr = arrivals.size
    emptied_any = False
    for r in range(rows):
        if (int(hist[r, kernels.COL_FLAG]) & kernels.FLAG_EMPTIED) != 0 and hist[r, kernels.COL_T] < train_end:
            emptied_any = True
            break
    all_absorbed = True
    all_uniform = True
    worst = -1.0
    any_spread = False
    for k in range(n_arr):
        t_k = arrivals[k]
        t_next = arrivals[k + 1] if k + 1 < n_arr else train_end
        absorbed = False
        spread = np.nan
        atol = 1e-12 * max(t_next, 1.0)
        found = False
        for r in range(rows):
            t = hist[r, kernels.COL_T]
            flag = int(hist[r, kernels.COL_FLAG])
            if (flag & kernels.FLAG_EMPTIED) != 0 and t > t_k and t <= t_next:
                absorbed = True
            if not found and abs(t - t_next) <= atol and (flag & _SPREAD_FLAGS) != 0:
                spread = (hist[r, kernels.COL_JMAX] - hist[r, kernels.COL_JMIN]) / quantum
                found = True
        if not absorbed:
            all_absorbed = False
        if not (spread <= uniform_fraction):  # NaN (no row at the instant) counts as not uniform
            all_uniform = False
        if spread == spread:
            any_spread = True
            if spread > worst:
                worst = spread
    if not any_spread:
        worst = np.nan
    if not emptied_any:
        return FLOODING, worst
    if all_absorbed and all_uniform:
        return QUANTIZED, worst
    return MATCHED, worst


@numba.njit(cache=True)
def crease_from_history(hist, rows, l0):
    """``(onset, largest margin)`` of the crease criterion on the top face's ``J``
    (:func:`reduced.fv1d.surface_crease`, the onset interpolated as
    :func:`hierarchy.crease.crease_events`; NaN when it never creases)."""
    onset = np.nan
    best = -np.inf
    previous = np.nan
    for r in range(rows):
        m = _margin(_layer_ratio(hist[r, kernels.COL_JSURF], l0))
        best = max(best, m)
        if onset != onset and m >= 0.0:
            t = hist[r, kernels.COL_T]
            if r == 0:
                onset = t
            else:
                t0 = hist[r - 1, kernels.COL_T]
                onset = t if t <= t0 or m == previous else t0 + (t - t0) * (0.0 - previous) / (m - previous)
        previous = m
    return onset, best


@numba.njit(cache=True, parallel=True)
def _run_points(cell_start, widths, distances, arr_start, arrivals, out_start, outputs, scalars, c, J0, J_wet,
                tol_abs, growth_max, uniform_fraction, scratch_rows, results, regime, steps, status):
    """Every point's ``run_column`` and regime (``scalars``: a row per point, columns ``S_*``)."""
    n_points = cell_start.size - 1
    for p in numba.prange(n_points):
        c0, c1 = cell_start[p], cell_start[p + 1]
        n = c1 - c0
        h = widths[c0:c1]
        dist = distances[c0 - p:c1 - p - 1]  # n - 1 distances per point
        arr = arrivals[arr_start[p]:arr_start[p + 1]]
        outs = outputs[out_start[p]:out_start[p + 1]]
        height, t_end = scalars[p, S_DROPLET_HEIGHT], scalars[p, S_T_END]
        dt_first, dt_max, max_steps = scalars[p, S_FIRST_STEP], scalars[p, S_MAX_STEP], int(scalars[p, S_MAX_STEPS])
        train_end, quantum, ramp = scalars[p, S_TRAIN_END], scalars[p, S_QUANTUM], scalars[p, S_RAMP]
        J = np.full(n, J0)
        hist = np.empty((scratch_rows, kernels.N_COLUMNS))
        profiles = np.zeros((outs.size, n))
        counters = np.zeros(kernels.N_COUNTERS, dtype=np.int64)
        state = np.zeros(kernels.N_STATE)
        code = kernels.run_column(
            J, h, dist, c, J0, J_wet, kernels.TrainEvents(kernels.PUDDLE, arr, height, math.inf, outs, t_end, 0.0),
            kernels.StepControl(ramp, tol_abs, dt_first, dt_max, 0.0, max_steps, growth_max),
            kernels.RunBuffers(hist, profiles, counters, state))
        rows = counters[kernels.CNT_ROWS]
        status[p] = code
        steps[p] = counters[kernels.CNT_STEPS]
        if code != kernels.OK:
            continue
        # the train-end value: the last history row at the train end (as fv1d._result)
        u_end = np.nan
        u_max = 0.0
        atol = 1e-12 * max(train_end, 1.0)
        for r in range(rows):
            u = hist[r, kernels.COL_V]
            if abs(hist[r, kernels.COL_T] - train_end) <= atol:
                u_end = u
            if u > u_max:
                u_max = u
        results[p, R_TRAIN_END_U] = max(u_end, 0.0)
        results[p, R_FINAL_U] = hist[rows - 1, kernels.COL_V]
        results[p, R_MAX_U] = u_max
        jmin, jmax, s = J[0], J[0], 0.0
        for i in range(n):
            jmin = min(jmin, J[i])
            jmax = max(jmax, J[i])
            s += h[i] * J[i]
        results[p, R_JMIN] = jmin
        results[p, R_JMAX] = jmax
        results[p, R_JMEAN] = s / np.sum(h)
        regime[p], results[p, R_SPREAD] = regime_from_history(hist, rows, arr, train_end, quantum, uniform_fraction)
        results[p, R_CREASE_ONSET], results[p, R_CREASE_MARGIN] = crease_from_history(hist, rows, c.l0)


_COMPILED = False


def compile_batch() -> None:
    """Compile (or load from the cache) the batch kernel with a two-point problem."""
    global _COMPILED
    if not _COMPILED:
        from hierarchy.case import read_case

        base = read_case("seed-disc", ["train.contact=puddle", "train.count=2"])
        base = dataclasses.replace(base, run=dataclasses.replace(base.run, output_times=()))
        _run_compiled(column_problems(base, [1.0, 2.0], [1e-9, 2e-9]), [2.0, 4.0], base, SCRATCH_ROWS)
        _COMPILED = True


def _serial_twin(dispatcher: numba.core.registry.CPUDispatcher, name: str) -> numba.core.registry.CPUDispatcher:
    """The same loop compiled without ``parallel`` (``prange`` runs as ``range``),
    under its own name so that numba's cache keeps the two apart."""
    function = dispatcher.py_func
    code = function.__code__.replace(co_name=name, co_qualname=name)
    twin = types.FunctionType(code, function.__globals__, name, function.__defaults__, function.__closure__)
    return numba.njit(cache=True)(twin)


# numba's threading layers are not fork-safe: a process forked from one that has
# already run a parallel kernel (the map's workers, when the map runs inside a
# process that used this module before, e.g. the report or a test session) would
# abort in its first parallel region. Such children run the serial twin; they
# are the parallelism of the map themselves.
_run_points_serial = _serial_twin(_run_points, "_run_points_serial")
_IMPORT_PID = os.getpid()


def _points_kernel() -> numba.core.registry.CPUDispatcher:
    return _run_points if os.getpid() == _IMPORT_PID else _run_points_serial


def _run_compiled(problems: list[fv1d.ColumnProblem], train_ends, base: Case,
                  scratch_rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The compiled call on ``problems``: ``(results, regime, steps, status)``, one row per point."""
    count = len(problems)
    schedules = [p.schedule() for p in problems]
    meshes = [fv1d.problem_mesh(p) for p in problems]
    cell_start = np.zeros(count + 1, dtype=np.int64)
    cell_start[1:] = np.cumsum([m.widths.size for m in meshes])
    widths = np.concatenate([m.widths for m in meshes])
    distances = np.concatenate([m.distances for m in meshes])
    arr_start = np.zeros(count + 1, dtype=np.int64)
    arr_list = [schedule.arrivals for schedule in schedules]
    arr_start[1:] = np.cumsum([a.size for a in arr_list])
    out_start = np.zeros(count + 1, dtype=np.int64)
    out_list = [schedule.output_times for schedule in schedules]
    out_start[1:] = np.cumsum([o.size for o in out_list])
    first = problems[0]
    D = first.diffusivity
    J0 = base.material.reference_swelling
    scalars = np.empty((count, N_SCALARS))  # columns S_*
    for k, (p, m) in enumerate(zip(problems, meshes)):
        # the quantum of J of one droplet on the column (reduced.fv1d.simulated_regime)
        quantum = p.droplet_height * J0 / p.thickness
        scalars[k] = (p.droplet_height, p.t_end,
                      p.first_step if p.first_step is not None else fv1d.FIRST_STEP_FRACTION * m.widths[0] ** 2 / D,
                      p.max_step, p.max_steps, min(train_ends[k], p.t_end), quantum, p.ramp_time)
    results = np.full((count, N_RESULTS), np.nan)
    regime = np.full(count, -1, dtype=np.int64)
    steps = np.zeros(count, dtype=np.int64)
    status = np.zeros(count, dtype=np.int64)
    tol_abs = float(first.tolerance) * (float(first.J_wet) - float(first.J0))
    _points_kernel()(cell_start, widths, distances, arr_start,
                np.concatenate(arr_list) if arr_list else np.zeros(0), out_start,
                np.concatenate(out_list) if out_list else np.zeros(0), scalars,
                first.kernel_constants(), float(first.J0), float(first.J_wet),
                tol_abs, float(fv1d.GROWTH_MAX), float(UNIFORM_FRACTION), int(scratch_rows),
                results, regime, steps, status)
    return results, regime, steps, status


def run_batch(base: Case, periods, volumes, fixed_duration: float | None = None,
              scratch_rows: int = SCRATCH_ROWS) -> BatchResult:
    """Level 1 at every (period, volume) pair of the two sequences (zipped) in one compiled call.

    ``base`` is the map's resolved base case (puddle contact, no output times); a point is
    :func:`point_case`. The train period must be the same for all droplets of a point
    (``Train.arrival_times``: ``k * period``)."""
    periods = np.asarray(periods, dtype=np.float64).ravel()
    volumes = np.asarray(volumes, dtype=np.float64).ravel()
    if periods.shape != volumes.shape:
        raise ValueError("periods and volumes must have the same length")
    fv1d.compile_kernels()
    problems = column_problems(base, periods, volumes, fixed_duration)
    results, regime, steps, status = _run_compiled(problems, periods * base.train.count, base, scratch_rows)
    fallback = status != kernels.OK
    for k in np.nonzero(fallback)[0]:  # rare: the single-run path with its retry
        try:
            result = fv1d.solve(point_case(base, periods[k], volumes[k], fixed_duration))
        except (SolverError, InputError):
            continue  # regime stays -1: a failed point (its kernel status is kept)
        regime[k] = REGIME_NAMES.index(result.temporal_regime)
        u = result.center_displacement
        events = result.crease_events()
        results[k] = (result.train_end_max_displacement, u[-1], float(np.max(result.max_displacement)),
                      result.final_min_J, result.final_max_J, result.final_mean_J,
                      result.diagnostics["regime"]["max_spread_before_next_over_quantum"],
                      np.nan if events["onset_s"] is None else events["onset_s"], events["max_margin"])
        steps[k] = result.steps
    return BatchResult(regime=regime, train_end_displacement=results[:, R_TRAIN_END_U],
                       final_displacement=results[:, R_FINAL_U], max_displacement=results[:, R_MAX_U],
                       final_min_J=results[:, R_JMIN], final_max_J=results[:, R_JMAX],
                       final_mean_J=results[:, R_JMEAN], max_spread_over_quantum=results[:, R_SPREAD],
                       crease_onset=results[:, R_CREASE_ONSET], crease_max_margin=results[:, R_CREASE_MARGIN],
                       steps=steps, status=status, fallback=fallback)
