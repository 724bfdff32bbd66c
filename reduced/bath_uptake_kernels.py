"""Compiled kernels of the level-1 bath-uptake geometries (:mod:`reduced.bath_uptake`).

One implicit (variable-step BDF2, or backward Euler) time loop, compiled whole, for three 1-D
problems in the *dry* radial / thickness coordinate ``X`` (cells numbered from
the symmetry plane or centre, ``X = 0``, to the wetted surface ``X = Xs``):

``SHEET_FREE``   free-standing sheet wetted on both faces (half of it),
                 uniform lateral stretch ``lam`` with ``lam^6 = <J^2>``;
``SHEET_BONDED`` the same with ``lam = l0`` held: a film bonded to an
                 impermeable substrate at ``X = 0``, wetted on top;
``SPHERE``       a sphere with radial equilibrium, ``mu = mu_lat(J; lam_t) - Omega sigma_rr``;
``CYLINDER``     a long cylinder (generalised plane strain): radial equilibrium
                 and one uniform axial stretch ``lam_z`` from zero axial force,
                 carried as the extra unknown ``J[n]`` (residual ``R[n]`` = the
                 axial force), ``mu = mu_lat(J; sqrt(lam_t lam_z)) - Omega sigma_rr``.

Unknowns are the cell values ``J_i``; the residual of cell ``i`` is

    v_i (J_i - J_i^old) / dt + A_{i+1/2} F_{i+1/2} - A_{i-1/2} F_{i-1/2} = 0,

``v_i`` the dry cell volume (width for sheets, ``(X+^3 - X-^3)/3`` for the
sphere), ``A`` the face area (1, or ``X^2``), ``F`` the outward dry-frame flux
of ``J`` (``Omega`` times the nominal solvent flux). The flux is
``F = -M_face (mu_b - mu_a) / dX`` with the *Kirchhoff mean mobility*

    M_face = [Phi(J_b; l) - Phi(J_a; l)] / [mu_lat(J_b; l) - mu_lat(J_a; l)],

``Phi`` and ``mu_lat`` the closed-form Kirchhoff potential and chemical
potential of :mod:`hierarchy.constitutive` at lateral stretch ``l`` (the
sheet's ``lam``, the sphere's hoop stretch at the face). For the sheets
``mu = mu_lat`` exactly, so the flux is the exact Kirchhoff difference
``-(Phi_b - Phi_a)/dX``; for the sphere the non-local part ``-Omega sigma_rr``
rides on the same mobility. The exponential mobility law multiplies ``M_face``
by the mean of ``exp(beta phi)`` of the two sides (``consts.mobility_exponent = beta``); a
finite surface permeance (``consts.permeance = k_s / RT``) makes the wetted surface a
Robin face (:func:`robin_surface_potential`). Drained, the wetted surface is a Dirichlet value
``mu = mu_b`` at ``X = Xs``, with the surface ``J_s`` from
``mu_lat(J_s; l_s) = mu_b`` (for the sphere: the surface is traction free,
``sigma_rr = 0``, so ``mu = mu_lat`` there too).

Newton's method with a finite-difference dense Jacobian (the residual is
non-local through ``lam`` / ``r(X)`` / ``sigma_rr``; ``N <= ~200``), a damping
that keeps every ``J > 1`` in every iterate, and step halving on failure.
"""

from __future__ import annotations

from collections import namedtuple

import numba
import numpy as np

from .compiled_law import COMPILED as _LAW  # hierarchy.constitutive compiled by numba
from .compiled_law import (
    illinois_bracket, invalidate_stale_cache,
)

invalidate_stale_cache(__file__)  # kernels inline the law: drop them when it changes

_mixing_potential = _LAW["mixing_potential"]
_lat_mu = _LAW["lateral_chemical_potential"]
_lat_mu_dJ = _LAW["lateral_chemical_potential_dJ"]
_lat_phi = _LAW["lateral_kirchhoff_potential"]
_lat_deff = _LAW["lateral_effective_diffusivity"]
_mobility_factor = _LAW["mobility_factor"]

