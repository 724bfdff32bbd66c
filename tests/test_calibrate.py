"""dropswell calibrate: observation files, recovery on independent synthetic data,
non-identifiability, the paper's data file (cheap versions; the coverage study over
30 noisy draws is the slow test in test_calibrate_coverage.py)."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dropswell.calibration import engine as calibrate
from dropswell.calibration.forward import Forward, Parameter, parse_vary
from dropswell.calibration.observations import load_observations, parse_observations
from dropswell.cli import main
from hierarchy.case import read_case
from hierarchy.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
PUDDLE = ["train.contact=puddle", "train.count=1", "run.duration=40 s", 'run.output_times=["40 s"]']
DISC_3MIN = ["run.duration=3 min", 'run.output_times=["3 min"]']
# the independent "truth" solver: level 1 at 4x the mesh and a 100x tighter time tolerance
FINE = ["numerics.resolution=4", "numerics.time_tolerance=1e-6"]


def _write(tmp_path, text, name="obs.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


GOOD = """
[[observation]]
name = "absorption"
case = "seed-disc"
set = {set}
model = "{model}"
quantity = "{quantity}"
value = 13.5
sigma = 1.5
unit = "{unit}"
"""


@pytest.mark.parametrize("model, quantity, unit, field", [
    ("fv9", "first_absorption_time", "s", "observation 'absorption'.model"),
    ("fv1d", "wobble", "s", "observation 'absorption'.quantity"),
    ("fv1d", "first_absorption_time", "parsecs per fortnight", "observation 'absorption'.unit"),
    ("fv1d", "first_absorption_time", "mm", "observation 'absorption'.unit"),  # wrong dimension
    ("level0", "max_stretch", "", "observation 'absorption'.quantity"),  # needs a run
])
def test_bad_observation_exits_2_naming_observation_and_field(tmp_path, capsys, model, quantity, unit, field):
    path = _write(tmp_path, GOOD.format(set=json.dumps(PUDDLE), model=model, quantity=quantity, unit=unit))
    assert main(["calibrate", str(path), "--vary", "material.diffusivity", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_missing_sigma_and_continuous_absorption_are_refused(tmp_path):
    text = GOOD.format(set=json.dumps(PUDDLE), model="fv1d", quantity="first_absorption_time", unit="s")
    with pytest.raises(InputError, match="'absorption'.sigma"):
        load_observations(_write(tmp_path, text.replace("sigma = 1.5", "")))
    # with continuous contact no puddle ever empties: refused before any run
    with pytest.raises(InputError, match="'absorption'.set"):
        load_observations(_write(tmp_path, GOOD.format(set="[]", model="fv1d", quantity="first_absorption_time",
                                                       unit="s")))
    with pytest.raises(InputError, match="--vary"):
        parse_vary("material.wobble")


def test_paper_file_parses_with_sources_and_si_values():
    from dropswell.calibration.observations import reading

    obs = load_observations(ROOT / "docs" / "data" / "phadnis2018.toml")
    by_name = {o.name: o for o in obs}
    assert len(obs) == 9 and all(o.source.startswith("Phadnis et al. 2018") for o in obs)
    # ranges: midpoint and half range (12-15 s); the 95 % CI of D: half width / 1.96
    assert by_name["cylinder first-droplet absorption time"].value[0] == 13.5
    assert by_name["cylinder first-droplet absorption time"].sigma[0] == 1.5
    assert by_name["ATR-FTIR diffusivity"].sigma[0] == pytest.approx((7.0e-9 - 2.6e-9) / 2 / 1.96, rel=2e-3)
    assert by_name["film max stretch at 7 min"].time == 420.0
    # the experiments as done: the film bonded to glass, pulsed droplets
    assert by_name["film max stretch at 7 min"].case.sample.bottom == "bonded"
    assert by_name["film first-droplet absorption time"].case.train.contact == "puddle"
    assert by_name["droplet evaporation time in the box"].kind == "lower_bound"
    # the default reading leaves out the alternative and the optional observation
    assert len(reading(obs)) == 7
    assert "cylinder centre stretch at 10 min" not in [o.name for o in reading(obs, ["cylinder top radial stretch at 10 min"])]


def _synthetic(D, chi):
    """Observations of a known material made by the fine level-1 solver (not the forward model)."""
    from dropswell.calibration.forward import evaluate as evaluate_point
    from dropswell.calibration.observations import predict
    from hierarchy.equilibrium import equilibrium_swelling

    truth = [f"material.diffusivity={D!r}", f"material.chi={chi!r}"]
    absorb = read_case("seed-disc", PUDDLE + FINE + truth)
    stretch = read_case("seed-disc", DISC_3MIN + FINE + truth)
    raw = {"observation": [
        {"name": "J_eq", "case": "seed-disc", "model": "level0", "quantity": "J_eq_free",
         "value": equilibrium_swelling(absorb.material, "free"), "sigma": 0.05},
        {"name": "absorption", "case": "seed-disc", "set": PUDDLE, "model": "fv1d",
         "quantity": "first_absorption_time", "value": 1.0, "sigma": 0.5, "unit": "s"},
        {"name": "stretch", "case": "seed-disc", "set": DISC_3MIN, "model": "fv1d", "quantity": "max_stretch",
         "time": "3 min", "value": 1.0, "sigma": 0.01},
    ]}
    obs = parse_observations(raw)
    obs[1].value = predict(obs[1], absorb, evaluate_point(absorb, "fv1d"))
    obs[2].value = predict(obs[2], stretch, evaluate_point(stretch, "fv1d"))
    return obs


def test_recovers_d_and_chi_from_an_independent_fine_solver():
    D, chi = 3.0e-9, 0.62
    obs = _synthetic(D, chi)
    forward = Forward(obs, parse_vary("material.diffusivity=1e-10:1e-7,material.chi=0:1.2"))
    result = calibrate.fit(forward, x0=np.array([math.log(8e-9), 0.45]))
    p = result["parameters"]
    assert result["status"] == "ok"
    for name, truth in (("material.diffusivity", D), ("material.chi", chi)):
        lo, hi = p[name]["ci95"]
        plo, phi = p[name]["ci95_profile"]
        # the truth inside both 95 % intervals (noise-free data: only the forward model's
        # discretisation error, which the sigmas dominate)
        assert lo < truth < hi and plo < truth < phi, (name, p[name])
    # D to better than 10 % (sigma of the absorption time 0.5 s of ~10 s: ~5 % in t ~ 5 % in D)
    assert p["material.diffusivity"]["value"] == pytest.approx(D, rel=0.1)
    assert result["chi_square"] < 1.0  # noise-free: only the resolution difference remains
    assert abs(result["correlation"]["material.chi"]["material.diffusivity"]) < 1.0


def test_one_absorption_time_cannot_give_d_and_chi():
    obs = _synthetic(3.0e-9, 0.62)[1:2]
    forward = Forward(obs, parse_vary("material.diffusivity=1e-10:1e-7,material.chi=0:1.2"))
    result = calibrate.fit(forward, x0=np.array([math.log(5e-9), 0.6]))
    assert result["status"] == "not identifiable"
    assert any("not identifiable" in w for w in result["warnings"])
    # one number, two parameters: no finite Jacobian interval, and chi's profile (D re-fitted)
    # stays within 3.84 of the minimum down to chi = 0
    assert all(math.isinf(p["sd_internal"]) for p in result["parameters"].values())
    chi = result["parameters"]["material.chi"]
    assert chi["ci95_profile_open"][0] and chi["ci95_profile"][0] == 0.0


def test_a_parameter_no_observation_depends_on_has_a_flat_profile():
    obs = _synthetic(3.0e-9, 0.62)[0:1]  # J_eq alone: independent of D
    forward = Forward(obs, parse_vary("material.diffusivity=1e-10:1e-7,material.chi=0:1.2"))
    result = calibrate.fit(forward, x0=np.array([math.log(5e-9), 0.5]))
    D = result["parameters"]["material.diffusivity"]
    assert result["status"] == "not identifiable"
    assert D["ci95_profile_open"] == [True, True] and D["ci95_profile"] == [1e-10, 1e-7]
    # flat: the profile is exactly zero (J_eq does not depend on D at all)
    assert max(result["profiles"]["material.diffusivity"]["delta_chi_square"]) < 1e-12
    # chi itself is determined: J_eq to 0.05 gives chi to ~0.01
    chi = result["parameters"]["material.chi"]
    assert chi["ci95"][1] - chi["ci95"][0] < 0.05


def test_beta_and_surface_permeance_from_one_absorption_time_are_not_identifiable():
    raw = {"observation": [{"name": "absorption", "case": "seed-disc",
                            "set": PUDDLE[:2] + ["run.duration=60 s", 'run.output_times=["60 s"]'],
                            "model": "fv1d", "quantity": "first_absorption_time", "value": 13.5, "sigma": 1.5,
                            "unit": "s"}]}
    forward = Forward(parse_observations(raw),
                      parse_vary("material.mobility_exponent=0:8,material.surface_permeance=1e-5:1e-3"))
    result = calibrate.fit(forward, x0=np.array([2.0, math.log(1e-4)]), do_profile=False)
    # one number cannot fix two parameters: reported as such, with no finite Jacobian interval
    assert result["status"] == "not identifiable"
    assert all(math.isinf(p["sd_internal"]) for p in result["parameters"].values())


def test_held_out_stretch_is_predicted_within_its_interval_and_check_model_plumbing():
    obs = _synthetic(3.0e-9, 0.62)
    params = parse_vary("material.diffusivity=1e-10:1e-7,material.chi=0:1.2")
    fitted = calibrate.fit(Forward(obs[:2], params), x0=np.array([math.log(5e-9), 0.6]), do_profile=False)
    (row,) = calibrate.predict_held_out(fitted, Forward(obs[2:], params))
    lo, hi = row["ci95_linear"]
    assert lo < row["predicted"] < hi
    # the fine solver's stretch lies within the propagated interval (J_eq to 0.05 and t_a to 0.5 s
    # leave the 3-min stretch uncertain by ~0.02, the mesh difference is ~1e-3)
    assert lo < row["value"] < hi
    # the re-runs at the interval ends bracket the prediction (the prediction is monotone along them)
    assert row["ci95_rerun"][0] < row["predicted"] < row["ci95_rerun"][1]
    # D and chi are well determined here: the re-runs confirm the linear interval, which is reported
    assert row["linearisation"] == "holds" and row["ci95"] == row["ci95_linear"]
    assert abs(row["normalised_error"]) < 2.0
    # check-model with the forward model itself changes nothing (same runs, same quantity)
    check = calibrate.check_model(fitted, Forward(obs[:2], params), "fv1d")
    assert [r["change"] for r in check["observations"]] == [0.0]


JEQ = """
[[observation]]
name = "J_eq"
case = "seed-disc"
model = "level0"
quantity = "J_eq_free"
value = 2.71
sigma = 0.05

