"""Level 2 (reduced.fv2d): closure limits, compiled vs numpy, level-1 reduction,
conservation, quantized J_n, convergence order, invariance, bad input.

Every tolerance is justified next to its assertion; the numbers measured when
these tests were written are in docs/parts/fv2d.md.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
from scipy.integrate import quad

from hierarchy import constitutive as law
from hierarchy.case import read_case
from hierarchy.classify import quantized_swelling
from hierarchy.errors import InputError, SolverError
from hierarchy.sorption import sorptivity
from reduced import fv2d, fv2d_kernels as kernels, fv2d_reference as reference
from reduced.compiled_law import C_D, model_constants
from reduced.fv2d_grid import GridSpacing, build_grid
from reduced.fv2d_law import radial_kirchhoff_potential, radial_mobility

sys.path.insert(0, os.path.dirname(__file__))
from fv2d_checks import level1_and_level2  # noqa: E402


@pytest.fixture(scope="module")
def material():
    return read_case("seed-disc").material


def small_problem(material, **kw):
    """A 2-D problem on a coarse grid (fast): free side, footprint half the radius."""
    defaults = dict(
        constants=material.constants(), J0=material.reference_swelling, radius=2e-3, thickness=1e-3,
        footprint=1e-3, side="free", bottom="roller", mode="continuous", t_end=20.0, contact_end=math.inf,
        base_axial=8, base_inner=5, base_outer=5,
    )
    defaults.update(kw)
    return fv2d.AxisymmetricProblem(**defaults)


# ---------------------------------------------------------------------------
# the closure's constitutive pieces
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("a_r, a", [(1.001, 1.001), (1.2, 1.1), (0.95, 1.3)])
def test_radial_potential_is_antiderivative_of_radial_mobility(material, a_r, a):
    chi, G, RT, omega, _, D = material.constants()
    for J1, J2 in [(1.003, 1.5), (1.5, 3.8), (2.0, 6.0)]:
        exact, _ = quad(lambda J: radial_mobility(J, chi, G, RT, omega, a_r, a, D), J1, J2, epsabs=0, epsrel=1e-13)
        diff = radial_kirchhoff_potential(J2, chi, G, RT, omega, a_r, a, D) - radial_kirchhoff_potential(
            J1, chi, G, RT, omega, a_r, a, D)
        # closed form vs adaptive quadrature: both near machine precision
        assert diff == pytest.approx(exact, rel=1e-10)


def test_closure_mobilities_follow_from_the_constitutive_potential(material):
    """``m_z = D (J-1)/RT (A^2/J^2) dmu/dJ`` and ``m_r = D (J-1)/(RT a_r^2) dmu/dJ``
    with ``mu(J; A) = RT mix(J) + Omega G (J/A^2 - 1/J)``, the P_zz = 0 pressure."""
    chi, G, RT, omega, _, D = material.constants()
    a_r, a = 1.17, 1.09
    A = a * a
    for J in (1.01, 1.7, 3.2):
        h = 1e-6 * J
        mu = lambda x: RT * law.mixing_potential(x, chi) + omega * G * (x / A ** 2 - 1.0 / x)  # noqa: E731
        assert law.lateral_chemical_potential(J, chi, G, RT, omega, a) == pytest.approx(mu(J), rel=1e-13)
        dmu = (mu(J + h) - mu(J - h)) / (2 * h)  # central difference, error ~ h^2 ~ 1e-12 relative
        m_z = D * (J - 1) / RT * (A * A / (J * J)) * dmu
        m_r = D * (J - 1) / (RT * a_r * a_r) * dmu
        assert law.lateral_effective_diffusivity(J, chi, G, RT, omega, a, D) == pytest.approx(m_z, rel=1e-7)
        assert radial_mobility(J, chi, G, RT, omega, a_r, a, D) == pytest.approx(m_r, rel=1e-7)


# ---------------------------------------------------------------------------
# closure limits and the compiled closure against the numpy reference
# ---------------------------------------------------------------------------
def closure_both(grid, J, side_code, J0, l0, single=True):
    """The compiled closure (the run's float32 ``W`` unless ``single`` is false) and the numpy reference."""
    state = kernels.closure_state(J.size, grid.shape[1])
    kernels.update_closure(J, grid.closure_model(side_code, J0, l0, single), state)
    ref = reference.closure(J, grid, side_code == kernels.SIDE_FREE, J0, l0)
    return state, state.wall_hoop, ref


def test_closure_limits_and_numpy_reference(material):
    J0, l0 = material.reference_swelling, material.reference_stretch
    grid = build_grid(12.5e-3, 1e-3, 5e-3, l0, "footprint", spacing=GridSpacing(base_axial=10, base_inner=12, base_outer=12))
    n = grid.cells
    # uniform swelling, free side: free isotropic swelling (a = J^(1/3), lam = J^(1/3)); the
    # influence matrix reproduces u = eps r exactly (a linear field is in the Q2 space), so only
    # the round-off of the FE solve (condition ~1e4) remains
    J = np.full(n, 1.8)
    cl, wall, ref = closure_both(grid, J, kernels.SIDE_FREE, J0, l0)
    free = 1.8 ** (1 / 3)
    np.testing.assert_allclose(cl.a_r, free, rtol=1e-10)
    np.testing.assert_allclose(cl.a_theta, free, rtol=1e-10)
    np.testing.assert_allclose(J / cl.area, free, rtol=1e-10)
    # r-independent field, roller side: laterally constrained, a = l0 (the level-1 kinematics)
    roller = build_grid(12.5e-3, 1e-3, 12.5e-3, l0, "footprint", spacing=GridSpacing(base_axial=10, base_inner=12), side="roller")
    Jc = np.empty(roller.cells)
    Jc[roller.kmap] = np.linspace(3.8, 1.003, roller.shape[1])[None, :]
    cl, wall, ref = closure_both(roller, Jc, kernels.SIDE_ROLLER, J0, l0)
    np.testing.assert_allclose(cl.a_r, l0, rtol=1e-12)
    np.testing.assert_allclose(cl.a_theta, l0, rtol=1e-12)
    # a swollen disc r < a through a thin sample (delta = a/50) in a dry annulus: the plane-stress
    # inclusion, hoop strain (1+nu)/2 eps + (1-nu)/2 eps a^2/R^2 with nu = 1/2, wall u/R = eps a^2/R^2.
    # Plane stress is the thin-plate limit: the 3-D solution differs near r = a (over ~delta),
    # so compare on r < a/2 and at the wall (linear closure: 1e-6 and 3e-9). The large-strain
    # correction of the closure changes the linear answer by O(eps) relative: measured 1.2e-3 at
    # eps = 3.3e-3, asserted 3e-3
    thin = build_grid(12.5e-3, 0.1e-3, 5e-3, l0, "footprint", spacing=GridSpacing(base_axial=6, base_inner=12, base_outer=12))
    Jd = np.full(thin.cells, J0)
    inside = thin.rc < 5e-3
    Jd[thin.kmap[inside, :]] = 1.01 * J0  # small strain: the large-strain correction is O(eps^2)
    cl, wall, ref = closure_both(thin, Jd, kernels.SIDE_FREE, J0, l0)
    eps = math.log(1.01) / 3
    expected = 0.75 * eps + 0.25 * eps * (5e-3 / 12.5e-3) ** 2
    hoop = np.log(cl.a_theta[thin.kmap[thin.rc < 2.5e-3, :]] / l0)
    np.testing.assert_allclose(hoop, expected, rtol=3e-3)
    assert wall[0] == pytest.approx(eps * (5e-3 / 12.5e-3) ** 2, rel=3e-3)
    # compiled against numpy on a random field: two solvers of the same large-strain fixed point
    # (kernel: preconditioned iteration stopped at 1e-12 changes; numpy: scipy root), so 1e-11
    # (the kernel with the float64 W here; the uniform and roller limits above ran with the run's float32 W)
    rng = np.random.default_rng(3)
    Jr = 1.003 + 2.5 * rng.random(n)
    cl, wall, (a_r, a_t, A, wall_ref) = closure_both(grid, Jr, kernels.SIDE_FREE, J0, l0, single=False)
    np.testing.assert_allclose(cl.a_r, a_r, rtol=1e-11)
    np.testing.assert_allclose(cl.a_theta, a_t, rtol=1e-11)
    np.testing.assert_allclose(wall, wall_ref, rtol=1e-11, atol=1e-15)
    # the run's float32 W on the same field: W's entries rounded by <= 2^-24 = 6e-8 relative, so the
    # log strains (<= 0.4 here) move by ~1e-8 absolute and the stretches by as much relative
    # (measured 2.1e-8 max); 1e-7 leaves a 5x margin and fails for any error well above float32 rounding
    single, wall32, _ = closure_both(grid, Jr, kernels.SIDE_FREE, J0, l0)
    for got, want in ((single.a_r, cl.a_r), (single.a_theta, cl.a_theta)):
        assert np.abs(got / want - 1.0).max() < 1e-7
    assert np.abs(wall32 - wall).max() < 1e-7 * np.abs(wall).max()


def test_influence_matrix_scales_with_the_sample():
    """Strains are dimensionless: lengths x 2 give displacements x 2 (the cache key is
    the non-dimensional grid, so this also checks the key)."""
    small = build_grid(3e-3, 2e-3, 1.5e-3, 1.001, "footprint", spacing=GridSpacing(base_axial=6, base_inner=5, base_outer=5))
    large = build_grid(6e-3, 4e-3, 3e-3, 1.001, "footprint", spacing=GridSpacing(base_axial=6, base_inner=5, base_outer=5))
    np.testing.assert_allclose(large.W, 2.0 * small.W, rtol=1e-12, atol=1e-12 * np.abs(large.W).max())
    bonded = build_grid(3e-3, 2e-3, 1.5e-3, 1.001, "footprint", spacing=GridSpacing(base_axial=6, base_inner=5, base_outer=5),
                        bottom="bonded")
    assert np.abs(bonded.W - small.W).max() > 0.01 * np.abs(small.W).max()  # the support is in the key


def test_thin_skin_on_a_wide_thick_sample_is_nearly_constrained_and_relaxes_at_a_free_edge(material):
    """A swollen top cell (J = 3.8) over the whole top of a dry cylinder R = 25 mm,
    delta = 12.5 mm: far from the side the skin is held by the dry body (lateral
    strain < 5% of free on r < R/2; measured 2.9-4.1% with the large-strain
    correction, 0.6-2.3% linear), at the free side wall it expands (> 30% of
    free; measured 62%, linear 40%) --
    the edge relaxation of a film on a substrate, over a length of the order of
    the film thickness (Freund & Suresh, Thin film materials, ch. 2)."""
    J0, l0 = material.reference_swelling, material.reference_stretch
    grid = build_grid(25e-3, 12.5e-3, 25e-3, l0, "footprint", spacing=GridSpacing(base_axial=20, base_inner=16, base_outer=8))
    J = np.full(grid.cells, J0)
    J[grid.kmap[:, 0]] = 3.8
    cl, wall, ref = closure_both(grid, J, kernels.SIDE_FREE, J0, l0)
    free = math.log(3.8 / J0) / 3
    lateral = np.log(cl.area[grid.kmap[:, 0]] / l0 ** 2) / 2
    assert np.all(lateral[grid.rc < 12.5e-3] < 0.05 * free)
    assert lateral[-1] > 0.3 * free


# ---------------------------------------------------------------------------
# operator and linear solver: compiled against numpy
# ---------------------------------------------------------------------------
def test_compiled_operator_matches_numpy_reference_and_finite_differences(material):
    J0, l0 = material.reference_swelling, material.reference_stretch
    c = model_constants(material.constants(), 0.0, math.inf)  # the Hong law, drained (read by name and index)
    grid = build_grid(3e-3, 1e-3, 1.5e-3, l0, "top+side", spacing=GridSpacing(base_axial=4, base_inner=3, base_outer=3))
    n = grid.cells
    rng = np.random.default_rng(7)
    J = 1.003 + 2.0 * rng.random(n)
    a_r, a_t, A, _ = reference.closure(J, grid, True, J0, l0)
    nf, nb = grid.face_inner_cell.size, grid.boundary_cell.size
    Jb = np.full(nb, 3.9)
    R_ref, dR_ref, total_ref = reference.operator(J, grid, a_r, A, c, True, Jb)
    faces, boundary = grid.faces(), grid.boundary_faces()
    fc = kernels.FaceClosure(np.empty(nf), np.empty(nf), np.empty(nb), np.empty(nb))
    kernels.face_closure(a_r, A, faces, boundary, fc)
    R = np.empty(n)
    total = kernels.net_inflow(J, c, faces, boundary, fc, True, Jb, R)
    scale = np.abs(R_ref).max()
    np.testing.assert_allclose(R, R_ref, rtol=0, atol=1e-12 * scale)
    assert total == pytest.approx(total_ref, rel=1e-12)
    # Newton matrix V - k dR/dJ from the banded assembly
    k = 0.37
    bw = grid.bandwidth
    AB = np.empty((n, 2 * bw + 1)); rhs = np.empty(n)
    kernels.assemble(J, grid.V * J, k, grid.V, c, faces, boundary, fc, True, Jb, AB, rhs, bw)
    dense = np.zeros((n, n))
    for row in range(n):
        for d in range(2 * bw + 1):
            col = row + d - bw
            if 0 <= col < n:
                dense[row, col] = AB[row, d]
    np.testing.assert_allclose(dense, np.diag(grid.V) - k * dR_ref, rtol=0, atol=1e-12 * np.abs(dense).max())
    np.testing.assert_allclose(rhs, k * R_ref, rtol=0, atol=1e-12 * k * scale)
    # dR/dJ against central differences of R (closure frozen); error ~ h^2 R''' ~ 1e-9 relative
    h = 1e-6
    for col in (0, n // 2, n - 1):
        Jp = J.copy(); Jp[col] += h
        Jm = J.copy(); Jm[col] -= h
        fd = (reference.operator(Jp, grid, a_r, A, c, True, Jb)[0] - reference.operator(Jm, grid, a_r, A, c, True, Jb)[0]) / (2 * h)
        np.testing.assert_allclose(dR_ref[:, col], fd, rtol=0, atol=1e-6 * np.abs(dR_ref).max())
    # banded LU (no pivoting) against a dense solve
    x = np.empty(n)
    b = rng.random(n)
    kernels.assemble(J, grid.V * J, k, grid.V, c, faces, boundary, fc, True, Jb, AB, rhs, bw)
    kernels.band_solve(AB, b, bw, x)
    np.testing.assert_allclose(x, np.linalg.solve(dense, b), rtol=1e-11, atol=1e-14)


def test_compiled_time_loop_matches_scipy_on_the_numpy_reference(material):
    """The whole compiled run (TR-BDF2 stages, implicit closure, wet surface
    values, events) against scipy's Radau integrating the numpy reference ODE
    ``V dJ/dt = R(J; closure(J))`` (wet values by brentq) on a 4 x 4 grid with
    the plate closure and a free side, continuous contact, t = 5 s. The
    difference is fv2d's time error: measured 4.4e-4, 8.9e-5, 4.7e-6, 2.3e-7
    for tolerances 2e-4, 1e-5, 1e-7, 1e-9 (~ tol^(2/3), second order)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    chi, G, RT, omega, l0, D = material.constants()
    J0 = material.reference_swelling
    p = small_problem(material, t_end=5.0, base_axial=4, base_inner=2, base_outer=2)
    grid = fv2d.make_grid(p)

    def rhs(t, J):
        a_r, a_t, A, _ = reference.closure(J, grid, True, J0, l0)
        Jb = np.array([brentq(lambda x: law.lateral_chemical_potential(x, chi, G, RT, omega, a), 1.0 + 1e-12, 1e3,
                              xtol=1e-14) for a in np.sqrt(A[grid.boundary_cell])])
        return reference.operator(J, grid, a_r, A, material.constants(), True, Jb)[0] / grid.V

    exact = solve_ivp(rhs, (0.0, 5.0), np.full(grid.cells, J0), method="Radau", rtol=1e-10, atol=1e-13,
                      first_step=1e-9).y[:, -1]
    errors = []
    for tol in (1e-7, 1e-9):
        p.tolerance = tol
        errors.append(np.abs(fv2d.run_problem(p).J - exact).max())
    assert errors[0] < 2e-5 and errors[1] < 1e-6 and errors[1] < errors[0] / 5, errors


# ---------------------------------------------------------------------------
# level 2 = level 1 for the laterally constrained column
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("contact", ["puddle", "continuous"])
def test_constrained_column_reproduces_level1_step_for_step(contact):
    case = read_case("seed-disc", overrides=[
        'sample.side="roller"', "sample.radius=5 mm", f'train.contact="{contact}"', "train.period=20 s",
        "train.count=5", "run.duration=200 s", 'run.output_times=["50 s", "150 s"]'])
    s1, s2 = level1_and_level2(case)
    # same integrator, same mesh, closure a = l0 exactly: the same steps ...
    assert s2.counters[kernels.CNT_STEPS] == s1.counters[0]
    # ... and the same field, to the Newton tolerance: every stage stops within NEWTON_TOL = 1e-10 of
    # its solution, level 1 after fresh Newton iterates, level 2 after iterates with the factors of
    # the step's first stage (benchmarks/NOTES.md, "Level 2", 6.4), so the two stop at different points
    # inside it; ~200-300 stages here, measured 1.4e-9 (puddle) and 5.8e-11 (continuous)
    J2 = s2.J[s2.grid.kmap]
    assert np.abs(J2 - s1.J[None, :]).max() < 1e-8
    area = math.pi * case.sample.radius ** 2
    absorbed1 = s1.history[-1, 1] * area
    absorbed2 = s2.history[-1, kernels.COL_V]
    # relative moves of the same size (measured 1.5e-9 / 2e-11)
    assert absorbed2 == pytest.approx(absorbed1, rel=1e-8)
    # the top displacement of every column equals level 1's
    assert s2.history[-1, kernels.COL_UC] == pytest.approx(s1.history[-1, 1], rel=1e-8)
    assert s2.history[-1, kernels.COL_UMAX] == pytest.approx(s1.history[-1, 1], rel=1e-8)


def test_stage_predictor_and_factor_reuse(material):
    """The stages start from the predictors (docs/parts/fv2d.md section 6.4) and reuse the
    factors of the first iterate (reduced.fv2d_kernels.newton_stage): predicted stages are
    counted, and the Newton iterates of the 114 stages here stay below 4 per stage
    (measured 355 = 3.1 per stage; 519 with neither the predictors nor the estimated stop)."""
    kw = dict(mode="puddle", arrivals=np.array([0.0, 4.0, 8.0]), droplet_volume=2e-10, t_end=20.0,
              output_times=np.array([10.0]))
    fast = fv2d.run_problem(small_problem(material, **kw))
    assert fast.counters[kernels.CNT_PREDICTED] > 0
    assert fast.counters[kernels.CNT_NEWTON] < 4 * fast.counters[kernels.CNT_STAGES]
    # the second stage of a step starts with the first stage's factors (the same k; measured 57
    # factorisations in 114 stages: one per step attempt)
    assert fast.counters[kernels.CNT_FACTOR] < 0.6 * fast.counters[kernels.CNT_STAGES]


def test_early_uptake_follows_similarity_solution(material):
    """Constrained column, fresh surface at mu = 0 (bath on the top of a roller
    sample): absorbed volume per area = S sqrt(D t) while the front is far from
    the bottom (t = 5 s: front ~ 0.2 mm in a 1 mm layer). Measured relative
    differences: -8.7e-4 at resolution 1 (top cell 1 um), 6e-5 at resolution 2
    (mesh error of the first cells); asserted 3e-3 and 1e-3, and decreasing."""
    S = sorptivity(material)
    errors = []
    for res in (1, 2):
        p = small_problem(material, side="roller", footprint=2e-3, mode="bath", t_end=5.0, base_axial=20,
                          axial_ratio=1.12, base_inner=2, base_outer=2, top_cell=1e-6, resolution=res)
        s = fv2d.run_problem(p)
        v = s.history[-1, kernels.COL_V] / (math.pi * p.radius ** 2)
        errors.append(abs(v / (S * math.sqrt(material.diffusivity * 5.0)) - 1.0))
    assert errors[0] < 3e-3 and errors[1] < 1e-3 and errors[1] < errors[0]


# ---------------------------------------------------------------------------
# conservation
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("contact", ["puddle", "continuous", "bath"])
def test_solvent_is_conserved(contact):
    """Absorbed + puddle = dispensed (puddle), absorbed = time integral of the
    inflow (continuous, bath), to 1e-9 relative: the discrete balance holds to
    the Newton tolerance (measured 1e-13 .. 1e-12)."""
    case = read_case("seed-disc", overrides=[
        "sample.radius=4 mm", "sample.thickness=1 mm", "train.footprint_radius=2 mm", "train.droplet_volume=1 uL",
        f'train.contact="{contact}"', "train.period=8 s", "train.count=4", "run.duration=60 s",
        'run.output_times=["10 s", "30 s"]'])
    result = fv2d.solve(case)
    assert result.mass_balance_error < 1e-9, result.mass_balance_error
    if contact == "puddle":
        assert result.diagnostics["puddle_emptied"] >= 1  # the located emptying was exercised
        # the puddle volume never goes negative (located to 1e-10 V_d)
        assert result.puddle_volume.min() >= -1e-9 * case.train.droplet_volume
    assert result.absorbed_volume[-1] > 0


# ---------------------------------------------------------------------------
# quantized growth after equilibration
# ---------------------------------------------------------------------------
def test_equilibrates_to_quantized_swelling_and_free_shape():
    """Small droplets, long period, small free sample: after the train the
    field relaxes to J_n = J0 + n V_d / V_p, uniform to 1% of the swelling
    J_n - J0, and the closure's shape is free isotropic swelling."""
    case = read_case("seed-disc", overrides=[
        "sample.radius=2 mm", "sample.thickness=0.5 mm", "train.footprint_radius=1 mm",
        "train.droplet_volume=0.05 uL", 'train.contact="puddle"', "train.period=1500 s", "train.count=3",
        "run.duration=12000 s", 'run.output_times=["1000 s"]'])
    result = fv2d.solve(case)
    J0 = case.material.reference_swelling
    Jn = float(quantized_swelling(case, 3))
    assert result.mass_balance_error < 1e-9
    assert result.puddle_volume[-1] == 0.0 or abs(result.puddle_volume[-1]) < 1e-9 * case.train.droplet_volume
    # mean J from the balance: J_n to the conservation tolerance
    assert result.final_mean_J == pytest.approx(Jn, rel=1e-9)
    # uniform to 1% of the swelling (measured spread: see docs/parts/fv2d.md)
    assert result.final_max_J - result.final_min_J < 0.01 * (Jn - J0)
    # the uniform free sample is stress-free: top and side displacements of free swelling
    free = (Jn / J0) ** (1 / 3) - 1
    assert result.max_displacement[-1] == pytest.approx(case.sample.thickness * free, rel=1e-2)
    r, z = result.profiles[max(result.profiles)]
    assert r.max() - case.sample.radius == pytest.approx(case.sample.radius * free, rel=1e-2)
    assert result.shape == "uniform"
    assert result.temporal_regime == "quantized"


# ---------------------------------------------------------------------------
# convergence under grid refinement (measured order)
# ---------------------------------------------------------------------------
def _refinement(material, resolutions=(1, 2, 4), **kw):
    values = []
    for res in resolutions:
        p = small_problem(material, resolution=res, t_end=30.0, tolerance=1e-7, **kw)
        s = fv2d.run_problem(p)
        values.append((s.history[-1, kernels.COL_V], s.history[-1, kernels.COL_UMAX]))
    values = np.array(values)
    e1 = np.abs(values[0] - values[1])
    e2 = np.abs(values[1] - values[2])
    return values, np.log2(e1 / e2), e2


def test_grid_convergence_order_column(material):
    """Nested grids (every cell split in two in r and Z; resolution 1, 2, 4) of
    the 2-D code on the constrained column (roller side, whole top wet),
    absorbed volume at 30 s, time error made negligible (tolerance 1e-7): the
    scheme is second order (measured 1.9987, as level 1)."""
    values, order, _ = _refinement(material, side="roller", footprint=2e-3, mode="bath", base_axial=40,
                                   axial_ratio=1.12, base_inner=1)
    assert 1.8 < order[0] < 2.2, order


@pytest.mark.slow
def test_grid_convergence_order_footprint_edge(material):
    """The same on a 2-D problem: footprint r <= 1 mm on a free 2 mm sample
    (plate closure). The switch from mu = 0 to no-flux at r = a is a sqrt
    singularity, which limits the absorbed volume to first order (measured
    1.08); the top displacement converges at 1.80. Asserted: > 0.8 and > 1.5,
    and the finest grid within 2% (Richardson estimate). Takes ~40 s."""
    values, order, e2 = _refinement(material, base_axial=12, axial_ratio=1.25, base_inner=6, base_outer=6)
    assert order[0] > 0.8 and order[1] > 1.5, order
    richardson = e2 / (2.0 ** order - 1.0)
    assert np.all(richardson < 0.02 * np.abs(values[2])), richardson / np.abs(values[2])


# ---------------------------------------------------------------------------
# invariance and the wetting step
# ---------------------------------------------------------------------------
def test_scale_invariance(material):
    """Lengths x k, times x k^2: identical steps, absorbed volume x k^3 and
    displacements x k to round-off (1e-9)."""
    k = 3.0
    base = dict(mode="puddle", arrivals=np.array([0.0, 5.0]), droplet_volume=2e-10, t_end=30.0,
                output_times=np.array([7.0]))
    p1 = small_problem(material, **base)
    s1 = fv2d.run_problem(p1)
    p2 = small_problem(material, mode="puddle", arrivals=np.array([0.0, 5.0 * k * k]), droplet_volume=2e-10 * k ** 3,
                       t_end=30.0 * k * k, output_times=np.array([7.0 * k * k]), radius=2e-3 * k,
                       thickness=1e-3 * k, footprint=1e-3 * k)
    s2 = fv2d.run_problem(p2)
    assert s1.counters[kernels.CNT_STEPS] == s2.counters[kernels.CNT_STEPS]
    assert s2.history[-1, kernels.COL_V] == pytest.approx(k ** 3 * s1.history[-1, kernels.COL_V], rel=1e-9)
    assert s2.history[-1, kernels.COL_UMAX] == pytest.approx(k * s1.history[-1, kernels.COL_UMAX], rel=1e-9)
    np.testing.assert_allclose(s2.J, s1.J, rtol=1e-9)


def _absorbed_at_outputs(solution):
    J0 = solution.problem.J0
    return np.array([np.sum(solution.grid.V * (J - J0)) / J0 for _, J in sorted(solution.snapshots.items())])


def test_wetting_ramp_only_shifts_time(material):
    """docs/theory.md, "Numerical hazards", as level 1: a linear ramp of the wet surface value
    over tau delays the uptake by a fraction of tau, so halving it changes the
    absorbed volume by ~ tau/(4 t) (0.4% at 10 tau, measured). Asserted: the
    change decays like 1/t, is below 0.1% from 100 ramp times on, and the
    default (no ramp, tiny first steps) is the tau -> 0 limit of the trend."""
    tau = 0.05
    times = np.array([10 * tau, 100 * tau, 1000 * tau])

    def uptake(ramp):
        p = small_problem(material, ramp_time=ramp, t_end=times[-1], output_times=times, tolerance=1e-5)
        return _absorbed_at_outputs(fv2d.run_problem(p))

    full, half, none = uptake(tau), uptake(tau / 2), uptake(0.0)
    change = half / full - 1.0
    assert np.all(change > 0)
    assert change[1] < 1e-3 and change[2] < 1e-4
    assert 6.0 < change[0] / change[1] < 14.0  # ~ 1/t: a pure time shift
    assert np.max(np.abs(none / half - 1.0) / change) < 1.2


def test_first_step_size_does_not_matter(material):
    values = []
    for first in (1e-6, 5e-7):
        p = small_problem(material, first_step=first, t_end=10.0, output_times=np.array([1.0, 10.0]))
        values.append(_absorbed_at_outputs(fv2d.run_problem(p)))
    # both follow the error-controlled steps after a few growth steps: 0.1%
    assert np.max(np.abs(values[1] / values[0] - 1.0)) < 1e-3


# ---------------------------------------------------------------------------
# the RunResult of a preset, regularity at the axis
# ---------------------------------------------------------------------------
def test_seed_disc_run_result():
    case = read_case("seed-disc")
    result = fv2d.solve(case)
    assert result.model == "fv2d" and result.completed
    assert result.mass_balance_error < 1e-9
    for t in list(case.train.arrival_times) + list(case.run.output_times):
        assert np.any(np.isclose(result.times, t, rtol=0, atol=1e-9)), t
    assert np.all(np.diff(result.times) > 0)
    assert set(case.run.output_times) <= set(result.profiles)
    assert len(result.fields) == len(result.profiles)
    f = result.fields[-1]
    nv = f.points.shape[0]
    assert f.cells["quad"].max() < nv and f.point_data["displacement"].shape == (nv, 2)
    for key in ("J", "mu", "solvent_fraction"):
        assert f.point_data[key].shape == (nv,) and np.all(np.isfinite(f.point_data[key]))
    assert result.shape == "mesa"  # case v of the paper
    assert result.compile_time_s >= 0 and result.wall_time_s > 0
    assert result.diagnostics["inflow_volume_m3"] == pytest.approx(result.absorbed_volume[-1], rel=1e-9)
    assert 0 < result.train_end_max_displacement
    # regular at the axis: the first columns' displacement and hoop strain vary smoothly
    r, z = result.profiles[max(result.profiles)]
    top = z[: len(r) // 2]
    assert abs(top[1] - top[2]) < 0.05 * abs(top[1] - case.sample.thickness)


# ---------------------------------------------------------------------------
# bad input and failures
# ---------------------------------------------------------------------------
def test_nonpositive_effective_diffusivity_is_input_error(material):
    """The Flory–Huggins law with constant chi has no spinodal on the swelling
    path J0 .. J(mu = 0) (docs/parts/fv2d.md), so the guards are exercised with
    an unphysical constant set: D_eff <= 0 -> InputError, in the case check and
    in the compiled kernel."""
    case = read_case("seed-disc")
    object.__setattr__(case.material, "diffusivity", -6.1e-9)  # bypass validation on purpose
    with pytest.raises(InputError, match="D_eff"):
        fv2d.solve(case)
    c = material.constants().copy()
    c[C_D] = -6.1e-9
    with pytest.raises(InputError, match="D_eff"):
        fv2d.run_problem(small_problem(material, constants=c))


def test_checkpoint_resume_gives_the_same_run():
    """Checkpoints at output times; resuming from the first continues the same
    run (same steps and final field to round-off)."""
    import pickle

    from hierarchy.results import RunOptions

    case = read_case("seed-disc", overrides=[
        "sample.radius=4 mm", "train.footprint_radius=2 mm", "train.droplet_volume=1 uL", 'train.contact="puddle"',
        "train.period=8 s", "train.count=3", "run.duration=40 s", 'run.output_times=["10 s", "20 s"]'])
    saved = []
    full = fv2d.solve(case, RunOptions(save_checkpoint=lambda state: saved.append(pickle.dumps(state))))
    assert len(saved) == 4  # 10 s, 20 s, the train end (24 s), the end (40 s)
    resumed = fv2d.solve(case, RunOptions(resume=True, load_checkpoint=lambda: pickle.loads(saved[0])))
    assert resumed.steps == full.steps
    assert resumed.absorbed_volume[-1] == pytest.approx(full.absorbed_volume[-1], rel=1e-12)
    assert resumed.mass_balance_error < 1e-9


def test_solver_failure_keeps_partial_state(material):
    p = small_problem(material, max_steps=5)
    with pytest.raises(SolverError) as info:
        fv2d.run_problem(p)
    assert info.value.time_reached is not None and info.value.time_reached < p.t_end
    assert isinstance(info.value.state, fv2d.Solution)


def test_the_validity_statement_quotes_the_cross_model_table():
    """The numbers of fv2d.VALIDITY (printed on every geometric map) are the
    largest differences of the generated table it cites: regenerating the
    table without updating the statement fails here."""
    import re
    from pathlib import Path

    table = (Path(__file__).resolve().parents[1] / "docs" / "parts" / "cross-model-table.md").read_text()
    rows = [line.split("|")[1:-1] for line in table.splitlines() if re.match(r"\| (seed|case)-", line)]
    absorbed = max(float(row[3].strip().rstrip("%")) for row in rows)
    max_u = max(float(row[4].strip().rstrip("%")) for row in rows)
    same_shape = sum(a.strip() == b.strip() for a, b in (row[6].split("/") for row in rows))
    assert f"same shape class in all {len(rows)}" in fv2d.VALIDITY and same_shape == len(rows)
    assert f"absorbed volume within {absorbed:.1f}%" in fv2d.VALIDITY
    assert f"max displacement within {max_u:.1f}%" in fv2d.VALIDITY


def test_the_top_cell_resolves_the_wet_skin_and_leaves_the_presets_alone():
    """The wet-skin rule binds for a large droplet on a small footprint (the random case that was 2.9 %
    from its resolution 2: a 47 um top cell across a 17 um skin), gives no preset another top cell,
    and scales like a length (lengths x2, times x4)."""
    from hierarchy.equilibrium import equilibrium_swelling
    from reduced.fv1d import droplet_top_cell

    def layer_rule(case):
        J_lat = equilibrium_swelling(case.material, "lateral")
        return droplet_top_cell(case.train.droplet_volume / case.train.footprint_area,
                                case.material.reference_swelling, J_lat, fv2d.TOP_CELLS_PER_DROPLET_LAYER)

    for name in ("seed-disc", "seed-cylinder", "case-ii", "case-iv", "case-vi", "phadnis-film"):
        for preset in ("pdms33-hexane", "pdms33-hexane-calibrated"):
            case = read_case(name, [f"material.preset={preset}"])
            assert fv2d.problem_from_case(case).top_cell == layer_rule(case), (name, preset)
    def small(L: float = 1.0) -> list[str]:  # lengths x L, volumes x L^3, times x L^2
        return [f"sample.radius={2.16e-3 * L}", f"sample.thickness={3.75e-3 * L}", "sample.side=roller",
                "train.count=2", f"train.droplet_volume={4.85e-9 * L ** 3}", f"train.period={17.6 * L ** 2}",
                f"train.footprint_radius={1.08e-3 * L}", "train.contact=continuous",
                f"run.duration={52.8 * L ** 2}", "run.output_times=[]"]

    case = read_case("seed-disc", small())
    J_lat = equilibrium_swelling(case.material, "lateral")
    top = fv2d.problem_from_case(case).top_cell
    assert layer_rule(case) > 40e-6  # the droplet layer's rule alone: 47 um
    assert top == pytest.approx(fv2d.wet_skin_depth(case.material, J_lat, 17.6) / fv2d.TOP_CELLS_PER_WET_SKIN)
    assert 6e-6 < top < 8e-6  # sqrt(1.66e-11 m^2/s x 17.6 s) / 2.5 = 6.8 um
    assert fv2d.problem_from_case(read_case("seed-disc", small(2.0))).top_cell == pytest.approx(2 * top, rel=1e-12)


def _random_rows(name: str) -> tuple[list[dict], float, float]:
    """The stored rows of ``benchmarks/cross_model_random.py`` in docs/data/``name`` (every run of both
    levels ended in a result) and their largest |difference| of absorbed volume and max displacement, %."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "docs" / "data" / name
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert all(row["fv2d"].get("ok") and row["fe"].get("ok") for row in rows)
    return (rows, 100 * max(abs(row["d_absorbed"]) for row in rows),
            100 * max(abs(row["d_max_u"]) for row in rows))


def test_the_validity_statement_quotes_the_random_cases():
    """The random-case numbers of fv2d.VALIDITY are the largest differences of the stored rows of
    ``benchmarks/cross_model_random.py`` (seeds 1-6, and 7-8 with ``--forms``) it cites, and its sign
    statement holds."""
    rows, absorbed, max_u = _random_rows("cross-model-random.jsonl")
    assert f"On {len(rows)} random variants" in fv2d.VALIDITY
    assert f"same shape class in {sum(row['same_shape'] for row in rows)}," in fv2d.VALIDITY
    assert f"absorbed volume within {absorbed:.1f}%" in fv2d.VALIDITY
    assert f"max displacement within {max_u:.1f}%" in fv2d.VALIDITY
    higher = [max(row["d_absorbed"], row["d_max_u"]) for row in rows]
    assert f"fv2d higher by over 0.1% in {sum(h > 1e-3 for h in higher)}, by at most {100 * max(higher):.1f}%" in fv2d.VALIDITY
    forms, absorbed, max_u = _random_rows("cross-model-random-forms.jsonl")
    assert (f"on {len(forms)} more with an exponential mobility, a surface permeance or an ambient vapour"
            in " ".join(fv2d.VALIDITY.split()))
    assert (f"the same shape class in {sum(row['same_shape'] for row in forms)}, absorbed volume within {absorbed:.1f}%, "
            f"max displacement within {max_u:.1f}%") in fv2d.VALIDITY


# a laterally constrained 1 mm column with its whole top wet: the closure's fixed point sees
# a layer-uniform field whose round-off across the radius (~1e-11 in J) is above its tolerance. Before the
# fixed point fell back to a preconditioner that contracts every part of the field
# (reduced.fv2d_kernels.update_closure), those deviations grew by (kappa - 1) c ~ 4 per iterate until exp()
# overflowed: ZeroDivisionError from run_segment at 17db64f for the calibrated column with exponents 2..6,
# and for the published column of the test above on the default radial grid
CONSTRAINED_THIN_COLUMN = ["sample.side=roller", "sample.radius=5 mm", "sample.thickness=1 mm",
                           "train.footprint_radius=5 mm", "material.preset=pdms33-hexane-calibrated",
                           "train.contact=continuous", "train.period=17.6 s", "train.count=34", "run.duration=10 min",
                           'run.output_times=["5 min"]']
PUBLISHED_COLUMN = ['sample.side="roller"', "sample.radius=5 mm", 'train.contact="continuous"', "train.period=20 s",
                    "train.count=5", "run.duration=200 s", 'run.output_times=["50 s", "150 s"]']


@pytest.mark.parametrize("overrides", [
    CONSTRAINED_THIN_COLUMN + ["material.mobility_law=exponential", "material.mobility_exponent=2"],
    CONSTRAINED_THIN_COLUMN + ["material.mobility_law=exponential", "material.mobility_exponent=4"],
    PUBLISHED_COLUMN,
], ids=["calibrated-exponential-2", "calibrated-exponential-4", "published-hong"])
def test_constrained_column_on_the_default_radial_grid_equals_level1(overrides):
    case = read_case("seed-disc", overrides=overrides)
    s1, s2 = level1_and_level2(case, default_radial_grid=True)
    # the closure is a = l0 to round-off (u = 0 for an r-independent field on a roller side): the same
    # steps as level 1 and the same field to the Newton tolerance, as in the test above (measured
    # 3.2e-10 for the published column; the closure now converges on the round-off's part too)
    assert s2.counters[kernels.CNT_STEPS] == s1.counters[0]
    assert np.abs(s2.J[s2.grid.kmap] - s1.J[None, :]).max() < 1e-8
    area = math.pi * case.sample.radius ** 2
    assert s2.history[-1, kernels.COL_V] == pytest.approx(s1.history[-1, 1] * area, rel=1e-8)
    assert s2.history[-1, kernels.COL_UMAX] == pytest.approx(s1.history[-1, 1], rel=1e-8)
