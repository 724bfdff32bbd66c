"""Named hypotheses, bound observations, readings and information criteria of ``dropswell calibrate``.

The fits here use closed-form observations only (level 0 and priors), so every number is exact and
no forward run is made; the engine itself is tested on runs in tests/test_calibrate.py."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from dropswell.calibration import engine as calibrate
from dropswell.calibration.forward import Forward, bound_residual, parse_vary
from dropswell.calibration.hypotheses import compare, load_hypotheses, observations_for, parse_hypotheses
from dropswell.calibration.observations import parse_observations, reading
from hierarchy.case import read_case
from hierarchy.equilibrium import equilibrium_swelling
from hierarchy.errors import InputError

K_V = 2.0e-6  # m/s: still air over a 5 mm puddle (docs/theory.md)


def _observations(extra=()):
    """J_eq of the calibrated material and the paper's '> 2 min' evaporation bound."""
    raw = {"observation": [
        {"name": "J_eq", "case": "phadnis-film", "model": "level0", "quantity": "J_eq_free", "value": 2.71,
         "sigma": 0.05},
        {"name": "evaporation", "case": "phadnis-film", "model": "level0", "quantity": "evaporation_time",
         "kind": "lower_bound", "value": 120.0, "sigma": 15.0, "unit": "s"},
        *extra,
    ]}
    return parse_observations(raw)


def test_a_bound_counts_only_where_it_is_violated():
    value, sigma = np.array([120.0]), np.array([15.0])
    assert bound_residual("lower_bound", np.array([150.0]), value, sigma)[0] == 0.0
    assert bound_residual("lower_bound", np.array([90.0]), value, sigma)[0] == pytest.approx(-2.0, rel=1e-15)
    assert bound_residual("lower_bound", np.array([math.inf]), value, sigma)[0] == 0.0  # no evaporation at all
    assert bound_residual("upper_bound", np.array([150.0]), value, sigma)[0] == pytest.approx(2.0, rel=1e-15)
    assert bound_residual("upper_bound", np.array([90.0]), value, sigma)[0] == 0.0
    assert bound_residual("value", np.array([90.0]), value, sigma)[0] == pytest.approx(-2.0, rel=1e-15)


def test_evaporation_time_is_the_level0_closed_form():
    case = read_case("phadnis-film", ["environment.vapour_activity=0.5", f"environment.vapour_transfer_coefficient={K_V}"])
    # V_d / (pi a^2 k_v (1 - a)): 10 uL on a 5 mm footprint, half-saturated gas
    assert case.droplet_evaporation_time == pytest.approx(1e-8 / (math.pi * 0.005 ** 2 * K_V * 0.5), rel=1e-12)
    assert read_case("phadnis-film").droplet_evaporation_time == math.inf


def test_a_lower_bound_on_the_evaporation_time_bounds_the_activity_from_below():
    """Fitting the activity alone to the bound: any activity at or above the closed-form limit
    satisfies it (chi-square 0, the bound inactive and not counted as a degree of freedom), and
    a start below it is pushed up to where the bound holds."""
    obs = _observations()
    fixed = [f"environment.vapour_transfer_coefficient={K_V}", "material.preset=pdms33-hexane-calibrated"]
    forward = Forward(obs, parse_vary("environment.vapour_activity=0:0.95"), fixed)
    result = calibrate.fit(forward, x0=np.array([0.1]), do_profile=False)
    limit = 1.0 - 1e-8 / (math.pi * 0.005 ** 2 * K_V * 120.0)  # the activity where t_evap = 120 s: 0.47
    a = result["parameters"]["environment.vapour_activity"]["value"]
    row = {r["name"]: r for r in result["observations"]}["evaporation"]
    assert row["kind"] == "lower_bound"
    # least squares stops where the violated bound's residual is below its tolerances: within 1 % of sigma
    assert a >= limit - 0.01 * 15.0 / 120.0 * (1 - limit)
    assert abs(row["residual"]) < 0.01
    # J_eq does not depend on the gas: its residual is the calibrated chi's (2.71 exactly)
    assert {r["name"]: r for r in result["observations"]}["J_eq"]["residual"] == pytest.approx(0.0, abs=1e-6)


def test_information_criteria():
    ic = calibrate.information_criteria(5.0, 7, 2)
    assert ic["aicc"] == pytest.approx(5.0 + 4.0 + 12.0 / 4.0, rel=1e-15)
    assert ic["bic"] == pytest.approx(5.0 + 2.0 * math.log(7), rel=1e-15)
    assert calibrate.information_criteria(1.0, 3, 2)["aicc"] == math.inf  # n <= k + 1: undefined


def test_readings_replace_or_add_observations():
    extra = [
        {"name": "J_eq other reading", "alternative_of": "J_eq", "case": "phadnis-film", "model": "level0",
         "quantity": "J_eq_free", "value": 2.5, "sigma": 0.05},
        {"name": "optional prior", "optional": True, "model": "prior", "quantity": "material.chi", "value": 0.6,
         "sigma": 0.1},
    ]
    obs = _observations(extra)
    assert [o.name for o in reading(obs)] == ["J_eq", "evaporation"]
    assert [o.name for o in reading(obs, ["J_eq other reading"])] == ["evaporation", "J_eq other reading"]
    assert [o.name for o in reading(obs, ["optional prior"])] == ["J_eq", "evaporation", "optional prior"]
    with pytest.raises(InputError, match="alternative_of"):
        parse_observations({"observation": [{**extra[0], "alternative_of": "nothing"}]})


