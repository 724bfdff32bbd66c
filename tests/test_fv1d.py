"""Level 1 (reduced.fv1d): closed forms, conservation, convergence, invariance.

Tolerances are justified next to each assertion; the numbers measured when
these tests were written are in docs/parts/fv1d.md.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from hierarchy.case import read_case
from hierarchy.classify import quantized_swelling, timescales
from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import InputError, SolverError
from hierarchy.sorption import sorptivity
from reduced import fv1d, fv1d_kernels as kernels, fv1d_reference as reference
from reduced.compiled_law import model_constants

PUDDLE = ['train.contact="puddle"']


@pytest.fixture(scope="module")
def material():
    return read_case("seed-disc").material


@pytest.fixture(scope="module")
def J_wet(material):
    return equilibrium_swelling(material, "lateral")


def column(material, J_wet, **kw):
    kw.setdefault("mode", "bath")
    return fv1d.ColumnProblem(constants=material.constants(), J0=material.reference_swelling, J_wet=J_wet, **kw)


def assert_balanced(result, tol=1e-9):
    """Mass balance (absorbed + puddle = dispensed, or absorbed = inflow) in every run."""
    assert result.mass_balance_error < tol, result.mass_balance_error


def column_balance(solution):
    """``(1/J0) sum h (J - J0)`` against the time integral of the inflow, relative."""
    v = solution.displacement[-1]
    inflow = solution.history[-1, kernels.COL_INFLOW]
    return abs(v - inflow) / max(abs(inflow), 1e-300)


# ---------------------------------------------------------------------------
# compiled kernel against the numpy reference
# ---------------------------------------------------------------------------
def test_compiled_step_matches_numpy_reference(material, J_wet):
    mesh = fv1d.graded_mesh(1e-3, 0.5)
    n = mesh.widths.size
    c = model_constants(material.constants(), 0.0, math.inf)  # the Hong law, drained (read by name and index)
    J0 = material.reference_swelling
    J = J0 + 0.5 * (1.0 + np.cos(np.pi * mesh.centres / 1e-3)) ** 2  # smooth, J in (J0, J0 + 2)
    dt = 0.37
    Jg, J1, est = np.empty(n), np.empty(n), np.empty(n)
    w, B, fn = np.zeros((12, n)), np.empty(n), np.empty(n)
    counters = np.zeros(kernels.N_COUNTERS, dtype=np.int64)
    ok, *_ = kernels.trbdf2_step(J, 0.0, dt, mesh.widths, mesh.distances, c, True,
                                 kernels.Wetting(0.0, J[0], J_wet, 0.0), kernels.StageWork(Jg, est, w, B, fn, counters),
                                 J1)
    assert ok
    J_ref, est_ref = reference.trbdf2_step(J, dt, mesh.widths, c, True, J_wet)
    # both converge Newton to 1e-10..1e-12 in J, quadratically: agreement far below
    assert np.max(np.abs(J1 - J_ref)) < 1e-12
    assert np.max(np.abs(est - est_ref)) < 1e-10 * np.max(np.abs(est_ref)) + 1e-13
    # residual itself, bit-for-bit up to round-off
    phi, deff, R, fm, dfm = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    kernels.evaluate(J, c, phi, deff, fm, dfm)
    top, _ = kernels.top_inflow(J, phi, deff, fm, dfm, c, mesh.widths[0], True, J_wet,
                                float(material.lateral_kirchhoff_potential(J_wet)), np.zeros(1))
    kernels.residual(phi, fm, mesh.distances, c[4] ** 2, top, R)
    R_ref, top_ref = reference.residual(J, mesh.widths, c, True, J_wet)
    scale = np.max(np.abs(R_ref))
    assert np.max(np.abs(R - R_ref)) < 1e-11 * scale
    assert abs(top - top_ref) < 1e-11 * abs(top_ref)


def test_compiled_run_matches_numpy_reference_march(material, J_wet):
    """The whole compiled time loop (fixed steps, bath) equals 40 reference steps."""
    problem = column(material, J_wet, thickness=1e-3, t_end=10.0, fixed_step=0.25, resolution=0.5,
                     output_times=np.array([10.0]))
    solution = fv1d.solve_column(problem)
    assert solution.counters[kernels.CNT_STEPS] == 40
    mesh = solution.mesh
    J_ref = reference.march(np.full(mesh.widths.size, material.reference_swelling), 0.25, 40, mesh.widths,
                            material.constants(), True, J_wet)
    assert np.max(np.abs(solution.J - J_ref)) < 1e-10


# ---------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------
def test_bath_long_time_is_the_constrained_equilibrium(material, J_wet):
    # 0.1 mm layer: slowest relaxation time 4 H^2/(pi^2 D_eff(J_s)) ~ 250 s; 1e5 s is 400 of them
    problem = column(material, J_wet, thickness=1e-4, t_end=1e5, output_times=np.array([1e5]))
    solution = fv1d.solve_column(problem)
    assert np.max(np.abs(solution.J - J_wet)) < 1e-6
    assert column_balance(solution) < 1e-9


def test_quantized_plateaus_and_final_state():
    # whole top wet (a = R_s), roller side: the column is the whole sample and
    # J_n = J0 + n V_d / V_p exactly; period 2e5 s >> delta^2 / min D_eff (~ 1e3 s here)
    case = read_case("seed-disc", PUDDLE + [
        'sample.side="roller"', 'sample.radius="5 mm"', 'train.footprint_radius="5 mm"', 'sample.thickness="0.5 mm"',
        "train.count=3", 'train.period="2e5 s"', 'run.duration="6e5 s"', 'run.output_times=["1.9e5 s", "3.9e5 s"]',
    ])
    result = fv1d.solve(case)
    J_n = quantized_swelling(case, np.arange(1, 4))
    plateaus = [result.thickness_profiles[t][1] for t in (1.9e5, 3.9e5, 6e5)]
    for J, expected in zip(plateaus, J_n):
        assert np.max(np.abs(J - expected)) < 1e-4
    assert abs(result.final_mean_J - J_n[-1]) < 1e-4
    assert abs(result.final_max_J - J_n[-1]) < 1e-4 and abs(result.final_min_J - J_n[-1]) < 1e-4
    assert result.temporal_regime == "quantized"
    assert result.shape == "uniform"
    assert "exact solution" in result.model_note
    assert_balanced(result)


def test_small_step_in_mu_follows_crank_series(material):
    """Surface J0 -> J0 + 1e-5: linear diffusion with l0^2 D_eff(J0) in Z; the
    nonlinearity enters at O(1e-5 dlnD/dJ) ~ 1e-4, the discretisation at ~3e-4
    (measured), both below the 1e-3 asked for."""
    J0 = material.reference_swelling
    dJ = 1e-5
    H = 1e-3
    D_lin = material.reference_stretch ** 2 * float(material.lateral_effective_diffusivity(J0))
    T = H * H / D_lin
    times = np.array([0.01, 0.03, 0.1, 0.3, 1.0, 2.0]) * T
    problem = column(material, J0 + dJ, thickness=H, t_end=times[-1], output_times=times)
    solution = fv1d.solve_column(problem)
    fraction = solution.at_outputs() / (dJ * H / J0)
    m = np.arange(200)[:, None]
    crank = 1.0 - np.sum(8.0 / ((2 * m + 1) ** 2 * np.pi ** 2)
                         * np.exp(-D_lin * (2 * m + 1) ** 2 * np.pi ** 2 * times / (4 * H * H)), axis=0)
    assert np.max(np.abs(fraction - crank)) < 1e-3
    assert column_balance(solution) < 1e-9


def test_early_uptake_is_sorptivity_times_sqrt_Dt(material, J_wet):
    """Semi-infinite regime (t << H^2/D = 2.6e4 s for 12.5 mm). The surface
    boundary layer is 19x thinner than sqrt(D t) (D_eff collapses 365x), so the
    mesh is refined twice and only t >= 10 s is checked (0.2% there, measured)."""
    S = sorptivity(material)
    D = material.diffusivity
    times = np.array([10.0, 30.0, 100.0])
    problem = column(material, J_wet, thickness=12.5e-3, t_end=100.0, output_times=times, resolution=4,
                     tolerance=2e-6)
    solution = fv1d.solve_column(problem)
    ratio = solution.at_outputs() / (S * np.sqrt(D * times))
    assert np.max(np.abs(ratio - 1.0)) < 5e-3


def test_first_puddle_empties_at_level0_absorption_time():
    # thick sample (front far from the bottom), a single droplet on the default footprint
    case = read_case("seed-cylinder", PUDDLE + ["train.count=1", 'run.duration="60 s"', "run.output_times=[]",
                                               ])
    result = fv1d.solve(case)
    t_a = timescales(case).absorption_s
    emptied = result.diagnostics["puddle_emptied_times_s"]
    assert len(emptied) == 1
    assert abs(emptied[0] / t_a - 1.0) < 5e-3
    assert_balanced(result)


# ---------------------------------------------------------------------------
# invariances
# ---------------------------------------------------------------------------
def _nondimensional(result, length, time_scale):
    times = result.times / time_scale
    return times, result.center_displacement / length, result.puddle_volume / length ** 3


def test_diffusivity_scaling_is_exact():
    """D x k with all times / k: the same non-dimensional run (to round-off)."""
    k = 3.0
    base = read_case("seed-disc", PUDDLE)
    scaled = read_case("seed-disc", PUDDLE + [
        f'material.diffusivity="{6.1e-9 * k} m^2/s"', f'train.period="{15.0 / k} s"',
        f'run.duration="{420.0 / k} s"', f'run.output_times=["{60 / k} s", "{180 / k} s", "{300 / k} s"]',
    ])
    a, b = fv1d.solve(base), fv1d.solve(scaled)
    ta, ua, qa = _nondimensional(a, 1.0, 1.0)
    tb, ub, qb = _nondimensional(b, 1.0, 1.0 / k)
    assert ta.shape == tb.shape
    assert np.allclose(ta, tb, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(ub - ua)) < 1e-6 * np.max(ua)
    assert np.max(np.abs(qb - qa)) < 1e-6 * np.max(qa)
    assert a.temporal_regime == b.temporal_regime
    assert_balanced(a), assert_balanced(b)


def test_length_scaling_is_exact():
    """Lengths x k, droplet volume x k^3, times x k^2: same non-dimensional run."""
    k = 2.5
    base = read_case("seed-disc", PUDDLE)
    scaled = read_case("seed-disc", PUDDLE + [
        f'sample.thickness="{1.0 * k} mm"', f'sample.radius="{12.5 * k} mm"', f'train.footprint_radius="{5.0 * k} mm"',
        f'train.droplet_volume="{10.0 * k ** 3} uL"', f'train.period="{15.0 * k * k} s"',
        f'run.duration="{420.0 * k * k} s"',
        f'run.output_times=["{60 * k * k} s", "{180 * k * k} s", "{300 * k * k} s"]',
    ])
    a, b = fv1d.solve(base), fv1d.solve(scaled)
    ta, ua, qa = _nondimensional(a, 1e-3, 1.0)
    tb, ub, qb = _nondimensional(b, 1e-3 * k, k * k)
    assert ta.shape == tb.shape
    assert np.allclose(ta, tb, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(ub - ua)) < 1e-6 * np.max(ua)
    assert np.max(np.abs(qb - qa)) < 1e-6 * np.max(qa)


# ---------------------------------------------------------------------------
# convergence
# ---------------------------------------------------------------------------
def test_space_convergence_is_second_order(material, J_wet):
    """Nested graded meshes (each cell split in two); absorbed volume at 30 s in
    a 1 mm bath layer, time error made negligible (tolerance 1e-7)."""
    values = []
    for resolution in (1, 2, 4):
        problem = column(material, J_wet, thickness=1e-3, t_end=30.0, output_times=np.array([30.0]),
                         resolution=resolution, tolerance=1e-7)
        values.append(fv1d.solve_column(problem).at_outputs()[0])
    d1, d2 = values[1] - values[0], values[2] - values[1]
    order = math.log2(abs(d1 / d2))
    assert 1.8 < order < 2.2, order  # measured 1.9987


def test_time_convergence_is_second_order(material, J_wet):
    """Constant steps (error control off) on a smooth problem: an insulated
    layer relaxing from a smooth profile (the wetting step is not smooth in
    time and would hide the scheme's order)."""
    H = 1e-3
    mesh = fv1d.graded_mesh(H, 1.0)
    initial = material.reference_swelling + 0.8 * (1.0 + np.cos(np.pi * mesh.centres / H))
    finals = []
    for dt in (2.0, 1.0, 0.5, 0.25):
        problem = column(material, J_wet, mode="insulated", thickness=H, t_end=40.0, fixed_step=dt,
                         initial=initial, output_times=np.array([40.0]))
        solution = fv1d.solve_column(problem)
        finals.append(solution.J.copy())
        # insulated: nothing enters or leaves
        assert abs(np.sum(mesh.widths * (solution.J - initial))) < 1e-12 * H
    diffs = [np.max(np.abs(finals[k] - finals[k + 1])) for k in range(3)]
    orders = [math.log2(diffs[k] / diffs[k + 1]) for k in range(2)]
    assert all(1.85 < p < 2.2 for p in orders), orders  # measured 2.02, 2.01


def test_default_resolution_is_within_half_a_percent_of_4x_refined():
    coarse = fv1d.solve(read_case("seed-disc", PUDDLE))
    fine = fv1d.solve(read_case("seed-disc", PUDDLE + ["numerics.resolution=4", "numerics.time_tolerance=2e-5"]))
    assert abs(coarse.center_displacement[-1] / fine.center_displacement[-1] - 1.0) < 5e-3
    assert abs(coarse.train_end_max_displacement / fine.train_end_max_displacement - 1.0) < 5e-3


# ---------------------------------------------------------------------------
# wetting: ramp and first step
# ---------------------------------------------------------------------------
def test_wetting_ramp_only_shifts_time(material, J_wet):
    """A ramp of the surface J over tau delays the sqrt(t) uptake by a fraction
    of tau, so halving it changes the absorbed volume by ~ a tau/(4 t): 0.35% at
    10 tau, 0.03% at 100 tau (measured). We assert the shift decays like 1/t and
    is below 0.1% from 100 ramp times on; the default (no ramp, tiny first
    steps) is the tau -> 0 limit."""
    tau = 0.1
    times = np.array([10 * tau, 100 * tau, 1000 * tau])

    def uptake(ramp):
        problem = column(material, J_wet, thickness=12.5e-3, t_end=times[-1], output_times=times,
                         resolution=2, ramp_time=ramp, tolerance=1e-5)
        return fv1d.solve_column(problem).at_outputs()

    full, half, none = uptake(tau), uptake(tau / 2), uptake(0.0)
    change = half / full - 1.0
    assert np.all(change > 0)
    assert change[1] < 1e-3 and change[2] < 1e-4
    assert 7.0 < change[0] / change[1] < 13.0  # ~ 1/t: a pure time shift
    assert np.max(np.abs(none / half - 1.0) / change) < 1.2  # no-ramp limit continues the trend


def test_first_step_size_does_not_matter(material, J_wet):
    times = np.array([1.0, 10.0])
    values = []
    for first in (1e-6, 5e-7):
        problem = column(material, J_wet, thickness=1e-3, t_end=10.0, output_times=times, first_step=first)
        values.append(fv1d.solve_column(problem).at_outputs())
    assert np.max(np.abs(values[1] / values[0] - 1.0)) < 1e-3


# ---------------------------------------------------------------------------
# the RunResult of a droplet train
# ---------------------------------------------------------------------------
def test_seed_disc_puddle_result_is_complete():
    case = read_case("seed-disc", PUDDLE)
    result = fv1d.solve(case)
    arrivals = case.train.arrival_times
    for t in list(arrivals) + list(case.run.output_times):
        assert np.any(np.isclose(result.times, t, rtol=0, atol=1e-9)), t
    assert set(result.profiles) == set(case.run.output_times) | {case.run.duration}
    assert set(result.thickness_profiles) == set(result.profiles)
    r, z = result.profiles[case.run.duration]
    assert r[0] == 0.0 and np.isclose(z[0], case.sample.thickness + result.center_displacement[-1])
    assert np.isclose(r[-1], case.sample.radius) and z[-1] == 0.0
    assert result.temporal_regime == "matched"  # first droplet empties (9.85 s < 15 s), later ones flood
    assert result.shape == "mesa"
    assert result.train_end_max_displacement > 0
    assert result.wall_time_s > 0 and result.compile_time_s > 0 and result.steps > 10
    assert np.all(result.absorbed_volume[1:] >= result.absorbed_volume[:-1] - 1e-18)
    assert_balanced(result)
    assert "column under the footprint" in result.model_note


@pytest.mark.parametrize("contact", ["continuous", "bath"])
def test_continuous_and_bath_report_inflow(contact):
    case = read_case("seed-disc", [f'train.contact="{contact}"'])
    result = fv1d.solve(case)
    inflow = result.diagnostics["inflow_volume_m3"]
    assert abs(result.absorbed_volume[-1] - inflow) < 1e-9 * inflow
    dispensed = np.searchsorted(np.asarray(case.train.arrival_times), result.times, side="right") * case.train.droplet_volume
    assert np.allclose(result.puddle_volume, dispensed - result.absorbed_volume, rtol=0, atol=1e-18)
    assert_balanced(result)
    if contact == "continuous":
        # insulated after count * period: the column then only redistributes
        after = result.times >= case.train.end_time
        assert np.ptp(result.absorbed_volume[after]) < 1e-12 * result.absorbed_volume[-1]


def test_regimes_from_the_simulation():
    flooding = fv1d.solve(read_case("seed-disc", PUDDLE + ['train.period="2 s"', 'run.duration="120 s"',
                                                              'run.output_times=["60 s"]']))
    assert flooding.temporal_regime == "flooding"
    assert flooding.diagnostics["puddle_emptied_times_s"] == [] or min(
        flooding.diagnostics["puddle_emptied_times_s"]) > flooding.case.train.end_time
    results = {}
    for period in (60, 200, 1000):
        results[period] = fv1d.solve(read_case("seed-disc", PUDDLE + [
            f'train.period="{period} s"', "train.count=4", f'run.duration="{4 * period} s"', "run.output_times=[]"]))
        # every droplet is absorbed within its period (t_a = 9.9 s on the fresh layer, ~ 15-30 s later)
        assert results[period].diagnostics["regime"]["droplets_absorbed_before_next"] == 4
    # 60 s: absorbed, far from uniform; 200 s: level 0 says quantized (t_a/t_dt = 0.05)
    # but the layer still carries a spread of ~1 quantum when the next droplet lands
    assert results[60].temporal_regime == "matched"
    assert results[200].temporal_regime == "matched"
    assert 0.5 < results[200].diagnostics["regime"]["max_spread_before_next_over_quantum"] < 2.0
    assert results[1000].temporal_regime == "quantized"
    for result in [flooding, *results.values()]:
        assert_balanced(result)


# ---------------------------------------------------------------------------
# bad input and failures
# ---------------------------------------------------------------------------
def test_spinodal_in_the_range_reached_is_input_error(material):
    # chi = 1: dmu/dJ < 0 for J > 2 chi/(2 chi - 1) = 2; a surface value of 3 crosses it
    spinodal = material.with_changes(chi=1.0)
    problem = fv1d.ColumnProblem(constants=spinodal.constants(), J0=spinodal.reference_swelling, J_wet=3.0,
                                 thickness=1e-3, mode="bath", t_end=1.0)
    with pytest.raises(InputError, match="spinodal"):
        fv1d.solve_column(problem)


def test_spinodal_through_simulate_is_input_error(monkeypatch):
    """A case cannot reach a spinodal with this law (the mu = 0 equilibrium lies
    below it); pretend the surface value did, to check the model's own guard."""
    import hierarchy.equilibrium as equilibrium

    monkeypatch.setattr(equilibrium, "equilibrium_swelling", lambda material, constraint="free", mu=0.0: 3.0)
    monkeypatch.setattr("hierarchy.sorption.check_positive_diffusivity", lambda *a, **k: None)
    case = read_case("seed-disc", ["material.chi=1.0"])
    with pytest.raises(InputError, match="spinodal"):
        fv1d.solve(case)


def test_step_budget_exhausted_is_solver_error_with_partial_state(material, J_wet):
    problem = column(material, J_wet, thickness=1e-3, t_end=100.0, max_steps=20)
    with pytest.raises(SolverError) as info:
        fv1d.solve_column(problem)
    assert 0 < info.value.time_reached < 100.0
    assert info.value.state.history.shape[0] > 1


# a fresh process: compile_kernels, then the numba dispatchers' cache statistics (hits, misses) of the
# kernels it called, summed over reduced/ and hierarchy/
_CACHE_PROBE = """
import sys
import reduced.fv1d as m
assert 'fipy' not in sys.modules
m.compile_kernels()
from numba.core.dispatcher import Dispatcher
hits = misses = 0
for name, module in list(sys.modules.items()):
    if name.split('.')[0] in ('reduced', 'hierarchy'):
        for obj in vars(module).values():
            if isinstance(obj, Dispatcher):
                hits += sum(obj.stats.cache_hits.values())
                misses += sum(obj.stats.cache_misses.values())
print(hits, misses)
"""


def test_import_is_light_and_cache_is_on_disk():
    """The kernels are cached on disk: a second fresh process loads them (a cache hit) and compiles
    nothing (no miss). Counted, not timed: a cold compile (a fresh clone, the first process here) takes
    7-25 s and a load 0.3-5 s depending on the machine's load, so no time limit separates them reliably."""
    subprocess.run([sys.executable, "-c", _CACHE_PROBE], capture_output=True, text=True, check=True)  # may compile
    out = subprocess.run([sys.executable, "-c", _CACHE_PROBE], capture_output=True, text=True, check=True)
    hits, misses = (int(v) for v in out.stdout.split())
    assert misses == 0 and hits >= 1, out.stdout
