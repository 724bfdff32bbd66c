"""The regime map: batch level 1 against single runs, the store and its resume, the quadtree,
the experiments' markers at the map's material, monotonic regimes, the CLI.

Small grids via options keep the default suite fast (the default 48 x 48 map and its
adaptive geometric map are the slow tests and benchmarks/bench_regime_map.py).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import xarray as xr

from dropswell.maps.regime_map import QuadTree, RegimeMapOptions, experiment_marks, regime_map, temporal_base
from hierarchy.classify import GEOMETRIC_CASES, REGIMES, Thresholds, classify, geometric_case
from hierarchy.errors import InputError

ORDER = {"flooding": 0, "matched": 1, "quantized": 2}


def small_options(**changes):
    base = dict(periods=("1 s", "3000 s", 8), volumes=("1 uL", "100 uL", 6), geometric_model="none", progress=False,
                workers=1, block_size=16)
    base.update(changes)
    return RegimeMapOptions(**base)


# ---------------------------------------------------------------------------
# batch level 1
# ---------------------------------------------------------------------------
POINTS = [(0.3, 1e-9), (3.0, 1e-8), (30.0, 3e-8), (300.0, 1e-7), (3000.0, 5e-9), (30000.0, 1e-8), (17.0, 1.2e-8)]


@pytest.mark.parametrize("overrides", [(), ("numerics.resolution=0.5", "material.diffusivity=3e-9 m^2/s"),
                                       # the model forms reach the compiled points (they were dropped before)
                                       ("numerics.resolution=0.5", "material.mobility_law=exponential",
                                        "material.mobility_exponent=2.0", 'material.surface_permeance="2e-5 m/s"')])
def test_batch_equals_single_runs(overrides):
    """Same kernel, same mesh, same steps: the batch must reproduce ``reduced.fv1d.solve`` of
    each point's own case (built by the case parser, as a sweep would) to round-off (1e-12)."""
    from hierarchy.case import apply_overrides, build_case
    from reduced import fv1d, fv1d_batch

    options = RegimeMapOptions(overrides=overrides)
    raw = temporal_base(options)
    raw.pop("name")
    base = build_case(apply_overrides(raw, list(overrides)))
    batch = fv1d_batch.run_batch(base, [p for p, _ in POINTS], [v for _, v in POINTS])
    assert not batch.fallback.any() and np.all(batch.status == 0)
    regimes = set()
    for k, (period, volume) in enumerate(POINTS):
        case = build_case(apply_overrides(raw, [*overrides, f"train.period={period}", f"train.droplet_volume={volume}"]))
        single = fv1d.solve(case)
        assert batch.regime_names[k] == single.temporal_regime
        assert batch.steps[k] == single.steps
        regimes.add(single.temporal_regime)
        for got, expected in ((batch.train_end_displacement[k], single.train_end_max_displacement),
                              (batch.final_displacement[k], single.center_displacement[-1]),
                              (batch.max_displacement[k], float(np.max(single.max_displacement))),
                              (batch.final_mean_J[k], single.final_mean_J), (batch.final_min_J[k], single.final_min_J),
                              (batch.final_max_J[k], single.final_max_J),
                              (batch.max_spread_over_quantum[k],
                               single.diagnostics["regime"]["max_spread_before_next_over_quantum"])):
            assert got == pytest.approx(expected, rel=1e-12, abs=0)
    if len(overrides) < 3:  # with the slower model forms no point of this list is "matched"
        assert regimes == set(REGIMES)  # the points exercise all three branches of the regime rule


def test_batch_falls_back_to_single_runs_when_its_scratch_is_too_small():
    """A point whose history does not fit the scratch buffer is re-run by reduced.fv1d.solve."""
    from reduced import fv1d_batch

    base = RegimeMapOptions()
    from dropswell.maps.regime_map import temporal_base_case

    case = temporal_base_case(base)
    full = fv1d_batch.run_batch(case, [3.0, 300.0], [1e-8, 1e-8])
    tiny = fv1d_batch.run_batch(case, [3.0, 300.0], [1e-8, 1e-8], scratch_rows=20)
    assert tiny.fallback.all() and not full.fallback.any()
    np.testing.assert_array_equal(tiny.regime, full.regime)
    np.testing.assert_allclose(tiny.train_end_displacement, full.train_end_displacement, rtol=1e-12)


