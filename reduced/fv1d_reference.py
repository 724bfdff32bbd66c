"""Plain-numpy reference of the fv1d kernels, written independently of
:mod:`reduced.fv1d_kernels` (vectorised differences, scipy's banded solver)
so that tests can compare the compiled code against it.

Only what a test needs: the residual ``R(J)``, one TR-BDF2 step with its error
estimate, and a fixed-step march for the insulated / wetted column.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_banded

from hierarchy import constitutive as law
from hierarchy.material import C_CHI, C_D, C_G, C_L0, C_OMEGA, C_RT

_MATERIAL = (C_CHI, C_G, C_RT, C_OMEGA, C_L0, C_D)  # the law's argument order


def _material(constants):
    """``chi, G, RT, omega, l0, D`` read by name from a constants array (the kernels' layout)."""
    return tuple(constants[k] for k in _MATERIAL)

GAMMA = 2.0 - math.sqrt(2.0)


def residual(J, widths, constants, wet, J_b):
    """``R = F_in - F_out`` per cell and the top inflow ``F_top``."""
    chi, G, RT, omega, l0, D = _material(constants)
    phi = law.lateral_kirchhoff_potential(J, chi, G, RT, omega, l0, D)
    centres = np.cumsum(widths) - 0.5 * widths
    flux = np.zeros(J.size + 1)  # downward flux through faces 0..n
    flux[1:-1] = l0 ** 2 * -np.diff(phi) / np.diff(centres)
    if wet:
        phi_b = law.lateral_kirchhoff_potential(J_b, chi, G, RT, omega, l0, D)
        flux[0] = l0 ** 2 * (phi_b - phi[0]) / (0.5 * widths[0])
    return flux[:-1] - flux[1:], flux[0]


def jacobian_banded(J, widths, constants, wet):
    """``dR/dJ`` in the (3, n) layout of :func:`scipy.linalg.solve_banded`."""
    chi, G, RT, omega, l0, D = _material(constants)
    deff = law.lateral_effective_diffusivity(J, chi, G, RT, omega, l0, D)
    centres = np.cumsum(widths) - 0.5 * widths
    conductance = l0 ** 2 / np.diff(centres)  # per interior face
    band = np.zeros((3, J.size))
    band[0, 1:] = conductance * deff[1:]  # dR_i/dJ_{i+1}
    band[2, :-1] = conductance * deff[:-1]  # dR_{i+1}/dJ_i
    band[1, :-1] -= conductance * deff[:-1]
    band[1, 1:] -= conductance * deff[1:]
    if wet:
        band[1, 0] -= l0 ** 2 * deff[0] / (0.5 * widths[0])
    return band


def _newton(J_guess, rhs, k, widths, constants, wet, J_b, tol=1e-12):
    J = J_guess.copy()
    for _ in range(50):
        R, _ = residual(J, widths, constants, wet, J_b)
        G = widths * J - k * R - rhs
        band = -k * jacobian_banded(J, widths, constants, wet)
        band[1] += widths
        delta = solve_banded((1, 1), band, -G)
        J = J + delta
        if np.max(np.abs(delta)) < tol:
            return J
    raise RuntimeError("reference Newton did not converge")


def trbdf2_step(J, dt, widths, constants, wet, J_b):
    """One TR-BDF2 step (constant boundary value); returns ``(J_new, estimate)``."""
    R_n, _ = residual(J, widths, constants, wet, J_b)
    k1 = 0.5 * GAMMA * dt
    J_g = _newton(J, widths * J + k1 * R_n, k1, widths, constants, wet, J_b)
    a = 1.0 / (GAMMA * (2.0 - GAMMA))
    b = -((1.0 - GAMMA) ** 2) / (GAMMA * (2.0 - GAMMA))
    c = (1.0 - GAMMA) / (2.0 - GAMMA)
    J_1 = _newton(J_g, widths * (a * J_g + b * J), c * dt, widths, constants, wet, J_b)
    f_n = R_n / widths
    f_g = residual(J_g, widths, constants, wet, J_b)[0] / widths
    f_1 = residual(J_1, widths, constants, wet, J_b)[0] / widths
    C = (-3.0 * GAMMA ** 2 + 4.0 * GAMMA - 2.0) / (12.0 * (2.0 - GAMMA))
    estimate = 2.0 * C * dt * (f_n / GAMMA - f_g / (GAMMA * (1.0 - GAMMA)) + f_1 / (1.0 - GAMMA))
    return J_1, estimate


def march(J, dt, steps, widths, constants, wet, J_b):
    """``steps`` fixed TR-BDF2 steps."""
    for _ in range(steps):
        J, _ = trbdf2_step(J, dt, widths, constants, wet, J_b)
    return J
