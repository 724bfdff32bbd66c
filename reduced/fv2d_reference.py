"""Plain-numpy reference of the level-2 closure and finite-volume operator.

Written independently of :mod:`reduced.fv2d_kernels` (vectorised, dense) so
that tests can check the compiled kernels against it: the closure's lateral
stretches, the net inflow ``R(J)`` and the Newton matrix ``V - k dR/dJ``.
"""

from __future__ import annotations

import numpy as np

from hierarchy import constitutive as law

from .fv2d_grid import Grid
from .fv2d_kernels import SWOLLEN_STRAIN
from .fv2d_law import radial_kirchhoff_potential, radial_mobility


def _blend(e, swollen):
    x = np.clip((e - 0.5 * swollen) / (0.5 * swollen), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def closure(J: np.ndarray, grid: Grid, side_free: bool, J0: float, l0: float, swollen: float = SWOLLEN_STRAIN):
    """``(a_r, a_theta, A)`` per cell (flat, cell numbering) and the wall hoop strain.

    The large-strain correction is solved here by ``scipy.optimize.root``
    (Powell hybrid, dense) on ``delta = w (e - P(a, J)/(6G) - eps)``, not by
    the kernel's preconditioned fixed point. ``side_free`` is not used: the
    support is inside ``grid.W`` (the influence matrix of
    :mod:`reduced.fv2d_elastic`)."""
    from scipy.optimize import root

    nr, nz = grid.shape
    eps = np.log(J / J0) / 3.0
    rf = grid.rf[:, None]

    def strains(eigen):
        u_out = (eigen @ grid.W).reshape(nr, nz)  # entry i * nz + j: outer face of cell (i, j)
        u_in = np.vstack([np.zeros((1, nz)), u_out[:-1]])
        hoop = (u_in + u_out) / (rf[:-1] + rf[1:])
        radial = (u_out - u_in) / (rf[1:] - rf[:-1])
        a_t = np.empty(J.size)
        a_r = np.empty(J.size)
        a_t[grid.kmap] = l0 * np.exp(hoop)
        a_r[grid.kmap] = l0 * np.exp(radial)
        return a_r, a_t, u_out[-1] / grid.rf[-1]

    w = _blend(eps, swollen)
    active = w > 0

    def residual(d):
        delta = np.zeros(J.size)
        delta[active] = d
        a_r, a_t, _ = strains(eps + delta)
        a = np.sqrt(a_r * a_t)[active]
        e = np.log(a / l0)
        target = w[active] * (e - law.lateral_nominal_stress(J[active], 1.0, a) / 6.0 - eps[active])
        return d - target

    delta = np.zeros(J.size)
    if active.any():
        solution = root(residual, np.zeros(int(active.sum())), method="hybr", tol=1e-14)
        delta[active] = solution.x
    a_r, a_t, wall = strains(eps + delta)
    return a_r, a_t, a_r * a_t, wall


def _potential(J, direction, a_r, a, c):
    chi, G, RT, omega, _, D = c
    if direction == 0:
        return radial_kirchhoff_potential(J, chi, G, RT, omega, a_r, a, D), radial_mobility(J, chi, G, RT, omega, a_r, a, D)
    return (law.lateral_kirchhoff_potential(J, chi, G, RT, omega, a, D),
            law.lateral_effective_diffusivity(J, chi, G, RT, omega, a, D))


def operator(J: np.ndarray, grid: Grid, a_r: np.ndarray, A: np.ndarray, c, wet: bool, Jb: np.ndarray):
    """Net inflow ``R`` (per cell), its dense Jacobian ``dR/dJ`` and the boundary inflow."""
    n = J.size
    fa_r = 0.5 * (a_r[grid.fp] + a_r[grid.fq])
    fa = (A[grid.fp] * A[grid.fq]) ** 0.25
    # evaluate both directions' potentials and pick per face
    php = np.where(grid.fdir == 0, *(_potential(J[grid.fp], 0, fa_r, fa, c)[0], _potential(J[grid.fp], 1, fa_r, fa, c)[0]))
    phq = np.where(grid.fdir == 0, *(_potential(J[grid.fq], 0, fa_r, fa, c)[0], _potential(J[grid.fq], 1, fa_r, fa, c)[0]))
    mp = np.where(grid.fdir == 0, *(_potential(J[grid.fp], 0, fa_r, fa, c)[1], _potential(J[grid.fp], 1, fa_r, fa, c)[1]))
    mq = np.where(grid.fdir == 0, *(_potential(J[grid.fq], 0, fa_r, fa, c)[1], _potential(J[grid.fq], 1, fa_r, fa, c)[1]))
    F = grid.ftr * (php - phq)
    R = np.zeros(n)
    np.add.at(R, grid.fp, -F)
    np.add.at(R, grid.fq, F)
    dR = np.zeros((n, n))
    np.add.at(dR, (grid.fp, grid.fp), -grid.ftr * mp)
    np.add.at(dR, (grid.fp, grid.fq), grid.ftr * mq)
    np.add.at(dR, (grid.fq, grid.fq), -grid.ftr * mq)
    np.add.at(dR, (grid.fq, grid.fp), grid.ftr * mp)
    total = 0.0
    if wet and grid.bc.size:
        ba_r = a_r[grid.bc]
        ba = np.sqrt(A[grid.bc])
        ph_b = np.where(grid.bdir == 0, _potential(Jb, 0, ba_r, ba, c)[0], _potential(Jb, 1, ba_r, ba, c)[0])
        ph_k = np.where(grid.bdir == 0, _potential(J[grid.bc], 0, ba_r, ba, c)[0],
                        _potential(J[grid.bc], 1, ba_r, ba, c)[0])
        m_k = np.where(grid.bdir == 0, _potential(J[grid.bc], 0, ba_r, ba, c)[1],
                       _potential(J[grid.bc], 1, ba_r, ba, c)[1])
        Fb = grid.btr * (ph_b - ph_k)
        np.add.at(R, grid.bc, Fb)
        np.add.at(dR, (grid.bc, grid.bc), -grid.btr * m_k)
        total = float(Fb.sum())
    return R, dR, total
