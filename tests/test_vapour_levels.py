"""Ambient vapour, evaporation, the exposure before the train, the spreading wetted
area and overflow at levels 1 and 2 and in the FiPy twin (docs/theory.md, "Ambient
vapour and evaporation", "The wetted area"; the numbers measured are in
docs/parts/fv1d.md and docs/parts/fv2d.md).

Every tolerance is justified next to its assertion."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
from scipy.special import erfcx

from hierarchy import constitutive as law
from hierarchy.case import read_case
from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import SolverError
from reduced import fipy_twin, fv1d, fv1d_kernels as k1, fv2d, fv2d_kernels as k2

sys.path.insert(0, os.path.dirname(__file__))
from kv0_reference import DATA, RUNS, SERIES, simulate  # noqa: E402

K_V = 2e-6  # m/s: still air over a 5 mm puddle (docs/theory.md, "Choosing k_v")
VAPOUR = ["environment.vapour_activity=0.8", f'environment.vapour_transfer_coefficient="{K_V} m/s"']


@pytest.fixture(scope="module")
def material():
    return read_case("seed-disc").material


def vapour_equilibrium(material, a):
    """The closed form: the laterally constrained J at mu = RT ln a (the dry polymer for a = 0)."""
    return equilibrium_swelling(material, "lateral", material.RT * math.log(a)) if a > 0 else 1.0


def reference_activity(material):
    """``a0 = exp(mu0/RT)``, the as-made state's activity."""
    return math.exp(material.reference_chemical_potential / material.RT)


def dry_column(material, **kw):
    """A level-1 column that is never wet (``insulated`` contact) in vapour."""
    kw.setdefault("vapour_activity", 0.8)
    kw.setdefault("vapour_transfer_coefficient", K_V)
    return fv1d.ColumnProblem(constants=material.constants(), J0=material.reference_swelling,
                              J_wet=equilibrium_swelling(material, "lateral"), mode="insulated", **kw)


def dry_sample(material, **kw):
    """A level-2 sample that is never wet (puddle contact without droplets) in vapour: by
    default the laterally constrained column (roller side, the whole top exposed)."""
    defaults = dict(constants=material.constants(), J0=material.reference_swelling, radius=2e-3, thickness=1e-4,
                    footprint=2e-3, side="roller", bottom="roller", mode="puddle", base_axial=10, base_inner=3,
                    base_outer=3, vapour_activity=0.8, vapour_transfer_coefficient=K_V)
    defaults.update(kw)
    return fv2d.AxisymmetricProblem(**defaults)


def linearised_uptake(material, activity, k_v, times):
    """Uptake per area of a fresh semi-infinite constrained layer whose dry surface takes up
    ``k_v (a - a_s)``, linearised about the as-made state (``a_s - a0 = s (J_s - J0)``, ``s =
    da/dJ``, diffusivity ``l0^2 D_eff(J0)``): the surface with heat transfer of Carslaw & Jaeger
    (section 2.7), ``k_v (a - a0) [e^{x^2} erfc x - 1 + 2 x / sqrt(pi)] / (h^2 D)``,
    ``x = h sqrt(D t)``, ``h = J0 k_v s / D``; ``k_v (a - a0) t`` to first order."""
    chi, G, RT, omega, l0, D = material.constants()
    J0 = material.reference_swelling
    a0 = reference_activity(material)
    s = a0 * float(law.lateral_chemical_potential_dJ(J0, chi, G, RT, omega, l0)) / RT
    D_lin = l0 ** 2 * float(law.lateral_effective_diffusivity(J0, chi, G, RT, omega, l0, D))
    h = J0 * k_v * s / D_lin
    x = h * np.sqrt(D_lin * times)
    return k_v * (activity - a0) / (h * h * D_lin) * (erfcx(x) - 1.0 + 2.0 * x / math.sqrt(math.pi))


def rows(history, flags, flag):
    return history[(flags & flag) != 0]


def order(values):
    """Observed order from three results on grids refined by 2: log2 of the ratio of differences."""
    d1, d2 = values[1] - values[0], values[2] - values[1]
    return math.log2(abs(d1 / d2))


# ---------------------------------------------------------------------------
# k_v = 0: the old arithmetic
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("key, model, preset, overrides", RUNS, ids=[run[0] for run in RUNS])
def test_without_vapour_the_results_are_those_stored_from_before_the_vapour_terms(key, model, preset, overrides):
    """Without ambient vapour no new term enters the arithmetic: the same steps and the
    same series as stored from the code before the vapour terms (tests/kv0_reference.py).
    Bit for bit on the machine that stored them (measured: every array identical); 1e-13
    relative leaves room for another CPU's rounding of the same operations (vector widths,
    fused multiply-adds in the reassociated dot products of fv2d's Anderson weights), while
    a new term of any size would move the series by far more."""
    stored = np.load(DATA)
    result = simulate(model, preset, overrides)
    assert result.steps == int(stored[f"{key}/steps"][0])
    for name in SERIES:
        want = stored[f"{key}/{name}"]
        got = np.asarray(getattr(result, name))
        assert got.shape == want.shape, name
        scale = max(np.abs(want).max(), 1e-300)
        assert np.abs(got - want).max() <= 1e-13 * scale, (name, np.abs(got - want).max() / scale)
    assert np.all(result.evaporated_volume == 0.0) and np.all(result.vapour_uptake == 0.0)