SHEET_FREE = 0
SHEET_BONDED = 1
SPHERE = 2
CYLINDER = 3

OK = 0
FAILED = 1

# record columns
REC_ABSORBED = 0  # int (J - J0) dV_dry (per dry area for sheets, per steradian for the sphere)
REC_INFLOW = 1  # time integral of the surface inflow, same measure
REC_SURFACE_J = 2
REC_STRETCH = 3  # sheet: lateral stretch lam; sphere: hoop stretch at the surface; cylinder: axial stretch
REC_CENTRE_J = 4  # J at X = 0 (extrapolated with zero slope)
REC_MIN_J = 5
REC_MAX_J = 6
REC_OUTER_RADIUS = 7  # sphere: current radius / sheet: current half thickness (dry-coordinate units)
N_REC = 8

# what residual reports besides R (its ``aux`` array)
AUX_SURFACE_J = 0  # J at the wetted surface
AUX_STRETCH = 1  # lateral stretch there (sheet: lam; sphere, cylinder: at the surface face)
AUX_INFLOW_RATE = 2  # surface inflow rate (dry-frame measure of REC_INFLOW)
AUX_SIZE = 3  # current outer radius / half thickness (dry-coordinate units)
N_AUX = 4

# counters
CNT_STEPS = 0
CNT_NEWTON = 1
CNT_REJECTED = 2
N_CNT = 3

# the solver settings of run, grouped (numba compiles and caches a namedtuple like a tuple)
SolverControl = namedtuple("SolverControl", "max_iter tol max_halvings order")
SolverControl.__doc__ = """Newton's iteration budget and tolerance (max ``|dJ|`` of the last
update), the step halvings allowed, the time scheme's order (1: backward Euler, 2: BDF2)."""


@numba.njit(cache=True)
def surface_swelling(mu_b, guess, chi, G, RT, omega, lam):
    """``J`` with ``mu_lat(J; lam) = mu_b``: safeguarded Newton on a bracket."""
    lo = 1.0 + 1e-13
    hi = 1e7
    J = guess if guess > lo else 1.5
    for _ in range(200):
        f = _lat_mu(J, chi, G, RT, omega, lam) - mu_b
        if f > 0.0:
            hi = min(hi, J)
        else:
            lo = max(lo, J)
        df = _lat_mu_dJ(J, chi, G, RT, omega, lam)
        step = f / df if df > 0.0 else 0.0
        Jn = J - step
        if df <= 0.0 or not (lo < Jn < hi):
            Jn = 0.5 * (lo + hi) if hi < 1e7 else 1.0 + 2.0 * (J - 1.0)
        if abs(Jn - J) <= 1e-14 * Jn:
            return Jn
        J = Jn
    return J


@numba.njit(cache=True)
def _mean_mobility(Ja, Jb, l, chi, G, RT, omega, D):
    """Kirchhoff mean mobility between states ``Ja`` and ``Jb`` at lateral stretch ``l``."""
    dmu = _lat_mu(Jb, chi, G, RT, omega, l) - _lat_mu(Ja, chi, G, RT, omega, l)
    if abs(Jb - Ja) < 1e-9 * (Ja - 1.0) or dmu == 0.0:
        Jm = 0.5 * (Ja + Jb)
        return _lat_deff(Jm, chi, G, RT, omega, l, D) / _lat_mu_dJ(Jm, chi, G, RT, omega, l)
    return (_lat_phi(Jb, chi, G, RT, omega, l, D) - _lat_phi(Ja, chi, G, RT, omega, l, D)) / dmu


@numba.njit(cache=True)
def _face_factor(Ja, Jb, beta):
    """Mean of ``exp(beta phi)`` of the face's two sides (1 for the Hong law, as fv1d)."""
    if beta == 0.0:
        return 1.0
    return 0.5 * (_mobility_factor(Ja, beta) + _mobility_factor(Jb, beta))