[[observation]]
name = "J_eq again"
case = "seed-disc"
model = "level0"
quantity = "J_eq_free"
value = 2.75
sigma = 0.05
"""


def test_cli_json_has_the_issue_keys_in_si_and_writes_its_files(tmp_path, capsys):
    path = _write(tmp_path, JEQ)
    out = tmp_path / "out"
    assert main(["calibrate", str(path), "--vary", "material.chi=0:1.5", "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["status"] == "ok"
    chi = result["parameters"]["material.chi"]
    assert set(chi) >= {"value", "ci95", "ci95_profile"}
    # two measurements of J_eq (2.71, 2.75, sigma 0.05): the fit sits at their mean, 2.73
    # (J_eq is close to linear in chi over this range)
    fitted = [row["fitted"] for row in result["observations"]]
    assert fitted[0] == pytest.approx(2.73, abs=2e-3)
    assert {"name", "value", "sigma", "fitted", "residual"} <= set(result["observations"][0])
    assert result["chi_square"] == pytest.approx(2 * 0.4 ** 2, rel=0.02)  # residuals -+0.4
    assert result["dof"] == 1 and 0 < result["p_value"] < 1
    assert result["correlation"]["material.chi"]["material.chi"] == pytest.approx(1.0)
    assert (out / "result.json").is_file() and (out / "calibrate_fit.png").is_file()
    assert (out / "calibrate_profiles.png").is_file()


def test_hold_out_of_an_unknown_observation_exits_2(tmp_path, capsys):
    path = _write(tmp_path, JEQ)
    assert main(["calibrate", str(path), "--vary", "material.chi", "--hold-out", "nope",
                 "--out", str(tmp_path / "o")]) == 2
    assert "--hold-out" in capsys.readouterr().err


def test_the_generated_study_applies_its_rules_and_ships_no_inadmissible_preset():
    """docs/data/what-explains.json: the verdict is the documented rule applied to the stored fits
    (recomputed here, not read), each hypothesis's admissibility is the literature file's verdict on
    its parameters (re-evaluated here), and a material preset is shipped only for an admissible
    preferred hypothesis (the issue: 'removed if none is admissible')."""
    import copy

    from dropswell.calibration import admissibility as ad
    from dropswell.calibration.explain import P_REJECT, report_section, verdict
    from dropswell.calibration.hypotheses import load_hypotheses
    from hierarchy.presets import MATERIAL_PRESETS

    data = json.loads((ROOT / "docs" / "data" / "what-explains.json").read_text())
    results = data["results"]
    names = [h.name for h in load_hypotheses(ROOT / "docs" / "data" / "phadnis2018-hypotheses.toml")]
    assert [r["name"] for r in results] == names  # every hypothesis of the file, in its order
    again = verdict(copy.deepcopy(results))
    assert {k: data["verdict"][k] for k in again} == again
    for r in results:
        b = r["bounded"]
        survives = b["p_value"] >= P_REJECT and all(abs(o["residual"]) <= 2.0 for o in b["observations"])
        assert r["survives"] == survives, r["name"]
        for kind in ("free", "bounded"):
            fit = r[kind]
            overrides = [*fit["settings"], *(f"{k}={v['value']!r}" for k, v in fit["parameters"].items())]
            if "material.mobility_exponent" in fit["parameters"]:
                overrides.append("material.mobility_law=exponential")
            case = read_case("phadnis-film", overrides)
            ok, failing = ad.admissible(case.material, case.environment)
            assert (fit["admissibility"]["admissible"], fit["admissibility"]["failing"]) == (ok, failing), (r["name"], kind)
    lines = report_section()
    assert lines[0] == "## What explains the measurements"
    assert all(sum(line.startswith(f"| {r['name']}: ") for line in lines) == 1 for r in results)
    fitted = [name for name in MATERIAL_PRESETS if name.endswith("-fitted")]
    if data["verdict"]["preferred"] is None:
        assert fitted == []
    else:
        assert fitted == ["pdms33-hexane-fitted"]
        preferred = next(r for r in results if r["name"] == data["verdict"]["preferred"])
        material = read_case("phadnis-film", ["material.preset=pdms33-hexane-fitted"]).material.to_dict()
        for name, entry in preferred["bounded"]["parameters"].items():
            if name.startswith("material."):  # the preset quotes the study's values to 3 digits
                assert material[name.split(".", 1)[1]] == pytest.approx(entry["value"], rel=2e-3), name


class _Analytic:
    """A stand-in for Forward with a closed-form, curved residual (no runs): r0 = (exp(a) - 2)/0.1,
    r1 = (a + b^2 - 1.5)/0.2, r2 = (b - 1)/0.3, so a's and b's profiles are not quadratic."""

    def __init__(self):
        # two unbounded linear coordinates (not material values: no run is made)
        self.parameters = [Parameter("material.chi", -3.0, 3.0, False),
                           Parameter("material.mobility_exponent", -3.0, 3.0, False)]
        self.calls = 0

    def residuals(self, xs):
        self.calls += len(xs)
        return [np.array([(math.exp(a) - 2) / 0.1, (a + b * b - 1.5) / 0.2, (b - 1) / 0.3]) for a, b in xs]


def _brute_force_interval(forward, index, x_best, chi2_best):
    """The exact profile's 3.84 crossings: the other parameter minimised by scipy on a fine grid."""
    from scipy.optimize import brentq, minimize_scalar

    other = 1 - index

    def delta(t):
        def chi2(u):
            x = np.empty(2)
            x[index], x[other] = t, u
            r = forward.residuals([x])[0]
            return float(r @ r)
        return minimize_scalar(chi2, bounds=(-3, 3), method="bounded", options={"xatol": 1e-10}).fun - chi2_best

    centre = x_best[index]
    return [brentq(lambda t: delta(t) - calibrate.DCHI2_95, centre - 2.0, centre),
            brentq(lambda t: delta(t) - calibrate.DCHI2_95, centre, centre + 2.0)]


