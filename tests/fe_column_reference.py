"""A converged 1-D reference for the laterally constrained column (tests only).

The level-1 equation ``dJ/dt = d/dZ(l0^2 D_eff(J) f(J) dJ/dZ)`` in the
reference thickness coordinate (0 = wetted top), ``D_eff`` the constrained
layer's effective diffusivity and ``f = exp(beta phi)`` the mobility factor,
both from :mod:`hierarchy` (``Material.lateral_effective_diffusivity``,
``Material.mobility_factor``); wetted top: the drained ``J = J_lat(mu_ext)``
or the flux-limited ``int dJ/dt dZ = J0 k_s (mu_ext - mu(J_top))/RT`` (the
current top area equals the reference area in the constrained column);
``mu_ext`` ramped as the FE ramps it (J-linear, ``fullfe.boundary``).
Method of lines: vertex-centred finite volumes (second order, half cells at
the ends) on a grid graded towards the top, scipy's Radau with a banded
Jacobian pattern at rtol 1e-9. Independent of reduced/ (the level-1 code of
another branch) and of the FE; used by tests/test_fe_model_forms.py.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

from fullfe.boundary import ramp_fraction, ramp_time
from hierarchy.equilibrium import equilibrium_swelling


def column_reference(case, times, nodes=400, growth=1.01):
    """Top displacement and absorbed volume (m, m^3) of the constrained column at ``times``."""
    m = case.material
    H = case.sample.thickness
    area = np.pi * case.sample.radius ** 2
    J0, l0, RT = m.reference_swelling, m.reference_stretch, m.RT
    sizes = growth ** np.arange(nodes - 1)
    Z = np.concatenate([[0.0], np.cumsum(sizes)]) * H / sizes.sum()
    h = np.diff(Z)
    vol = np.concatenate([[h[0] / 2], (h[:-1] + h[1:]) / 2, [h[-1] / 2]])
    J_wet = equilibrium_swelling(m, "lateral")
    ramp = ramp_time(case)
    drained = m.drained_surface

    def J_ext(t):
        return J0 + (J_wet - J0) * ramp_fraction(t, ramp)

    def rhs(t, y):
        J = y
        if drained:
            J = np.concatenate([[J_ext(t)], y])
        Jm = 0.5 * (J[:-1] + J[1:])
        k = l0 * l0 * m.lateral_effective_diffusivity(Jm) * m.mobility_factor(Jm)
        flux = -k * np.diff(J) / h  # along +Z, into the body
        div = np.zeros_like(J)
        div[:-1] -= flux
        div[1:] += flux
        if not drained:
            mu_ext = m.lateral_chemical_potential(J_ext(t))
            div[0] += J0 * m.surface_permeance * (mu_ext - m.lateral_chemical_potential(J[0])) / RT
        dJ = div / vol
        return dJ[1:] if drained else dJ

    n = nodes - 1 if drained else nodes
    pattern = sp.diags([np.ones(n - 1), np.ones(n), np.ones(n - 1)], [-1, 0, 1])
    y0 = np.full(n, J0)
    t_eval = np.asarray(times, dtype=float)
    stops = sorted({0.0, *([ramp] if ramp < t_eval[-1] else []), *t_eval})
    u, absorbed, y = [], [], y0
    out = {}
    for a, b in zip(stops[:-1], stops[1:]):  # restart at the ramp's kink
        sol = solve_ivp(rhs, (a, b), y, method="Radau", rtol=1e-9, atol=1e-12 * J0, jac_sparsity=pattern)
        y = sol.y[:, -1]
        out[b] = y
    for t in t_eval:
        J = out[t]
        if drained:
            J = np.concatenate([[J_ext(t)], J])
        excess = float(np.sum((J - J0) * vol))
        u.append(excess / J0)
        absorbed.append(excess / J0 * area)
    return np.array(u), np.array(absorbed)
