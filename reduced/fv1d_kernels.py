"""Compiled kernels of the level-1 column (``reduced.fv1d``).

Everything works on plain float arrays; the geometry (cell widths ``h`` and
centre-to-centre distances ``dist``) is precomputed by the factory in
:mod:`reduced.fv1d`. The whole time loop of a run — droplet arrivals, the
puddle emptying, output times, the end of continuous contact, the
post-train phase — is :func:`run_column`, one compiled call.

Discretisation (see docs/parts/fv1d.md):

* cell-centred finite volumes in the reference thickness coordinate ``Z``
  (``Z = 0`` the wetted top face, ``Z = H`` the bottom), unknown ``J`` per cell;
* downward flux through an interior face ``F = l0^2 (Phi_i - Phi_{i+1}) / dist_i``
  with ``Phi`` the closed-form Kirchhoff potential (exact for steady states,
  conservative); top face while wet ``F_top = l0^2 (Phi_b - Phi_0) / (h_0 / 2)``
  with ``Phi_b = Phi(J_b)``, ``J_b`` the wet surface value; zero otherwise and at
  the bottom;
* ``h_i dJ_i/dt = F_{i-1/2} - F_{i+1/2} =: R_i(J)``;
* TR-BDF2 (gamma = 2 - sqrt 2), L-stable, second order, with the embedded
  local-error estimate of Bank et al. (1985); Newton on each stage with the
  Thomas algorithm (the Jacobian is tridiagonal and an M-matrix since
  ``dPhi/dJ = D_eff > 0``), step halving whenever an iterate would leave
  ``J > 1``.
* puddle (volume per footprint area ``q``): ``dq/dt = -F_top / J0``, integrated
  by the same stages, so ``sum h J + J0 q`` is invariant to round-off.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .compiled_law import invalidate_stale_cache, lateral_effective_diffusivity, lateral_kirchhoff_potential

# numba's cache of these kernels embeds the compiled constitutive functions but is
# keyed on this file only: drop it when hierarchy/constitutive.py has changed
invalidate_stale_cache(__file__)

GAMMA = 2.0 - math.sqrt(2.0)
# local error constant of TR-BDF2: LTE = C h^3 y'''
ERROR_CONSTANT = (-3.0 * GAMMA ** 2 + 4.0 * GAMMA - 2.0) / (12.0 * (2.0 - GAMMA))
BDF_A = 1.0 / (GAMMA * (2.0 - GAMMA))
BDF_B = -((1.0 - GAMMA) ** 2) / (GAMMA * (2.0 - GAMMA))
BDF_C = (1.0 - GAMMA) / (2.0 - GAMMA)

# contact modes
PUDDLE, CONTINUOUS, BATH, INSULATED = 0, 1, 2, 3
# history columns
(COL_T, COL_V, COL_Q, COL_WET, COL_INFLOW, COL_JMIN, COL_JMAX, COL_FLAG) = range(8)
N_COLUMNS = 8
# history row flags (bits)
FLAG_STEP, FLAG_BEFORE_ARRIVAL, FLAG_ARRIVAL, FLAG_OUTPUT, FLAG_EMPTIED, FLAG_CONTACT_END, FLAG_START, FLAG_END = (
    1, 2, 4, 8, 16, 32, 64, 128)
# counters
(CNT_STEPS, CNT_REJECTED, CNT_NEWTON, CNT_NEWTON_FAIL, CNT_ROOT, CNT_ROWS, CNT_EMPTIED, CNT_LINESEARCH) = range(8)
N_COUNTERS = 8
# status
OK, FAIL_NEWTON, FAIL_STEPS, FAIL_ROWS = 0, 1, 2, 3

NEWTON_MAX_ITER = 30
NEWTON_TOL = 1e-10  # max |delta J| at convergence (absolute; J is O(1))
J_FLOOR = 1.0 + 1e-12  # the dry state J = 1 is a log singularity


@numba.njit(cache=True)
def evaluate(J, c, phi, deff):
    """Kirchhoff potential and its derivative D_eff per cell."""
    chi, G, RT, omega, l0, D = c[0], c[1], c[2], c[3], c[4], c[5]
    for i in range(J.size):
        phi[i] = lateral_kirchhoff_potential(J[i], chi, G, RT, omega, l0, D)
        deff[i] = lateral_effective_diffusivity(J[i], chi, G, RT, omega, l0, D)


@numba.njit(cache=True)
def residual(phi, dist, h0, l0sq, wet, phi_b, R):
    """``R_i = F_{i-1/2} - F_{i+1/2}``; returns the top inflow ``F_top``."""
    n = phi.size
    top = 0.0
    if wet:
        top = l0sq * (phi_b - phi[0]) / (0.5 * h0)
    upper = top
    for i in range(n - 1):
        lower = l0sq * (phi[i] - phi[i + 1]) / dist[i]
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
def newton_stage(J, B, k, h, dist, c, wet, phi_b, w, counters):
    """Solve ``h J - k R(J) = B`` for ``J`` in place (start: the value in ``J``).

    ``w`` is a (9, n) work array. Returns ``(converged, F_top)``.
    """
    n = J.size
    phi, deff, R, lo, di, up, rhs, dx, tmp = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8]
    l0sq = c[4] * c[4]
    h0 = h[0]
    for it in range(NEWTON_MAX_ITER):
        evaluate(J, c, phi, deff)
        residual(phi, dist, h0, l0sq, wet, phi_b, R)
        for i in range(n):
            rhs[i] = -(h[i] * J[i] - k * R[i] - B[i])
        # Jacobian of G = h J - k R
        for i in range(n):
            dRdJ = 0.0
            if i > 0:
                dRdJ -= l0sq * deff[i] / dist[i - 1]
                lo[i] = -k * l0sq * deff[i - 1] / dist[i - 1]
            else:
                lo[i] = 0.0
                if wet:
                    dRdJ -= l0sq * deff[0] / (0.5 * h0)
            if i < n - 1:
                dRdJ -= l0sq * deff[i] / dist[i]
                up[i] = -k * l0sq * deff[i + 1] / dist[i]
            else:
                up[i] = 0.0
            di[i] = h[i] - k * dRdJ
        thomas(lo, di, up, rhs, tmp, dx)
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
        for i in range(n):
            step = scale * dx[i]
            J[i] += step
            if abs(step) > biggest:
                biggest = abs(step)
        if not (biggest == biggest):  # NaN
            return False, 0.0
        if biggest <= NEWTON_TOL and scale == 1.0:
            evaluate(J, c, phi, deff)
            top = 0.0
            if wet:
                top = l0sq * (phi_b - phi[0]) / (0.5 * h0)
            return True, top
    counters[CNT_NEWTON_FAIL] += 1
    return False, 0.0


@numba.njit(cache=True)
def boundary_value(t, wet_since, J_start, J_wet, ramp):
    """Surface value while wet: ``J_wet``, or a linear ramp in ``J`` from the top
    cell's value at wetting to ``J_wet`` over ``ramp`` seconds."""
    if ramp <= 0.0:
        return J_wet
    s = (t - wet_since) / ramp
    if s >= 1.0:
        return J_wet
    if s < 0.0:
        s = 0.0
    return J_start + (J_wet - J_start) * s


