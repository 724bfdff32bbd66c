"""``dropswell fit-diffusivity``: D from synthetic uptake / ATR-onset data made
by the forward models themselves, interval coverage, bad input."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dropswell.calibration import uptake_fit as cal
from dropswell.commands import fit_diffusivity as command
from hierarchy.case import read_case
from hierarchy.errors import InputError

D_TRUE = 4.0e-9  # the "unknown" truth, away from the case's 6.1e-9


@pytest.fixture(scope="module")
def case():
    # a 0.5 mm sheet / film of radius 5 mm, or a sphere of radius 5 mm
    return read_case("seed-disc", ['sample.thickness="0.5 mm"', 'sample.radius="5 mm"'])


def _write_uptake(path, times, volumes, column="absorbed_volume_m3", factor=1.0):
    with open(path, "w") as handle:
        handle.write(f"time_s,{column}\n")
        for t, v in zip(times, volumes):
            handle.write(f"{float(t)!r},{float(v) * factor!r}\n")


def _args(case, data, geometry, tmp_path, **kw):
    base = dict(case=case, data=str(data), geometry=geometry, J_eq=None, fit_chi=False, onset_fraction=None,
                figure=str(tmp_path / "fit.png"), cells=None, cylinder_bottom="wetted", onset_uncertainty=None,
                # data made by the forward family itself: no refinement (it would see the family's own
                # discretisation error as a bias); the Richardson estimate is still added to the interval
                max_refinement=0)
    base.update(kw)
    return argparse.Namespace(**base)


def _family(case, geometry, t_max, cells=None):
    L = case.sample.radius if geometry == "sphere" else case.sample.thickness
    return cal.forward_family(case, geometry, 10 ** cal.SCAN_DECADES * case.material.diffusivity * t_max / L ** 2 * 1.01,
                              cells=cells)


# ---------------------------------------------------------------- recovery
@pytest.mark.parametrize("geometry, t_max", [("free-sheet", 600.0), ("sphere", 1200.0), ("bonded-film", 600.0)])
def test_noisy_synthetic_data_recover_the_true_D_within_the_interval(geometry, t_max, case, tmp_path):
    family = _family(case, geometry, t_max)
    times = np.linspace(0.0, t_max, 16)
    rng = np.random.default_rng(11)
    volumes = family.volume(times, D_TRUE) + 0.01 * family.volume_eq * rng.standard_normal(times.size)
    data = tmp_path / "uptake.csv"
    _write_uptake(data, times, volumes)
    result = command.run(_args(case, data, geometry, tmp_path))
    lo, hi = result["ci95"]
    assert lo < D_TRUE < hi
    assert lo < result["D"] < hi
    assert hi / lo < 1.6  # the data do constrain D
    assert len(result["residuals"]) == 16
    assert result["residual_std"] == pytest.approx(0.01 * family.volume_eq, rel=0.5)  # noise level recovered
    assert result["J_eq_free_implied"] == pytest.approx(9.708, rel=1e-3)  # the published chi = 0.4
    assert open(result["figure"], "rb").read(4) == b"\x89PNG"
    assert "95 % interval" in command.render(result)


def test_noise_free_data_give_the_true_D(case, tmp_path):
    family = _family(case, "sphere", 1200.0)
    times = np.linspace(60.0, 1200.0, 10)
    data = tmp_path / "uptake.csv"
    _write_uptake(data, times, family.volume(times, D_TRUE))
    result = command.run(_args(case, data, "sphere", tmp_path))
    assert result["D"] == pytest.approx(D_TRUE, rel=1e-6)


def test_mass_gain_column_is_converted_with_the_solvent_density(case, tmp_path):
    family = _family(case, "free-sheet", 600.0)
    times = np.linspace(0.0, 600.0, 12)
    grams = family.volume(times, D_TRUE) * case.material.solvent_density * 1e3  # m^3 -> g
    data = tmp_path / "mass.csv"
    _write_uptake(data, times, grams, column="mass_gain_g")
    result = command.run(_args(case, data, "free-sheet", tmp_path))
    assert result["D"] == pytest.approx(D_TRUE, rel=1e-6)
    assert result["data_column"] == "mass_gain_g"


def test_measured_J_eq_calibrates_chi_first(case, tmp_path):
    calibrated = read_case("seed-disc", ['sample.thickness="0.5 mm"', 'sample.radius="5 mm"',
                                         'material.preset="pdms33-hexane-calibrated"'])
    family = _family(calibrated, "free-sheet", 600.0)
    times = np.linspace(0.0, 600.0, 12)
    data = tmp_path / "uptake.csv"
    _write_uptake(data, times, family.volume(times, D_TRUE))
    result = command.run(_args(case, data, "free-sheet", tmp_path, J_eq=2.71))
    assert result["J_eq_free_implied"] == pytest.approx(2.71, rel=1e-9)
    assert result["chi"] == pytest.approx(calibrated.material.chi, rel=1e-9)
    assert result["D"] == pytest.approx(D_TRUE, rel=1e-6)


def test_chi_fitted_together_with_D(tmp_path):
    """Data from chi = 0.45 (J_eq 7.0) on a 1 mm sphere up to 72 % of the
    uptake, noise 0.5 % of V_eq: the joint fit (started from the case's
    chi = 0.4) recovers both within their intervals (measured chi = 0.445,
    D = 3.80e-9, 15 forward runs: central differences in chi)."""
    sphere = ['sample.thickness="0.5 mm"', 'sample.radius="1 mm"', 'train.footprint_radius="1 mm"']
    truth = read_case("seed-disc", sphere + ["material.chi=0.45"])
    family = _family(truth, "sphere", 10000.0, cells=24)
    times = np.linspace(0.0, 10000.0, 20)
    rng = np.random.default_rng(3)
    volumes = family.volume(times, D_TRUE) + 0.005 * family.volume_eq * rng.standard_normal(times.size)
    data = tmp_path / "uptake.csv"
    _write_uptake(data, times, volumes)
    result = command.run(_args(read_case("seed-disc", sphere), data, "sphere", tmp_path, fit_chi=True, cells=24))
    assert result["parameters"] == 2
    assert result["ci95"][0] < D_TRUE < result["ci95"][1]
    assert result["chi_ci95"][0] < 0.45 < result["chi_ci95"][1]
    assert result["chi"] == pytest.approx(0.45, abs=0.01)


# ---------------------------------------------------------------- coverage
def _coverage(family, draws, seed):
    times = np.linspace(0.0, 600.0, 16)
    clean = family.volume(times, D_TRUE)
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(draws):
        noisy = clean + 0.01 * family.volume_eq * rng.standard_normal(times.size)
        lo, hi = cal.fit_family(family, times, noisy, 6.1e-9)["ci95"]
        hits += lo < D_TRUE < hi
    return hits / draws


def test_interval_coverage_over_repeated_noisy_draws(case):
    """300 draws (16 points, noise 1 % of V_eq), one forward run for all of
    them (scale invariance). Measured coverage 0.947 with this seed; binomial
    sd at 300 draws is 0.0126, so [0.91, 0.99] is a 3-sigma band around 0.95."""
    family = _family(case, "free-sheet", 600.0, cells=30)
    rate = _coverage(family, 300, seed=2026)
    assert 0.91 <= rate <= 0.99, rate


@pytest.mark.slow
def test_interval_coverage_2000_draws(case):
    """Long version: 2000 draws, 3-sigma band 0.95 +- 0.015 (measured 0.9545)."""
    family = _family(case, "free-sheet", 600.0)
    rate = _coverage(family, 2000, seed=7)
    assert 0.935 <= rate <= 0.965, rate


# ---------------------------------------------------------------- ATR onset
def test_atr_onsets_recover_D(case, tmp_path):
    tau_on = cal.onset_tau(case, 0.02)
    h = np.array([0.3e-3, 0.5e-3, 0.7e-3, 0.9e-3])
    rng = np.random.default_rng(5)
    onset = tau_on * h ** 2 / D_TRUE * np.exp(0.05 * rng.standard_normal(h.size))
    data = tmp_path / "atr.csv"
    data.write_text("thickness_m,onset_time_s\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(h, onset)))
    result = command.run(_args(case, data, "bonded-film", tmp_path))
    assert result["ci95"][0] < D_TRUE < result["ci95"][1]
    assert result["tau_onset"] == pytest.approx(tau_on)
    assert result["degrees_of_freedom"] == 3
    assert open(result["figure"], "rb").read(4) == b"\x89PNG"


def test_single_atr_onset_with_a_known_timing_uncertainty(case, tmp_path):
    """One film, onset known to 10 %: D within the normal interval, whose
    half-width in ln D is 1.96 * 0.1."""
    tau_on = cal.onset_tau(case, 0.02)
    h = 0.5e-3
    data = tmp_path / "atr1.csv"
    data.write_text(f"thickness_m,onset_time_s\n{h!r},{tau_on * h ** 2 / D_TRUE * 1.05!r}\n")
    result = command.run(_args(case, data, "bonded-film", tmp_path, onset_uncertainty=0.1))
    lo, hi = result["ci95"]
    assert lo < D_TRUE < hi
    assert math.log(hi / lo) == pytest.approx(2 * 1.959963984540054 * 0.1, rel=1e-9)
    assert result["D"] == pytest.approx(D_TRUE / 1.05, rel=1e-9)  # the same tau_on as here


def test_atr_onset_is_converged_and_threshold_monotone(case):
    """tau_on on 40 and 80 cells agree to 0.2 % (measured 9e-4; 80 -> 160:
    2.6e-4); a higher threshold comes later."""
    a = cal.onset_tau(case, 0.02, cells=40)
    b = cal.onset_tau(case, 0.02, cells=80)
    assert a == pytest.approx(b, rel=2e-3)
    assert cal.onset_tau(case, 0.05, cells=40) > a


def test_atr_interval_coverage(case):
    """1000 draws of 4 onsets with 5 % log-normal timing noise through
    uptake_fit.fit_onsets (one forward run for all: tau_on); the t-interval is
    exact for this log-linear model. Measured coverage 0.947 with this seed
    (binomial sd 0.007)."""
    tau_on = cal.onset_tau(case, 0.02)
    h = np.array([0.3e-3, 0.5e-3, 0.7e-3, 0.9e-3])
    rng = np.random.default_rng(99)
    hits = 0
    for _ in range(1000):
        onset = tau_on * h ** 2 / D_TRUE * np.exp(0.05 * rng.standard_normal(h.size))
        lo, hi = cal.fit_onsets(case, h, onset, 0.02, tau_on=tau_on)["ci95"]
        hits += lo < D_TRUE < hi
    assert 0.925 <= hits / 1000 <= 0.975


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("content, match", [
    ("t,absorbed_volume_m3\n0,0\n1,1e-9\n", "time_s"),
    ("time_s,volume\n0,0\n1,1e-9\n", "mass_gain_g or absorbed_volume_m3"),
    ("time_s,absorbed_volume_m3\n0,0\n10,1e-9\n5,2e-9\n", "strictly increasing"),
    ("time_s,absorbed_volume_m3\n-1,0\n10,1e-9\n", "non-negative"),
    ("time_s,absorbed_volume_m3\n10,1e-9\n", "more data points than fitted parameters"),
    ("time_s,absorbed_volume_m3\n0,0\n10,abc\n", "numbers in column"),
    ("thickness_m\n1e-3\n", "time_s"),
    ("thickness_m,onset_time_s\n1e-3,20\n", "at least 2 onsets"),
])
def test_bad_data_files(content, match, case, tmp_path):
    data = tmp_path / "bad.csv"
    data.write_text(content)
    with pytest.raises(InputError, match=match):
        command.run(_args(case, data, "bonded-film", tmp_path))


def test_two_points_are_too_few_for_two_parameters(case, tmp_path):
    data = tmp_path / "two.csv"
    data.write_text("time_s,absorbed_volume_m3\n10,1e-9\n20,2e-9\n")
    with pytest.raises(InputError, match=r"fitted parameters \(2\)"):
        command.run(_args(case, data, "sphere", tmp_path, fit_chi=True))


def test_cylinder_surrogate_limits_and_recovery(case, tmp_path):
    """The product-rule surrogate reduces to its factors: a flat disc
    (delta/R_s = 0.01) follows the free sheet, a slender rod (delta/R_s = 100)
    the long cylinder, to 1e-3 over the fitted range; data from the surrogate
    with noise recover D within the interval, with the not-validated warning."""
    from reduced import bath_uptake

    unit = case.material.with_changes(diffusivity=1.0)
    tau = np.logspace(-4, 0, 30)
    flat = read_case("seed-disc", ['sample.thickness="0.05 mm"', 'sample.radius="5 mm"'])
    surrogate = cal.forward_family(flat, "cylinder", 10.0, cells=30)
    sheet = bath_uptake.simulate_uptake(unit, "free-sheet", 1.0, 10.0, cells=30)
    assert np.allclose(surrogate.fraction_at(tau), np.interp(tau, sheet.times, sheet.fraction), atol=1e-3)
    rod = read_case("seed-disc", ['sample.thickness="100 mm"', 'sample.radius="1 mm"', 'train.footprint_radius="1 mm"'])
    surrogate = cal.forward_family(rod, "cylinder", 1e-3, cells=30)
    long_cylinder = bath_uptake.simulate_uptake(unit, "long-cylinder", 1.0, 10.0, cells=30)
    tau_rod = tau * 1e-4  # tau = D t / delta^2 = (D t / R^2) (R / delta)^2
    assert np.allclose(surrogate.fraction_at(tau_rod), np.interp(tau, long_cylinder.times, long_cylinder.fraction), atol=1e-3)

    family = _family(case, "cylinder", 600.0, cells=30)
    times = np.linspace(0.0, 600.0, 14)
    rng = np.random.default_rng(8)
    data = tmp_path / "cyl.csv"
    _write_uptake(data, times, family.volume(times, D_TRUE) + 0.01 * family.volume_eq * rng.standard_normal(times.size))
    result = command.run(_args(case, data, "cylinder", tmp_path, cells=30))
    assert result["ci95"][0] < D_TRUE < result["ci95"][1]
    assert any("checked against the level-3 FE for one case only" in w for w in result["warnings"])


def test_cli_exit_status_2_with_one_line(tmp_path):
    data = tmp_path / "bad.csv"
    data.write_text("time_s,absorbed_volume_m3\n0,0\n10,1e-9\n5,2e-9\n")
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "fit-diffusivity", str(data), "--geometry", "free-sheet"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "strictly increasing" in proc.stderr


def test_cli_json_output(tmp_path, case):
    family = _family(case, "bonded-film", 600.0)
    times = np.linspace(0.0, 600.0, 8)
    data = tmp_path / "uptake.csv"
    _write_uptake(data, times, family.volume(times, D_TRUE))
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "fit-diffusivity", str(data), "--geometry", "bonded-film",
                           "--set", "sample.thickness=0.5 mm", "--set", "sample.radius=5 mm", "--json", "--max-refinement", "0"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["D"] == pytest.approx(D_TRUE, rel=1e-4)
    assert len(result["ci95"]) == 2 and len(result["residuals"]) == 8


def test_bonded_film_fit_is_model_independent(case, tmp_path):
    """Noise-free data from the independent bonded film of reduced.bath_uptake,
    fitted with the fv1d family: the same D to 0.3 % (the two implementations
    agree to < 0.1 % in uptake; uptake ~ sqrt(D) doubles the relative error)."""
    from reduced import bath_uptake

    area = math.pi * case.sample.radius ** 2
    times = np.linspace(0.0, 600.0, 13)
    film = bath_uptake.simulate_uptake(case.material.with_changes(diffusivity=D_TRUE), "bonded-film",
                                       case.sample.thickness, 600.0, area=area, output_times=times[1:], cells=80)
    volumes = np.interp(times, film.times, film.absorbed_volume)
    data = tmp_path / "film.csv"
    _write_uptake(data, times, volumes)
    result = command.run(_args(case, data, "bonded-film", tmp_path))
    assert result["D"] == pytest.approx(D_TRUE, rel=3e-3)
    assert result["forward_model"].startswith("reduced.fv1d")


@pytest.mark.slow
def test_cylinder_surrogate_against_the_fe_bath():
    """The seed cylinder (R_s 5 mm, delta 12.5 mm) in a bath with its bottom on
    the roller substrate: the product-rule surrogate against the level-3 FE
    (resolution 0.5, ~70 s) at 10, 30, 60 s. Measured once with the FE of the
    time: surrogate 0.5 %, 1.4 %, 1.7 % below the FE; bound 3 %."""
    try:
        import fullfe
    except ImportError:
        pytest.skip("fullfe not available")
    from hierarchy.errors import SolverError

    case = read_case("seed-cylinder", ['train.contact="bath"', 'run.duration="60 s"',
                                       'run.output_times=["10 s", "30 s", "60 s"]', "numerics.resolution=0.5"])
    try:
        fe = fullfe.solve(case)
    except SolverError as error:
        pytest.skip(f"the FE did not finish: {error}")
    D, delta = case.material.diffusivity, case.sample.thickness
    family = cal.forward_family(case, "cylinder", D * 60.0 / delta ** 2 * 1.01, cylinder_bottom="substrate")
    for t in (10.0, 30.0, 60.0):
        k = int(np.argmin(abs(np.asarray(fe.times) - t)))
        assert family.volume(np.array([t]), D)[0] == pytest.approx(fe.absorbed_volume[k], rel=0.03)


# ---------------------------------------------------------------- issue 14: defect 7 (the forward family's tau grid)
def test_tables_merge_points_one_rounding_apart():
    """Two output times one ulp apart (a geometric grid's last point and the
    run's end) were two tau values one rounding apart, or equal: PCHIP refused
    them ('x must be strictly increasing')."""
    t_end = 73932.0
    tau = np.array([1.0, 2.0, np.nextafter(t_end, 0.0), t_end, t_end])
    table = cal._Tabulated(tau, np.array([0.1, 0.2, 0.9, 0.9, 0.9]))
    assert table.tau.tolist() == [1.0, 2.0, tau[2]]  # the first of the near-equal points kept
    assert table(np.array([1.5]))[0] == pytest.approx(0.15, abs=0.02)  # PCHIP between 0.1 and 0.2 in ln tau


def _film_case():
    # the issue's bonded film: R = 5.64 mm, 0.5 mm thick
    return read_case("seed-disc", ['sample.thickness="0.5 mm"', 'sample.radius="5.64 mm"'])


@pytest.mark.parametrize("t_cut", [55.0, 800.0, 3000.0])
def test_bonded_film_fit_on_the_issues_time_ranges(t_cut):
    """The issue's data (25 points at geometric times 5 .. 3000 s) cut at 55 s,
    800 s or kept whole crashed in uptake_fit._Tabulated on main; fitted data
    from the fv1d family (refinement 2) give a D within 1 % of the truth (the
    families' discretisation difference is ~0.1 %)."""
    case = _film_case()
    times = np.geomspace(5.0, 3000.0, 25)
    times = times[times <= t_cut]
    family = cal.forward_family(case, "bonded-film", 4.3e-9 * 3000.0 / 0.5e-3 ** 2 * 1.01, refinement=2)
    data = cal.UptakeData(times=times, volumes=family.volume(times, 4.3e-9), column="absorbed_volume_m3", path="-")
    result = cal.fit_uptake(case, data, "bonded-film", max_refinement=0)
    assert result["status"] == "ok"
    assert result["D"] == pytest.approx(4.3e-9, rel=0.01)


@pytest.mark.parametrize("geometry", ["bonded-film", "free-sheet", "sphere", "cylinder"])
def test_forward_family_tables_over_random_time_ranges(geometry):
    """Random data ranges (5 per geometry, t_max 1 s .. 1e5 s as in fit_uptake's
    tau_max) at the coarsest resolution: every family builds a strictly
    increasing table (merged points at least 1e-9 apart) whose fractions stay
    in [0, 1.001] (1 + the closed form's 1e-4 agreement, and interpolation)."""
    case = read_case("seed-disc", ['sample.thickness="0.5 mm"', 'sample.radius="5 mm"'])
    L = case.sample.radius if geometry == "sphere" else case.sample.thickness
    rng = np.random.default_rng(14)
    for t_max in 10 ** rng.uniform(0.0, 5.0, 5):
        tau_max = 10 ** cal.SCAN_DECADES * case.material.diffusivity * t_max / L ** 2 * 1.01
        family = cal.forward_family(case, geometry, tau_max, cells=8, refinement=-1)
        assert np.all(family.tau[1:] > family.tau[:-1] * (1 + 1e-9)), t_max
        values = family.fraction_at(np.geomspace(family.tau[0] / 10, family.tau[-1], 50))
        assert np.all((values >= 0) & (values <= 1.001)), t_max


# ---------------------------------------------------------------- issue 14: defect 6 (status of a fit)
def test_negative_uptake_is_not_an_ok_fit(case):
    """Negative uptake volumes: on main D went to the search edge with exit 0;
    now status 'at bound' with the reason as the first warning."""
    times = np.linspace(10.0, 600.0, 10)
    data = cal.UptakeData(times=times, volumes=-1e-9 * np.ones(10), column="absorbed_volume_m3", path="-")
    result = cal.fit_uptake(case, data, "bonded-film", max_refinement=0)
    assert result["status"] == "at bound"
    assert result["warnings"][0].startswith("fit status 'at bound'") and "negative" in result["warnings"][0]


def test_sphere_data_far_above_the_equilibrium_is_not_an_ok_fit(case):
    """A sphere fit on data 60x above its equilibrium uptake: status 'at bound'
    and the reason names the ratio to V_eq."""
    family = _family(case, "sphere", 1200.0, cells=12)
    times = np.linspace(60.0, 1200.0, 10)
    data = cal.UptakeData(times=times, volumes=60 * family.volume(times, D_TRUE), column="absorbed_volume_m3", path="-")
    result = cal.fit_uptake(case, data, "sphere", cells=12, max_refinement=0)
    assert result["status"] == "at bound"
    assert "x the model's equilibrium uptake" in result["status_reason"]


def test_fit_status_rules():
    """The rules of uptake_fit.fit_status on hand-made summaries: an interval
    wider than a factor 10 either way is 'not identifiable', an infinite one
    (singular J^T J) too, an optimiser that stopped early 'not converged'."""
    base = {"ln_D": 0.0, "student_t_0975": 2.0, "ln_D_standard_error": 0.01}
    assert cal.fit_status(base, -5.0, 5.0, True) == ("ok", "")
    assert cal.fit_status({**base, "ln_D_standard_error": 1.2}, -5.0, 5.0, True)[0] == "not identifiable"  # 2.4 > ln 10
    assert cal.fit_status({**base, "ln_D_standard_error": math.inf}, -5.0, 5.0, True)[0] == "not identifiable"
    assert cal.fit_status(base, -5.0, 5.0, False)[0] == "not converged"
    assert cal.fit_status({**base, "ln_D": 5.0 - 1e-4}, -5.0, 5.0, True)[0] == "at bound"


def _cli(*argv):
    """``dropswell fit-diffusivity ARGV`` through the CLI's entry point in this
    process (the same main() as the console script; no interpreter start-up)."""
    import contextlib
    import io

    from dropswell import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["fit-diffusivity", *map(str, argv)])
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())


