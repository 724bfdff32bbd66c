"""The crease criterion (hierarchy.crease): its closed forms, its check by the
product's own mechanics (fullfe.crease_check), and its evaluation on the
wetted surface of every level (fv1d, fv2d, fe) with the outputs it feeds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hierarchy import crease
from hierarchy.case import read_case

PUBLISHED = 'material.preset="pdms33-hexane"'
CALIBRATED = 'material.preset="pdms33-hexane-calibrated"'
J_LATERAL = {"published": 3.8354782656614637, "calibrated": 2.3891543116664025}  # docs/theory.md


# ---------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------
def test_closed_forms_of_the_criterion():
    # plane strain: the ratio 2.4 is a compressive strain of 1 - 2.4^-1/2 = 0.3545
    # (Cao & Hutchinson 2012: 0.354; Hong, Zhao & Suo 2009: 0.35)
    assert crease.plane_strain_critical_strain() == pytest.approx(0.35450, abs=1e-5)
    assert crease.plane_strain_ratio(1.0 - crease.plane_strain_critical_strain()) == pytest.approx(2.4, rel=1e-14)
    # Biot: xi^3 + xi^2 + 3 xi - 1 = 0, stretch sqrt(xi) = 0.5437 (compressive strain 0.456)
    xi = crease.BIOT_STRETCH ** 2
    assert xi ** 3 + xi ** 2 + 3 * xi - 1 == pytest.approx(0.0, abs=1e-15)
    assert crease.BIOT_STRETCH == pytest.approx(0.5437, abs=5e-5)
    assert crease.BIOT_RATIO == pytest.approx(3.383, abs=5e-4)
    # the laterally constrained layer F = diag(l0, l0, J/l0^2): J / l0^3, the closure's ratio alike
    l0 = 1.003 ** (1 / 3)
    assert crease.constrained_layer_ratio(2.4, l0) == pytest.approx(crease.closure_ratio(2.4, l0, l0), rel=1e-15)
    # the ratio is that of the stretches relative to the free-swelling state J^(1/3) (isotropic scaling)
    J, a_r, a_t = 2.7, 1.02, 1.07
    scale = J ** (1 / 3)
    relative = (J / (a_r * a_t) / scale) / min(a_r / scale, a_t / scale)
    assert crease.closure_ratio(J, a_r, a_t) == pytest.approx(relative, rel=1e-14)
    # the crease plane is that of the more compressed in-plane direction
    assert crease.crease_ratio(3.0, 1.5, 1.2) == pytest.approx(2.5)
    # the two materials' constrained surfaces (theory.md): 3.824 creases, 2.382 does not
    assert crease.crease_margin(crease.constrained_layer_ratio(J_LATERAL["published"], l0)) == pytest.approx(0.5933, abs=1e-4)
    assert crease.crease_margin(crease.constrained_layer_ratio(J_LATERAL["calibrated"], l0)) == pytest.approx(-0.0075, abs=1e-4)


def test_crease_events_interpolate_onset_and_end_and_collect_the_region():
    t = np.array([0.0, 1.0, 2.0, 2.0, 3.0, 4.0, 5.0])
    m = np.array([-0.2, -0.1, 0.1, 0.3, 0.1, -0.1, -0.3])
    inner = np.where(m >= 0, [0, 0, 2e-3, 1e-3, 1.5e-3, 0, 0], np.nan)
    outer = np.where(m >= 0, [0, 0, 3e-3, 4e-3, 3.5e-3, 0, 0], np.nan)
    events = crease.crease_events(t, m, inner, outer)
    assert events["onset_s"] == pytest.approx(1.5)  # linear between the rows at 1 s and 2 s
    assert events["end_s"] == pytest.approx(3.5)
    assert (events["inner_radius_m"], events["outer_radius_m"]) == (1e-3, 4e-3)
    assert events["max_margin"] == pytest.approx(0.3)
    # still creased at the end: no end time; never creased: nothing but the margin
    assert crease.crease_events(t[:4], m[:4])["end_s"] is None
    never = crease.crease_events(t, m - 1.0)
    assert never["onset_s"] is None and never["inner_radius_m"] is None
    assert never["max_margin"] == pytest.approx(-0.7)
    # a jump at an event row (two rows at one time) starts the creased state at that instant
    assert crease.crease_events([0.0, 2.0, 2.0], [-0.5, -0.5, 0.2])["onset_s"] == 2.0


# ---------------------------------------------------------------------------
# the check by the product's own mechanics (fast versions; fine ones are slow)
# ---------------------------------------------------------------------------
def test_crease_energy_changes_sign_at_the_published_strain():
    """The folded against the smooth block: its energy difference changes sign
    within 0.01 of the published 0.35. On this coarse mesh (tip elements L/4,
    5111 dofs, strain steps 0.01) at 0.3567; L/8, L/16: 0.3561, 0.3560 (0.3564,
    0.3563 with steps of 0.005; a seed half as large: 0.3537; docs/parts/crease.md),
    so the coarse mesh is within 0.001 of the converged value of this seed and
    0.004 above the half-space's 0.353: 0.01 holds with room."""
    from fullfe.crease_check import crease_energy_sweep

    sweep = crease_energy_sweep([0.33, 0.35, 0.36], contact=1 / 16, tip_size=1 / 64, fold_steps=6)
    assert sweep.energy_difference[1] == pytest.approx(0.0344, abs=2e-3)  # 0.0344 with 8 fold steps
    assert sweep.energy_difference[0] > 0 > sweep.energy_difference[-1]
    assert np.all(sweep.penetration == 0.0)  # the fold is a state up to there
    assert abs(sweep.critical_strain - 0.35) < 0.01
    assert abs(sweep.critical_strain - crease.plane_strain_critical_strain()) < 0.005


