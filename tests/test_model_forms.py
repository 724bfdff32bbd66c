"""Model forms of issue 15 at levels 0 and 1: the exponential mobility law
(``exp(beta phi)`` on the Hong mobility) and the surface permeance ``k_s``
(docs/theory.md, "Mobility laws" and "Surface permeance").

Tolerances are justified next to each assertion; measured values in comments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hierarchy.case import read_case
from hierarchy.classify import timescales
from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.sorption import sorptivity
from reduced import fv1d

PUDDLE_ONE = ['train.contact="puddle"', "train.count=1", 'run.duration="60 s"', "run.output_times=[]"]


@pytest.fixture(scope="module")
def material():
    return read_case("seed-disc").material


def column(material, **kw):
    kw.setdefault("mode", "bath")
    return fv1d.ColumnProblem(
        constants=material.constants(), J0=material.reference_swelling,
        J_wet=equilibrium_swelling(material, "lateral"), mobility_exponent=material.mobility_exponent,
        surface_permeance=material.surface_permeance, **kw)


def exponential(material, beta):
    return material.with_changes(mobility_law="exponential", mobility_exponent=beta)


# ---------------------------------------------------------------------------
# beta = 0 and k_s = inf are today's model
# ---------------------------------------------------------------------------
def test_level0_hong_law_is_the_beta_zero_limit(material):
    """exp(0) = 1 exactly: the similarity solution, hence S and t_a, are the same
    numbers (bit for bit) for the exponential law at beta = 0; a drained surface
    adds exactly 0 s of surface-limited time."""
    case = read_case("seed-disc")
    same = read_case("seed-disc", ['material.mobility_law="exponential"', "material.mobility_exponent=0"])
    assert timescales(same).absorption_s == timescales(case).absorption_s
    assert timescales(case).absorption_surface_s == 0.0
    # the limit is continuous: beta = 1e-6 moves S by O(beta) (measured 4e-7)
    assert abs(sorptivity(exponential(material, 1e-6)) / sorptivity(material) - 1.0) < 1e-5


def test_level1_new_code_paths_converge_to_todays_model(material):
    """The general paths (face mobility factor, Robin surface) with beta -> 0 and
    k_s -> inf approach the default run: beta = 1e-9 changes fluxes by ~1e-9 and
    k_s = 1e3 m/s leaves a surface drop mu/RT ~ 1e-8; with a tight time
    tolerance (1e-8) the step sequences differ by less than that (measured 3e-8
    relative). The default-law run itself is bit-identical to main (the face
    factor is exactly 1.0; checked against main's kernels for the seed-disc and
    seed-cylinder presets when this was written, see docs/theory.md)."""
    times = np.array([1.0, 10.0, 30.0])
    base = fv1d.solve_column(column(material, thickness=1e-3, t_end=30.0, output_times=times, tolerance=1e-8))
    near = fv1d.solve_column(column(exponential(material, 1e-9).with_changes(surface_permeance=1e3),
                                    thickness=1e-3, t_end=30.0, output_times=times, tolerance=1e-8))
    assert np.max(np.abs(near.at_outputs() / base.at_outputs() - 1.0)) < 1e-6


# ---------------------------------------------------------------------------
# level 1 against closed forms
# ---------------------------------------------------------------------------
def test_small_permeance_uptake_is_linear_in_time(material):
    """k_s = 1e-10 m/s: the surface barely moves from J0 while the potential drop
    mu_ext - mu0 sits across the surface, so the uptake per dry area is
    l0^2 k_s (mu_ext - mu0)/RT t (per reference area: without l0^2; the column's
    current wetted area is its reference area). The surface's rise makes the
    rate fall slowly: measured -0.03%, -0.07%, -0.14% at 1, 5, 20 s (< 1% asked)."""
    slow = material.with_changes(surface_permeance=1e-10)
    times = np.array([1.0, 5.0, 20.0])
    solution = fv1d.solve_column(column(slow, thickness=1e-3, t_end=20.0, output_times=times))
    rate = slow.surface_permeance * (0.0 - slow.reference_chemical_potential) / slow.RT
    per_dry_area = slow.reference_stretch ** 2 * solution.at_outputs()
    expected = slow.reference_stretch ** 2 * rate * times
    assert np.max(np.abs(per_dry_area / expected - 1.0)) < 1e-2


@pytest.mark.parametrize("beta", [2.0, 3.0])
def test_early_uptake_with_beta_is_the_level0_sorptivity(material, beta):
    """Semi-infinite regime of a 12.5 mm layer, mesh refined 4x, tight tolerance
    (as the beta = 0 test of test_fv1d.py): measured within 1e-4 (beta = 2) and
    3e-4 (beta = 3) of S sqrt(D t) from 10 s to 100 s (0.5% asked)."""
    m = exponential(material, beta)
    S = sorptivity(m)
    assert S > 1.4 * sorptivity(material)  # the law matters: 0.80 / 1.01 against 0.52
    times = np.array([10.0, 30.0, 100.0])
    solution = fv1d.solve_column(column(m, thickness=12.5e-3, t_end=100.0, output_times=times, resolution=4,
                                        tolerance=2e-6))
    ratio = solution.at_outputs() / (S * np.sqrt(m.diffusivity * times))
    assert np.max(np.abs(ratio - 1.0)) < 5e-3


def test_space_convergence_with_beta_2_is_second_order(material):
    """Nested meshes (each cell split in two), 1 mm bath layer at 30 s, time
    error negligible (tolerance 1e-7). Measured order 2.006."""
    m = exponential(material, 2.0)
    values = [fv1d.solve_column(column(m, thickness=1e-3, t_end=30.0, output_times=np.array([30.0]),
                                       resolution=res, tolerance=1e-7)).at_outputs()[0] for res in (1, 2, 4)]
    order = math.log2(abs((values[1] - values[0]) / (values[2] - values[1])))
    assert 1.8 < order < 2.2, order


def test_mass_balance_with_finite_permeance_and_beta():
    """Puddle run (4 droplets) with k_s = 2e-7 m/s and beta = 3: absorbed +
    puddle = dispensed and absorbed = time integral of the Robin inflow, both
    to 1e-9 (the stage quadrature of the inflow is the scheme's own)."""
    case = read_case("seed-disc", ['train.contact="puddle"', "train.count=4", 'run.duration="90 s"',
                                   "run.output_times=[]", "material.surface_permeance=2e-7",
                                   'material.mobility_law="exponential"', "material.mobility_exponent=3"])
    result = fv1d.solve(case)
    assert result.mass_balance_error < 1e-9, result.mass_balance_error
    inflow = result.diagnostics["inflow_volume_m3"]
    assert abs(result.absorbed_volume[-1] - inflow) < 1e-9 * inflow


def test_permeance_slows_the_first_droplet_as_level0_says():
    """First-droplet absorption time with k_s = 2e-6 m/s (seed-disc): level 0's
    time-compression blend against level 1. Measured 95.3 s (level 0) against
    85.7 s (level 1), +11%; over k_s = 2e-7 .. 2e-5 the blend is within -8% ..
    +13% of level 1 (docs/theory.md). Asserted: within 20%, and both far above
    the drained 9.85 s."""
    case = read_case("seed-disc", PUDDLE_ONE[:2] + ['run.duration="200 s"', "run.output_times=[]",
                                                    "material.surface_permeance=2e-6"])
    t_level0 = timescales(case).absorption_s
    emptied = fv1d.solve(case).diagnostics["puddle_emptied_times_s"]
    assert len(emptied) == 1
    assert abs(emptied[0] / t_level0 - 1.0) < 0.2
    assert emptied[0] > 5 * timescales(read_case("seed-disc")).absorption_s


# ---------------------------------------------------------------------------
# the wetting ramp does not bias the first-droplet time
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("preset", ["seed-disc", "seed-cylinder"])
def test_level3_default_ramp_changes_first_droplet_time_by_less_than_half_a_percent(preset):
    """Levels 1 and 2 wet by a step by default (no ramp). The FE's default ramp
    (2e-3 R_d^2 / D = 0.59 s, fullfe.boundary.DEFAULT_RAMP_FRACTION), applied
    here, delays the first droplet's absorption by about half the ramp; halving
    it changes the time by 0.38% (seed-disc 0.385%, seed-cylinder 0.383%,
    measured), below the 0.5% asked."""
    case = read_case(preset, PUDDLE_ONE)
    ramp = 2e-3 * case.train.droplet_radius ** 2 / case.material.diffusivity
    times = [fv1d.solve(read_case(preset, PUDDLE_ONE + [f"numerics.wet_ramp_time={f * ramp}"]))
             .diagnostics["puddle_emptied_times_s"][0] for f in (1.0, 0.5)]
    assert abs(times[0] / times[1] - 1.0) < 5e-3


# ---------------------------------------------------------------------------
# exposed: sweeps over the model forms
# ---------------------------------------------------------------------------
@pytest.mark.slow  # a 4-point sweep through the sweep machinery: ~80 s on the shared machine
def test_sweep_over_beta_and_permeance(tmp_path):
    """A 2 x 2 fv1d sweep over material.mobility_exponent and
    material.surface_permeance ("inf" accepted): the coordinates are the parsed
    values, and the uptake after two droplets grows with beta (faster
    transport) and falls with a finite k_s (a surface resistance) - the
    ordering the physics fixes, so a wrongly routed key fails."""
    from dropswell.sweeps import make_sweep, run_sweep

    sweep = make_sweep("seed-disc", "fv1d", {"material.mobility_exponent": [1, 3],
                                             "material.surface_permeance": ["inf", "2e-7 m/s"]},
                       base_overrides=['material.mobility_law="exponential"', 'train.contact="puddle"',
                                       "train.count=2", 'run.duration="30 s"', "run.output_times=[]"])
    dataset, stats = run_sweep(sweep, tmp_path, workers=1, progress=False)
    absorbed = dataset["absorbed_volume_m3"]
    beta = dataset["material.mobility_exponent"].values
    ks = dataset["material.surface_permeance"].values
    assert sorted(beta.tolist()) == [1.0, 3.0]
    assert np.isinf(ks).sum() == 1 and 2e-7 in ks.tolist()
    drained = absorbed.sel({"material.surface_permeance": np.inf})
    assert float(drained.sel({"material.mobility_exponent": 3.0})) > float(drained.sel({"material.mobility_exponent": 1.0}))
    for b in (1.0, 3.0):
        row = absorbed.sel({"material.mobility_exponent": b})
        assert float(row.sel({"material.surface_permeance": 2e-7})) < float(row.sel({"material.surface_permeance": np.inf}))


def test_mobility_factor_and_its_derivative():
    """exp(beta phi) at phi = 1 - 1/J, and its J-derivative against a central
    difference (step 1e-6: truncation ~1e-12, round-off ~1e-10 relative); the
    kernels' shortcut f beta / J^2 is the same number."""
    from hierarchy import constitutive as law

    J = np.linspace(1.01, 4.0, 7)
    beta = 2.5
    assert np.allclose(law.mobility_factor(J, beta), np.exp(beta * (1 - 1 / J)), rtol=1e-15)
    fd = (law.mobility_factor(J + 1e-6, beta) - law.mobility_factor(J - 1e-6, beta)) / 2e-6
    assert np.max(np.abs(law.mobility_factor_dJ(J, beta) / fd - 1.0)) < 1e-8
    assert np.allclose(law.mobility_factor_dJ(J, beta), law.mobility_factor(J, beta) * beta / J ** 2, rtol=1e-14)