# ---------------------------------------------------------------------------
# level 1
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("a", [0.0, 0.3, 0.8, 1.0])
def test_fv1d_dry_layer_reaches_the_constrained_vapour_equilibrium(material, a):
    """A dry 0.1 mm constrained layer in a gas of activity a ends uniform at the closed-form
    J(mu = RT ln a), the dry polymer for a = 0 (a < a0: the layer dries, J -> 1 without a
    crash). The slowest approach is a = 1 (the activity of a nearly saturated layer hardly
    moves with J: 2.5e-4 left at 3e4 s), so the run is 1e5 s with a tolerance of 1e-6
    (the default's time error in that slow tail is 1.7e-7 there); measured 1.1e-12 (a = 0:
    the Newton floor J - 1 = 1e-12), 7e-16, 8e-15, 1.7e-9 (a = 1, still approaching). Everything taken up came through
    the top: to 1e-9, except that a layer dried to the floor keeps losing the flux at the
    floor, k_v a(J_floor) ~ 1e-17 m/s, which its J can no longer show."""
    t_end = 1e5
    problem = dry_column(material, thickness=1e-4, t_end=t_end, output_times=np.array([t_end]), vapour_activity=a,
                         tolerance=1e-6)
    solution = fv1d.solve_column(problem)
    J_a = vapour_equilibrium(material, a)
    assert np.abs(solution.J - J_a).max() < 1e-8
    final = solution.history[-1]
    floor = K_V * math.exp(float(material.lateral_chemical_potential(solution.J.max())) / material.RT) * t_end
    assert abs(final[k1.COL_V] - final[k1.COL_UPTAKE]) <= 1e-9 * abs(final[k1.COL_UPTAKE]) + (floor if a == 0 else 0)



def test_fv1d_early_uptake_is_gas_side_limited(material):
    """A fresh constrained layer in vapour takes up k_v (a - a0) per area and time while its
    surface is still near the as-made state: the uptake over k_v (a - a0) t tends to 1 as
    t -> 0 and follows the linearised solution (Carslaw & Jaeger's surface with heat
    transfer) over three decades, the rest being the nonlinearity of the law. k_v = 2e-7
    m/s stretches the gas-side regime (it scales as k_v^-2) to about a second."""
    k_v, a = 2e-7, 0.8
    times = np.array([1e-3, 1e-2, 1e-1, 1.0])
    problem = dry_column(material, thickness=2e-3, t_end=1.0, output_times=times, vapour_activity=a,
                         vapour_transfer_coefficient=k_v, top_cell=2e-7, tolerance=1e-6)
    solution = fv1d.solve_column(problem)
    uptake = rows(solution.history, solution.flags, k1.FLAG_OUTPUT)[:, k1.COL_UPTAKE]
    linear = k_v * (a - reference_activity(material)) * times
    assert abs(uptake[0] / linear[0] - 1.0) < 5e-4
    assert np.all(np.diff(uptake / linear) < 0)  # the surface fills: the rate falls below k_v (a - a0)
    assert np.abs(uptake / linearised_uptake(material, a, k_v, times) - 1.0).max() < 2e-5


def fitted_order(steps, finals):
    """Convergence order from a log-log fit of the differences of successive results against
    the step (or cell) size: the slope of log |y_h - y_h/2| over log h."""
    diffs = [np.max(np.abs(np.asarray(finals[k]) - np.asarray(finals[k + 1]))) for k in range(len(finals) - 1)]
    return float(np.polyfit(np.log(steps[:-1]), np.log(diffs), 1)[0])