# ---------------------------------------------------------------------------
# the temporal map, its store and resume
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("regime-map")
    summary = regime_map(out, small_options())
    with xr.open_dataset(out / "regime_map.nc") as ds:
        dataset = ds.load()
    return out, summary, dataset


def test_small_map_has_three_regimes_ordered_in_period_and_volume(small_map):
    """Along each droplet volume a longer period can only move flooding -> matched -> quantized,
    a larger droplet at fixed period only the other way; the corners agree with level 0."""
    _, summary, ds = small_map
    assert np.all(ds["temporal_status"].values == "ok")
    codes = np.vectorize(ORDER.get)(ds["temporal_regime"].values)
    assert np.all(np.diff(codes, axis=0) >= 0), codes
    assert np.all(np.diff(codes, axis=1) <= 0), codes
    level0 = ds["temporal_regime_level0"].values
    assert level0[0, -1] == ds["temporal_regime"].values[0, -1] == "flooding"
    assert level0[-1, 0] == ds["temporal_regime"].values[-1, 0] == "quantized"
    assert summary["temporal_regimes_found"] == sorted(REGIMES)
    assert summary["temporal_points"] == 48 and ds.attrs["temporal_points"] == 48


def test_absorption_time_is_level0s_at_every_volume(small_map):
    """The y axis: level 0's t_a of each volume's own case (grows as V_d^2)."""
    from dropswell.maps.regime_map import temporal_base_case

    _, _, ds = small_map
    base = temporal_base_case(small_options())
    for j in (0, 3, 5):
        volume = float(ds["droplet_volume_m3"].values[j])
        import dataclasses

        case = dataclasses.replace(base, train=dataclasses.replace(base.train, droplet_volume=volume))
        assert ds["absorption_s"].values[0, j] == pytest.approx(classify(case)["timescales"]["absorption_s"], rel=1e-12)


def test_a_train_beyond_the_layer_capacity_is_never_quantized(small_map):
    """capacity_fraction = count V_d / (pi a^2 delta (J_lat - J0)/J0); above 1 the layer cannot
    absorb every droplet, so the simulation must not report quantized growth there."""
    from hierarchy.case import read_case
    from hierarchy.equilibrium import equilibrium_swelling

    _, _, ds = small_map
    material = read_case("seed-disc").material
    J0 = material.reference_swelling
    capacity = 1e-3 * (equilibrium_swelling(material, "lateral") - J0) / J0
    expected = 6 * ds["droplet_volume_m3"].values / (np.pi * 5e-3 ** 2) / capacity
    np.testing.assert_allclose(ds["capacity_fraction"].values[0], expected, rtol=1e-12)
    over = ds["capacity_fraction"].values > 1.0
    assert over.any() and not over.all()
    assert not np.any(ds["temporal_regime"].values[over] == "quantized")


def test_outputs_and_one_store_dataset_per_map(small_map):
    out, summary, ds = small_map
    for name in ("temporal_map.png", "geometric_map.png", "regime_map.nc", "regime_map.csv"):
        assert (out / name).stat().st_size > 1000, name
    assert [p.name for p in (out / "store").iterdir()] == [ds.attrs["temporal_store"]]  # no per-point files
    assert not (out / "points").exists()
    lines = (out / "regime_map.csv").read_text().splitlines()
    assert len(lines) == 1 + 48  # header + one row per temporal point (no level-2 runs)
    assert summary["failed"] == 0 and summary["level2"].startswith("not available")


def test_a_rerun_reuses_the_stored_map(small_map):
    out, _, ds = small_map
    again = regime_map(out, small_options())
    assert again["computed"] == 0
    with xr.open_dataset(out / "regime_map.nc") as reread:
        xr.testing.assert_identical(reread.load()["temporal_regime"], ds["temporal_regime"])


