"""Level 0: sorptivity, absorption time, regimes, geometric cases, J_n."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.sparse import diags

from hierarchy.case import read_case
from hierarchy.classify import Thresholds, classify, geometric_case, quantized_swelling, temporal_regime
from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import InputError
from hierarchy.sorption import similarity_solution

PUBLISHED = read_case("seed-disc").material
CALIBRATED = read_case("seed-disc", ["material.preset=pdms33-hexane-calibrated"]).material


def method_of_lines_uptake(material, cells, depth, t_end):
    """Independent fine-grid solution of the constrained layer whose surface
    jumps to mu = 0: cell-centred FV with *arithmetic* face diffusivities
    (not the Kirchhoff form used by the models), scipy BDF in time.
    Returns absorbed volume per reference area at t_end."""
    J0, l0sq = material.reference_swelling, material.reference_stretch ** 2
    Js = equilibrium_swelling(material, "lateral")
    # geometric grading towards the wetted face Z = 0
    ratio = 1.02
    widths = ratio ** np.arange(cells)
    widths *= depth / widths.sum()
    faces = np.concatenate([[0.0], np.cumsum(widths)])
    centres = 0.5 * (faces[1:] + faces[:-1])
    gaps = np.diff(np.concatenate([[0.0], centres]))  # distance surface->c0, c0->c1, ...

    def deff(J):
        return l0sq * material.lateral_effective_diffusivity(J)

    def rhs(t, J):
        D_cells = deff(J)
        D_top = 0.5 * (deff(Js) + D_cells[0])
        flux = np.empty(cells + 1)  # downward flux of J through faces
        flux[0] = D_top * (Js - J[0]) / gaps[0]
        flux[1:-1] = 0.5 * (D_cells[1:] + D_cells[:-1]) * (J[:-1] - J[1:]) / gaps[1:]
        flux[-1] = 0.0
        return (flux[:-1] - flux[1:]) / widths

    sparsity = diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(cells, cells))
    sol = solve_ivp(rhs, (0.0, t_end), np.full(cells, J0), method="BDF", jac_sparsity=sparsity,
                    rtol=1e-9, atol=1e-12, first_step=1e-12 * t_end)
    J = sol.y[:, -1]
    return np.sum((J - J0) * widths) / J0


@pytest.mark.parametrize("material", [PUBLISHED, CALIBRATED], ids=["published", "calibrated"])
def test_sorptivity_against_fine_grid_solution(material):
    """S from the similarity ODE against the method of lines on two grids.

    Tolerance: the method of lines differs from S by 5e-5 (300 cells) and
    1e-5 (600 cells) relative (measured, 2026-12-14); the limit 2e-4 is four
    times the coarse grid's error, far below the 0.5% that the level-1
    early-time test relies on, and the finer grid must not be worse.
    """
    S = similarity_solution(material).sorptivity
    D = material.diffusivity
    t_end = 20.0
    depth = 12 * np.sqrt(D * t_end)  # semi-infinite for this time (front at ~3 sqrt(D t))
    coarse = method_of_lines_uptake(material, 300, depth, t_end) / np.sqrt(D * t_end)
    fine = method_of_lines_uptake(material, 600, depth, t_end) / np.sqrt(D * t_end)
    assert coarse == pytest.approx(S, rel=2e-4)
    assert abs(fine - S) <= abs(coarse - S) * 1.01


def test_similarity_profile_and_flux_identity():
    sol = similarity_solution(PUBLISHED)
    J0 = PUBLISHED.reference_swelling
    assert sol.swelling[0] == pytest.approx(equilibrium_swelling(PUBLISHED, "lateral"))
    assert sol.swelling[-1] == pytest.approx(J0, abs=1e-8)
    assert np.all(np.diff(sol.swelling) <= 1e-12)  # monotone front
    # S from the surface flux (how it is computed) equals the integral of the profile
    integral = np.trapezoid(sol.swelling - J0, sol.eta) / J0
    assert integral == pytest.approx(sol.sorptivity, rel=1e-4)


def test_first_droplet_absorption_time_seed_disc():
    result = classify(read_case("seed-disc"))
    t_a = result["timescales"]["absorption_s"]
    # issue 2: near 10 s (the paper measured 12-15 s; see docs/theory.md)
    assert 9.0 < t_a < 11.0
    assert result["timescales"]["absorption_scaling_s"] == pytest.approx((1.3365e-3) ** 2 / 6.1e-9, rel=1e-3)


@pytest.mark.parametrize(
    "preset, case",
    [("seed-cylinder", "iii"), ("seed-disc", "v"), ("case-ii", "ii"), ("case-iii", "iii"),
     ("case-iv", "iv"), ("case-v", "v"), ("case-vi", "vi")],
)
def test_geometric_case_of_presets(preset, case):
    assert classify(read_case(preset))["geometric_case"] == case


def test_geometric_case_thresholds_cover_all_cases():
    Rd = 1e-3
    seen = {geometric_case(Rd, d * Rd, w * Rd) for d in (0.05, 1, 20) for w in (3, 30)}
    assert seen == {"i", "ii", "iii", "iv", "v", "vi"}
    # boundaries are where documented
    assert geometric_case(Rd, 0.19 * Rd, 3 * Rd) == "i"
    assert geometric_case(Rd, 0.21 * Rd, 3 * Rd) == "ii"
    assert geometric_case(Rd, 5.1 * Rd, 3 * Rd) == "iii"
    assert geometric_case(Rd, 1 * Rd, 10.1 * Rd) == "v"


def test_temporal_regime_thresholds():
    assert temporal_regime(10, 5) == "flooding"
    assert temporal_regime(10, 10) == "flooding"
    assert temporal_regime(10, 15) == "matched"
    assert temporal_regime(10, 100) == "quantized"
    assert temporal_regime(10, 50, Thresholds(quantized_ratio=0.25)) == "quantized"
    with pytest.raises(InputError):
        Thresholds(quantized_ratio=2.0)
    # the paper's experiments are matched (t_a comparable to the period)
    assert classify(read_case("seed-disc"))["temporal_regime"] == "matched"
    assert classify(read_case("seed-cylinder"))["temporal_regime"] == "matched"


def test_quantized_growth_counts_solvent_volume_over_dry_volume():
    case = read_case("seed-cylinder")
    V_dry = np.pi * 5e-3 ** 2 * 12.5e-3 / 1.003
    assert quantized_swelling(case, 34) == pytest.approx(1.003 + 34 * 1e-8 / V_dry, rel=1e-12)
    assert quantized_swelling(case, 0) == pytest.approx(1.003)