def test_fv1d_vapour_term_converges_at_second_order_in_space_and_time(material):
    """Space: nested meshes (each cell split in two, resolution 1 .. 8), the uptake of a dry
    1 mm column in vapour at 30 s with the time error made negligible (tolerance 1e-8).
    Time: constant steps 2 .. 0.25 s (error control off) on the same column relaxing from a
    smooth profile in vapour for 40 s. Both second order (log-log fit of the successive
    differences; measured 1.999 and 2.010)."""

    uptakes = []
    for resolution in (1, 2, 4, 8):
        problem = dry_column(material, thickness=1e-3, t_end=30.0, output_times=np.array([30.0]),
                             resolution=resolution, tolerance=1e-8)
        uptakes.append(fv1d.solve_column(problem).history[-1, k1.COL_UPTAKE])
    space = fitted_order(np.array([1.0, 0.5, 0.25, 0.125]), uptakes)
    mesh = fv1d.graded_mesh(1e-3, 1.0)
    initial = material.reference_swelling + 0.3 * (1.0 + np.cos(np.pi * mesh.centres / 1e-3))
    finals = []
    for dt in (2.0, 1.0, 0.5, 0.25):
        problem = dry_column(material, thickness=1e-3, t_end=40.0, fixed_step=dt, initial=initial,
                             output_times=np.array([40.0]))
        finals.append(fv1d.solve_column(problem).J.copy())
    time_order = fitted_order(np.array([2.0, 1.0, 0.5, 0.25]), finals)
    assert 1.85 < space < 2.2 and 1.85 < time_order < 2.2, (space, time_order)


def wet_time(history, flags, column_wet):
    """Time the top was wet from a history: the intervals after which a row is wet or ends
    with the puddle emptied."""
    t = history[:, 0]
    wet = (history[1:, column_wet] > 0.5) | ((flags[1:] & k1.FLAG_EMPTIED) != 0)
    return float(np.sum(np.diff(t) * wet))


def test_fv1d_puddle_train_with_evaporation_and_exposure_keeps_the_balance():
    """A puddle train in vapour after 5 min in the box: absorbed + puddle + evaporated =
    dispensed + vapour uptake to 1e-9 (measured 5e-15: TR-BDF2 carries the stage rates like
    J itself); the evaporated volume is k_v (1 - a) A times the time the top was wet
    (constant rate: exact to round-off, measured 2e-16); the run starts at -5 min from the
    as-made state and takes up vapour before the first droplet."""
    case = read_case("seed-disc", ['train.contact="puddle"', 'environment.exposure_before_train="5 min"'] + VAPOUR)
    result = fv1d.solve(case)
    assert result.mass_balance_error < 1e-9, result.mass_balance_error
    assert result.times[0] == -300.0 and result.absorbed_volume[0] == 0.0 and result.center_displacement[0] == 0.0
    before = result.times <= 0.0
    assert result.vapour_uptake[before][-1] > 0 and np.all(result.evaporated_volume[before] == 0.0)
    solution = fv1d.solve_column(fv1d.problem_from_case(case))
    area = fv1d.column_area(case)
    expected = case.environment.evaporation_rate * area * wet_time(solution.history, solution.flags, k1.COL_WET)
    assert result.evaporated_volume[-1] == pytest.approx(expected, rel=1e-12)
    assert result.final_values()["evaporated_volume_m3"] == result.evaporated_volume[-1]


def test_the_volume_plot_shows_the_exchange_with_the_gas_only_when_there_is_one():
    """timeseries.png's volume panel (dropswell.plot.volumes): the evaporated volume and the vapour
    uptake are drawn, in uL, where the run exchanged solvent with the gas; without vapour the panel
    is the two curves it always had."""
    from dropswell import plot

    short = ['train.contact="puddle"', "train.count=2", 'run.duration="60 s"', 'run.output_times=["60 s"]']
    labels = {}
    for name, extra in (("dry", []), ("vapour", VAPOUR + ['environment.exposure_before_train="1 min"'])):
        result = fv1d.solve(read_case("seed-disc", short + extra))
        fig, ax = plot.subplots()
        lines = plot.volumes(result, ax, arrivals=False)
        labels[name] = {line.get_label(): line for line in lines}
    assert set(labels["dry"]) == {"puddle volume", "absorbed volume"}
    line = labels["vapour"]["taken up from the vapour"]
    assert line.get_ydata()[-1] == pytest.approx(1e9 * result.vapour_uptake[-1], rel=1e-12) and line.get_ydata()[-1] > 0
    evaporated = labels["vapour"]["evaporated from the puddle"].get_ydata()
    assert evaporated[-1] == pytest.approx(1e9 * result.evaporated_volume[-1], rel=1e-12) and evaporated[-1] > 0


def test_fv1d_first_puddle_with_evaporation_empties_at_the_level0_lifetime():
    """One droplet on a thick fresh sample (front far from the bottom) in a drying gas: the
    puddle is absorbed (S sqrt(D t), unchanged by the evaporation: the wet surface is held at
    its equilibrium) and evaporates (k_v (1 - a) t), so it empties at the level-0 lifetime
    (hierarchy.sorption.absorption_time_with_evaporation) within 5e-3, the tolerance of the
    test without evaporation (tests/test_fv1d.py; measured 2.2e-3: the mesh error of the first
    cells); a third of the lifetime without evaporation here."""
    from hierarchy.classify import timescales  # noqa: PLC0415

    overrides = ['train.contact="puddle"', "train.count=1", 'run.duration="60 s"', "run.output_times=[]",
                 "environment.vapour_activity=0.0", 'environment.vapour_transfer_coefficient="20 um/s"']
    case = read_case("seed-cylinder", overrides)
    emptied = fv1d.solve(case).diagnostics["puddle_emptied_times_s"]
    ts = timescales(case)
    assert len(emptied) == 1
    assert abs(emptied[0] / ts.absorption_with_evaporation_s - 1.0) < 5e-3
    assert ts.absorption_with_evaporation_s < 0.8 * ts.absorption_s  # the evaporation matters here


