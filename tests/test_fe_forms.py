"""Level 3 (fullfe): the discrete equations themselves, on small meshes.

* the residual vanishes in the stress-free pre-swollen reference state;
* the assembled Jacobian equals a central finite-difference Jacobian at a
  deformed, non-uniform state (every block: uu, u-mu, mu-u, mu-mu);
* mesh coordinate 0 is r: the weights 2 pi r dA integrate the sample volume;
* hoop terms are evaluated at interior quadrature points only (r > 0) and stay
  bounded as r -> 0;
* the inertia count used for instability detection equals the dense
  eigenvalue count;
* the exponential mobility law and the Robin term of a flux-limited wet
  surface: their Jacobians against finite differences, beta = 0 is the Hong
  law to the bit, the Robin term's area element (hoop stretch included).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hierarchy.case import read_case
from fullfe.forms import Discretisation
from fullfe.mesh import build_mesh, graded_points
from fullfe.output import drained_stability
from fullfe.problem import FEProblem


def _small(overrides=()):
    case = read_case("seed-cylinder", ["numerics.resolution=0.15", *overrides])
    section = build_mesh(case, 0.5)
    return case, Discretisation(section, case.material)


def _reference_state(case, disc):
    x = np.zeros(disc.n)
    x[disc.n_u:] = case.material.reference_chemical_potential / case.material.RT
    return x


def _deformed_state(case, disc):
    """Expansive, sheared, non-uniform displacement and a non-uniform mu."""
    x = _reference_state(case, disc)
    r, z = disc.u_location
    radial = disc.u_component == 0
    x[: disc.n_u] = np.where(radial, r * (0.15 + 0.03 * np.cos(2 * z)), 0.2 * z + 0.02 * np.sin(3 * r))
    rm, zm = disc.m_location
    x[disc.n_u:] *= 0.5 + 0.3 * np.cos(rm + 2 * zm)
    return x


def central_differences(residual, x, eps=1e-7):
    """The finite-difference Jacobian of ``residual`` at ``x`` (central, step ``eps``)."""
    columns = []
    for j in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[j] += eps
        xm[j] -= eps
        columns.append((residual(xp) - residual(xm)) / (2 * eps))
    return np.stack(columns, axis=1)


def test_residual_vanishes_in_reference_state():
    case, disc = _small()
    x = _reference_state(case, disc)
    J = disc.volume_ratio(x)
    assert np.allclose(J, case.material.reference_swelling, rtol=1e-14)
    R, K = disc.assemble(x, J, 1e-3)
    # scale: one mechanical row of a unit stress (P/G = 1) and one mass row of
    # the mixing pressure RT/(Omega G) ~ 250 (cancellation happens at that size)
    scale = np.abs(K).max() * 1e-3
    assert np.max(np.abs(R)) <= 1e-12 * max(scale, 1.0) * 1e3
    assert np.max(np.abs(R[: disc.n_u])) < 1e-10
    # no rate, no gradient: only the round-off of the Q1 gradient of a constant mu
    assert np.max(np.abs(R[disc.n_u:])) < 1e-14


def _surface(case, disc, biot=0.7):
    """The Robin term on the wetted facets and a non-uniform external potential."""
    from fullfe.boundary import wet_facets
    from fullfe.forms import WetSurface

    wet = WetSurface(disc, wet_facets(disc, case), biot)
    assert wet.u_dofs.shape[1] >= 2  # wetted facets exist
    rm, zm = disc.m_location
    m_ext = 0.3 * case.material.reference_chemical_potential / case.material.RT * (1 + 0.5 * np.sin(3 * rm))
    return wet, m_ext


@pytest.mark.parametrize("overrides, robin", [
    ((), False),
    (('material.mobility_law="exponential"', "material.mobility_exponent=3"), False),
    (("material.surface_permeance=2e-7 m/s",), True),
    (('material.mobility_law="exponential"', "material.mobility_exponent=2", "sample.side=roller"), True),
])
def test_jacobian_matches_finite_differences(overrides, robin):
    """Every block (uu, u-mu, mu-u, mu-mu) of the exact Jacobian, with the
    mobility factor's J-derivative and the Robin term's u- and mu-derivatives
    (the area element da/dA moves with the displacement)."""
    case, disc = _small(overrides)
    x = _deformed_state(case, disc)
    assert disc.admissible(x)
    surface = _surface(case, disc) if robin else None
    J_old = disc.volume_ratio(x) * 0.99
    dtau = 1e-2
    _, K = disc.assemble(x, J_old, dtau, surface=surface)
    K = K.toarray()
    fd = central_differences(lambda v: disc.assemble(v, J_old, dtau, False, surface=surface)[0], x)
    nu = disc.n_u
    blocks = {"uu": (slice(0, nu), slice(0, nu)), "um": (slice(0, nu), slice(nu, None)),
              "mu": (slice(nu, None), slice(0, nu)), "mm": (slice(nu, None), slice(nu, None))}
    for name, (rows, cols) in blocks.items():
        exact, approx = K[rows, cols], fd[rows, cols]
        # central differences: truncation ~eps^2, round-off ~1e-16 |R| / eps
        assert np.max(np.abs(exact - approx)) <= 1e-6 * np.max(np.abs(exact)), name
    if robin:
        # the Robin term alone (its entries are small against the bulk ones)
        wet, m_ext = surface
        K_s = wet.jacobian(x, m_ext).toarray()
        fd_s = central_differences(lambda v: wet.residual(v, m_ext), x)
        for name, cols in (("m-u", slice(0, nu)), ("m-m", slice(nu, None))):
            exact, approx = K_s[nu:, cols], fd_s[nu:, cols]
            assert np.max(np.abs(exact)) > 0, name
            assert np.max(np.abs(exact - approx)) <= 1e-6 * np.max(np.abs(exact)), name


def test_mesh_coordinate_zero_is_radius_and_weights_integrate_volume():
    case, disc = _small()
    L = disc.section.length_scale
    volume = np.sum(disc.weight) * L ** 3
    assert volume == pytest.approx(case.sample.reference_volume, rel=1e-12)
    # mesh extent: coordinate 0 spans the radius, coordinate 1 the thickness
    p = disc.section.mesh.p
    assert p[0].max() * L == pytest.approx(case.sample.radius, rel=1e-12)
    assert p[1].max() * L == pytest.approx(case.sample.thickness, rel=1e-12)


def test_hoop_terms_only_at_interior_points_and_regular_at_axis():
    case, disc = _small()
    assert np.all(disc.r_q > 0)
    # u_r = r * const: hoop strain u_r / r equals the radial gradient everywhere,
    # including the elements touching the axis (regular as r -> 0)
    x = _reference_state(case, disc)
    x[: disc.n_u] = np.where(disc.u_component == 0, 0.1 * disc.u_location[0], 0.0)
    F = disc.deformation(x)  # dry-referenced F = l0 (I + Grad u)
    assert np.allclose(F[4], F[0], rtol=1e-12)
    assert np.allclose(F[0], disc.l0 * 1.1, rtol=1e-12)


def test_axis_dofs_are_fixed_radially():
    case = read_case("seed-cylinder", ["numerics.resolution=0.15"])
    problem = FEProblem(case)
    d = problem.disc
    on_axis = (np.abs(d.u_location[0]) < 1e-12) & (d.u_component == 0)
    assert np.all(np.isin(np.nonzero(on_axis)[0], problem.fixed_u))
    bottom_z = (np.abs(d.u_location[1]) < 1e-12) & (d.u_component == 1)
    assert np.all(np.isin(np.nonzero(bottom_z)[0], problem.fixed_u))
    # roller bottom: the radial component is free there (except on the axis)
    bottom_r = (np.abs(d.u_location[1]) < 1e-12) & (d.u_component == 0) & (d.u_location[0] > 0)
    assert not np.any(np.isin(np.nonzero(bottom_r)[0], problem.fixed_u))


def test_inertia_count_equals_dense_eigenvalues():
    case, disc = _small()
    problem_fixed = np.nonzero((np.abs(disc.u_location[0]) < 1e-12) & (disc.u_component == 0)
                               | (np.abs(disc.u_location[1]) < 1e-12) & (disc.u_component == 1))[0]
    for x in (_reference_state(case, disc), _laterally_swollen(case, disc, 3.0)):
        negatives, _ = drained_stability(disc, x, problem_fixed)
        K = disc.mechanical_tangent(x).toarray()
        free = np.setdiff1d(np.arange(disc.n_u), problem_fixed)
        dense = int(np.sum(np.linalg.eigvalsh(K[np.ix_(free, free)]) < 0))
        assert negatives == dense
    # the reference state is stable; a laterally constrained layer at J = 3
    # (above the creasing threshold ~2.4) is not
    assert drained_stability(disc, _reference_state(case, disc), problem_fixed)[0] == 0
    assert drained_stability(disc, _laterally_swollen(case, disc, 3.0), problem_fixed)[0] > 0


def _laterally_swollen(case, disc, J):
    x = _reference_state(case, disc)
    stretch = J / case.material.reference_swelling
    x[: disc.n_u] = np.where(disc.u_component == 1, (stretch - 1.0) * disc.u_location[1], 0.0)
    x[disc.n_u:] = case.material.lateral_chemical_potential(J) / case.material.RT
    return x


def test_admissibility_rejects_dry_states():
    case, disc = _small()
    x = _reference_state(case, disc)
    assert disc.admissible(x)
    x[: disc.n_u] = np.where(disc.u_component == 1, -0.005 * disc.u_location[1], 0.0)  # J < 1
    assert not disc.admissible(x)


def test_graded_points_sizes():
    pts = graded_points(1.0, 0.01, 0.1, 1.2, toward=1.0)
    h = np.diff(pts)
    assert pts[0] == 0.0 and pts[-1] == 1.0
    assert h[-1] == pytest.approx(0.01, rel=0.3)  # smallest at the graded end
    assert np.all(h[:-1] / h[1:] <= 1.2 * 1.3)  # geometric growth (after rescaling)
    assert h.max() <= 0.1 * 1.3
    assert math.isclose(h.sum(), 1.0)


@pytest.mark.parametrize("name", ["seed-disc", "seed-cylinder"])
def test_coarsest_size_capped_along_the_longer_direction(name):
    """fullfe.mesh: the coarsest element is H_MAX of the shorter extent in the
    shorter direction and at most ASPECT times that in the longer one, and the
    grading still reaches the finest size at the wet edge and the top."""
    from fullfe import mesh as fm

    case = read_case(name, [])
    section = build_mesh(case, 0.5)
    hr, hz = np.diff(section.r_points), np.diff(section.z_points)
    R, H = section.radius, section.height
    shorter = min(R, H)
    base = fm.H_MAX * shorter
    tol = 1.3  # the remainder is spread over the elements (graded_points)
    assert max(hr.max(), hz.max()) <= fm.ASPECT * base * tol
    assert (hz if H <= R else hr).max() <= base * tol
    assert (hr if H <= R else hz).max() >= 2 * base  # the cap, not H_MAX x shorter, bounds the longer direction
    i = int(np.argmin(np.abs(section.r_points - section.footprint)))
    assert min(hr[max(i - 1, 0)], hr[min(i, hr.size - 1)]) == pytest.approx(hz[-1], rel=0.3)


@pytest.mark.parametrize("overrides, robin, viscosity, dtau", [
    ((), False, 0.0, 1e-2),
    (('material.mobility_law="exponential"', "material.mobility_exponent=3"), True, 0.4, 3e-3),
    (("sample.side=roller",), False, 0.0, math.inf),
])
def test_compiled_assembly_equals_the_numpy_contractions(overrides, robin, viscosity, dtau):
    """The numba kernels (fullfe.kernels) against the numpy contractions they
    replace, residual and Jacobian, at a deformed non-uniform state with the
    model forms, the viscous term and no storage (dtau = inf): the same sums in
    another order, so equal to round-off (1e-12 of each block's largest entry)."""
    case, disc = _small(overrides)
    x = _deformed_state(case, disc)
    surface = _surface(case, disc) if robin else None
    J_old = disc.volume_ratio(x) * 0.99
    F_old = disc.deformation(x) * 0.995
    got = disc.assemble(x, J_old, dtau, F_old=F_old, viscosity=viscosity, surface=surface)
    F = disc.deformation(x)
    disc.compiled = False
    want = disc.assemble(x, J_old, dtau, F_old=F_old, viscosity=viscosity, surface=surface)
    assert np.max(np.abs(disc.deformation(x) - F)) <= 1e-14 * np.max(np.abs(F))
    nu = disc.n_u
    for rows in (slice(0, nu), slice(nu, None)):
        assert np.max(np.abs(got[0][rows] - want[0][rows])) <= 1e-12 * np.max(np.abs(want[0][rows]))
        for cols in (slice(0, nu), slice(nu, None)):
            a, b = got[1][rows, cols].toarray(), want[1][rows, cols].toarray()
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))