def test_an_interrupted_map_resumes_to_the_uninterrupted_one(small_map, tmp_path):
    """Stop after 1 of 3 blocks, resume: the map equals the uninterrupted one (all quantities)."""
    _, _, ds = small_map
    partial = regime_map(tmp_path, small_options(), max_temporal_blocks=1)
    assert partial["complete"] is False and partial["temporal_blocks_done"] == 1 and partial["temporal_blocks"] == 3
    resumed = regime_map(tmp_path, small_options())
    assert resumed["computed_temporal_blocks"] == 2
    with xr.open_dataset(tmp_path / "regime_map.nc") as reread:
        reread = reread.load()
    for name in ("temporal_regime", "temporal_train_end_displacement_m", "temporal_final_mean_J", "temporal_steps"):
        xr.testing.assert_identical(reread[name], ds[name])


def test_experiment_markers_sit_at_the_material_of_the_map(tmp_path):
    """Defect 12 of issue 14: with --material pdms33-hexane-calibrated the paper's experiments are
    marked at the calibrated material's t_a (level 0 of that material), not the published one's."""
    from hierarchy.case import read_case

    calibrated = small_options(material="pdms33-hexane-calibrated")
    marks = {m["name"]: m for m in experiment_marks(calibrated, Thresholds())}
    published = {m["name"]: m for m in experiment_marks(small_options(), Thresholds())}
    for name in ("seed-cylinder", "seed-disc"):
        case = read_case(name, ['material.preset="pdms33-hexane-calibrated"'])
        expected = classify(case)["timescales"]["absorption_s"]
        assert marks[name]["absorption_s"] == pytest.approx(expected, rel=1e-12)
        # the two materials' t_a differ by far more than the comparison's tolerance
        assert abs(published[name]["absorption_s"] / expected - 1) > 0.05
    summary = regime_map(tmp_path, small_options(material="pdms33-hexane-calibrated", periods=("1 s", "100 s", 2),
                                                 volumes=("1 uL", "10 uL", 2)))
    with xr.open_dataset(summary["dataset"]) as ds:
        assert ds.attrs["experiment_seed-disc_absorption_s"] == pytest.approx(marks["seed-disc"]["absorption_s"],
                                                                              rel=1e-12)
        assert "pdms33-hexane-calibrated" in ds.attrs["temporal_base_case_json"]


# ---------------------------------------------------------------------------
# the geometric map
# ---------------------------------------------------------------------------
def test_quadtree_refines_only_where_corners_disagree():
    """A circle's inside/outside on a 5 x 5 coarse grid refined 3 levels: effective 32 cells per
    axis, the finest cells only along the circle, far fewer nodes than the full 33 x 33 lattice."""
    tree = QuadTree(np.geomspace(1, 100, 5), np.geomspace(1, 100, 5), 3)

    def inside(node):
        return (node[0] - 16) ** 2 + (node[1] - 16) ** 2 < 11.3 ** 2

    nodes = set(tree.coarse_nodes())
    while tree.cells:
        nodes.update(tree.refine(inside))
    assert tree.effective_resolution() == 32
    assert len(nodes) < 0.6 * 33 * 33
    raster = tree.raster(inside)
    exact = np.array([[inside((i, j)) for j in range(33)] for i in range(33)])
    # the raster differs from the exact class only in cells the coarse corners all missed
    assert np.mean(raster != exact) < 0.02
    for i, j, s in tree.leaves:
        if s == 1:
            continue
        assert len({inside(c) for c in QuadTree.corners((i, j, s))}) == 1


@pytest.fixture(scope="module")
def geometric_map(tmp_path_factory):
    """2 x 2 coarse nodes across the wide/narrow boundary, one refinement level: 9 level-2 runs."""
    out = tmp_path_factory.mktemp("geometric")
    options = small_options(periods=("1 s", "100 s", 2), volumes=("1 uL", "10 uL", 2), geometric_model="fv2d",
                            thickness_ratios=(0.3, 1.0, 2), width_ratios=(4.0, 30.0, 2), refine_levels=1,
                            geometric_count=3)
    summary = regime_map(out, options)
    with xr.open_dataset(out / "regime_map.nc") as ds:
        dataset = ds.load()
    return out, options, summary, dataset