def test_fv1d_exposure_is_a_dry_run_before_the_train(material):
    """The state at the first droplet after an exposure T is that of the dry column run for
    T (an insulated column in vapour), and the train after it that of a train started from
    that state: the same steps offset in time by T (measured: the uptake identical, the
    absorbed volume within 7e-13 relative; 1e-9 allows the times' rounding to move a step)."""
    T = 120.0
    case = read_case("phadnis-film", [f'environment.exposure_before_train="{T} s"', 'run.duration="1 min"',
                                      'run.output_times=["30 s"]'] + VAPOUR)
    exposed = fv1d.solve_column(fv1d.problem_from_case(case))
    at_zero = exposed.history[np.nonzero(exposed.history[:, 0] == 0.0)[0][0]]
    plain = fv1d.problem_from_case(case)
    dry = dry_column(material, thickness=plain.thickness, t_end=T, output_times=np.array([T]),
                     top_cell=plain.top_cell)
    dry_solution = fv1d.solve_column(dry)
    assert at_zero[k1.COL_UPTAKE] == pytest.approx(dry_solution.history[-1, k1.COL_UPTAKE], rel=1e-9)
    plain.t_start = 0.0
    plain.initial = dry_solution.J
    restarted = fv1d.solve_column(plain)
    gain = exposed.history[-1, k1.COL_V] - at_zero[k1.COL_V]
    assert gain == pytest.approx(restarted.history[-1, k1.COL_V] - restarted.history[0, k1.COL_V], rel=1e-9)


# ---------------------------------------------------------------------------
# the FiPy twin: an independent check of level 1
# ---------------------------------------------------------------------------
def test_twin_dry_layer_reaches_the_constrained_vapour_equilibrium(material):
    """The twin's dry top in vapour (its own linearised source) brings the 0.1 mm layer to
    J(mu = RT ln a) too (backward Euler: the steady state is exact whatever the steps, so
    they grow by 30 %); measured 2e-12."""
    problem = dry_column(material, thickness=1e-4, t_end=1e5, output_times=np.array([1e5]))
    solution = fipy_twin.solve_column(problem, growth=1.3)
    assert np.abs(solution.J - vapour_equilibrium(material, 0.8)).max() < 1e-8


def twin_puddle(material, **kw):
    """A 1 mm column under a puddle that evaporates (a = 0.5, k_v = 20 um/s: a tenth of the
    column's inflow), coarse (resolution 0.5) so that the twin takes seconds."""
    kw = dict(dict(thickness=1e-3, mode="puddle", resolution=0.5, first_step=1e-3, vapour_activity=0.5,
                   vapour_transfer_coefficient=2e-5), **kw)
    return fv1d.ColumnProblem(constants=material.constants(), J0=material.reference_swelling,
                              J_wet=equilibrium_swelling(material, "lateral"), **kw)


@pytest.mark.parametrize("mode", ["dry", pytest.param("puddle", marks=pytest.mark.slow),
                                  pytest.param("train", marks=pytest.mark.slow)])
def test_twin_equals_fv1d_with_vapour_and_evaporation(material, mode):
    """The twin against fv1d on a column in vapour (dry, ~15 s), and (slow: minutes) under
    an evaporating puddle and on a train with evaporation after an exposure, the puddle
    emptying in between: the difference is the twin's first-order time error (halving growth - 1 halves
    it; the Richardson extrapolation lands on fv1d within 2e-3: tests/fipy_twin_checks.py;
    measured ratios 1.71-1.74, 1.82-1.99, 1.80-1.90, extrapolations within 5.4e-4, 8.1e-4,
    2.5e-4)."""
    from fipy_twin_checks import assert_first_order_time_error  # noqa: PLC0415

    if mode == "dry":
        problem = dry_column(material, thickness=1e-3, t_end=10.0, output_times=np.array([2.0, 10.0]),
                             resolution=0.5, first_step=1e-3)
    elif mode == "puddle":
        problem = twin_puddle(material, t_end=6.0, arrivals=np.array([0.0]), droplet_height=1e-4,
                              output_times=np.array([2.0, 6.0]))
    else:
        problem = twin_puddle(material, t_end=10.0, arrivals=np.array([0.0, 5.0]), droplet_height=1e-5,
                              output_times=np.array([3.0, 10.0]), t_start=-5.0)
    assert_first_order_time_error(problem)
    column = fv1d.solve_column(problem)
    final = column.history[-1]
    moved = final[k1.COL_UPTAKE] if mode == "dry" else final[k1.COL_EVAPORATED]
    assert moved > 0  # the term the comparison is about is there
    if mode == "train":
        assert column.counters[k1.CNT_EMPTIED] >= 1


