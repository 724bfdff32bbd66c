"""Plain-numpy reference of the level-2 closure and finite-volume operator.

Written independently of :mod:`reduced.fv2d_kernels` (vectorised, dense) so
that tests can check the compiled kernels against it: the closure's lateral
stretches, the net inflow ``R(J)`` and the Newton matrix ``V - k dR/dJ``.
"""

from __future__ import annotations

import numpy as np

from hierarchy import constitutive as law
from hierarchy.material import C_CHI, C_D, C_G, C_OMEGA, C_RT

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
    chi, G, RT, omega, D = c[C_CHI], c[C_G], c[C_RT], c[C_OMEGA], c[C_D]
    if direction == 0:
        return radial_kirchhoff_potential(J, chi, G, RT, omega, a_r, a, D), radial_mobility(J, chi, G, RT, omega, a_r, a, D)
    return (law.lateral_kirchhoff_potential(J, chi, G, RT, omega, a, D),
            law.lateral_effective_diffusivity(J, chi, G, RT, omega, a, D))


def operator(J: np.ndarray, grid: Grid, a_r: np.ndarray, A: np.ndarray, c, wet: bool, Jb: np.ndarray):
    """Net inflow ``R`` (per cell), its dense Jacobian ``dR/dJ`` and the boundary inflow."""
    n = J.size
    fa_r = 0.5 * (a_r[grid.face_inner_cell] + a_r[grid.face_outer_cell])
    fa = (A[grid.face_inner_cell] * A[grid.face_outer_cell]) ** 0.25
    # evaluate both directions' potentials and pick per face
    php = np.where(grid.face_direction == 0, *(_potential(J[grid.face_inner_cell], 0, fa_r, fa, c)[0], _potential(J[grid.face_inner_cell], 1, fa_r, fa, c)[0]))
    phq = np.where(grid.face_direction == 0, *(_potential(J[grid.face_outer_cell], 0, fa_r, fa, c)[0], _potential(J[grid.face_outer_cell], 1, fa_r, fa, c)[0]))
    mp = np.where(grid.face_direction == 0, *(_potential(J[grid.face_inner_cell], 0, fa_r, fa, c)[1], _potential(J[grid.face_inner_cell], 1, fa_r, fa, c)[1]))
    mq = np.where(grid.face_direction == 0, *(_potential(J[grid.face_outer_cell], 0, fa_r, fa, c)[1], _potential(J[grid.face_outer_cell], 1, fa_r, fa, c)[1]))
    F = grid.face_transmissibility * (php - phq)
    R = np.zeros(n)
    np.add.at(R, grid.face_inner_cell, -F)
    np.add.at(R, grid.face_outer_cell, F)
    dR = np.zeros((n, n))
    np.add.at(dR, (grid.face_inner_cell, grid.face_inner_cell), -grid.face_transmissibility * mp)
    np.add.at(dR, (grid.face_inner_cell, grid.face_outer_cell), grid.face_transmissibility * mq)
    np.add.at(dR, (grid.face_outer_cell, grid.face_outer_cell), -grid.face_transmissibility * mq)
    np.add.at(dR, (grid.face_outer_cell, grid.face_inner_cell), grid.face_transmissibility * mp)
    total = 0.0
    if wet and grid.boundary_cell.size:
        ba_r = a_r[grid.boundary_cell]
        ba = np.sqrt(A[grid.boundary_cell])
        ph_b = np.where(grid.boundary_direction == 0, _potential(Jb, 0, ba_r, ba, c)[0], _potential(Jb, 1, ba_r, ba, c)[0])
        ph_k = np.where(grid.boundary_direction == 0, _potential(J[grid.boundary_cell], 0, ba_r, ba, c)[0],
                        _potential(J[grid.boundary_cell], 1, ba_r, ba, c)[0])
        m_k = np.where(grid.boundary_direction == 0, _potential(J[grid.boundary_cell], 0, ba_r, ba, c)[1],
                       _potential(J[grid.boundary_cell], 1, ba_r, ba, c)[1])
        Fb = grid.boundary_transmissibility * (ph_b - ph_k)
        np.add.at(R, grid.boundary_cell, Fb)
        np.add.at(dR, (grid.boundary_cell, grid.boundary_cell), -grid.boundary_transmissibility * m_k)
        total = float(Fb.sum())
    return R, dR, total