def test_biot_threshold_from_the_tangent_eigenvalues():
    """The homogeneously compressed layer's smallest eigenvalue through zero, the
    longest mode of a layer 16/pi wavelengths thick (the half-space limit):
    within 0.5 % of Biot's 0.5437 on this coarse mesh (-0.26 % measured;
    -0.025 % with twice the columns, docs/theory.md)."""
    from fullfe.crease_check import biot_threshold

    sweep = biot_threshold([16.0], nx=4, first=False)
    assert sweep.critical_stretch[0] == pytest.approx(crease.BIOT_STRETCH, rel=5e-3)


@pytest.mark.slow
def test_crease_check_converges_on_finer_meshes():
    """Finer tips and a smaller seed: the sign change moves by less than 0.002
    and stays within 0.01 of 0.35; the Biot sweep reaches 0.1 % of the half-space
    value for k H >= 4 and lies below it for the thinner layer."""
    from fullfe.crease_check import biot_threshold, crease_energy_sweep

    strains = [0.33, 0.34, 0.345, 0.35, 0.355, 0.36]
    coarse = crease_energy_sweep(strains, contact=1 / 16, tip_size=1 / 128, fold_steps=8)
    fine = crease_energy_sweep(strains, contact=1 / 16, tip_size=1 / 256, fold_steps=8)
    assert abs(fine.critical_strain - coarse.critical_strain) < 0.002
    assert abs(fine.critical_strain - 0.35) < 0.01
    sweep = biot_threshold([2.0, 4.0, 16.0], nx=8, first=False)
    assert sweep.critical_stretch[0] < sweep.critical_stretch[1]
    assert sweep.critical_stretch[1:] == pytest.approx(crease.BIOT_STRETCH, rel=1e-3)


# ---------------------------------------------------------------------------
# evaluation on the wetted surface of every level
# ---------------------------------------------------------------------------
def _l0(case):
    return case.material.reference_stretch


def test_level1_surface_is_the_constrained_closed_form_and_onset_follows_the_ramp():
    from reduced import fv1d

    published = read_case("seed-disc", [PUBLISHED, "numerics.wet_ramp_time=0.1 s"])
    result = fv1d.solve(published)
    events = result.crease_events()
    # the ramp takes the surface J linearly from J0 to J_s: the ratio 2.4 at that fraction of it
    J0 = published.material.reference_swelling
    fraction = (crease.CREASE_RATIO * _l0(published) ** 3 - J0) / (J_LATERAL["published"] - J0)
    assert events["onset_s"] == pytest.approx(fraction * 0.1, rel=1e-9)
    assert events["max_margin"] == pytest.approx(
        crease.crease_margin(crease.constrained_layer_ratio(J_LATERAL["published"], _l0(published))), rel=1e-12)
    assert (events["inner_radius_m"], events["outer_radius_m"]) == (0.0, published.train.footprint_radius)
    calibrated = fv1d.solve(read_case("seed-disc", [CALIBRATED]))
    events = calibrated.crease_events()
    assert events["onset_s"] is None and events["end_s"] is None
    assert events["max_margin"] == pytest.approx(-0.0075, abs=1e-4)