def test_twin_evaporation_and_exposure_keep_its_balance(material):
    """The twin's own bookkeeping of an exposure (the dry top takes up vapour from -2 s) and of
    the evaporation (k_v (1 - a) per area while wet, exactly: a constant rate over each step)
    closes the balance, absorbed + puddle + evaporated = dispensed + uptake, to round-off."""
    problem = twin_puddle(material, t_end=1.0, arrivals=np.array([0.0]), droplet_height=1e-4,
                          output_times=np.array([1.0]), t_start=-2.0, first_step=1e-2)
    twin = fipy_twin.solve_column(problem, growth=1.3)
    final = twin.history[-1]
    assert final[k1.COL_Q] > 0  # wet from 0 to 1 s
    assert final[k1.COL_EVAPORATED] == pytest.approx(2e-5 * (1.0 - 0.5) * 1.0, rel=1e-12)
    assert final[k1.COL_UPTAKE] > 0
    balance = final[k1.COL_V] + final[k1.COL_Q] + final[k1.COL_EVAPORATED] - 1e-4 - final[k1.COL_UPTAKE]
    assert abs(balance) < 1e-12 * 1e-4




# ---------------------------------------------------------------------------
# level 2
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("a", [0.0, 0.3, 0.8])
def test_fv2d_dry_constrained_layer_reaches_the_vapour_equilibrium(material, a):
    """The level-2 constrained column (roller side, the whole top exposed, never wet) in a
    gas of activity a ends uniform at J(mu = RT ln a), as level 1 (measured 6.9e-12 (a = 0,
    the Newton floor), 7e-16, 1.6e-14). Not a = 1: the elastic closure's fixed point does
    not converge on a roller column swollen uniformly beyond J ~ 1.5 (a limitation of the
    closure, not of the vapour term, docs/parts/fv2d.md; level 1 runs a = 1)."""
    t_end = 1e5
    problem = dry_sample(material, t_end=t_end, output_times=np.array([t_end]), vapour_activity=a, tolerance=1e-6)
    solution = fv2d.run_problem(problem)
    assert np.abs(solution.J - vapour_equilibrium(material, a)).max() < 1e-8
    # everything taken up came through the top (less, dried to the floor, the flux there: level 1's test)
    final, area = solution.history[-1], math.pi * problem.radius ** 2
    floor = K_V * math.exp(float(material.lateral_chemical_potential(solution.J.max())) / material.RT) * t_end * area
    assert abs(final[k2.COL_V] - final[k2.COL_UPTAKE]) <= 1e-9 * abs(final[k2.COL_UPTAKE]) + (floor if a == 0 else 0)


def test_fv2d_equals_fv1d_on_the_constrained_column_in_vapour(material):
    """Where level 2's closure is exact (roller side, the whole top exposed) it is level 1:
    (1) a dry column in vapour with constant steps: the same field to 1e-10 (each stage
    converged to 1e-10; measured 1.8e-12) and uptake to 1e-9 (measured 1.1e-11);
    (2) a puddle train after an exposure in vapour with evaporation, steps by the error
    control: the same number of steps, the field within 1e-8 (measured 1.4e-9) and the
    volumes within 1e-7 (measured 1.3e-8): in the dry phases the error estimates are small
    and carry each model's Newton tolerance, so the step sizes drift apart by ~1e-6."""
    from fv2d_checks import level1_and_level2  # noqa: PLC0415

    p1 = dry_column(material, thickness=1e-3, t_end=200.0, fixed_step=0.5, output_times=np.array([200.0]))
    mesh = fv1d.problem_mesh(p1)
    p2 = dry_sample(material, thickness=1e-3, t_end=200.0, fixed_step=0.5, first_step=0.5,
                    output_times=np.array([200.0]), axial_widths=mesh.widths)
    s1, s2 = fv1d.solve_column(p1), fv2d.run_problem(p2)
    assert s2.counters[k2.CNT_STEPS] == s1.counters[k1.CNT_STEPS]
    assert np.abs(s2.J[s2.grid.kmap] - s1.J[None, :]).max() < 1e-10
    area = math.pi * p2.radius ** 2
    assert s2.history[-1, k2.COL_UPTAKE] == pytest.approx(s1.history[-1, k1.COL_UPTAKE] * area, rel=1e-9)
    case = read_case("seed-disc", overrides=[
        'sample.side="roller"', "sample.radius=5 mm", 'train.contact="puddle"', "train.period=20 s",
        "train.count=5", "run.duration=200 s", 'run.output_times=["50 s", "150 s"]',
        'environment.exposure_before_train="60 s"'] + VAPOUR)
    s1, s2 = level1_and_level2(case)
    assert s2.counters[k2.CNT_STEPS] == s1.counters[k1.CNT_STEPS]
    assert np.abs(s2.J[s2.grid.kmap] - s1.J[None, :]).max() < 1e-8
    area = math.pi * case.sample.radius ** 2
    for c1, c2 in ((k1.COL_V, k2.COL_V), (k1.COL_UPTAKE, k2.COL_UPTAKE), (k1.COL_EVAPORATED, k2.COL_EVAPORATED)):
        assert s2.history[-1, c2] == pytest.approx(s1.history[-1, c1] * area, rel=1e-7)