@numba.njit(cache=True)
def robin_surface_potential(mu_c, J_c, mu_b, dX, l_s, kRT, chi, G, RT, omega, D, beta, Js_guess):
    """Surface potential ``mu_s`` of a wetted face with permeance (docs/theory.md,
    "Surface permeance"): the half-cell flux ``M (mu_s - mu_c) / dX`` (Kirchhoff
    mean mobility times the face factor) equals the inflow per dry area
    ``l_s^2 (k_s/RT) (mu_b - mu_s)``, ``l_s^2`` the current-over-dry area of the
    surface. ``h(mu_s)`` changes sign between ``mu_c`` and ``mu_b``: Illinois
    false position. Returns ``(mu_s, J_s)``."""
    lo, hi = mu_c, mu_b
    if lo == hi:
        return mu_b, surface_swelling(mu_b, Js_guess, chi, G, RT, omega, l_s)
    sign = 1.0 if hi > lo else -1.0
    Js = Js_guess
    h_lo = -l_s * l_s * kRT * (mu_b - lo) * sign
    Js = surface_swelling(hi, Js, chi, G, RT, omega, l_s)
    h_hi = (_mean_mobility(J_c, Js, l_s, chi, G, RT, omega, D) * _face_factor(J_c, Js, beta)
            * (hi - mu_c) / dX) * sign
    mu = hi
    side = 0
    for _ in range(200):
        mu = hi - h_hi * (hi - lo) / (h_hi - h_lo)
        Js = surface_swelling(mu, Js, chi, G, RT, omega, l_s)
        h = (_mean_mobility(J_c, Js, l_s, chi, G, RT, omega, D) * _face_factor(J_c, Js, beta) * (mu - mu_c) / dX
             - l_s * l_s * kRT * (mu_b - mu)) * sign
        if abs(hi - lo) <= 1e-13 * (abs(mu_b - mu_c) + 1e-300) or h == 0.0:
            break
        # h > 0 towards mu_b: ``hi`` is the positive end of the bracket
        hi, h_hi, lo, h_lo, side = illinois_bracket(mu, h, hi, h_hi, lo, h_lo, side)
    return mu, Js


