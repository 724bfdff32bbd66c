"""The regime map: the default run's data, monotonic regimes, level-2 fallback, CLI.

The default map (55 level-1 runs, 16 level-2 runs, the two experiments) is
computed once for the module (about 15 s of CPU on 2 cores); everything is
asserted on the Dataset and the CSV, not on pixels.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import xarray as xr

from dropswell.regime_map import RegimeMapOptions, regime_map
from hierarchy.classify import GEOMETRIC_CASES, REGIMES, Thresholds, geometric_case
from hierarchy.errors import InputError

ORDER = {"flooding": 0, "matched": 1, "quantized": 2}


@pytest.fixture(scope="module")
def default_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("regime-map")
    summary = regime_map(out, RegimeMapOptions(progress=False))
    with xr.open_dataset(out / "regime_map.nc") as ds:
        dataset = ds.load()
    return out, summary, dataset


def test_default_map_has_all_three_temporal_regimes(default_map):
    _, summary, ds = default_map
    assert np.all(ds["temporal_status"].values == "ok"), ds["temporal_error"].values
    assert set(np.unique(ds["temporal_regime"].values)) == set(REGIMES)
    assert summary["temporal_regimes_found"] == sorted(REGIMES)


def test_simulated_regime_is_monotonic_in_the_period(default_map):
    """Along each droplet volume, a longer period can only move flooding -> matched -> quantized,
    and a larger droplet at fixed period only the other way."""
    _, _, ds = default_map
    codes = np.vectorize(ORDER.get)(ds["temporal_regime"].transpose("period_s", "droplet_volume_m3").values)
    assert np.all(np.diff(codes, axis=0) >= 0), codes
    assert np.all(np.diff(codes, axis=1) <= 0), codes
    # the corners agree with level 0's estimate (far from its boundaries)
    level0 = ds["temporal_regime_level0"].transpose("period_s", "droplet_volume_m3").values
    assert level0[0, -1] == ds["temporal_regime"].transpose("period_s", "droplet_volume_m3").values[0, -1] == "flooding"
    assert level0[-1, 0] == ds["temporal_regime"].transpose("period_s", "droplet_volume_m3").values[-1, 0] == "quantized"


def test_absorption_time_grows_as_the_droplet_volume_squared(default_map):
    """The y axis of the temporal map: level 0's t_a = (V_d / (pi a^2 S sqrt(D)))^2."""
    _, _, ds = default_map
    t_a = ds["absorption_s"].isel(period_s=0).values
    volumes = ds["droplet_volume_m3"].values
    np.testing.assert_allclose(t_a / volumes ** 2, t_a[0] / volumes[0] ** 2, rtol=1e-9)
    assert float(ds["absorption_s"].std("period_s").max()) <= 1e-9 * float(t_a.max())


def test_a_train_beyond_the_layer_capacity_is_never_quantized(default_map):
    """capacity_fraction = count V_d / (pi a^2 delta (J_lat - J0)/J0); above 1 the layer cannot
    absorb every droplet, so the simulation must not report quantized growth there."""
    from hierarchy.case import load_case
    from hierarchy.equilibrium import equilibrium_swelling

    _, _, ds = default_map
    material = load_case("seed-disc").material
    J0 = material.reference_swelling
    capacity = 1e-3 * (equilibrium_swelling(material, "lateral") - J0) / J0
    expected = 6 * ds["droplet_volume_m3"] / (np.pi * 5e-3 ** 2) / capacity
    np.testing.assert_allclose(ds["capacity_fraction"].isel(period_s=0).values, expected.values, rtol=1e-12)
    over = ds["capacity_fraction"].values > 1.0
    assert over.any() and not over.all()
    assert not np.any(ds["temporal_regime"].values[over] == "quantized")


def test_default_map_has_every_geometric_case_with_a_level2_shape(default_map):
    _, summary, ds = default_map
    assert ds.attrs["level2_available"] == 1
    assert set(np.unique(ds["geometric_case"].values)) == set(GEOMETRIC_CASES)
    assert np.all(ds["geometric_status"].values == "ok"), ds["geometric_error"].values
    assert set(np.unique(ds["shape"].values)) <= {"mushroom", "mesa", "cap", "uniform"}
    assert np.all(ds["train_end_max_displacement_m"].values > 0)
    # each cell's case is level 0's classification of that cell's own geometry
    r_d = ds.attrs["droplet_radius_m"]
    for h in ds["thickness_m"].values:
        for r in ds["radius_m"].values:
            cell = ds["geometric_case"].sel(thickness_m=h, radius_m=r).item()
            assert cell == geometric_case(r_d, h, 2 * r, Thresholds())
    assert summary["geometric_cases_found"] == sorted(GEOMETRIC_CASES)