def test_fv2d_early_uptake_through_top_and_free_side_is_gas_side_limited(material):
    """A fresh sample with a free side in vapour takes up k_v (a - a0) per current area
    through the top and the side alike at first (the current area is the reference area at
    t = 0): the uptake over k_v (a - a0) (pi R^2 + 2 pi R H) t follows the level-1 column's
    linearised curve (the same semi-infinite surface on every face) within 3e-5 (measured
    2.4e-6 and 1e-5: the corner). The cells next to each face must be thin (0.1 um here): the
    half-cell between a coarse cell and its surface state is a resistance that lowers the
    first uptake by ~k_v s J0 dx / (2 D) (2 % on the default 0.5 mm side cells of a 2 mm
    sample at k_v = 2e-7; a first-order mesh error that the refinement removes)."""
    R, H, k_v, a = 1e-3, 0.5e-3, 2e-7, 0.8
    times = np.array([1e-3, 1e-2, 2e-2])
    problem = dry_sample(material, side="free", radius=R, footprint=R, thickness=H, t_end=2e-2, output_times=times,
                         vapour_activity=a, vapour_transfer_coefficient=k_v, top_cell=2e-7, tolerance=1e-6,
                         base_inner=30, base_axial=10, axial_ratio=1.5, radial_ratio=1.3)
    solution = fv2d.run_problem(problem)
    assert np.diff(solution.grid.rf)[-1] < 2e-7  # the side's cells as thin as the top's
    measured = rows(solution.history, solution.flags, k2.FLAG_OUTPUT)
    area = math.pi * R * R + 2.0 * math.pi * R * H
    ratio = measured[:, k2.COL_UPTAKE] / (k_v * (a - reference_activity(material)) * area * measured[:, k2.COL_T])
    t = measured[:, k2.COL_T]
    expected = linearised_uptake(material, a, k_v, t) / (k_v * (a - reference_activity(material)) * t)
    assert np.abs(ratio - expected).max() < 3e-5, ratio - expected


FREE_SAMPLE = dict(side="free", radius=2e-3, footprint=1e-3, thickness=1e-3, base_axial=8, axial_ratio=1.25,
                   base_inner=4, base_outer=4)


def space_order(material, **kw):
    """Uptake of a dry sample in vapour at 30 s on nested grids (every cell split in two in r
    and Z; resolution 1, 2, 4), the time error made negligible (tolerance 1e-8)."""
    uptakes = []
    for resolution in (1, 2, 4):
        problem = dry_sample(material, t_end=30.0, output_times=np.array([30.0]), resolution=resolution,
                             tolerance=1e-8, **kw)
        uptakes.append(fv2d.run_problem(problem).history[-1, k2.COL_UPTAKE])
    return order(uptakes)


def test_fv2d_vapour_term_converges_at_second_order_in_space_and_time(material):
    """Space: the constrained column in vapour (measured 2.000; the 2-D sample with a free
    side: the slow test below). Time: constant steps 2 .. 0.25 s for 40 s on a dry 2 mm
    sample with a free side in vapour (the top and the side exchange): second order
    (log-log fit of the successive differences, measured 2.01)."""
    space = space_order(material, thickness=1e-3, base_axial=20, axial_ratio=1.12, base_inner=1)
    finals = []
    for dt in (2.0, 1.0, 0.5, 0.25):
        problem = dry_sample(material, t_end=40.0, output_times=np.array([40.0]), fixed_step=dt, first_step=dt,
                             **FREE_SAMPLE)
        finals.append(fv2d.run_problem(problem).J.copy())
    time_order = fitted_order(np.array([2.0, 1.0, 0.5, 0.25]), finals)
    assert 1.85 < space < 2.2 and 1.85 < time_order < 2.2, (space, time_order)


@pytest.mark.slow
def test_fv2d_vapour_term_converges_at_second_order_in_space_on_a_free_sample(material):
    """The same in space on the 2-D sample with a free side (the top and the side exchange,
    the footprint's grid line at 1 mm): second order (measured 2.03). Takes ~80 s."""
    assert 1.8 < space_order(material, **FREE_SAMPLE) < 2.3