@numba.njit(cache=True)
def residual(geometry, J, Jold, dt, xf, xc, consts, mu_b, Js_guess, R, aux, alpha=1.0):
    """Fill ``R``; ``aux`` receives the ``AUX_*`` values (J_s, stretch, surface inflow rate, outer size).

    Storage term ``v (alpha J - Jold) / dt``: backward Euler with ``alpha = 1``
    and ``Jold = J^n``; variable-step BDF2 with ``alpha = (1+2w)/(1+w)`` and
    ``Jold = (1+w) J^n - w^2/(1+w) J^(n-1)``, ``w = dt_n / dt_(n-1)``."""
    chi, G, RT, omega, l0, D = consts.chi, consts.G, consts.RT, consts.omega, consts.l0, consts.D
    # model forms (reduced.compiled_law.KernelConstants): the mobility exponent, and k_s / RT of the wetted
    # surface (inf: drained)
    beta, kRT = consts.mobility_exponent, consts.permeance
    n = xc.size  # cells; a long cylinder has one more unknown, its axial stretch J[n]
    Xs = xf[n]
    mu = np.empty(n)
    lface = np.empty(n + 1)  # lateral stretch at faces
    if geometry == SPHERE:
        # kinematics: r^3 = int 3 J X^2 dX; stretches at centres
        r3f = np.empty(n + 1)
        r3f[0] = 0.0
        lr = np.empty(n)
        rc = np.empty(n)
        for i in range(n):
            r3f[i + 1] = r3f[i] + J[i] * (xf[i + 1] ** 3 - xf[i] ** 3)
            rc3 = r3f[i] + J[i] * (xc[i] ** 3 - xf[i] ** 3)
            rc[i] = rc3 ** (1.0 / 3.0)
            lt = rc[i] / xc[i]
            lr[i] = J[i] / (lt * lt)
        for i in range(1, n + 1):
            lface[i] = r3f[i] ** (1.0 / 3.0) / xf[i]
        lface[0] = lface[1]
        # radial equilibrium: sigma_rr(X) = int_X^Xs 2G (lr^2 - lt^2) lr / (J r) dX'
        tail = 0.0
        for i in range(n - 1, -1, -1):
            lt = rc[i] / xc[i]
            g = 2.0 * G * (lr[i] * lr[i] - lt * lt) * lr[i] / (J[i] * rc[i])
            sigma = tail + g * (xf[i + 1] - xc[i])
            tail += g * (xf[i + 1] - xf[i])
            pressure = G * (lr[i] * lr[i] - 1.0) / J[i] - sigma
            mu[i] = RT * _mixing_potential(J[i], chi) + omega * pressure
        lam_s = lface[n]
        size = r3f[n] ** (1.0 / 3.0)
    elif geometry == CYLINDER:
        # long cylinder, generalised plane strain: uniform axial stretch lz = J[n]
        lz = J[n]
        r2f = np.empty(n + 1)
        r2f[0] = 0.0
        lr = np.empty(n)
        rc = np.empty(n)
        for i in range(n):
            r2f[i + 1] = r2f[i] + J[i] * (xf[i + 1] ** 2 - xf[i] ** 2) / lz
            rc[i] = np.sqrt(r2f[i] + J[i] * (xc[i] ** 2 - xf[i] ** 2) / lz)
            lt = rc[i] / xc[i]
            lr[i] = J[i] / (lt * lz)
        # lateral stretch of the constrained-layer functions: l^2 = lam_t lam_z
        for i in range(1, n + 1):
            lface[i] = np.sqrt(np.sqrt(r2f[i]) / xf[i] * lz)
        lface[0] = lface[1]
        # radial equilibrium d sigma_rr/dr + (sigma_rr - sigma_tt)/r = 0, sigma_rr(surface) = 0;
        # zero axial force int sigma_zz r dr = 0 is the extra equation for lz
        tail = 0.0
        force = 0.0
        for i in range(n - 1, -1, -1):
            lt = rc[i] / xc[i]
            g = G * (lr[i] * lr[i] - lt * lt) * lr[i] / (J[i] * rc[i])
            sigma = tail + g * (xf[i + 1] - xc[i])
            tail += g * (xf[i + 1] - xf[i])
            pressure = G * (lr[i] * lr[i] - 1.0) / J[i] - sigma
            mu[i] = RT * _mixing_potential(J[i], chi) + omega * pressure
            szz = G * (lz * lz - lr[i] * lr[i]) / J[i] + sigma
            force += szz * rc[i] * lr[i] * (xf[i + 1] - xf[i])
        R[n] = force / (G * Xs * Xs)
        lam_s = lface[n]
        size = np.sqrt(r2f[n])
    else:
        if geometry == SHEET_FREE:
            m2 = 0.0
            for i in range(n):
                m2 += (xf[i + 1] - xf[i]) * J[i] * J[i]
            lam = (m2 / Xs) ** (1.0 / 6.0)
        else:
            lam = l0
        for i in range(n):
            mu[i] = _lat_mu(J[i], chi, G, RT, omega, lam)
        for i in range(n + 1):
            lface[i] = lam
        lam_s = lam
        size = 0.0
        for i in range(n):
            size += (xf[i + 1] - xf[i]) * J[i]
        size /= lam * lam
    if kRT == np.inf:
        mu_s = mu_b
        Js = surface_swelling(mu_b, Js_guess, chi, G, RT, omega, lam_s)
    else:
        mu_s, Js = robin_surface_potential(mu[n - 1], J[n - 1], mu_b, Xs - xc[n - 1], lam_s, kRT, chi, G, RT,
                                           omega, D, beta, Js_guess)
    # fluxes (outward) times face areas
    flux = np.zeros(n + 1)
    for i in range(n - 1):
        l = lface[i + 1]
        M = _mean_mobility(J[i], J[i + 1], l, chi, G, RT, omega, D) * _face_factor(J[i], J[i + 1], beta)
        area = _face_area(geometry, xf[i + 1])
        flux[i + 1] = -area * M * (mu[i + 1] - mu[i]) / (xc[i + 1] - xc[i])
    M = _mean_mobility(J[n - 1], Js, lam_s, chi, G, RT, omega, D) * _face_factor(J[n - 1], Js, beta)
    area = _face_area(geometry, Xs)
    flux[n] = -area * M * (mu_s - mu[n - 1]) / (Xs - xc[n - 1])
    for i in range(n):
        v = _cell_volume(geometry, xf[i], xf[i + 1])
        R[i] = v * (alpha * J[i] - Jold[i]) / dt + flux[i + 1] - flux[i]
    aux[AUX_SURFACE_J] = Js
    aux[AUX_STRETCH] = lam_s
    aux[AUX_INFLOW_RATE] = -flux[n]
    aux[AUX_SIZE] = size