def test_default_outputs_are_complete(default_map):
    out, summary, ds = default_map
    for name in ("temporal_map.png", "geometric_map.png", "regime_map.nc", "regime_map.csv",
                 "temporal/sweep.nc", "geometric/sweep.nc"):
        assert (out / name).stat().st_size > 1000, name
    with open(out / "regime_map.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == ds.sizes["period_s"] * ds.sizes["droplet_volume_m3"] + ds.sizes["thickness_m"] * ds.sizes["radius_m"]
    assert {r["temporal_regime"] for r in rows if r["map"] == "temporal"} == set(REGIMES)
    options = json.loads(ds.attrs["options_json"])
    assert options["temporal_model"] == "fv1d" and options["geometric_model"] == "fv2d"
    assert ds.attrs["software_version"] and "pdms33-hexane" in ds.attrs["temporal_base_case_json"]
    assert ds.attrs["experiment_seed-disc_temporal_regime"] in REGIMES
    assert summary["workers"] >= 1 and summary["failed"] == 0


def test_a_rerun_reuses_every_point(default_map):
    out, _, ds = default_map
    again = regime_map(out, RegimeMapOptions(progress=False))
    assert again["computed"] == 0
    with xr.open_dataset(out / "regime_map.nc") as reread:
        xr.testing.assert_identical(reread.load()["temporal_regime"], ds["temporal_regime"])


def small_options(**changes):
    base = dict(periods=("1 s", "3000 s", 3), volumes=("1 uL", "30 uL", 2), geometric_model="none", progress=False)
    base.update(changes)
    return RegimeMapOptions(**base)


def test_without_level2_the_map_says_so_and_has_no_shapes(tmp_path):
    summary = regime_map(tmp_path, small_options())
    with xr.open_dataset(tmp_path / "regime_map.nc") as ds:
        assert ds.attrs["level2_available"] == 0
        assert "shape" not in ds and "level 2 not available" in ds.attrs["level2_note"]
        assert set(np.unique(ds["geometric_case"].values)) == set(GEOMETRIC_CASES)  # level-0 regions still there
    assert summary["level2"].startswith("not available")
    assert summary["geometric_points"] == 0 and summary["shapes_found"] == []


@pytest.mark.parametrize("changes, field", [
    ({"periods": ("60 s", "5 s", 3)}, "sweep.train.period"),
    ({"volumes": ("1 uL", "3 s", 3)}, "sweep.train.droplet_volume.stop"),
    ({"thickness_ratios": (0.1, 1.0, 0)}, "--thickness-ratios"),
    ({"material": "pdms-unknown"}, "--material"),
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
    assert (tmp_path / "temporal_map.png").exists()
    assert main(["regime-map", "--out", str(tmp_path), "--temporal-model", "fv9d"]) == 2
    assert "--temporal-model" in capsys.readouterr().err


@pytest.mark.slow
def test_half_resolution_level2_keeps_shapes_and_displacements(default_map, tmp_path):
    """The default geometric map runs level 2 at resolution 0.5; at the model's default (1)
    every cell must have the same shape class and a max displacement within 5%."""
    _, _, coarse = default_map
    regime_map(tmp_path, RegimeMapOptions(progress=False, geometric_resolution=1.0,
                                          periods=("1 s", "10 s", 2), volumes=("1 uL", "10 uL", 2)))
    with xr.open_dataset(tmp_path / "regime_map.nc") as fine:
        fine = fine.load()
    assert np.all(fine["geometric_status"].values == "ok")
    np.testing.assert_array_equal(fine["shape"].values, coarse["shape"].values)
    relative = np.abs(coarse["train_end_max_displacement_m"] / fine["train_end_max_displacement_m"] - 1.0)
    print("max relative change of the max displacement, resolution 0.5 vs 1:", float(relative.max()))
    assert float(relative.max()) < 0.05