def test_geometric_map_refines_cells_with_disagreeing_corners(geometric_map):
    _, _, summary, ds = geometric_map
    assert summary["geometric_runs"] == ds.sizes["run"] == 9  # the one coarse cell spans cases ii and v
    assert summary["geometric_effective_resolution"] == ds.attrs["geometric_effective_resolution"] == 2
    assert np.all(ds["run_status"].values == "ok"), ds["run_error"].values
    assert set(ds["run_shape"].values) <= {"uniform", "mushroom", "mesa", "cap"}
    assert np.all(ds["run_train_end_max_displacement_m"].values > 0)
    r_d = ds.attrs["droplet_radius_m"]
    for x, y, case in zip(ds["run_width_over_droplet_radius"].values, ds["run_thickness_over_droplet_radius"].values,
                          ds["run_case"].values):
        assert case == geometric_case(r_d, y * r_d, x * r_d, Thresholds())
    assert "quadtree" in ds.attrs["geometric_refinement_rule"]


def test_geometric_map_resumes_from_its_store(geometric_map):
    """Drop the refined runs from the stored dataset; a re-run computes exactly those again and
    gives the same map."""
    out, options, _, ds = geometric_map
    store = next((out / "store").glob("geometric-*.nc"))
    with xr.open_dataset(store) as stored:
        stored = stored.load()
    coarse = (stored["i"] % 2 == 0) & (stored["j"] % 2 == 0)
    truncated = stored.isel(run=np.nonzero(coarse.values)[0])
    truncated.to_netcdf(store)
    again = regime_map(out, options)
    assert again["computed_geometric_runs"] == 5 and again["computed_temporal_blocks"] == 0
    with xr.open_dataset(out / "regime_map.nc") as reread:
        reread = reread.load()
    for name in ("run_shape", "run_train_end_max_displacement_m", "raster_shape"):
        xr.testing.assert_identical(reread[name], ds[name])


def test_without_level2_the_map_says_so_and_has_no_shapes(small_map):
    _, summary, ds = small_map
    assert ds.attrs["level2_available"] == 0
    assert "raster_shape" not in ds and "level 2 not available" in ds.attrs["level2_note"]
    assert set(np.unique(ds["raster_case"].values)) == set(GEOMETRIC_CASES)  # level-0 regions still there
    assert summary["geometric_runs"] == 0 and summary["shapes_found"] == []


# ---------------------------------------------------------------------------
# input errors and the CLI
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("changes, field", [
    ({"periods": ("60 s", "5 s", 3)}, "--periods"),
    ({"volumes": ("1 uL", "3 s", 3)}, "--volumes STOP"),
    ({"thickness_ratios": (0.1, 1.0, 0)}, "--thickness-ratios"),
    ({"material": "pdms-unknown"}, "--material"),
    ({"refine_levels": -1}, "--refine-levels"),
    ({"temporal_model": "fe"}, "--temporal-model"),
])
def test_bad_options_raise_input_error(tmp_path, changes, field):
    with pytest.raises(InputError) as error:
        regime_map(tmp_path, small_options(**changes))
    assert error.value.field == field