def test_zero_beta_and_drained_surface_are_todays_equations_to_the_bit():
    """beta = 0 with the exponential law is the Hong law: the same residual and
    Jacobian bit for bit (the factor exp(0) = 1 is exact, and the beta = 0
    branch is taken); a drained surface adds no term."""
    case, disc = _small()
    case_b, disc_b = _small(('material.mobility_law="exponential"', "material.mobility_exponent=0",
                             'material.surface_permeance="inf"'))
    assert disc_b.beta == 0.0 and case_b.material.drained_surface
    x = _deformed_state(case, disc)
    J_old = disc.volume_ratio(x) * 0.99
    R, K = disc.assemble(x, J_old, 1e-2)
    R_b, K_b = disc_b.assemble(x, J_old, 1e-2)
    assert np.array_equal(R, R_b)
    assert (K != K_b).nnz == 0
    assert FEProblem(case_b).wet_surface is None


def test_mobility_factor_multiplies_the_flux_rows():
    """With beta > 0 and no storage change, the solvent rows are the Hong
    rows with the mobility (J - 1)/J0 multiplied by exp(beta (1 - 1/J))
    (hierarchy.constitutive.mobility_factor) at every quadrature point: for a
    uniform J the factor is one number, so the rows scale by exactly it."""
    from hierarchy.constitutive import mobility_factor

    case, disc = _small()
    _, disc_b = _small(('material.mobility_law="exponential"', "material.mobility_exponent=3"))
    J = 2.0
    x = _laterally_swollen(case, disc, J)
    rm, zm = disc.m_location
    x[disc.n_u:] += 0.01 * np.cos(rm + zm)  # a mu gradient, uniform J
    J_q = disc.volume_ratio(x)
    R = disc.assemble(x, J_q, 1.0, False)[0][disc.n_u:]
    R_b = disc_b.assemble(x, J_q, 1.0, False)[0][disc.n_u:]
    # rounding of J_q (uniform to ~1e-15) and of the sums: relative 1e-12
    assert np.allclose(R_b, mobility_factor(J, 3.0) * R, rtol=1e-12, atol=1e-12 * np.abs(R_b).max())