def test_profile_root_finder_matches_a_brute_force_profile_of_a_curved_model():
    forward = _Analytic()
    problem = calibrate.Problem(forward)
    x, fun, _ = calibrate.minimise(problem, np.array([0.0, 0.0]), np.ones(2, bool))
    jac = problem.jacobian(x)
    cov = np.linalg.inv(jac.T @ jac)
    sd = np.sqrt(np.diag(cov))
    curves = calibrate.profile_likelihood(problem, x, fun, jac, cov, sd)
    calls = forward.calls
    for index in range(2):
        exact = _brute_force_interval(_Analytic(), index, x, float(fun @ fun))
        found = curves[index][2]
        assert not curves[index][3]  # bracketed, not extrapolated
        # the secant stops within |sqrt(delta chi^2) - 1.96| <= 0.1 and interpolates between the
        # bracketing points; on this curved profile that places each end within 1 % of the
        # half-width of the exact crossing (the Jacobian's interval is off by more: asserted below)
        half = exact[1] - exact[0]
        assert found == pytest.approx(exact, abs=0.01 * half), (index, found, exact)
    linear = [x[1] - calibrate.Z95 * sd[1], x[1] + calibrate.Z95 * sd[1]]
    assert max(abs(j - e) for j, e in zip(linear, exact)) > 0.03 * half  # the curvature matters here
    # the fit and both profiles in fewer than 150 residual vectors (one vector = one batch of runs)
    assert calls < 150