def test_cli_runs_and_reports_json(tmp_path, capsys):
    from dropswell.cli import main

    argv = ["regime-map", "--out", str(tmp_path), "--periods", "1 s", "3000 s", "3", "--volumes", "1 uL", "30 uL", "2",
            "--geometric-model", "none", "--workers", "1", "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["temporal_points"] == 6 and result["workers"] == 1
    assert result["geometric_runs"] == 0 and result["geometric_effective_resolution"] == 32
    assert (tmp_path / "temporal_map.png").exists()
    assert main(["regime-map", "--out", str(tmp_path), "--temporal-model", "fv9d"]) == 2
    assert "--temporal-model" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# slow: the default map
# ---------------------------------------------------------------------------
@pytest.mark.slow
def test_default_map_is_dense_and_refined(tmp_path):
    summary = regime_map(tmp_path, RegimeMapOptions(progress=False))
    assert summary["temporal_points"] >= 48 * 48
    assert summary["geometric_effective_resolution"] >= 32
    assert summary["temporal_regimes_found"] == sorted(REGIMES)
    assert summary["geometric_cases_found"] == sorted(GEOMETRIC_CASES)
    assert summary["failed"] == 0 and summary["level2"] == "ok"
    print("default map:", {k: summary[k] for k in ("geometric_runs", "wall_time_s", "shapes_found")})
    assert math.isfinite(summary["wall_time_s"])


# ---------------------------------------------------------------------------
# the figures: legends inside, boundaries on the cells, markers not hidden
# ---------------------------------------------------------------------------
def _drawn(monkeypatch, draw, *args):
    """Draw a map figure; returns the Figure (laid out and rendered by its savefig)."""
    from dropswell.maps import figures as regime_map_plot

    made = []
    real = regime_map_plot.new_figure
    monkeypatch.setattr(regime_map_plot, "new_figure", lambda **kw: made.append(real(**kw)) or made[-1])
    draw(*args)
    return made[0]


def test_the_temporal_map_legend_fits_and_its_boundaries_follow_the_cells(small_map, tmp_path, monkeypatch):
    """17db64f: the legend was wider than the figure (clipped at both edges), and the boundaries were
    contours through the cell centres, which on a coarse grid (8 x 6 here) cross cells of one regime."""
    from matplotlib.collections import LineCollection

    from dropswell.maps.figures import cell_edges, plot_temporal

    _, _, ds = small_map
    thresholds = Thresholds()
    fig = _drawn(monkeypatch, plot_temporal, ds, tmp_path / "t.png", thresholds,
                 experiment_marks(small_options(), thresholds))
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # the layout of the saved file (the same figure size and dpi)
    box = fig.legends[0].get_window_extent(canvas.get_renderer())
    # inside the figure with room for another font's metrics: the published figure overflowed at both
    # edges; here 17db64f's legend took 93 % of the width with this font, the wrapped one 73 %
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.width <= 0.85 * fig.bbox.width
    ax = fig.axes[0]
    boundaries = [c for c in ax.collections if isinstance(c, LineCollection) and c.get_linewidth()[0] == 2.2]
    assert len(boundaries) == 1
    x_edges, y_edges = cell_edges(ds["period_s"].values), cell_edges(ds["absorption_s"].values[0])
    for segment in boundaries[0].get_segments():  # every boundary runs along a cell edge
        (x0, y0), (x1, y1) = segment
        assert (np.isclose(x0, x1) and np.any(np.isclose(x0, x_edges, rtol=1e-12))) or \
               (np.isclose(y0, y1) and np.any(np.isclose(y0, y_edges, rtol=1e-12)))
    regime = ds["temporal_regime"].values
    changes = int(np.sum(regime[1:, :] != regime[:-1, :]) + np.sum(regime[:, 1:] != regime[:, :-1]))
    assert len(boundaries[0].get_segments()) == changes > 0


def test_the_geometric_map_keeps_its_runs_visible(geometric_map, tmp_path, monkeypatch):
    """17db64f: the "caps need" box in case vi and the boxed mm labels hid run markers."""
    from dropswell.maps.figures import plot_geometric

    _, options, _, ds = geometric_map
    thresholds = Thresholds()
    fig = _drawn(monkeypatch, plot_geometric, ds, tmp_path / "g.png", thresholds, experiment_marks(options, thresholds))
    ax = fig.axes[0]
    assert not any("caps need" in text.get_text() for text in ax.texts)  # in the legend's note now
    assert "caps need footprint" in fig.legends[0].get_title().get_text()
    labels = [text for text in ax.texts if text.get_text().endswith(" mm")]
    assert labels and all(text.get_bbox_patch() is None for text in labels)  # no box over a marker
    runs = [line for line in ax.lines if line.get_marker() in (".", "x")]
    assert runs and min(line.get_zorder() for line in runs) > max(text.get_zorder() for text in ax.texts)
