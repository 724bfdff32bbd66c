"""The constitutive core against closed forms and its own derivatives."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import root

from hierarchy import constitutive as law
from hierarchy.case import read_case
from hierarchy.equilibrium import equilibrium_swelling, fit_chi
from hierarchy.material import Material

PUBLISHED = read_case("seed-disc").material


def material(chi, G, J0):
    return PUBLISHED.with_changes(chi=chi, shear_modulus=G, reference_swelling=J0, name="hypothesis")


def test_reference_state_is_stress_free_and_at_mu0():
    m = PUBLISHED
    J0, l0 = m.reference_swelling, m.reference_stretch
    # the free-swelling pressure and the constrained-layer pressure coincide at J0 (P = 0 both ways)
    assert law.lateral_pressure(J0, m.shear_modulus, l0) == pytest.approx(law.free_swelling_pressure(J0, m.shear_modulus), rel=1e-10)  # cancellation in lam - 1/lam
    F = np.eye(3) * l0
    P = law.nominal_stress(F, law.free_swelling_pressure(J0, m.shear_modulus), m.shear_modulus)
    assert np.max(np.abs(P)) < 1e-9 * m.shear_modulus
    assert m.free_chemical_potential(J0) == pytest.approx(m.reference_chemical_potential, rel=1e-13)
    assert m.lateral_chemical_potential(J0) == pytest.approx(m.reference_chemical_potential, rel=1e-13)
    # the u-mu stress at mu0 vanishes in the reference state too
    P = law.u_mu_nominal_stress(F, m.reference_chemical_potential, m.chi, m.shear_modulus, m.RT, m.molar_volume)
    assert np.max(np.abs(P)) < 1e-8 * m.shear_modulus
    assert m.reference_concentration == pytest.approx(22.8, abs=0.1)  # paper: c0 ~ 23 mol/m^3
    assert m.reference_chemical_potential == pytest.approx(-1.1e4, rel=0.1)  # DESIGN: mu0 ~ -11 kJ/mol


def test_u_mu_stress_is_the_derivative_of_the_free_energy():
    m = PUBLISHED
    rng = np.random.default_rng(1)
    F = np.eye(3) * 1.2 + 0.05 * rng.standard_normal((3, 3))
    mu = -300.0
    args = (m.chi, m.shear_modulus, m.RT, m.molar_volume)
    P = law.u_mu_nominal_stress(F, mu, *args)
    h = 1e-6
    numeric = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            dF = np.zeros((3, 3)); dF[i, j] = h
            numeric[i, j] = (law.u_mu_free_energy(F + dF, mu, *args) - law.u_mu_free_energy(F - dF, mu, *args)) / (2 * h)
    np.testing.assert_allclose(P, numeric, rtol=1e-6, atol=1e-6 * m.shear_modulus)


def test_derivatives_and_kirchhoff_potential():
    m = PUBLISHED
    J = np.linspace(1.01, 9.0, 50)
    h = 1e-6
    c = m.constants()
    dmu = (m.lateral_chemical_potential(J + h) - m.lateral_chemical_potential(J - h)) / (2 * h)
    np.testing.assert_allclose(law.lateral_chemical_potential_dJ(J, *c[:5]), dmu, rtol=1e-6)
    dphi = (m.lateral_kirchhoff_potential(J + h) - m.lateral_kirchhoff_potential(J - h)) / (2 * h)
    np.testing.assert_allclose(dphi, m.lateral_effective_diffusivity(J), rtol=1e-6)
    assert abs(m.lateral_kirchhoff_potential(m.reference_swelling)) < 1e-12 * m.diffusivity  # l0**3 == J0 to rounding
    dmu_free = (m.free_chemical_potential(J + h) - m.free_chemical_potential(J - h)) / (2 * h)
    np.testing.assert_allclose(law.free_chemical_potential_dJ(J, m.chi, m.shear_modulus, m.RT, m.molar_volume), dmu_free, rtol=1e-6)
    d2 = (law.volumetric_energy_dJ(J + h, 0.0, *c[[0, 2, 3]]) - law.volumetric_energy_dJ(J - h, 0.0, *c[[0, 2, 3]])) / (2 * h)
    np.testing.assert_allclose(law.volumetric_energy_dJ2(J, *c[[0, 2, 3]]), d2, rtol=1e-6)


def test_effective_diffusivity_limits():
    m = PUBLISHED
    # near the dry state the mobility does not degenerate: D_eff -> D l0^4 / J^2 -> D
    assert m.lateral_effective_diffusivity(1.0 + 1e-9) == pytest.approx(m.diffusivity * m.reference_stretch ** 4, rel=1e-6)
    # docs/theory.md, "Numerical hazards": D_eff falls by about 365x between J0 and the constrained J_eq
    J_lat = equilibrium_swelling(m, "lateral")
    ratio = m.lateral_effective_diffusivity(m.reference_swelling) / m.lateral_effective_diffusivity(J_lat)
    assert ratio == pytest.approx(365, rel=0.01)


def test_published_equilibria_and_calibration():
    m = PUBLISHED
    assert equilibrium_swelling(m, "free") == pytest.approx(9.708, abs=1e-3)
    assert equilibrium_swelling(m, "lateral") == pytest.approx(3.835, abs=1e-3)
    chi = fit_chi(m, 2.71, "free")
    assert chi == pytest.approx(0.661, abs=1e-3)
    assert equilibrium_swelling(m.with_changes(chi=chi), "free") == pytest.approx(2.71, rel=1e-12)
    chi_lat = fit_chi(m, 2.0, "lateral")
    assert equilibrium_swelling(m.with_changes(chi=chi_lat), "lateral") == pytest.approx(2.0, rel=1e-12)


def _independent_free(m: Material, guess_stretch):
    """Stretch and pressure as two unknowns: mu = 0 and P = G(l - 1/l) - p l^2 = 0."""
    def residual(x):
        lam, p_scaled = x
        J = lam ** 3
        p = p_scaled * m.shear_modulus
        mu = law.chemical_potential(J, p, m.chi, m.RT, m.molar_volume) / m.RT
        stress = (m.shear_modulus * (lam - 1 / lam) - p * lam ** 2) / m.shear_modulus
        return [mu, stress]

    sol = root(residual, [guess_stretch, 0.0], method="hybr", options={"xtol": 1e-14})
    return sol.x[0] ** 3, sol.success


def _independent_lateral(m: Material, guess_stretch):
    l0 = m.reference_stretch

    def residual(x):
        lam, p_scaled = x
        J = l0 ** 2 * lam
        p = p_scaled * m.shear_modulus
        mu = law.chemical_potential(J, p, m.chi, m.RT, m.molar_volume) / m.RT
        stress = (m.shear_modulus * (lam - 1 / lam) - p * J / lam) / m.shear_modulus
        return [mu, stress]

    sol = root(residual, [guess_stretch, 0.0], method="hybr", options={"xtol": 1e-14})
    return l0 ** 2 * sol.x[0], sol.success


@settings(max_examples=150, deadline=None)
@given(
    chi=st.floats(0.0, 1.2),
    log_G=st.floats(np.log10(1e3), np.log10(1e7)),
    J0=st.floats(1.0005, 1.05),
)
def test_equilibria_against_independent_two_unknown_solve(chi, log_G, J0):
    m = material(chi, 10 ** log_G, J0)
    for constraint, independent, potential in (
        ("free", _independent_free, m.free_chemical_potential),
        ("lateral", _independent_lateral, m.lateral_chemical_potential),
    ):
        J = equilibrium_swelling(m, constraint)
        # residual of mu below 1e-10 RT (the criterion)
        assert abs(potential(J)) < 1e-10 * m.RT
        # the two-unknown solve started 3% away converges to the same state
        guess = (J ** (1 / 3) if constraint == "free" else J / m.reference_stretch ** 2) * 1.03
        J_ind, ok = independent(m, guess)
        if ok:
            assert J_ind == pytest.approx(J, rel=1e-8)


def test_lateral_nominal_stress_is_the_nominal_stress_of_the_layer():
    """The closure's lateral stress equals the rr entry of the general nominal
    stress with the P_zz = 0 pressure (round-off), vanishes at free swelling,
    and its log-strain derivative matches a central difference (h^2 ~ 1e-12)."""
    G = 75e3
    for J, a in ((1.003, 1.001), (2.4, 1.05), (3.84, 1.0), (6.0, 1.6)):
        lam = J / (a * a)
        F = np.diag([a, lam, a])  # components (r, z, theta)
        P = law.nominal_stress(F, law.lateral_pressure(J, G, a), G)
        assert law.lateral_nominal_stress(J, G, a) == pytest.approx(P[0, 0], rel=1e-12, abs=1e-9 * G)
        assert abs(P[1, 1]) < 1e-9 * G
        h = 1e-6
        fd = (law.lateral_nominal_stress(J, G, a * np.exp(h)) - law.lateral_nominal_stress(J, G, a * np.exp(-h))) / (2 * h)
        assert law.lateral_nominal_stress_dlna(J, G, a) == pytest.approx(fd, rel=1e-7)
        assert law.lateral_nominal_stress(J, G, J ** (1 / 3)) == pytest.approx(0.0, abs=1e-12 * G)