def test_level2_constrained_column_equals_level1_and_the_skin_creases_within_the_footprint():
    from reduced import fv1d, fv2d

    column = read_case("seed-cylinder", [PUBLISHED, "sample.side=roller", "train.footprint_radius=5 mm",
                                         "run.duration=2 s", "run.output_times=['2 s']"])
    one, two = fv1d.solve(column), fv2d.solve(column)
    # the closure is exact for the column (a_r = a_theta = l0): the same surface, the same onset
    assert two.crease_events()["onset_s"] == one.crease_events()["onset_s"] == 0.0
    assert two.crease_events()["max_margin"] == pytest.approx(one.crease_events()["max_margin"], rel=1e-9)
    # 5 s: the onset is at the wetting, the region the footprint from then on
    disc = fv2d.solve(read_case("seed-disc", [PUBLISHED, "run.duration=5 s", "run.output_times=['5 s']"]))
    events = disc.crease_events()
    assert events["onset_s"] == 0.0
    # the creased skin is the wetted footprint (5 mm): the top cells' centres within it
    assert 0.0 < events["inner_radius_m"] < 1e-3 and 4e-3 < events["outer_radius_m"] <= 5e-3


def test_level3_surface_on_the_constrained_column_is_the_closed_form():
    """The traction-free closure of the surface (fullfe.crease) gives the
    constrained layer's J / l0^3 on the column to the Newton tolerance once the
    wetting ramp is over, and the ramp's linear J before (the column's lateral
    stretch is l0 exactly)."""
    import fullfe

    case = read_case("seed-cylinder", [CALIBRATED, "sample.side=roller", "numerics.resolution=0.5",
                                       "run.duration=2 s", "run.output_times=['2 s']"])
    result = fullfe.solve(case)
    expected = crease.crease_margin(crease.constrained_layer_ratio(J_LATERAL["calibrated"], _l0(case)))
    ramp = result.diagnostics["wet_ramp_time_s"]
    after = result.times > ramp * (1 + 1e-9)
    # the top's mu/RT is converged to fullfe.newton.STEP_TOLERANCE (1e-8): the margin to a tenth of it
    # (measured 3.9e-10 in the first steps after the ramp, decaying)
    assert np.allclose(result.crease_margin[after], expected, rtol=0, atol=1e-9)
    during = (result.times > 0) & ~after
    J0 = case.material.reference_swelling
    linear = J0 + (J_LATERAL["calibrated"] - J0) * result.times[during] / ramp
    assert np.allclose(result.crease_margin[during],
                       crease.crease_margin(crease.constrained_layer_ratio(linear, _l0(case))), atol=1e-9)
    assert result.crease_events()["onset_s"] is None