@numba.njit(cache=True)
def _face_area(geometry, x):
    """Face area per unit solid angle / radian / lateral area."""
    if geometry == SPHERE:
        return x * x
    if geometry == CYLINDER:
        return x
    return 1.0


@numba.njit(cache=True)
def _cell_volume(geometry, a, b):
    if geometry == SPHERE:
        return (b ** 3 - a ** 3) / 3.0
    if geometry == CYLINDER:
        return 0.5 * (b * b - a * a)
    return b - a


@numba.njit(cache=True)
def newton_step(geometry, Jold, dt, xf, xc, consts, mu_b, Js_guess, J, aux, max_iter, tol, alpha):
    """Backward-Euler step from ``Jold`` over ``dt``; ``J`` holds the initial
    guess and receives the solution. Returns the iteration count or -1."""
    n = J.size
    R = np.empty(n)
    Rp = np.empty(n)
    Jac = np.empty((n, n))
    auxp = np.empty(N_AUX)
    Jp = np.empty(n)
    for it in range(max_iter):
        residual(geometry, J, Jold, dt, xf, xc, consts, mu_b, Js_guess, R, aux, alpha)
        for j in range(n):
            for k in range(n):
                Jp[k] = J[k]
            eps = 1e-7 * (J[j] - 1.0) + 1e-12
            Jp[j] = J[j] + eps
            residual(geometry, Jp, Jold, dt, xf, xc, consts, mu_b, aux[AUX_SURFACE_J], Rp, auxp, alpha)
            for k in range(n):
                Jac[k, j] = (Rp[k] - R[k]) / eps
        delta = np.linalg.solve(Jac, -R)
        # damping: every J stays above the dry singularity (J > 1) in every iterate
        scale = 1.0
        for k in range(n):
            if J[k] + scale * delta[k] <= 1.0 + 0.1 * (J[k] - 1.0):
                scale = min(scale, 0.9 * (J[k] - 1.0) / (-delta[k]))
        worst = 0.0
        for k in range(n):
            J[k] += scale * delta[k]
            worst = max(worst, abs(scale * delta[k]))
        if not np.isfinite(worst):
            return -1
        if worst < tol and scale == 1.0:
            residual(geometry, J, Jold, dt, xf, xc, consts, mu_b, Js_guess, R, aux, alpha)
            return it + 1
    return -1


