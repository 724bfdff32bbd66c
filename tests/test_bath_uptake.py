"""Level-1 bath uptake (reduced.bath_uptake): free sheet, bonded film, sphere.

Measured on this machine (see docs/parts/calibration.md for the table):
orders of convergence 1.84-1.96 in space and 2.01-2.03 in time (BDF2);
linear limit within 2.5e-4 of Crank's series; mass balance ~1e-13;
bonded film within 0.08 % of reduced.fv1d.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hierarchy.case import read_case
from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import InputError
from hierarchy.sorption import sorptivity
from reduced import bath_uptake as bu
from reduced import bath_uptake_kernels as kernels
from reduced.compiled_law import model_constants

UNIT = dict(diffusivity=1.0)  # D = 1 m^2/s, size 1 m: time = t D / L^2 (exact scale invariance)


@pytest.fixture(scope="module")
def published():
    return read_case("seed-disc").material.with_changes(**UNIT)


@pytest.fixture(scope="module")
def calibrated():
    return read_case("seed-disc", ['material.preset="pdms33-hexane-calibrated"']).material.with_changes(**UNIT)


def crank_sheet(tau, terms=200):
    """Crank (1975) eq. 4.18: sheet of half-thickness 1 wetted on both faces."""
    k = np.arange(terms)
    rate = (2 * k + 1) ** 2 * np.pi ** 2 / 4
    return 1 - np.sum(8 / ((2 * k + 1) ** 2 * np.pi ** 2) * np.exp(-np.outer(tau, rate)), axis=1)


def crank_cylinder(tau, terms=400):
    """Crank (1975) eq. 5.23: long cylinder of radius 1 (roots of J0)."""
    from scipy.special import jn_zeros

    a = jn_zeros(0, terms)
    return 1 - np.sum(4 / a ** 2 * np.exp(-np.outer(tau, a ** 2)), axis=1)


def crank_sphere(tau, terms=400):
    """Crank (1975) eq. 6.20: sphere of radius 1."""
    k = np.arange(1, terms + 1)
    return 1 - 6 / np.pi ** 2 * np.sum(np.exp(-np.outer(tau, k ** 2 * np.pi ** 2)) / k ** 2, axis=1)


# ---------------------------------------------------------------- equilibrium
@pytest.mark.parametrize("geometry", ["free-sheet", "sphere", "long-cylinder"])
@pytest.mark.parametrize("which", ["published", "calibrated"])
def test_long_time_state_is_the_closed_form_free_equilibrium(geometry, which, request):
    material = request.getfixturevalue(which)
    J_eq = equilibrium_swelling(material, "free")  # 9.708 published, 2.71 calibrated
    solution = bu.simulate_uptake(material, geometry, 1.0, 3e3, cells=30)
    # every cell within 1e-4 relative of J_eq; the uptake equals the closed form
    assert solution.min_swelling[-1] == pytest.approx(J_eq, rel=1e-4)
    assert solution.max_swelling[-1] == pytest.approx(J_eq, rel=1e-4)
    assert solution.fraction[-1] == pytest.approx(1.0, abs=1e-4)
    if geometry in ("free-sheet", "long-cylinder"):  # uniform state: lateral / axial stretch J^(1/3)
        assert solution.stretch[-1] == pytest.approx(J_eq ** (1 / 3), rel=1e-4)


def test_bonded_film_tends_to_the_lateral_equilibrium(published):
    J_lat = equilibrium_swelling(published, "lateral")  # 3.835
    solution = bu.simulate_uptake(published, "bonded-film", 1.0, 3e3, cells=30)
    assert solution.surface_swelling[-1] == pytest.approx(J_lat, rel=1e-12)
    assert solution.min_swelling[-1] == pytest.approx(J_lat, rel=1e-4)
    assert solution.stretch[-1] == published.reference_stretch


def test_free_sheet_surface_starts_at_the_constrained_value(published):
    """A dry core holds the lateral stretch at l0 at first, so the wetted face
    starts near the lateral equilibrium 3.835 and ends at the free 9.708."""
    solution = bu.simulate_uptake(published, "free-sheet", 1.0, 3e3, cells=30)
    assert solution.surface_swelling[1] == pytest.approx(equilibrium_swelling(published, "lateral"), rel=1e-3)
    assert solution.surface_swelling[-1] == pytest.approx(equilibrium_swelling(published, "free"), rel=1e-4)
    # lam^6 = <J^2> = <J>^2 + var(J): between l0 and slightly above J_eq^(1/3)
    # while the profile flattens (so not monotone to the end)
    assert solution.stretch.min() >= published.reference_stretch * (1 - 1e-12)
    assert solution.stretch.max() <= equilibrium_swelling(published, "free") ** (1 / 3) * (1 + 1e-3)


# ---------------------------------------------------------------- linear limit
@pytest.mark.parametrize("geometry, crank, half", [
    ("free-sheet", crank_sheet, 0.5), ("sphere", crank_sphere, 1.0), ("long-cylinder", crank_cylinder, 1.0)])
def test_small_step_limit_is_cranks_series(geometry, crank, half, published):
    """Bath potential mu0 + 1e-4 |mu0|: J rises by 1.3e-6, linear Fickian
    diffusion with D_lin = D_eff(J0) (dry frame) on the dry half-thickness /
    radius. Measured max deviation 2.4e-4 / 2.5e-4 / 2.8e-4 (sheet / sphere /
    long cylinder, cells 60); the stress coupling
    changes D_lin by O(Omega G / RT * (J0 - 1)) ~ 1e-5."""
    mu0 = published.reference_chemical_potential
    solution = bu.simulate_uptake(published, geometry, 1.0, 2.0, cells=60, surface_potential=mu0 + 1e-4 * abs(mu0))
    assert solution.equilibrium_swelling - published.reference_swelling < 2e-6
    D_lin = published.lateral_effective_diffusivity(published.reference_swelling)
    X = half / published.reference_stretch
    tau = solution.times * D_lin / X ** 2
    window = (tau > 1e-3) & (tau < 1.0)
    deviation = np.abs(solution.fraction[window] - crank(tau[window]))
    assert deviation.max() < 5e-4
    assert solution.fraction[-1] == pytest.approx(crank(tau[-1:])[0], abs=1e-5)  # 1 - 2e-6 .. 1 - 2e-9


# ---------------------------------------------------------------- early sorption
def test_bonded_film_early_uptake_follows_the_sorptivity(calibrated):
    """v = S sqrt(D t) (hierarchy.sorption) while the front is far from the
    substrate: at t = 1e-3 (front at ~0.1 of the thickness) within 1.5 % on
    60 cells, and the error shrinks by at least 40 % on 120 cells (measured
    -0.98 % and -0.26 %: second order)."""
    S = sorptivity(calibrated)
    errors = []
    for cells in (60, 120):
        solution = bu.simulate_uptake(calibrated, "bonded-film", 1.0, 1e-3, cells=cells)
        errors.append(abs(solution.absorbed_volume[-1] / math.sqrt(1e-3) / S - 1))
    assert errors[0] < 0.015
    assert errors[1] < 0.6 * errors[0]


# ---------------------------------------------------------------- conservation
@pytest.mark.parametrize("geometry", ["free-sheet", "bonded-film", "sphere", "long-cylinder"])
@pytest.mark.parametrize("order", [1, 2])
def test_absorbed_volume_equals_time_integral_of_inflow(geometry, order, published):
    solution = bu.simulate_uptake(published, geometry, 1.0, 1.0, cells=20, order=order, area=2.5)
    assert solution.mass_balance_error < 1e-10
    assert np.all(np.diff(solution.absorbed_volume) > -1e-15)


# ---------------------------------------------------------------- convergence
def _orders(values):
    d = np.abs(np.diff(values))
    return np.log2(d[:-1] / d[1:])


@pytest.mark.parametrize("geometry", ["free-sheet", "sphere", "long-cylinder"])
def test_measured_order_in_space_is_two(geometry, published):
    """Absorbed volume at t = 0.05 (D = L = 1) on 15, 30, 60 cells (the same
    time grid, so the time error cancels in the differences). Measured
    1.87 (sheet) / 1.84 (sphere) / 1.79 (long cylinder) from 15-30-60,
    1.94 / 1.96 / 1.92 from 30-60-120."""
    grid = bu.time_grid(0.05, 0.25, 1e-9, 40)
    values = [bu.simulate_uptake(published, geometry, 1.0, 0.05, cells=n, grid=grid).absorbed_volume[-1] for n in (15, 30, 60)]
    assert _orders(values)[0] == pytest.approx(2.0, abs=0.25)


@pytest.mark.parametrize("geometry", ["free-sheet", "sphere", "long-cylinder"])
def test_measured_order_in_time_is_two_for_bdf2(geometry, published):
    """10, 20, 40 steps per decade on 30 cells: measured 2.02 / 2.03 / 2.03."""
    values = [bu.simulate_uptake(published, geometry, 1.0, 0.05, cells=30, steps_per_decade=k).absorbed_volume[-1]
              for k in (10, 20, 40)]
    assert _orders(values)[0] == pytest.approx(2.0, abs=0.2)


@pytest.mark.slow
@pytest.mark.parametrize("geometry", ["free-sheet", "sphere", "bonded-film", "long-cylinder"])
def test_measured_orders_on_finer_meshes(geometry, published):
    grid = bu.time_grid(0.05, 0.25, 1e-9, 40)
    values = [bu.simulate_uptake(published, geometry, 1.0, 0.05, cells=n, grid=grid).absorbed_volume[-1] for n in (15, 30, 60, 120)]
    assert _orders(values)[-1] == pytest.approx(2.0, abs=0.1)
    values = [bu.simulate_uptake(published, geometry, 1.0, 0.05, cells=30, steps_per_decade=k).absorbed_volume[-1]
              for k in (10, 20, 40, 80)]
    assert _orders(values)[-1] == pytest.approx(2.0, abs=0.1)


def test_wetting_step_resolution_does_not_matter(published):
    """The wetting step is resolved by geometric steps from 1e-9 diffusion
    times: halving that first step changes the uptake at t = 0.05 by < 1e-5
    (measured 1e-7 .. 1.4e-6), far below the 0.1 % the design asks of a ramp."""
    for geometry in ("free-sheet", "sphere"):
        a = bu.simulate_uptake(published, geometry, 1.0, 0.05, cells=30).absorbed_volume[-1]
        b = bu.simulate_uptake(published, geometry, 1.0, 0.05, cells=30, first_step=0.5e-9).absorbed_volume[-1]
        assert abs(a - b) / a < 1e-5


# ---------------------------------------------------------------- invariance, kernel, cross-model
def test_scale_invariance(published):
    """Lengths x k, times x k^2: the same fractional uptake (to round-off)."""
    base = bu.simulate_uptake(published, "sphere", 1.0, 0.1, cells=20)
    k = 1e-3
    scaled_material = published.with_changes(diffusivity=2.0)
    scaled = bu.simulate_uptake(scaled_material, "sphere", k, 0.1 * k ** 2 / 2.0, cells=20)
    assert np.allclose(scaled.times * 2.0 / k ** 2, base.times, rtol=1e-12)
    assert np.allclose(scaled.fraction, base.fraction, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("geometry", [kernels.SHEET_FREE, kernels.SHEET_BONDED, kernels.SPHERE, kernels.CYLINDER])
def test_compiled_residual_matches_its_python_original(geometry, published):
    rng = np.random.default_rng(geometry)
    n = 12
    xf = bu.graded_faces(1.0, n, 5.0)
    xc = 0.5 * (xf[1:] + xf[:-1])
    unknowns = n + 1 if geometry == kernels.CYLINDER else n
    J = 1.003 + 2.0 * rng.random(unknowns)
    Jold = J - 0.01 * rng.random(unknowns)
    consts = model_constants(published.constants(), 0.0, np.inf)  # the Hong law, drained
    out = []
    for fn in (kernels.residual, kernels.residual.py_func):
        R, aux = np.empty(unknowns), np.empty(4)
        fn(geometry, J, Jold, 0.1, xf, xc, consts, 0.0, 2.0, R, aux, 1.3)
        out.append((R, aux))
    assert np.allclose(out[0][0], out[1][0], rtol=1e-10, atol=1e-14)
    assert np.allclose(out[0][1], out[1][1], rtol=1e-10)


@pytest.mark.parametrize("forms, rel", [
    ([], 1e-3),
    # model forms (docs/theory.md): the face-mean mobility factor and the Robin face in both codes;
    # 0.5%: the two codes' surface-state solves on different meshes add to the 0.1% of the Hong law
    (['material.mobility_law="exponential"', "material.mobility_exponent=3"], 5e-3),
    (["material.surface_permeance=2e-7 m/s"], 5e-3),
], ids=["hong", "beta=3", "k_s=2e-7"])
def test_bonded_film_matches_fv1d_bath(forms, rel):
    """Two independent implementations of the constrained layer (fv1d: TR-BDF2,
    adaptive; this one: BDF2, dense Newton) agree within 0.1 % (measured
    0.02-0.07 %) for the seed disc in a bath."""
    from reduced import fv1d

    case = read_case("seed-disc", ['train.contact="bath"', 'run.duration="30 min"',
                                   'run.output_times=["10 s", "1 min", "5 min", "30 min"]', *forms])
    reference = fv1d.solve(case)
    area = math.pi * case.sample.radius ** 2
    mine = bu.simulate_uptake(case.material, "bonded-film", case.sample.thickness, case.run.duration, area=area,
                              output_times=case.run.output_times)
    for t in case.run.output_times:
        i = int(np.argmin(abs(reference.times - t)))
        j = int(np.argmin(abs(mine.times - t)))
        assert mine.absorbed_volume[j] == pytest.approx(reference.absorbed_volume[i], rel=rel)


# ---------------------------------------------------------------- bad input
def test_bad_input(published):
    with pytest.raises(InputError, match="geometry"):
        bu.simulate_uptake(published, "cube", 1.0, 1.0)
    with pytest.raises(InputError, match="size"):
        bu.simulate_uptake(published, "sphere", -1.0, 1.0)
    with pytest.raises(InputError, match="surface_potential"):
        bu.simulate_uptake(published, "sphere", 1.0, 1.0, surface_potential=2 * published.reference_chemical_potential)