def test_cli_not_ok_fit_exits_3_after_printing_the_result(tmp_path):
    data = tmp_path / "negative.csv"
    _write_uptake(data, np.linspace(10.0, 600.0, 10), -1e-9 * np.ones(10))
    proc = _cli(data, "--geometry", "bonded-film", "--json", "--figure", tmp_path / "f.png")
    assert proc.returncode == 3, proc.stderr
    assert json.loads(proc.stdout)["status"] == "at bound"
    assert len(proc.stderr.strip().splitlines()) == 1 and "fit status 'at bound'" in proc.stderr
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"  # the figure still helps to see why


# ---------------------------------------------------------------- issue 14: defect 5 (unwritable figure path)
@pytest.mark.parametrize("json_flag", [False, True])
def test_unwritable_figure_exits_2_with_the_fit_printed(tmp_path, json_flag, case):
    family = _family(case, "bonded-film", 600.0)
    data = tmp_path / "uptake.csv"
    times = np.linspace(0.0, 600.0, 8)
    _write_uptake(data, times, family.volume(times, D_TRUE))
    proc = _cli(data, "--geometry", "bonded-film", "--set", "sample.thickness=0.5 mm", "--set", "sample.radius=5 mm",
                "--max-refinement", "0", "--figure", "/proc/x.png", *(["--json"] if json_flag else []))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--figure" in lines[0] and "Traceback" not in proc.stderr
    if json_flag:
        assert json.loads(proc.stdout)["D"] == pytest.approx(D_TRUE, rel=1e-4)
    else:
        assert "D = 4e-09 m^2/s" in proc.stdout