def test_model_error_is_twice_the_refinement_change_added_to_sigma():
    obs = _synthetic(3.0e-9, 0.62)
    params = parse_vary("material.diffusivity=1e-10:1e-7,material.chi=0:1.2")
    result = calibrate.fit(Forward(obs, params), x0=np.array([math.log(5e-9), 0.6]), do_profile=False,
                           model_error=True)
    assert result["model_error"]["factor"] == 2.0
    rows = result["observations"]
    assert rows[0]["model_error"] == 0.0  # J_eq: closed form, no discretisation
    # an independent evaluation at the final optimum: level 1 at its default and at the refined numerics
    x = result["_x"]
    coarse = Forward(obs, params).values([x])[0]
    fine = Forward(obs, params).refined().values([x])[0]
    for row, c, f, o in zip(rows[1:], coarse[1:], fine[1:], obs[1:]):
        expected = 2.0 * abs(float(f[0]) - float(c[0]))
        # estimated at the first optimum, which the refit moves by a small fraction of the interval:
        # the estimate there agrees with the one at the final optimum to 20 %
        assert row["model_error"] == pytest.approx(expected, rel=0.2), row
        assert 0 < row["model_error"] < 0.5 * float(o.sigma[0])  # the level-1 mesh error is below the sigmas
        assert row["sigma_total"] == pytest.approx(math.hypot(float(o.sigma[0]), row["model_error"]), rel=1e-12)