@numba.njit(cache=True)
def run(geometry, J, times, xf, xc, consts, mu_b, J0, solver, records, counters):
    """March ``J`` through ``times`` (``times[0]`` = initial time); at every time
    fill a row of ``records``. ``solver``: a :data:`SolverControl`; its ``order``
    1: backward Euler; 2: variable-step BDF2 (backward Euler for the first
    step). The inflow volume is integrated with the same formula as the storage
    term, so absorbed = inflow to round-off. Returns (status, index of the last
    time reached)."""
    max_iter, tol, max_halvings, order = solver
    n = J.size
    aux = np.zeros(N_AUX)
    Jhist = J.copy()
    Jprev = J.copy()
    Jtrial = J.copy()
    Js_guess = 1.5
    residual(geometry, J, Jhist, 1.0, xf, xc, consts, mu_b, Js_guess, np.empty(n), aux, 1.0)
    Js_guess = aux[AUX_SURFACE_J]
    inflow = 0.0
    inflow_prev = 0.0
    h_prev = -1.0  # no previous step yet
    _record(geometry, J, xf, xc, J0, aux, inflow, records, 0)
    for k in range(times.size - 1):
        t = times[k]
        target = times[k + 1]
        h = target - t
        halvings = 0
        while t < target * (1.0 - 1e-14):
            h = min(h, target - t)
            if order == 2 and h_prev > 0.0:
                w = h / h_prev
                alpha = (1.0 + 2.0 * w) / (1.0 + w)
                b = 1.0 + w
                c = w * w / (1.0 + w)
            else:
                alpha = 1.0
                b = 1.0
                c = 0.0
            for m in range(n):
                Jhist[m] = b * J[m] - c * Jprev[m]
                Jtrial[m] = J[m]
            its = newton_step(geometry, Jhist, h, xf, xc, consts, mu_b, Js_guess, Jtrial, aux, max_iter, tol, alpha)
            if its < 0:
                counters[CNT_REJECTED] += 1
                halvings += 1
                if halvings > max_halvings:
                    return FAILED, k
                h *= 0.5
                continue
            counters[CNT_STEPS] += 1
            counters[CNT_NEWTON] += its
            for m in range(n):
                Jprev[m] = J[m]
                J[m] = Jtrial[m]
            Js_guess = aux[AUX_SURFACE_J]
            new_inflow = (b * inflow - c * inflow_prev + h * aux[AUX_INFLOW_RATE]) / alpha
            inflow_prev = inflow
            inflow = new_inflow
            t += h
            h_prev = h
            h = min(2.0 * h, target - t) if halvings > 0 else h
        _record(geometry, J, xf, xc, J0, aux, inflow, records, k + 1)
    return OK, times.size - 1


@numba.njit(cache=True)
def _record(geometry, J, xf, xc, J0, aux, inflow, records, k):
    n = xc.size
    absorbed = 0.0
    lo = J[0]
    hi = J[0]
    for i in range(n):
        v = _cell_volume(geometry, xf[i], xf[i + 1])
        absorbed += v * (J[i] - J0)
        lo = min(lo, J[i])
        hi = max(hi, J[i])
    records[k, REC_ABSORBED] = absorbed
    records[k, REC_INFLOW] = inflow
    records[k, REC_SURFACE_J] = aux[AUX_SURFACE_J]
    records[k, REC_STRETCH] = J[n] if geometry == CYLINDER else aux[AUX_STRETCH]
    # zero-slope parabola through the first two centres: J(0) = J_0 - (J_1 - J_0) x0^2 / (x1^2 - x0^2)
    x0 = xc[0]
    x1 = xc[1]
    records[k, REC_CENTRE_J] = J[0] - (J[1] - J[0]) * x0 * x0 / (x1 * x1 - x0 * x0)
    records[k, REC_MIN_J] = min(lo, aux[AUX_SURFACE_J])
    records[k, REC_MAX_J] = max(hi, aux[AUX_SURFACE_J])
    records[k, REC_OUTER_RADIUS] = aux[AUX_SIZE]