# ---------------------------------------------------------------- issue 14: defect 8 (honest intervals)
def test_interval_covers_data_from_an_independent_converged_solver():
    """The issue's case (bonded film, D = 4.3e-9, 25 points at geometric times
    5 .. 200 s, 0.5 % noise): on main the forward bias (0.5 %) exceeded the
    half-width (0.37 %) and the interval missed the truth. Now the fit of the
    noise-free converged data is off by less than a third of the interval's
    half-width (measured: bias 0.03 %, half-width 0.6 %), and 4 noisy draws all cover."""
    case = _film_case()
    times = np.geomspace(5.0, 3000.0, 25)
    times = times[times <= 200.0]
    clean = cal.converged_uptake(case, "bonded-film", 4.3e-9, times)  # fv1d at 8x cells, tolerance 1e-9
    exact = cal.fit_uptake(case, cal.UptakeData(times, clean, "absorbed_volume_m3", "-"), "bonded-film")
    rng = np.random.default_rng(2026)
    for _ in range(4):
        noisy = clean * (1 + 0.005 * rng.standard_normal(times.size))
        result = cal.fit_uptake(case, cal.UptakeData(times, noisy, "absorbed_volume_m3", "-"), "bonded-film")
        assert result["status"] == "ok"
        assert result["ci95"][0] < 4.3e-9 < result["ci95"][1], result["ci95"]
        assert abs(exact["ln_D"] - math.log(4.3e-9)) < result["ln_D_half_width"] / 3
        assert result["ln_D_discretisation_error"] < result["ln_D_statistical_half_width"] / 3 + 1e-12


