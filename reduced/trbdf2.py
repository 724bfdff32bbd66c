"""The TR-BDF2 time stepping shared by the compiled models of levels 1 and 2
(:mod:`reduced.fv1d_kernels`, :mod:`reduced.fv2d_kernels`), compiled by numba.

Written once here: the integrator's constants, the two stages and the embedded
error estimate (:func:`step`), the damped Newton correction of a stage
(:func:`newton_update`), the steps between two events with their error
control (:func:`advance`), the ramp of the wet surface value, the stage
quadrature of the boundary inflow (:func:`stage_combine`) and the location of
the instant a puddle empties or crosses a level (:func:`locate_level`).

What differs between the models — the residual, its Jacobian and linear
solve (each model's Newton loop), the boundary values, the closure and the
history rows — comes in as compiled callbacks (numba
dispatchers passed as arguments, each with a tuple ``args`` of its model's
arrays): every model gets its own specialisation, cached with the model's
kernels. The functions taking callbacks are inlined into their callers at
numba's IR level (``inline="always"``): a dispatcher that survived as a value
passed to a compiled call would be a process address, which numba refuses to
cache.

* TR-BDF2 (gamma = 2 - sqrt 2), L-stable, second order: a trapezoidal stage
  to ``t + gamma dt``, a BDF2 stage through ``t, t + gamma dt, t + dt``, with
  the embedded local-error estimate of Bank et al. (1985);
* Newton on each stage, damped so that every iterate keeps ``J > 1``;
* error per unit tolerance ``max |est| / tol_abs``; a step is accepted when it
  is <= 1 and the next one is ``0.9 err^(-1/3)`` times longer (clipped to
  ``[0.2, growth_max]``); a failed Newton retries at a quarter of the step.

The model kernels embed these functions: a model kernel module passes this
file to ``invalidate_stale_cache`` so its numba cache is dropped when this
file changes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from .compiled_law import J_FLOOR, illinois_bracket

GAMMA = 2.0 - math.sqrt(2.0)
# local error constant of TR-BDF2: LTE = C h^3 y'''
ERROR_CONSTANT = (-3.0 * GAMMA ** 2 + 4.0 * GAMMA - 2.0) / (12.0 * (2.0 - GAMMA))
BDF_A = 1.0 / (GAMMA * (2.0 - GAMMA))
BDF_B = -((1.0 - GAMMA) ** 2) / (GAMMA * (2.0 - GAMMA))
BDF_C = (1.0 - GAMMA) / (2.0 - GAMMA)

# contact modes
PUDDLE, CONTINUOUS, BATH = 0, 1, 2
# history row flags (bits)
FLAG_STEP, FLAG_BEFORE_ARRIVAL, FLAG_ARRIVAL, FLAG_OUTPUT, FLAG_EMPTIED, FLAG_CONTACT_END, FLAG_START, FLAG_END = (
    1, 2, 4, 8, 16, 32, 64, 128)
# a level of the puddle crossed (CROSSED, SWITCHED); the start of contact after an exposure to the vapour
FLAG_LEVEL, FLAG_SWITCHED, FLAG_CONTACT_START = 256, 512, 1024
# counters (a model may append its own)
(CNT_STEPS, CNT_REJECTED, CNT_NEWTON, CNT_NEWTON_FAIL, CNT_ROOT, CNT_ROWS, CNT_EMPTIED, CNT_LINESEARCH) = range(8)
# status (a model may append its own)
OK, FAIL_NEWTON, FAIL_STEPS, FAIL_ROWS = 0, 1, 2, 3

FAILURE_REASONS = {
    FAIL_NEWTON: "Newton did not converge even with the smallest time step",
    FAIL_STEPS: "more than {max_steps} time steps",
    FAIL_ROWS: "history buffer full",
}

NEWTON_MAX_ITER = 30
NEWTON_TOL = 1e-10  # max |delta J| at convergence (absolute; J is O(1))
NEWTON_DIVERGED, NEWTON_ITERATE, NEWTON_CONVERGED = -1, 0, 1  # outcomes of newton_update
# what a step ends with in the puddle (:func:`puddle_level`): nothing, the puddle emptied, a level of
# the puddle crossed where the boundary fluxes only bend (a face of a spreading wetted area), a level
# where they jump (the end of an overflow)
NO_EVENT, EMPTIED, CROSSED, SWITCHED = 0, 1, 2, 3
# the boundary rates at a stage point, what the models' stage callbacks return: the inflow through the
# wet faces, the net inflow from the vapour through the dry ones (both in the model's ``V dJ/dt``
# units), the puddle's evaporation (liquid volume per time, in the units of the puddle ``q``)
NO_RATES = (0.0, 0.0, 0.0)


class StepArrays(NamedTuple):
    """The arrays :func:`advance` updates in place: the state ``J``, the end of a step ``J1``,
    the puddle's trial steps ``Jtry`` (:func:`locate_level`), the local error estimate
    ``est``, the counters (``CNT_*``) and ``exchange``: the net uptake from the vapour and
    the evaporated volume so far (:func:`accept`)."""
    J: np.ndarray
    J1: np.ndarray
    Jtry: np.ndarray
    est: np.ndarray
    counters: np.ndarray
    exchange: np.ndarray


class Puddle(NamedTuple):
    """What the steps read of the contact and the puddle: the contact ``mode`` (PUDDLE,
    CONTINUOUS, BATH), the puddle's tolerance ``qtol`` (its units), its ``levels`` and
    ``switches`` (:func:`crossed_level`) and the reference ``J0`` (a wet inflow over ``J0``
    is a liquid volume)."""
    mode: int
    qtol: float
    levels: np.ndarray
    switches: np.ndarray
    J0: float


class March(NamedTuple):
    """The run's scalars between the steps (:func:`advance`): the time ``t``, the next step
    ``dt``, the puddle ``q``, whether the boundary is ``wet``, the ``inflow`` integral and the
    last accepted error ``last_err``."""
    t: float
    dt: float
    q: float
    wet: bool
    inflow: float
    last_err: float


# ---------------------------------------------------------------------------
# stages
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def newton_update(J, dx, counters):
    """Apply the Newton correction ``dx`` to the iterate ``J`` (in place),
    halved until every value keeps ``J > 1``.

    Returns ``NEWTON_DIVERGED`` (a NaN), ``NEWTON_CONVERGED`` (a correction of
    at most ``NEWTON_TOL``: a full step, or one halved at the floor, which only a
    layer dried to within ``NEWTON_TOL`` of ``J = 1`` by a dry gas asks for) or
    ``NEWTON_ITERATE``. The loop around it, at most
    ``NEWTON_MAX_ITER`` corrections, is the model's (its linear solve): a
    generic loop with the solve as a callback unpacks the model's arrays in
    every iteration, which made a level-1 step ~8 % slower.
    """
    n = J.size
    counters[CNT_NEWTON] += 1
    # damping: every iterate keeps J > 1
    scale = 1.0
    for _ in range(60):
        ok = True
        for i in range(n):
            if not (J[i] + scale * dx[i] > J_FLOOR):
                ok = False
                break
        if ok:
            break
        scale *= 0.5
        counters[CNT_LINESEARCH] += 1
    biggest = 0.0
    full = 0.0
    for i in range(n):
        step = scale * dx[i]
        J[i] += step
        if abs(step) > biggest:
            biggest = abs(step)
        if abs(dx[i]) > full:
            full = abs(dx[i])
    if not (biggest == biggest):  # NaN
        return NEWTON_DIVERGED
    if biggest <= NEWTON_TOL and (scale == 1.0 or full <= NEWTON_TOL):
        return NEWTON_CONVERGED
    return NEWTON_ITERATE



@numba.njit(cache=True, inline="always")
def step(rate, solve, args, Jn, t, dt, V, Jg, J1, est, B, fn, R):
    """One TR-BDF2 step of ``V dJ/dt = R(J, t)`` from ``(t, Jn)``. Writes ``Jg``
    (stage), ``J1`` (end), ``est`` (local error estimate per cell).

    ``rate(args, Jn, t, R)`` writes ``R`` and returns the boundary rates
    (:data:`NO_RATES`: wet inflow, vapour inflow, evaporation);
    ``solve(args, J, B, k, t_stage)`` solves ``V J - k R(J, t_stage) = B`` in
    place and returns ``(converged, rates)``. ``B``, ``fn`` are work arrays.
    Returns ``(converged, F_n, F_g, F_1)``: the boundary rates at the three
    stage points, which :func:`stage_combine` integrates like ``J`` itself.
    """
    n = Jn.size
    Fn = rate(args, Jn, t, R)
    for i in range(n):
        fn[i] = R[i] / V[i]
    # stage 1: trapezoidal rule to t + gamma dt
    k1 = 0.5 * GAMMA * dt
    for i in range(n):
        B[i] = V[i] * Jn[i] + k1 * R[i]
        Jg[i] = Jn[i]
    ok, Fg = solve(args, Jg, B, k1, t + GAMMA * dt)
    if not ok:
        return False, Fn, NO_RATES, NO_RATES
    # stage 2: BDF2 through t, t + gamma dt, t + dt
    k2 = BDF_C * dt
    for i in range(n):
        B[i] = V[i] * (BDF_A * Jg[i] + BDF_B * Jn[i])
        # predictor: extrapolate through the stage
        J1[i] = Jn[i] + (Jg[i] - Jn[i]) / GAMMA
        if not (J1[i] > J_FLOOR):
            J1[i] = Jg[i]
    ok, F1 = solve(args, J1, B, k2, t + dt)
    if not ok:
        return False, Fn, Fg, NO_RATES
    # embedded error estimate (Bank et al. 1985, Hosea & Shampine 1996):
    # 2 C dt (f_n/gamma - f_g/(gamma(1-gamma)) + f_1/(1-gamma)), with the stage
    # derivatives taken from the stage equations themselves
    for i in range(n):
        fg = 2.0 * (Jg[i] - Jn[i]) / (GAMMA * dt) - fn[i]
        f1 = (J1[i] - BDF_A * Jg[i] - BDF_B * Jn[i]) / k2
        est[i] = 2.0 * ERROR_CONSTANT * dt * (
            fn[i] / GAMMA - fg / (GAMMA * (1.0 - GAMMA)) + f1 / (1.0 - GAMMA))
    return True, Fn, Fg, F1


@numba.njit(cache=True)
def stage_combine(yn, dt, Fn, Fg, F1):
    """Apply the TR-BDF2 stages to ``dy/dt = F``: the value at ``t + dt``."""
    yg = yn + 0.5 * GAMMA * dt * (Fn + Fg)
    return BDF_A * yg + BDF_B * yn + BDF_C * dt * F1


@numba.njit(cache=True)
def ramp_fraction(t, wet_since, ramp):
    """How far the wet surface value has come from the value at wetting (0) to
    the wet value (1): linear over ``ramp`` seconds, 1 without a ramp."""
    if ramp <= 0.0:
        return 1.0
    s = (t - wet_since) / ramp
    return min(1.0, max(0.0, s))


# ---------------------------------------------------------------------------
# step control
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def error_norm(est, tol_abs):
    """Local error per unit tolerance: ``max |est| / tol_abs``."""
    e = 0.0
    for i in range(est.size):
        r = abs(est[i]) / tol_abs
        if r > e:
            e = r
    return e


@numba.njit(cache=True)
def stage_arrays(n):
    """Work arrays of a run of ``n`` cells: ``Jg, J1, Jtry, est, B, fn``
    (stage, end of step, the puddle's trial steps, error estimate, stage
    right-hand side, rate at the start)."""
    return np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)


@numba.njit(cache=True)
def restart_step(dt, fixed_dt, dt_first):
    """The step after the boundary condition switched (wetting, drying):
    ``dt_first`` again, unless the steps are fixed."""
    if fixed_dt <= 0.0:
        return dt_first
    return dt


@numba.njit(cache=True)
def trial_step(t, dt, dt_max, t_next):
    """The step to try from ``t``: ``dt`` (at most ``dt_max``), stretched or
    shortened to land on the next event when close. Returns ``(dt_try, landing)``."""
    dt_try = min(dt, dt_max)
    if t + dt_try >= t_next * (1.0 - 1e-13) or t + 1.05 * dt_try >= t_next:
        return t_next - t, True
    return dt_try, False


@numba.njit(cache=True)
def retry_step(t, dt_try):
    """After a failed Newton: a quarter of the step. Returns ``(dt, too_small)``."""
    dt = 0.25 * dt_try
    return dt, dt < 1e-14 * max(abs(t), 1e-3) or dt < 1e-300


@numba.njit(cache=True)
def rejected_step(dt_try, err):
    """The step after one rejected with error ``err > 1``."""
    return dt_try * max(0.2, 0.9 * err ** (-1.0 / 3.0))


@numba.njit(cache=True)
def next_step(dt, dt_try, err, landing, emptied, fixed_dt, dt_first, growth_max):
    """The step after an accepted one of ``dt_try`` (``dt``: the step tried before)."""
    if fixed_dt > 0.0:
        return fixed_dt
    if emptied:
        return dt_first
    factor = growth_max if err <= 0.0 else min(growth_max, max(0.2, 0.9 * err ** (-1.0 / 3.0)))
    new_dt = dt_try * factor
    if landing and new_dt < dt:
        new_dt = dt  # a step shortened to land on an event says little
    return new_dt


# ---------------------------------------------------------------------------
# the steps between two events
# ---------------------------------------------------------------------------
@numba.njit(cache=True, inline="always")
def advance(attempt, trial, failed, rejected, record, args, arrays, march, t_next, puddle, control):
    """March ``arrays.J`` (in place) from ``march.t`` to the next event at ``t_next``: error
    controlled TR-BDF2 steps (constant ones with ``control.fixed_dt > 0``), the last one
    landing on ``t_next``; a step in which the puddle empties, or crosses one of
    its ``levels`` (:func:`puddle_level`), ends there.

    ``arrays`` a :class:`StepArrays`, ``march`` a :class:`March` (the state at the start),
    ``puddle`` a :class:`Puddle`, ``control`` the model's step control (any named tuple with
    ``tol_abs, dt_first, dt_max, fixed_dt, max_steps, growth_max``).
    The model's callbacks, each with its tuple ``args``:
    ``attempt(args, wet, t, dt, q)``: the step into ``J1`` (and ``est``) from the
    puddle ``q``, returning ``(converged, F_n, F_g, F_1)`` (the boundary rates,
    :data:`NO_RATES`); ``trial(args, wet, t, s, q)``: the same into ``Jtry`` (see
    :func:`locate_level`); ``failed(args)``: after a failed Newton, returns the
    status (``OK``: retry at a quarter of the step); ``rejected(args)``: after a
    step rejected by the error control; ``record(args, t, q, wet, inflow, flag)``:
    after every accepted step (False: history full). ``arrays.exchange`` is updated in place
    (:func:`accept`).

    Returns ``(status, March at the end)``.
    """
    t, dt, q, wet, inflow, last_err = march
    counters, est = arrays.counters, arrays.est
    fixed_dt = control.fixed_dt
    status = OK
    while t < t_next:
        if counters[CNT_STEPS] + counters[CNT_REJECTED] >= control.max_steps:
            status = FAIL_STEPS
            break
        dt_try, landing = trial_step(t, dt, control.dt_max, t_next)
        ok, Fn, Fg, F1 = attempt(args, wet, t, dt_try, q)
        if not ok:
            status = failed(args)
            if status != OK:
                break
            counters[CNT_REJECTED] += 1
            dt, too_small = retry_step(t, dt_try)
            if too_small:
                status = FAIL_NEWTON
                break
            continue
        # a step across a level where the boundary fluxes bend or switch ends there before its
        # error is judged (the error of a step across the bend would only shrink it towards it)
        found, event, dt_try, landing, q1, rates = puddle_level(
            trial, args, puddle, arrays, wet, t, dt_try, landing, q, 1, (Fn, Fg, F1))
        err = 0.0
        if found and fixed_dt <= 0.0:
            err = error_norm(est, control.tol_abs)
            if err > 1.0:
                counters[CNT_REJECTED] += 1
                dt = rejected_step(dt_try, err)
                rejected(args)
                continue
        if found and event == NO_EVENT:  # the emptying, after the error control
            found, event, dt_try, landing, q1, rates = puddle_level(
                trial, args, puddle, arrays, wet, t, dt_try, landing, q, 0, rates)
        if not found:
            status = FAIL_NEWTON
            break

        t, wet, inflow, flag = accept(arrays, t, t_next, dt_try, landing, wet, event, inflow, rates, puddle.J0)
        q = q1
        last_err = err
        if not record(args, t, q, wet, inflow, flag):
            status = FAIL_ROWS
            break
        # a crossing that only bends the fluxes does not restart the steps; one that switches them does
        dt = next_step(dt, dt_try, err, landing or event == CROSSED, event == EMPTIED or event == SWITCHED, fixed_dt,
                       control.dt_first, control.growth_max)
    return status, March(t, dt, q, wet, inflow, last_err)


# ---------------------------------------------------------------------------
# the puddle
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def puddle_drain(dt, rates, J0):
    """What leaves the puddle over a step of ``dt`` with stage rates ``rates = (F_n, F_g, F_1)``
    (each :data:`NO_RATES`): the wet inflow (over ``J0``: a liquid volume) and the evaporation."""
    Fn, Fg, F1 = rates
    return stage_combine(0.0, dt, Fn[0], Fg[0], F1[0]) / J0 + stage_combine(0.0, dt, Fn[2], Fg[2], F1[2])


@numba.njit(cache=True)
def crossed_level(levels, switches, lowest, q, q1, qtol):
    """The level of the puddle a step from ``q`` to ``q1`` reaches first, its index in
    ``levels`` (sorted; ``levels[0] = 0``, the emptying), or -1; levels below
    ``lowest`` are not looked at.

    A level within ``qtol`` of ``q`` has just been crossed (located) and is not
    crossed again; ``levels[0]`` is reached as soon as ``q1 <= qtol``. Returns
    ``(index, event)`` with the event: EMPTIED, CROSSED or, where ``switches`` is
    set, SWITCHED."""
    if q1 < q:
        for k in range(levels.size - 1, 0, -1):  # downwards: the highest level below q comes first
            if levels[k] < q - qtol and q1 <= levels[k] + qtol:
                return k, SWITCHED if switches[k] != 0.0 else CROSSED
        if lowest == 0 and q1 <= levels[0] + qtol:
            return 0, EMPTIED
    elif q1 > q:
        for k in range(1, levels.size):
            if levels[k] > q + qtol and q1 >= levels[k] - qtol:
                return k, SWITCHED if switches[k] != 0.0 else CROSSED
    return -1, NO_EVENT


@numba.njit(cache=True, inline="always")
def puddle_level(trial, args, puddle, arrays, wet, t, dt_try, landing, q, lowest, rates):
    """The puddle (volume ``q`` before the step, per area at level 1) at the end of a step
    of ``dt_try`` with boundary rates ``rates = (F_n, F_g, F_1)``: ``dq/dt = -F_wet / J0 - E``.

    A step that takes the puddle across one of its ``puddle.levels`` from ``lowest`` on
    (:func:`crossed_level`) beyond ``puddle.qtol`` is shortened to end there
    (:func:`locate_level`, ``trial`` and ``args`` as there): then ``arrays.J1`` holds the
    state at that instant and ``landing`` is off. Returns ``(found, event, dt_try, landing,
    q1, rates)``; ``found`` False: the crossing could not be located.
    """
    levels, qtol = puddle.levels, puddle.qtol
    if not (puddle.mode == PUDDLE and wet) or lowest >= levels.size:
        return True, NO_EVENT, dt_try, landing, q, rates
    q1 = q - puddle_drain(dt_try, rates, puddle.J0)
    k, event = crossed_level(levels, puddle.switches, lowest, q, q1, qtol)

    if k < 0:
        return True, NO_EVENT, dt_try, landing, q1, rates
    level = levels[k]
    if abs(q1 - level) <= qtol:
        return True, event, dt_try, landing, q1, rates
    found, s, qs, rates = locate_level(trial, args, puddle, arrays, wet, t, dt_try, q, q1, level)
    return found, event, s, False, qs, rates


@numba.njit(cache=True)
def accept(arrays, t, t_next, dt_try, landing, wet, event, inflow, rates, J0):
    """Take the step with stage rates ``rates = (F_n, F_g, F_1)``: ``arrays.J`` becomes
    ``arrays.J1``, the inflow integral (volume per reference area at level 1) is advanced,
    and so are ``exchange[0]``, the net uptake from the vapour, and ``exchange[1]``, the
    evaporated volume (0 without ambient vapour). Returns ``(t, wet, inflow, history flag)``."""
    J, J1, exchange, counters = arrays.J, arrays.J1, arrays.exchange, arrays.counters
    Fn, Fg, F1 = rates
    if wet:
        inflow = stage_combine(inflow, dt_try, Fn[0] / J0, Fg[0] / J0, F1[0] / J0)
    exchange[0] = stage_combine(exchange[0], dt_try, Fn[1] / J0, Fg[1] / J0, F1[1] / J0)
    exchange[1] = stage_combine(exchange[1], dt_try, Fn[2], Fg[2], F1[2])
    t_new = t + dt_try
    if landing:
        t_new = t_next
    for i in range(J.size):
        J[i] = J1[i]
    counters[CNT_STEPS] += 1
    flag = FLAG_STEP
    if event == EMPTIED:
        wet = False
        counters[CNT_EMPTIED] += 1
        flag = FLAG_EMPTIED
    elif event == CROSSED:
        flag = FLAG_STEP | FLAG_LEVEL
    elif event == SWITCHED:
        flag = FLAG_STEP | FLAG_LEVEL | FLAG_SWITCHED
    return t_new, wet, inflow, flag


@numba.njit(cache=True, inline="always")
def locate_level(trial, args, puddle, arrays, wet, t, dt_try, q, q1, level):
    """The instant the puddle reaches ``level`` within a step that overshot it
    (``q`` before, ``q1`` after the step, beyond ``puddle.qtol``): Illinois false position
    on ``q(t + s) - level`` over ``s`` in ``(0, dt_try)``.

    ``trial(args, wet, t, s, q)`` is the TR-BDF2 step of length ``s`` from ``t`` into
    ``arrays.Jtry``, returning ``(converged, F_n, F_g, F_1)``. On success ``arrays.J1`` holds
    the state at the crossing. Returns ``(found, s, q(t + s), (F_n, F_g, F_1))``.
    """
    J1, Jtry, counters = arrays.J1, arrays.Jtry, arrays.counters
    qtol, J0 = puddle.qtol, puddle.J0
    n = J1.size
    sign = 1.0 if q1 < q else -1.0  # the early end of the bracket is the positive one
    s_lo, q_lo = 0.0, sign * (q - level)
    s_hi, q_hi = dt_try, sign * (q1 - level)
    side = 0
    Fn, Fg, F1 = NO_RATES, NO_RATES, NO_RATES
    for _ in range(100):
        counters[CNT_ROOT] += 1
        s = s_lo + (s_hi - s_lo) * q_lo / (q_lo - q_hi)
        if not (s > s_lo and s < s_hi):
            s = 0.5 * (s_lo + s_hi)
        ok, Fn, Fg, F1 = trial(args, wet, t, s, q)
        if not ok:
            s_hi = s  # treat as overshoot; shrink
            continue
        qs = q - puddle_drain(s, (Fn, Fg, F1), J0)
        if abs(qs - level) <= qtol or (s_hi - s_lo) <= 1e-12 * abs(t + s):
            for i in range(n):
                J1[i] = Jtry[i]
            return True, s, qs, (Fn, Fg, F1)
        s_lo, q_lo, s_hi, q_hi, side = illinois_bracket(s, sign * (qs - level), s_lo, q_lo, s_hi, q_hi, side)
    return False, dt_try, q1, (Fn, Fg, F1)


# ---------------------------------------------------------------------------
# the wrappers' failure report
# ---------------------------------------------------------------------------
def failure_message(model: str, status: int, max_steps: int, t: float) -> str:
    """The one-line reason a compiled run stopped with ``status`` at time ``t`` (s)."""
    reason = FAILURE_REASONS.get(status, "unknown failure").format(max_steps=max_steps)
    return f"{model}: {reason} at t = {t:.6g} s"