def test_robin_area_element_includes_the_hoop_stretch():
    """The wet top of a radially stretched section: the inflow of the Robin
    term is Bi (m_ext - m) times the *current* wetted area pi (a (1+e))^2 (in
    units of the thickness), i.e. da/dA = (1+e)^2 = F_tt F_rr, the hoop stretch
    F_tt = 1 + u_r/r (r = mesh coordinate 0) included; an axial stretch does
    not change the top's area."""
    case, disc = _small()
    wet, _ = _surface(case, disc, biot=0.7)
    a = disc.section.footprint
    x = _reference_state(case, disc)
    m_ext = np.full(disc.n_m, x[-1] + 0.5)  # m_ext - m = 0.5 everywhere
    e = 0.1
    x[: disc.n_u] = np.where(disc.u_component == 0, e * disc.u_location[0], 0.3 * disc.u_location[1])
    # Q2 represents the linear field exactly; the Gauss rule integrates 2 pi r exactly: round-off
    assert wet.inflow_rate(x, m_ext) == pytest.approx(0.7 * 0.5 * math.pi * (a * (1 + e)) ** 2, rel=1e-12)


def test_compiled_assembly_equals_the_numpy_contractions_at_a_solver_state():
    """The same comparison at a state the solver reached: seed-disc (footprint
    smaller than the top, graded mesh), exponential mobility, a flux-limited
    wet surface and the ambient vapour, 0.5 s into continuous contact (a swollen
    skin with the steep mu and J gradients the run's iterations see), the stage's
    own storage step and surfaces. Tolerance as above: the kernels' sums in
    another order, 1e-12 of each block's largest entry."""
    from fullfe.problem import FEProblem
    from fullfe.solver import Integrator
    from hierarchy.results import RunOptions

    case = read_case("seed-disc", [
        "numerics.resolution=0.3", 'material.mobility_law="exponential"', "material.mobility_exponent=2",
        "material.surface_permeance=2e-6 m/s", "environment.vapour_activity=0.5",
        "environment.vapour_transfer_coefficient=1e-4 m/s", "run.duration=0.5 s", "run.output_times=[]"])
    problem = FEProblem(case)
    integrator = Integrator(problem, RunOptions())
    integrator.fresh_state()
    state = integrator.run().step
    disc = problem.disc
    surfaces = integrator._surfaces(state.t)
    assert len(surfaces) == 2  # the wet surface's Robin term and the dry facets' vapour term
    J = state.J_q
    assert J.max() > 1.1 * disc.J0  # swollen in the skin (1.14 at the top against J0 = 1.003)
    dtau = 0.1 / problem.T  # a stage of 0.1 s
    J_old = J * (1.0 - 1e-3)
    got = disc.assemble(state.x, J_old, dtau, surface=surfaces)
    disc.compiled = False
    want = disc.assemble(state.x, J_old, dtau, surface=surfaces)
    nu = disc.n_u
    for rows in (slice(0, nu), slice(nu, None)):
        assert np.max(np.abs(got[0][rows] - want[0][rows])) <= 1e-12 * np.max(np.abs(want[0][rows]))
        for cols in (slice(0, nu), slice(nu, None)):
            a, b = got[1][rows, cols], want[1][rows, cols]
            assert abs(a - b).max() <= 1e-12 * abs(b).max()