# ---------------------------------------------------------------- issue 14: mutated data CSVs (hypothesis)
_VALID_ROWS = [(0.0, 0.0), (30.0, 2.1e-9), (60.0, 3.0e-9), (120.0, 4.2e-9), (240.0, 5.9e-9), (480.0, 8.1e-9)]
_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10 ** 30, 10 ** 30).map(str),
    st.sampled_from(["", " ", "abc", "nan", "-inf", "1e999", "0x10", "1,5", '"3"', "\x00", "é", "1e-300", "-0"]),
    st.text(max_size=6),
)
_HEADERS = st.sampled_from(["time_s", "absorbed_volume_m3", "mass_gain_g", "thickness_m", "onset_time_s", "t", "", "time_s "])


@st.composite
def _mutated_csv(draw):
    header = ["time_s", "absorbed_volume_m3"]
    rows = [[repr(t), repr(v)] for t, v in _VALID_ROWS]
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["cell", "header", "drop_row", "dup_row", "swap", "extra_col", "truncate", "blank"]))
        if kind == "cell" and rows:
            row = rows[draw(st.integers(0, len(rows) - 1))]
            if row:
                row[draw(st.integers(0, len(row) - 1))] = draw(_CELLS)
        elif kind == "header":
            header[draw(st.integers(0, len(header) - 1))] = draw(_HEADERS)
        elif kind == "drop_row" and rows:
            rows.pop(draw(st.integers(0, len(rows) - 1)))
        elif kind == "dup_row" and rows:
            rows.append(list(rows[draw(st.integers(0, len(rows) - 1))]))
        elif kind == "swap" and len(rows) > 1:
            i, j = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, len(rows) - 1))
            rows[i], rows[j] = rows[j], rows[i]
        elif kind == "extra_col":
            header.append(draw(_HEADERS))
            rows = [r + [draw(_CELLS)] for r in rows]
        elif kind == "truncate" and rows:
            rows[-1] = rows[-1][:1]
        elif kind == "blank":
            rows.insert(draw(st.integers(0, len(rows))), [])
    text = ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    if draw(st.booleans()) and draw(st.booleans()):
        text = "\ufeff" + text
    scale = draw(st.sampled_from([1.0, -1.0, 60.0, 1e-6, 0.0]))  # negative, far above V_eq, tiny, zero uptake
    return text, scale