HYPOTHESES = {"hypothesis": [
    {"name": "chi only", "title": "chi fitted", "vary": "material.chi=0.3:1.2"},
    {"name": "chi and G", "title": "chi and G fitted", "vary": "material.chi=0.3:1.2,material.shear_modulus=1e4:1e6",
     "cases": {"phadnis-film": {"set": ["material.temperature=300 K"]}}},
]}


def test_hypothesis_settings_go_before_each_observations_own():
    hyps = parse_hypotheses({"hypothesis": [
        {"name": "H", "vary": "material.chi", "set": ["train.contact=continuous"],
         "cases": {"phadnis-film": {"set": ["sample.thickness=1 mm"]}}}]})
    obs = parse_observations({"observation": [
        {"name": "first droplet", "case": "phadnis-film", "set": ["train.contact=puddle", "train.count=1"],
         "model": "fv1d", "quantity": "first_absorption_time", "value": 13.5, "sigma": 1.5, "unit": "s"},
        {"name": "stretch", "case": "phadnis-film", "model": "fv2d", "quantity": "max_stretch", "value": 1.5,
         "sigma": 0.1}]})
    first, stretch = observations_for(obs, hyps[0])
    assert first.case.train.contact == "puddle"  # the observation's own set wins
    assert stretch.case.train.contact == "continuous"
    assert stretch.case.sample.thickness == pytest.approx(1e-3, rel=1e-12)


def test_compare_ranks_by_aicc_on_closed_forms():
    obs = _observations([
        {"name": "G one", "model": "prior", "quantity": "material.shear_modulus", "value": 1.0e5, "sigma": 2.0e4,
         "unit": "Pa"},
        {"name": "G two", "model": "prior", "quantity": "material.shear_modulus", "value": 1.5e5, "sigma": 5.0e4,
         "unit": "Pa"}])
    result = compare(obs, parse_hypotheses(HYPOTHESES), store=None, workers=1, profile=False, cross=False)
    first, second = result["hypotheses"]
    # chi alone reaches J_eq exactly with the preset's G = 75 kPa and pays both G priors:
    # ((75 - 100)/20)^2 + ((75 - 150)/50)^2 = 3.8125
    assert first["chi_square"] == pytest.approx(3.8125, rel=1e-5)
    # chi and G: J_eq exact, G at the priors' weighted mean 106.9 kPa: chi-square 0.8621
    assert second["chi_square"] == pytest.approx(0.86207, rel=1e-3)
    assert (first["n_parameters"], second["n_parameters"]) == (1, 2)
    assert first["n_data"] == second["n_data"] == 3  # the satisfied evaporation bound is not counted
    assert first["aicc"] == pytest.approx(3.8125 + 2 + 4 / 1, rel=1e-5)
    assert second["aicc"] == math.inf  # 3 data, 2 parameters: AICc undefined
    assert (first["delta_aicc"], second["delta_aicc"]) == (0.0, math.inf)
    chi = first["parameters"]["material.chi"]["value"]
    case = read_case("phadnis-film", [f"material.chi={float(chi)!r}"])
    assert equilibrium_swelling(case.material, "free") == pytest.approx(2.71, abs=1e-4)


@pytest.mark.parametrize("text, field", [
    ("[[hypothesis]]\nname = 'H'\n", "hypothesis 'H'.vary"),
    ("[[hypothesis]]\nname = 'H'\nvary = 'material.chi'\nwobble = 1\n", "hypothesis 'H'.wobble"),
    ("[[hypothesis]]\nname = 'H'\nvary = 'material.chi'\nset = 'x'\n", "hypothesis 'H'.set"),
    ("[[hypothesis]]\nname = 'H'\nvary = 'material.chi'\n[[hypothesis]]\nname = 'H'\nvary = 'material.chi'\n",
     "hypothesis 'H'.name"),
    ("x = 1\n", "hypothesis"),  # no [[hypothesis]] table at all
])
def test_bad_hypothesis_files_name_the_field(tmp_path, text, field):
    path = tmp_path / "h.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as error:
        load_hypotheses(path)
    assert error.value.field == field


def test_the_paper_hypotheses_file_parses_and_applies(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    hyps = load_hypotheses(root / "docs" / "data" / "phadnis2018-hypotheses.toml")
    assert [h.name for h in hyps] == ["H0", "H1", "H2", "H3", "H4", "H5"]
    from dropswell.calibration.observations import load_observations

    obs = load_observations(root / "docs" / "data" / "phadnis2018.toml")
    h0 = {o.name: o for o in observations_for(obs, hyps[0])}
    assert h0["film max stretch at 7 min"].case.sample.bottom == "roller"
    assert h0["film max stretch at 7 min"].case.train.contact == "continuous"
    assert h0["film first-droplet absorption time"].case.train.contact == "puddle"
    h1 = {o.name: o for o in observations_for(obs, hyps[1])}
    assert h1["film max stretch at 7 min"].case.sample.bottom == "bonded"


def test_cli_refuses_vary_beside_hypotheses(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "calibrate", str(root / "docs/data/phadnis2018.toml"),
                           "--hypotheses", str(root / "docs/data/phadnis2018-hypotheses.toml"), "--vary",
                           "material.chi", "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--hypotheses" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "calibrate", str(root / "docs/data/phadnis2018.toml"),
                           "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and "--vary" in proc.stderr