def test_fv2d_puddle_train_in_vapour_keeps_the_balance():
    """The bonded film under a puddle train after 5 min in vapour (a = 0.8, k_v = 2 um/s):
    absorbed + puddle + evaporated = dispensed + uptake to 1e-9 (measured 8.7e-12: every
    stage's balance holds to the Newton tolerance); the dry top beyond the footprint and
    the side wall take up vapour all along, the puddle evaporates while it lasts."""
    case = read_case("phadnis-film", ["numerics.resolution=0.5", 'run.duration="2 min"', 'run.output_times=["1 min"]',
                                      'environment.exposure_before_train="5 min"'] + VAPOUR)
    result = fv2d.solve(case)
    assert result.mass_balance_error < 1e-9, result.mass_balance_error
    # the as-made state at the start (the column integral of J/(A l0) - 1: round-off, 2e-19 m)
    assert result.times[0] == -300.0 and abs(result.max_displacement[0]) < 1e-15 * case.sample.thickness

    assert result.vapour_uptake[-1] > 0 and result.evaporated_volume[-1] > 0
    assert result.final_values()["vapour_uptake_m3"] == result.vapour_uptake[-1]


# ---------------------------------------------------------------------------
# the spreading wetted area and overflow (level 2)
# ---------------------------------------------------------------------------
SPREADING = ['train.wetted_area="spreading"', "numerics.resolution=0.5", 'run.duration="2 min"',
             'run.output_times=["1 min"]']


def test_spreading_puddle_wets_what_its_volume_covers_and_keeps_the_balance():
    """The spreading law on the bonded film in vapour: at the end the wet fractions of the top
    faces cover exactly the wetted radius of the law, a = min(R_s, max(a_fp, sqrt(q/(pi h))))
    (hierarchy.case.Train.wetted_radius; the face holding the edge wet over its part inside
    a, so sum f A = pi a^2 to round-off); every step that the receding edge crossed a face
    radius ends there (q at the level pi h r^2 within 1e-10 V_d); the balance closes to
    1e-9 (measured 2.6e-11)."""
    case = read_case("phadnis-film", SPREADING + VAPOUR)
    problem = fv2d.problem_from_case(case)
    solution = fv2d.run_problem(problem)
    q = solution.history[-1, k2.COL_Q]
    assert q > case.train.droplet_volume  # spread beyond the footprint at the end
    assert solution.wetted_radius() == pytest.approx(case.train.wetted_radius(q, case.sample.radius), rel=1e-12)
    levels = fv2d._Run(problem).exchange["levels"]
    crossed = rows(solution.history, solution.flags, k2.FLAG_LEVEL)[:, k2.COL_Q]
    assert crossed.size >= 5
    assert all(np.min(np.abs(levels - v)) <= 1e-10 * case.train.droplet_volume for v in crossed)
    result = fv2d.run_result(case, solution, 0.0, True)
    assert result.mass_balance_error < 1e-9, result.mass_balance_error
    assert result.diagnostics["level_crossings"] == crossed.size


def test_spreading_is_capped_by_the_sample_and_floored_at_the_footprint():
    """A puddle layer of 1 um spreads one droplet over the whole film: every top face wet,
    the wetted radius R_s (not more); with the default layer (one droplet on the footprint)
    a single droplet wets exactly the footprint, so the first droplet's run equals the fixed
    footprint's up to the exchange faces' bookkeeping (measured identical)."""
    capped = read_case("phadnis-film", SPREADING[:1] + ['train.puddle_thickness="1 um"', 'run.duration="0.1 s"',
                                                        "run.output_times=[]"])
    solution = fv2d.run_problem(fv2d.problem_from_case(capped))
    top = solution.grid.boundary_direction == k2.AXIAL
    assert np.all(solution.wet_fraction[top] == 1.0)
    assert solution.wetted_radius() == pytest.approx(capped.sample.radius, rel=1e-12)
    one = ['train.count=1', 'run.duration="10 s"', "run.output_times=[]", "numerics.resolution=0.5"]
    spread = fv2d.solve(read_case("phadnis-film", one + ['train.wetted_area="spreading"']))
    fixed = fv2d.solve(read_case("phadnis-film", one))
    assert np.array_equal(spread.absorbed_volume, fixed.absorbed_volume)
    assert np.array_equal(spread.times, fixed.times)


