"""Constitutive functions for the level-2 kernels, compiled by numba.

Nothing of ``mu(J)`` is re-derived here: the functions of
:mod:`hierarchy.constitutive` are re-bound to a namespace whose names point at
compiled callees and compiled with ``numba.njit(cache=True)`` (by
:mod:`reduced.compiled_law`, shared with level 1; the bytecode is that of
``hierarchy/constitutive.py``).

The level-2 closure (docs/parts/fv2d.md) gives every cell a deformation
``F = diag(a_r, a_theta, lam)`` with area stretch ``A = a_r a_theta`` and
``lam = J / A``; ``P_zz = 0`` makes the pressure ``G (lam^2 - 1)/J``, which is
``hierarchy.constitutive.lateral_pressure(J, G, a)`` with ``a = sqrt(A)``. So
every ``lateral_*`` function of the constitutive core, called with ``l0``
replaced by the local ``a``, is the closure's chemical potential, its
J-derivative at fixed ``A`` and the axial (``C^-1_zz = A^2/J^2``) effective
diffusivity and Kirchhoff potential.

The radial flux needs ``C^-1_rr = 1/a_r^2`` instead; its mobility and
Kirchhoff potential are the two small functions below (plain arithmetic, so
they too run vectorised in numpy and compiled in numba; a test checks the
closed-form antiderivative against quadrature of the mobility).
"""

from __future__ import annotations

import types

import numba
import numpy as np

from hierarchy import constitutive as _law


def radial_mobility(J, chi, G, RT, omega, a_r, a, D):
    """``dPhi_r/dJ = D (J - 1)/(RT a_r^2) dmu/dJ|_A`` (m^2/s): the radial
    effective diffusivity (dry frame) of a cell with radial stretch ``a_r`` and
    area stretch ``A = a^2``."""
    return D * (J - 1.0) / (RT * a_r * a_r) * lateral_chemical_potential_dJ(J, chi, G, RT, omega, a)


def radial_kirchhoff_potential(J, chi, G, RT, omega, a_r, a, D):
    """Closed-form antiderivative in ``J`` of :func:`radial_mobility` (m^2/s),
    up to a constant (only differences at equal ``a_r, a`` are used):

    ``(D/a_r^2) [ -1/J + 2 chi (1/J - 1/(2 J^2)) + g ((J^2/2 - J)/a^4 + ln J + 1/J) ]``,
    ``g = Omega G / RT``.
    """
    g = omega * G / RT
    a4 = a ** 4
    mixing = -1.0 / J + 2.0 * chi * (1.0 / J - 0.5 / (J * J))
    elastic = g * ((0.5 * J * J - J) / a4 + np.log(J) + 1.0 / J)
    return D / (a_r * a_r) * (mixing + elastic)


def _compile():
    """The compiled core (shared with every compiled model) plus the two radial
    functions, compiled against it."""
    from .compiled_law import COMPILED as core

    compiled = dict(core)
    own = {"np": np, "__name__": __name__, "lateral_chemical_potential_dJ": core["lateral_chemical_potential_dJ"]}
    for fn in (radial_mobility, radial_kirchhoff_potential):
        rebound = types.FunctionType(fn.__code__, own, fn.__name__)
        rebound.__qualname__ = "compiled_" + fn.__qualname__
        compiled[fn.__name__] = numba.njit(cache=True)(rebound)
    return compiled


# numpy versions of the callee the radial functions use (module globals)
lateral_chemical_potential_dJ = _law.lateral_chemical_potential_dJ

COMPILED = _compile()

c_lateral_chemical_potential = COMPILED["lateral_chemical_potential"]
c_lateral_nominal_stress = COMPILED["lateral_nominal_stress"]
c_lateral_nominal_stress_dlna = COMPILED["lateral_nominal_stress_dlna"]
c_lateral_chemical_potential_dJ = COMPILED["lateral_chemical_potential_dJ"]
c_lateral_effective_diffusivity = COMPILED["lateral_effective_diffusivity"]
c_lateral_kirchhoff_potential = COMPILED["lateral_kirchhoff_potential"]
c_radial_mobility = COMPILED["radial_mobility"]
c_radial_kirchhoff_potential = COMPILED["radial_kirchhoff_potential"]