def test_outputs_carry_the_crease_and_mark_what_follows_onset(tmp_path):
    """summary.json keys (null when none), the timeseries column, RunResult's
    to_xarray, and the post-instability marking from the onset on."""
    import csv

    from dropswell.run.runner import run_case

    summary = run_case(read_case("seed-disc", [PUBLISHED, "numerics.wet_ramp_time=0.1 s"]), "fv1d",
                       tmp_path / "published", progress=False)
    assert summary["crease_onset_s"] == pytest.approx(0.04957496, rel=1e-6)
    assert summary["crease_outer_radius_m"] == pytest.approx(5e-3)
    assert summary["post_instability"] is True and summary["post_instability_from_s"] == summary["crease_onset_s"]
    assert any("crease onset" in w for w in summary["warnings"])
    with open(tmp_path / "published" / "timeseries.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        assert int(row["post_instability"]) == (float(row["time_s"]) >= summary["crease_onset_s"]), row
        assert (float(row["crease_margin"]) >= 0) == (float(row["time_s"]) >= summary["crease_onset_s"]), row
    calibrated = run_case(read_case("seed-disc", [CALIBRATED]), "fv1d", tmp_path / "calibrated", progress=False)
    stored = json.loads((tmp_path / "calibrated" / "summary.json").read_text())
    for key in ("crease_onset_s", "crease_end_s", "crease_inner_radius_m", "crease_outer_radius_m"):
        assert stored[key] is None, key
    assert stored["crease_max_margin"] == pytest.approx(-0.0075, abs=1e-4)
    assert calibrated["post_instability"] is False

    from reduced import fv1d

    dataset = fv1d.solve(read_case("seed-disc", [CALIBRATED])).to_xarray()
    assert "series_crease_margin" in dataset and math.isnan(float(dataset["crease_onset_s"]))
    assert dataset["crease_onset_s"].attrs["units"] == "s"


def test_the_temporal_map_batch_evaluates_the_criterion_as_single_runs():
    """reduced.fv1d_batch's compiled crease onset and margin equal reduced.fv1d's (the same
    history), with a ramp so that the onset is a time inside a step."""
    from dropswell.maps.regime_map import RegimeMapOptions, temporal_base_case
    from reduced import fv1d, fv1d_batch

    base = temporal_base_case(RegimeMapOptions(overrides=("numerics.wet_ramp_time=0.05 s",)))
    periods, volumes = [2.0, 40.0], [2e-9, 20e-9]
    batch = fv1d_batch.run_batch(base, periods, volumes)
    for k, (period, volume) in enumerate(zip(periods, volumes)):
        single = fv1d.solve(fv1d_batch.point_case(base, period, volume)).crease_events()
        assert batch.crease_onset[k] == pytest.approx(single["onset_s"], rel=1e-12)
        assert batch.crease_max_margin[k] == pytest.approx(single["max_margin"], rel=1e-12)


def test_the_report_answers_each_case_from_the_records():
    from dropswell.report.build import crease_answers, crease_onset_table

    common = {"case": "phadnis-film", "status": "ok", "wall_s": 1.0, "first_wetting_s": 0.0, "ramp_s": 0.02,
              "end_time_s": 420.0}
    records = [
        {**common, "material": "published", "model": "fe", "resolution": 0.5, "onset_s": 0.01, "end_s": None,
         "intervals_s": [[0.01, 9.7], [15.0, None]], "intervals": 2, "inner_radius_m": 1e-4, "outer_radius_m": 5e-3,
         "max_margin": 0.59, "max_margin_at_s": 0.02, "onset_after_wetting_over_ramp": 0.5},
        {**common, "material": "calibrated", "model": "fe", "resolution": 0.5, "onset_s": None, "end_s": None,
         "intervals_s": [], "intervals": 0, "inner_radius_m": None, "outer_radius_m": None,
         "max_margin": -0.0076, "max_margin_at_s": 0.02, "onset_after_wetting_over_ramp": None},
    ]
    answers = "\n".join(crease_answers(records))
    assert "phadnis-film, published**: creases at the first droplet's wetting" in answers
    assert "the first crease closes at 9.7 s, 1 more creased interval" in answers
    assert "phadnis-film, calibrated**: does not crease (fe)" in answers and "-0.76%" in answers
    table = crease_onset_table(records)
    assert any("| phadnis-film | published | fe | 0.5 | yes | 0.01 |" in line for line in table)


def test_the_mesh_table_compares_refinements_and_level_2_with_level_3():
    """The mesh-independence table: the onset after the first wetting and the first closing
    on each level-3 mesh against the next coarser one (0.0146/0.0145 - 1 = +0.69 %,
    10.0/9.8 - 1 = +2.04 %), a shorter run on one mesh against the longer, and level 2 with
    level 3's ramp against level 3's finest mesh; a case that never creases has no row."""
    from dropswell.report.build import crease_mesh_table

    common = {"case": "phadnis-film", "material": "published", "status": "ok", "wall_s": 1.0, "first_wetting_s": 0.0,
              "ramp_s": 0.029, "intervals": 2, "inner_radius_m": 1e-4, "outer_radius_m": 5e-3, "max_margin": 0.59,
              "max_margin_at_s": 0.02, "onset_after_wetting_over_ramp": 0.5, "end_s": None}
    records = [
        {**common, "model": "fe", "resolution": 1.0, "onset_s": 0.0145, "intervals_s": [[0.0145, 9.8], [15.0, None]],
         "end_time_s": 420.0},
        {**common, "model": "fe", "resolution": 2.0, "onset_s": 0.0146, "intervals_s": [[0.0146, 10.0], [15.0, None]],
         "end_time_s": 20.0, "duration_s": 20.0},
        {**common, "model": "fe", "resolution": 2.0, "onset_s": 0.0146, "intervals_s": [[0.0146, 10.0], [15.0, None]],
         "end_time_s": 420.0},
        {**common, "model": "fv2d", "ramp": "fe", "resolution": 1.0, "onset_s": 0.0146 * 0.99,
         "intervals_s": [[0.0146 * 0.99, 9.5]], "end_time_s": 420.0},
        {**common, "material": "calibrated", "model": "fe", "resolution": 1.0, "onset_s": None, "intervals_s": [],
         "end_time_s": 420.0, "max_margin": -0.01},
    ]
    table = crease_mesh_table(records)
    assert len(table) == 2 + 4
    assert table[3] == ("| phadnis-film | published | 3 (2) | 420 | 0.0146 | +0.69% (from the coarser mesh) | 10 | "
                        "+2.04% |")
    assert table[4] == "| phadnis-film | published | 3 (2) | 20 | 0.0146 | +0.00% (same mesh, shorter run) | 10 | +0.00% |"
    assert table[5] == ("| phadnis-film | published | 2 (fe's ramp) | 420 | 0.014454 | -1.00% (from level 3 at 2) | 9.5 | "
                        "-5.00% (from level 3 at 2) |")