@pytest.mark.slow
def test_spreading_converges_under_refinement_in_space_and_time():
    """The spreading film in vapour (1 min, 4 droplets, the edge crossing faces between them):
    resolution 0.5, 1, 2 and time tolerance 2e-4, 2e-5, 2e-6 (docs/parts/fv2d.md has the
    table of 2 min). The absorbed volume and the maximum displacement change less at each
    refinement (the face crossings located, the edge's face wet over its fraction: smooth
    in a(t)), and the default (resolution 1) is within 1 % of the finest (measured 0.68 % in
    the absorbed volume at 1 min; at 2 min 0.36 % and 0.19 %). Takes ~8 min on a loaded
    2-core machine (resolution 2: 2688 cells)."""
    base = ['train.wetted_area="spreading"', 'run.duration="1 min"', 'run.output_times=["30 s"]'] + VAPOUR
    space = [fv2d.solve(read_case("phadnis-film", base + [f"numerics.resolution={r}"])) for r in (0.5, 1, 2)]
    time = [fv2d.solve(read_case("phadnis-film", base + ["numerics.resolution=0.5",
                                                           f"numerics.time_tolerance={tol}"]))
            for tol in (2e-4, 2e-5, 2e-6)]
    for runs in (space, time):
        for name in ("absorbed_volume", "max_displacement"):
            v = [float(getattr(r, name)[-1]) for r in runs]
            assert abs(v[2] - v[1]) < abs(v[1] - v[0]), (name, v)
            assert abs(v[1] / v[2] - 1.0) < 0.01, (name, v)
        assert all(r.mass_balance_error < 1e-9 for r in runs)


OVERFLOW_CYLINDER = ['sample.radius="3 mm"', 'train.footprint_radius="3 mm"', 'run.duration="3 min"',
                     'run.output_times=["1 min"]', "numerics.resolution=0.5"]


def test_overflow_wets_the_side_wall_only_above_the_capacity():
    """A puddle pinned on the top of a narrow cylinder overflows above (2/3) pi R_s^3: below
    the capacity the run equals the run without overflow (the side faces listed but dry:
    identical series, measured), above it the side wall absorbs too (more than twice the
    absorbed volume at 3 min here), each overflow ends when the puddle is back at the
    capacity (located: q within 1e-10 V_d of it), and the balance closes to 1e-9 (measured
    3.4e-12)."""
    short = ['train.overflow="side-wall"', "numerics.resolution=0.5", 'run.duration="2 min"',
             'run.output_times=["1 min"]']
    below = fv2d.solve(read_case("phadnis-cylinder", short))
    plain = fv2d.solve(read_case("phadnis-cylinder", short[1:]))
    assert below.puddle_volume.max() < below.case.overflow_capacity
    for name in ("times", "absorbed_volume", "max_displacement", "puddle_volume"):
        assert np.array_equal(getattr(below, name), getattr(plain, name)), name
    case = read_case("phadnis-cylinder", OVERFLOW_CYLINDER + ['train.overflow="side-wall"'])
    overflow = fv2d.solve(case)
    pinned = fv2d.solve(read_case("phadnis-cylinder", OVERFLOW_CYLINDER))
    ends = overflow.diagnostics["overflow_end_times_s"]
    assert len(ends) >= 2 and overflow.puddle_volume.max() > case.overflow_capacity
    at_ends = np.interp(ends, overflow.times, overflow.puddle_volume)
    assert np.abs(at_ends - case.overflow_capacity).max() <= 1e-10 * case.train.droplet_volume
    assert overflow.absorbed_volume[-1] > 2.0 * pinned.absorbed_volume[-1]
    first = np.searchsorted(overflow.times, ends[0])  # identical until the first overflow began
    before = overflow.times < overflow.times[np.argmax(overflow.puddle_volume > case.overflow_capacity)]
    assert first > 0 and np.array_equal(overflow.absorbed_volume[before], pinned.absorbed_volume[:before.sum()])
    assert overflow.mass_balance_error < 1e-9, overflow.mass_balance_error


# ---------------------------------------------------------------------------
# a dry gas and a saturated one: a result or a solver error, never a crash
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("a", [0.0, 1.0])
@pytest.mark.parametrize("model", ["fv1d", "fv2d"])
def test_dry_and_saturated_gas_run_through(model, a):
    """a = 0 (below a0: the dry surfaces dry out towards J -> 1) and a = 1 (no evaporation,
    the dry surfaces swell to the wet equilibrium) run through the models' front door with
    an exposure and a puddle train: a complete result, the balance closed to 1e-9."""
    run = {"fv1d": fv1d.solve, "fv2d": fv2d.solve}[model]
    case = read_case("phadnis-film", ["numerics.resolution=0.5", 'run.duration="1 min"', 'run.output_times=["30 s"]',
                                      f"environment.vapour_activity={a}", 'environment.exposure_before_train="2 min"',
                                      'environment.vapour_transfer_coefficient="2 um/s"'])
    try:
        result = run(case)
    except SolverError as error:  # a clean failure is allowed (exit 3), a traceback is not
        pytest.fail(f"solver failure: {error}")
    assert result.completed and result.mass_balance_error < 1e-9
    assert (result.vapour_uptake[-1] < 0) == (a == 0.0)
    assert (result.evaporated_volume[-1] == 0) == (a == 1.0)