@numba.njit(cache=True)
def trbdf2_step(Jn, t, dt, h, dist, c, wet, wet_since, J_start, J_wet, ramp, J0,
                Jg, J1, est, w, B, fn, counters):
    """One TR-BDF2 step from ``(t, Jn)``. Writes ``Jg`` (stage), ``J1`` (end),
    ``est`` (local error estimate per cell).

    Returns ``(converged, Ftop_n, Ftop_g, Ftop_1)``: the top inflow at the three
    stage points, which :func:`stage_combine` integrates like ``J`` itself.
    """
    n = Jn.size
    chi, G, RT, omega, l0, D = c[0], c[1], c[2], c[3], c[4], c[5]
    l0sq = l0 * l0
    phi = w[0]
    deff = w[1]
    R = w[2]
    phi_bn = 0.0
    if wet:
        phi_bn = lateral_kirchhoff_potential(boundary_value(t, wet_since, J_start, J_wet, ramp), chi, G, RT, omega, l0, D)
    evaluate(Jn, c, phi, deff)
    Fn = residual(phi, dist, h[0], l0sq, wet, phi_bn, R)
    for i in range(n):
        fn[i] = R[i] / h[i]
    # stage 1: trapezoidal rule to t + gamma dt
    k1 = 0.5 * GAMMA * dt
    phi_bg = 0.0
    if wet:
        phi_bg = lateral_kirchhoff_potential(
            boundary_value(t + GAMMA * dt, wet_since, J_start, J_wet, ramp), chi, G, RT, omega, l0, D)
    for i in range(n):
        B[i] = h[i] * Jn[i] + k1 * R[i]
        Jg[i] = Jn[i]
    ok, Fg = newton_stage(Jg, B, k1, h, dist, c, wet, phi_bg, w, counters)
    if not ok:
        return False, Fn, 0.0, 0.0
    # stage 2: BDF2 through t, t + gamma dt, t + dt
    k2 = BDF_C * dt
    phi_b1 = 0.0
    if wet:
        phi_b1 = lateral_kirchhoff_potential(
            boundary_value(t + dt, wet_since, J_start, J_wet, ramp), chi, G, RT, omega, l0, D)
    for i in range(n):
        B[i] = h[i] * (BDF_A * Jg[i] + BDF_B * Jn[i])
        # predictor: extrapolate through the stage
        J1[i] = Jn[i] + (Jg[i] - Jn[i]) / GAMMA
        if not (J1[i] > J_FLOOR):
            J1[i] = Jg[i]
    ok, F1 = newton_stage(J1, B, k2, h, dist, c, wet, phi_b1, w, counters)
    if not ok:
        return False, Fn, Fg, 0.0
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
def _record(hist, counters, t, v, q, wet, inflow, J, flag):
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
    counters[CNT_ROWS] = row + 1
    return True