def _fuzz_once(tmp_path, text, scale):
    import contextlib
    import io

    from dropswell import cli

    if scale != 1.0:  # rescale the volume column of the intact rows (nonsense data that parse)
        lines = text.splitlines()
        for k, line in enumerate(lines[1:], 1):
            parts = line.split(",")
            try:
                parts[1] = repr(float(parts[1]) * scale)
            except (IndexError, ValueError):
                continue
            lines[k] = ",".join(parts)
        text = "\n".join(lines) + "\n"
    data = tmp_path / "fuzz.csv"
    data.write_bytes(text.encode("utf-8", "surrogatepass"))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(["fit-diffusivity", str(data), "--geometry", "free-sheet", "--cells", "8", "--max-refinement", "0",
                       "--set", "sample.thickness=0.5 mm", "--json", "--figure", str(tmp_path / "fuzz.png")])
    assert rc in (0, 2, 3), (rc, text, err.getvalue())
    assert "Traceback" not in err.getvalue()
    if rc == 2:
        assert len(err.getvalue().strip().splitlines()) == 1, err.getvalue()
    else:  # a fit: printed, with a documented status; 3 only for a status other than ok
        result = json.loads(out.getvalue())
        assert result["status"] in cal.STATUSES
        assert (rc == 3) == (result["status"] != "ok"), (rc, result["status"])
        assert result["D"] > 0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_mutated_csv())