@numba.njit(cache=True)
def _content(J, h, J0):
    """Absorbed volume per reference area ``(1/J0) sum h (J - J0)`` (= top displacement)."""
    s = 0.0
    for i in range(J.size):
        s += h[i] * (J[i] - J0)
    return s / J0


@numba.njit(cache=True)
def _error_norm(est, J, tol_abs):
    e = 0.0
    for i in range(J.size):
        r = abs(est[i]) / tol_abs
        if r > e:
            e = r
    return e


@numba.njit(cache=True)
def run_column(J, h, dist, c, J0, J_wet, mode, arrivals, droplet_height, contact_end,
               output_times, t_end, ramp, tol_abs, dt_first, dt_max, fixed_dt, max_steps,
               growth_max, hist, profiles, counters, state):
    """March the column from ``t = 0`` to ``t_end``; ``J`` is updated in place.

    ``mode``: PUDDLE / CONTINUOUS / BATH / INSULATED. ``arrivals``: droplet
    arrival times (sorted, <= t_end); ``droplet_height``: ``V_d`` / footprint
    area (the puddle ``q`` is a volume per area). ``contact_end``: end of
    continuous contact. ``fixed_dt > 0`` switches error control off (constant
    steps, still landing on every event). ``profiles[k]`` receives ``J`` at
    ``output_times[k]``. ``state`` (out): [t, q, inflow, dt, last accepted
    error]. Returns the status code.
    """
    n = J.size
    w = np.empty((9, n))
    Jg = np.empty(n)
    J1 = np.empty(n)
    Jtry = np.empty(n)
    est = np.empty(n)
    B = np.empty(n)
    fn = np.empty(n)
    qtol = 1e-10 * droplet_height
    t = 0.0
    q = 0.0  # puddle per area (puddle mode only)
    inflow = 0.0  # time integral of F_top / J0: volume per reference area
    wet = mode == CONTINUOUS or mode == BATH
    wet_since = 0.0
    J_start = J[0]
    dt = dt_first if fixed_dt <= 0.0 else fixed_dt
    ka = 0
    ko = 0
    n_arr = arrivals.size
    n_out = output_times.size
    contact_open = mode == CONTINUOUS
    status = OK
    last_err = 0.0
    if not _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, FLAG_START):
        return FAIL_ROWS
    while True:
        # ---- events at the current time ------------------------------------
        while ka < n_arr and arrivals[ka] <= t:
            if mode == PUDDLE:
                if t > 0.0:  # at t = 0 the start row is that state
                    _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, FLAG_BEFORE_ARRIVAL)
                q += droplet_height
                if not wet:
                    wet = True
                    wet_since = t
                    J_start = J[0]
                    if fixed_dt <= 0.0:
                        dt = dt_first
            if not _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, FLAG_ARRIVAL):
                return FAIL_ROWS
            ka += 1
        if contact_open and contact_end <= t:
            contact_open = False
            wet = False
            if fixed_dt <= 0.0:
                dt = dt_first
            if not _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, FLAG_CONTACT_END):
                return FAIL_ROWS
        while ko < n_out and output_times[ko] <= t:
            for i in range(n):
                profiles[ko, i] = J[i]
            if not _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, FLAG_OUTPUT):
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
        # ---- steps up to the next event ------------------------------------
        while t < t_next:
            if counters[CNT_STEPS] + counters[CNT_REJECTED] >= max_steps:
                status = FAIL_STEPS
                break
            dt_try = min(dt, dt_max)
            landing = False
            if t + dt_try >= t_next * (1.0 - 1e-13) or t + 1.05 * dt_try >= t_next:
                dt_try = t_next - t
                landing = True
            ok, Fn, Fg, F1 = trbdf2_step(J, t, dt_try, h, dist, c, wet, wet_since, J_start, J_wet, ramp, J0,
                                         Jg, J1, est, w, B, fn, counters)
            if not ok:
                counters[CNT_REJECTED] += 1
                dt = 0.25 * dt_try
                if dt < 1e-14 * max(t, 1e-3) or dt < 1e-300:
                    status = FAIL_NEWTON
                    break
                continue
            err = 0.0
            if fixed_dt <= 0.0:
                err = _error_norm(est, J, tol_abs)
                if err > 1.0:
                    counters[CNT_REJECTED] += 1
                    dt = dt_try * max(0.2, 0.9 * err ** (-1.0 / 3.0))
                    continue
            q1 = q
            if mode == PUDDLE and wet:
                q1 = q - stage_combine(0.0, dt_try, Fn, Fg, F1) / J0
            emptied = False
            if mode == PUDDLE and wet and q1 <= qtol:
                emptied = True
                if q1 < -qtol:
                    # locate the instant the puddle empties: Illinois false
                    # position on q(t + s) over s in (0, dt_try)
                    s_lo, q_lo = 0.0, q
                    s_hi, q_hi = dt_try, q1
                    side = 0
                    found = False
                    for _ in range(100):
                        counters[CNT_ROOT] += 1
                        s = s_lo + (s_hi - s_lo) * q_lo / (q_lo - q_hi)
                        if not (s > s_lo and s < s_hi):
                            s = 0.5 * (s_lo + s_hi)
                        ok, Fn, Fg, F1 = trbdf2_step(J, t, s, h, dist, c, wet, wet_since, J_start, J_wet, ramp,
                                                     J0, Jg, Jtry, est, w, B, fn, counters)
                        if not ok:
                            s_hi, q_hi = s, q_hi  # treat as overshoot; shrink
                            continue
                        qs = q - stage_combine(0.0, s, Fn, Fg, F1) / J0
                        if abs(qs) <= qtol or (s_hi - s_lo) <= 1e-12 * (t + s):
                            for i in range(n):
                                J1[i] = Jtry[i]
                            dt_try = s
                            q1 = qs
                            found = True
                            break
                        if qs > 0.0:
                            s_lo, q_lo = s, qs
                            if side == 1:
                                q_hi *= 0.5
                            side = 1
                        else:
                            s_hi, q_hi = s, qs
                            if side == -1:
                                q_lo *= 0.5
                            side = -1
                    if not found:
                        status = FAIL_NEWTON
                        break
                    landing = False
            # ---- accept ----------------------------------------------------
            if wet:
                inflow = stage_combine(inflow, dt_try, Fn / J0, Fg / J0, F1 / J0)
            t_new = t + dt_try
            if landing:
                t_new = t_next
            for i in range(n):
                J[i] = J1[i]
            q = q1
            t = t_new
            counters[CNT_STEPS] += 1
            last_err = err
            flag = FLAG_STEP
            if emptied:
                wet = False
                counters[CNT_EMPTIED] += 1
                flag = FLAG_EMPTIED
            if not _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, flag):
                return FAIL_ROWS
            if fixed_dt > 0.0:
                dt = fixed_dt
            elif emptied:
                dt = dt_first
            else:
                factor = growth_max if err <= 0.0 else min(growth_max, max(0.2, 0.9 * err ** (-1.0 / 3.0)))
                new_dt = dt_try * factor
                if landing and new_dt < dt:
                    new_dt = dt  # a step shortened to land on an event says little
                dt = new_dt
        if status != OK:
            break
    state[0] = t
    state[1] = q
    state[2] = inflow
    state[3] = dt
    state[4] = last_err
    if status == OK:
        _record(hist, counters, t, _content(J, h, J0), q, wet, inflow, J, FLAG_END)
    return status