def test_mutated_uptake_csv_never_tracebacks(tmp_path, sample):
    """40 mutated uptake CSVs (1500 in the slow version) (bad cells, headers, rows, BOM, and data scaled
    to negative, zero, tiny or 60x the equilibrium) through the real CLI entry
    point: exit 0, 2 (one stderr line) or 3 (a non-ok status, result printed);
    never a traceback or exit 1."""
    _fuzz_once(tmp_path, *sample)


@pytest.mark.slow
@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(_mutated_csv())
def test_mutated_uptake_csv_never_tracebacks_long(tmp_path, sample):
    _fuzz_once(tmp_path, *sample)


@pytest.mark.slow
def test_coverage_study_on_independent_data():
    """benchmarks/fit_coverage.py (42 draws: bonded film, free sheet, sphere at
    D = 2e-9 and 8e-9, noise 0.1 % of V_eq, converged independent data; ~15 min
    on the loaded 2-core machine). Recorded: see docs/parts/calibration.md. With
    42 draws the binomial sd at 0.95 is 0.034: the bound 0.85 is 3 sd below."""
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "benchmarks" / "fit_coverage.py"
    rate = runpy.run_path(str(script), run_name="fit_coverage")["main"]([])
    assert 0.85 <= rate <= 1.0, rate
