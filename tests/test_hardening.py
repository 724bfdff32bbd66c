"""Regressions of the second hardening round (CHANGELOG.md, "Fixed (hardening, round two)"): each test
names the defect and how it behaved at the branch point 17db64f. The environment faults (caches,
output directories, signals, races) are in test_faults.py, the level-2 crash in test_fv2d.py."""

from __future__ import annotations

import json
import math
import os
import sys
import time

import pytest

from dropswell.cli import main

sys.path.insert(0, os.path.dirname(__file__))
from cli_checks import run_main  # noqa: E402


def one_error_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dropswell {command}: error: "), err
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------------------
# 3: limits on map and sweep sizes, checked before anything is allocated
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("args, field", [
    (["--periods", "1 s", "10 s", "100000000"], "--periods x --volumes"),
    (["--periods", "1 s", "10 s", "400", "--volumes", "1 uL", "10 uL", "400"], "--periods x --volumes"),
    (["--refine-levels", "30"], "--refine-levels"),
    (["--refine-levels", "12"], "--width-ratios x --thickness-ratios"),
])
def test_regime_map_sizes_are_limited_before_allocation(args, field, tmp_path, capsys, monkeypatch):
    """17db64f: 100000000 periods grew to 5 GB in 30 s, --refine-levels 30 an ArrayMemoryError traceback,
    12 hung. Now exit 2 at once, one line, before any run."""
    from dropswell.maps import regime_map

    monkeypatch.setattr(regime_map, "TemporalStore", lambda *a, **k: pytest.fail("allocated the temporal map"))
    started = time.perf_counter()
    code, out, err = run_main(["regime-map", "--out", str(tmp_path / "map"), "--quiet", *args], capsys)
    assert code == 2 and out == ""
    line = one_error_line(err, "regime-map")
    assert f"error: {field}: got" in line and "at most" in line
    assert time.perf_counter() - started < 10.0  # nothing is computed (the default map takes minutes)


def test_a_sweep_grid_over_the_limit_is_refused_before_its_values_are_resolved(tmp_path, capsys, monkeypatch):
    """17db64f: 2 x 1e4 x 1e4 points (each axis under its 100 000 limit) resolved 2e4 cases before the
    product was checked and spun at --dry-run; now the product of the axes' lengths is checked first."""
    from dropswell.sweeps import spec

    calls = []
    real = spec._resolve
    monkeypatch.setattr(spec, "_resolve", lambda *a: calls.append(a) or real(*a))
    path = tmp_path / "big.toml"
    path.write_text('base = "seed-disc"\nmodel = "fv1d"\n[sweep]\n"train.count" = [2, 3]\n'
                    '"train.period" = {start = "5 s", stop = "60 s", num = 10000}\n'
                    '"sample.thickness" = {start = "1 mm", stop = "2 mm", num = 10000}\n')
    code, out, err = run_main(["sweep", str(path), "--dry-run"], capsys)
    assert code == 2
    line = one_error_line(err, "sweep")
    assert "2 x 10000 x 10000 = 200000000 grid points" in line and "at most 100000" in line
    assert len(calls) <= 1  # the base case only


def test_the_collected_dataset_stays_within_its_memory_limit():
    """The series of a large sweep are resampled on fewer times, so that they take at most half of
    MAX_DATASET_BYTES (17db64f: 4000 times per point whatever the number of points: 16 GB at 100 000)."""
    from dropswell.sweeps import MAX_DATASET_BYTES, MAX_SWEEP_POINTS, MAX_UNION_TIMES, SERIES
    from dropswell.sweeps.dataset import time_grid_limit

    assert time_grid_limit(10) == MAX_UNION_TIMES
    for points in (1000, 30_000, MAX_SWEEP_POINTS):
        assert 8 * len(SERIES) * points * time_grid_limit(points) <= MAX_DATASET_BYTES // 2


# ---------------------------------------------------------------------------
# 5: one rule for output times beyond the duration, with a warning
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["fv1d", "fv2d", "fe"])
def test_a_shorter_preset_run_keeps_its_end_profiles_with_a_warning(model, tmp_path, capsys):
    """17db64f: ``run seed-disc --model fe --set train.count=3`` dropped the preset's output times (all
    beyond the 45 s duration) and wrote a profiles.csv with only its header, no profiles.png, no fields,
    silently; levels 1-2 added the end. One rule now (every model records the end), with a warning."""
    import csv

    out = tmp_path / model
    code, _, err = run_main(["run", "seed-disc", "--model", model, "--quiet", "--out", str(out), "--set",
                             "train.count=3", "--set", "numerics.resolution=0.3"], capsys)
    assert code == 0, err
    assert "the preset's 60 s, 180 s, 300 s, 420 s lie beyond run.duration = 45 s and were dropped" in err
    with open(out / "profiles.csv") as handle:
        rows = list(csv.reader(handle))[1:]
    assert rows and {float(row[0]) for row in rows} == {45.0}
    assert (out / "profiles.png").is_file()
    if model != "fv1d":  # the 2-D models' fields at the end
        assert (out / "fields.xdmf").is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert any("were dropped" in w for w in summary["warnings"])


# ---------------------------------------------------------------------------
# 7: observation and uptake files that are not UTF-8
# ---------------------------------------------------------------------------
NUL_CSV = b"time_s,absorbed_volume_m3\n0\x00,1e-9\n"


def _obs_file(tmp_path, text: str | bytes, name="obs.toml"):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


UPTAKE_OBS = """
[[observation]]
name = "uptake"
case = "seed-disc"
model = "fv1d"
quantity = "uptake_curve"
data = "uptake.csv"
relative_sigma = 0.05
"""


@pytest.mark.parametrize("content", [
    b'[[observation]]\nname = "caf\xe9"\nmodel = "level0"\nquantity = "J_eq_free"\nvalue = 2.71\nsigma = 0.05\n',
    bytes(range(256)),
], ids=["latin-1", "binary"])
def test_an_observation_file_that_is_not_utf8_is_bad_input(content, tmp_path, capsys):
    """17db64f: UnicodeDecodeError traceback (exit 1)."""
    code, _, err = run_main(["calibrate", str(_obs_file(tmp_path, content)), "--vary", "material.chi"], capsys)
    assert code == 2
    assert "OBS.toml" in one_error_line(err, "calibrate") and "UTF-8" in err


@pytest.mark.parametrize("content", ["time_s,absorbed_volume_m3\n0,0\n60,1e-9\n".encode("utf-16"), NUL_CSV],
                         ids=["utf-16", "NUL"])
def test_an_uptake_csv_that_is_not_utf8_text_is_bad_input(content, tmp_path, capsys):
    """17db64f: UnicodeDecodeError (and csv.Error for a NUL byte) tracebacks."""
    (tmp_path / "uptake.csv").write_bytes(content)
    code, _, err = run_main(["calibrate", str(_obs_file(tmp_path, UPTAKE_OBS)), "--vary", "material.chi"], capsys)
    assert code == 2
    assert "observation 'uptake'.data" in one_error_line(err, "calibrate")


def test_the_other_csv_readers_refuse_a_nul_byte_in_one_line(tmp_path, capsys):
    """The same class elsewhere: fit-diffusivity's data and profile's --times CSV raised csv.Error."""
    data = tmp_path / "uptake.csv"
    data.write_bytes(NUL_CSV)
    code, _, err = run_main(["fit-diffusivity", str(data), "--geometry", "bonded-film"], capsys)
    assert code == 2 and "DATA.csv" in one_error_line(err, "fit-diffusivity")
    from dropswell.imaging.profiles import times_from_csv
    from hierarchy.errors import InputError

    (tmp_path / "times.csv").write_bytes(b"image,time_s\nframe\x00.png,3\n")
    with pytest.raises(InputError, match="--times"):
        times_from_csv(tmp_path / "times.csv", [tmp_path / "frame.png"])


def test_a_sweep_store_point_that_is_not_json_text_counts_as_unfinished(tmp_path):
    """A point file of binary garbage (a disk error, another program): recomputed, not a traceback."""
    from dropswell.sweeps import Store

    store = Store(tmp_path)
    store.path("k").write_bytes(bytes(range(256)))
    assert store.load("k") is None and not store.finished("k")


# ---------------------------------------------------------------------------
# 9, 14: fit statuses that read no better than the fit; units in the table
# ---------------------------------------------------------------------------
def _jeq_observations(*values, sigma=0.05):
    return "".join(f'[[observation]]\nname = "J_eq {k}"\ncase = "seed-disc"\nmodel = "level0"\n'
                   f'quantity = "J_eq_free"\nvalue = {v}\nsigma = {sigma}\n\n' for k, v in enumerate(values))


def test_a_fit_rejected_by_chi_square_is_a_poor_fit_with_a_scaled_interval(tmp_path, capsys):
    """17db64f: the README's own example printed ``status: ok`` at p = 0.016 with intervals that take the
    sigmas as right. Two measurements of J_eq 10 sigma apart (2.5 and 3.0 +- 0.05): chi^2 = 2 x 5^2 = 50 on
    1 dof, p ~ 1.5e-12."""
    path = _obs_file(tmp_path, _jeq_observations(2.5, 3.0))
    code, out, err = run_main(["calibrate", str(path), "--vary", "material.chi", "--no-profile", "--json",
                               "--out", str(tmp_path / "out")], capsys)
    assert code == 0
    result = json.loads(out)
    assert result["status"] == "poor fit"
    assert result["chi_square"] == pytest.approx(50.0, rel=0.02)  # J_eq ~ linear in chi over 2.5..3.0
    assert result["p_value"] < 1e-10
    chi = result["parameters"]["material.chi"]
    # the scaled interval: sigma estimated from the residuals, the Jacobian half-width times
    # sqrt(chi^2/dof) = sqrt(50) = 7.07 and Student's t(0.975, 1) = 12.71 for 1.96 (chi is linear: the
    # widths' ratio is exact to the rounding of the interval's ends, hence 1e-6)
    from scipy.stats import t as student

    jac = chi["ci95"][1] - chi["ci95"][0]
    factor = math.sqrt(result["chi_square"]) * student.ppf(0.975, 1) / 1.959963984540054
    assert chi["ci95_scaled"][1] - chi["ci95_scaled"][0] == pytest.approx(factor * jac, rel=1e-6)
    assert "poor fit" in err and "too narrow" in err and "sqrt(chi^2/dof)" in err


def test_fewer_observations_than_parameters_has_no_negative_dof_or_zero_correlation(tmp_path, capsys):
    """17db64f: "with -1 dof" and a correlation of +0.000 for the undetermined pair."""
    path = _obs_file(tmp_path, _jeq_observations(2.71))
    code, out, err = run_main(["calibrate", str(path), "--vary", "material.chi,material.diffusivity",
                               "--no-profile", "--out", str(tmp_path / "out")], capsys)
    assert code == 0
    assert "with 0 dof, p = -" in out and "-1 dof" not in out
    assert "chi/diffusivity undetermined" in out and "+0.000" not in out
    assert "fewer observed values (1) than parameters (2)" in err
    assert "not identifiable" in out.splitlines()[0]


def test_the_observation_table_names_its_units(tmp_path, capsys):
    """17db64f: value, sigma and fitted printed in SI without a unit."""
    path = _obs_file(tmp_path, _jeq_observations(2.71, 2.75) + (
        '[[observation]]\nname = "D prior"\ncase = "seed-disc"\nmodel = "prior"\nquantity = "material.diffusivity"\n'
        'value = 6e-9\nsigma = 1e-9\nunit = "m^2/s"\n'))
    code, out, _ = run_main(["calibrate", str(path), "--vary", "material.chi,material.diffusivity", "--no-profile",
                             "--out", str(tmp_path / "out")], capsys)
    assert code == 0
    header = next(line for line in out.splitlines() if line.strip().startswith("observation"))
    assert header.rstrip().endswith("unit")
    prior = next(line for line in out.splitlines() if line.strip().startswith("D prior"))
    assert prior.rstrip().endswith("m^2/s")
    assert "material.diffusivity = " in out and " m^2/s  95 %" in out


# ---------------------------------------------------------------------------
# 10, 11, 13: --vary bounds, --fix, --workers
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("vary, expected", [
    ("material.chi=0:5", "within the values the material accepts, [-1, 1.5]"),
    ("material.chi=-3:1", "within the values the material accepts, [-1, 1.5]"),
    ("material.shear_modulus=1e-6:1e15", "within the values the material accepts, [0.001, 1e+12] Pa"),
    ("material.diffusivity=1e-25:1e-9", "within the values the material accepts, [1e-20, 0.001] m^2/s"),
    ("material.mobility_exponent=-1:3", "within the values the material accepts, [0, inf]"),
    ("material.chi=1:0.5", "lo < hi (here lo = 1 >= hi = 0.5)"),
    ("material.diffusivity=0:1e-9", "lo > 0 (material.diffusivity is fitted in ln)"),
])
def test_vary_bounds_are_checked_against_the_material(vary, expected, tmp_path, capsys):
    """17db64f: chi 0:5, -3:1 and G 1e-6:1e15 were accepted (the fit then failed with a Python dict in its
    message), and chi=1:0.5 was told "lo > 0" although -0.5:1 is fine."""
    path = _obs_file(tmp_path, _jeq_observations(2.71))
    code, _, err = run_main(["calibrate", str(path), "--vary", vary], capsys)
    assert code == 2
    line = one_error_line(err, "calibrate")
    assert expected in line, line
    assert "lo > 0" not in line or "ln" in line


def test_a_material_the_fit_reaches_that_it_refuses_is_named_without_a_dict():
    from dropswell.calibration.forward import Forward, Parameter
    from dropswell.calibration.observations import parse_observations
    from hierarchy.errors import InputError

    obs = parse_observations({"observation": [{"name": "J", "model": "level0", "quantity": "J_eq_free",
                                               "value": 2.71, "sigma": 0.05}]})
    forward = Forward(obs, [Parameter("material.chi", 0.0, 5.0, False)])
    with pytest.raises(InputError) as caught:
        forward.cases([3.0])
    assert "material.chi=3" in str(caught.value) and "{" not in str(caught.value)


@pytest.mark.parametrize("extra, expected", [
    (["--fix", "material.chi=0.5"], "--fix: got material.chi=0.5; expected a key that --vary does not fit"),
    (["--workers", "0"], "--workers: got 0; expected a positive whole number"),
])
def test_conflicting_fix_and_zero_workers_are_refused(extra, expected, tmp_path, capsys):
    """17db64f: both accepted silently (the --fix value was then overwritten by the fit; 0 workers meant
    "all the cores")."""
    path = _obs_file(tmp_path, _jeq_observations(2.71))
    code, _, err = run_main(["calibrate", str(path), "--vary", "material.chi", *extra], capsys)
    assert code == 2 and expected in one_error_line(err, "calibrate")


# ---------------------------------------------------------------------------
# 12, 15: observation values no measurement can have; the list of quantities
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("quantity, value, extra", [
    ("J_eq_free", -2.71, ""), ("J_eq_free", 0.9, ""),
    ("first_absorption_time", -3.0, 'unit = "s"\nset = ["train.contact=puddle"]\nmodel = "fv1d"\n'),
    ("max_stretch", -1.2, 'model = "fv1d"\n'),
])
def test_impossible_observation_values_are_refused(quantity, value, extra, tmp_path, capsys):
    """17db64f: J_eq = -2.71 and a negative time were accepted (and fitted)."""
    model = "" if "model" in extra else 'model = "level0"\n'
    path = _obs_file(tmp_path, f'[[observation]]\nname = "x"\ncase = "seed-disc"\n{model}{extra}'
                               f'quantity = "{quantity}"\nvalue = {value}\nsigma = 0.05\n')
    code, _, err = run_main(["calibrate", str(path), "--vary", "material.chi"], capsys)
    assert code == 2 and "observation 'x'.value" in one_error_line(err, "calibrate")


def test_an_uptake_curve_with_a_negative_time_is_refused(tmp_path, capsys):
    (tmp_path / "uptake.csv").write_text("time_s,absorbed_volume_m3\n-5,0\n60,1e-9\n")
    code, _, err = run_main(["calibrate", str(_obs_file(tmp_path, UPTAKE_OBS)), "--vary", "material.chi"], capsys)
    assert code == 2 and "times >= 0" in one_error_line(err, "calibrate")


def test_the_list_of_valid_quantities_names_each_once(tmp_path, capsys):
    """17db64f: four names (the time series' columns, also summary keys) were listed twice."""
    path = _obs_file(tmp_path, '[[observation]]\nname = "x"\nmodel = "fv1d"\nquantity = "nope"\nvalue = 1\nsigma = 1\n')
    code, _, err = run_main(["calibrate", str(path), "--vary", "material.chi"], capsys)
    assert code == 2
    names = one_error_line(err, "calibrate").split("expected one of: ")[1].split(", ")
    assert len(names) == len(set(names)) and "center_displacement_m" in names


# ---------------------------------------------------------------------------
# 17, 19: regime-map off a terminal, its --help
# ---------------------------------------------------------------------------
def test_regime_map_off_a_terminal_says_what_it_does_at_once(tmp_path):
    """17db64f: nothing on stderr for 43 s (warm) to 4 min (cold) when stderr is not a terminal."""
    import subprocess
    import sys

    process = subprocess.Popen(
        [sys.executable, "-m", "dropswell.cli", "regime-map", "--out", str(tmp_path / "map"), "--geometric-model",
         "none", "--periods", "1 s", "100 s", "4", "--volumes", "1 uL", "10 uL", "4"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    first = process.stderr.readline()
    _, rest = process.communicate(timeout=600)
    assert process.returncode == 0, rest
    assert first.startswith("dropswell regime-map: started (temporal map: 4 x 4 level-1 points")
    assert "tasks done" in rest


def test_regime_map_help_lists_every_material_preset(capsys):
    """17db64f: the help named two of the three material presets (a fixed list, not the registry)."""
    from hierarchy.presets import MATERIAL_PRESETS

    with pytest.raises(SystemExit):
        main(["regime-map", "--help"])
    text = "".join(capsys.readouterr().out.split())  # (argparse wraps at hyphens)
    assert len(MATERIAL_PRESETS) >= 2
    for name in MATERIAL_PRESETS:
        assert name in text


# ---------------------------------------------------------------------------
# 21, 22: failures that exited 0 silently
# ---------------------------------------------------------------------------
FAILING_MODEL = """
from hierarchy.errors import SolverError


def simulate(case, options=None):
    raise SolverError("this model always fails", time_reached=0.0)
"""


def test_a_sweep_whose_every_point_fails_exits_3_and_says_so(tmp_path, capsys, monkeypatch):
    """17db64f: exit 0 with nothing on stderr (the dataset was all failures)."""
    (tmp_path / "always_fails.py").write_text(FAILING_MODEL)
    monkeypatch.syspath_prepend(str(tmp_path))
    sweep = tmp_path / "s.toml"
    sweep.write_text('base = "seed-disc"\nmodel = "always_fails:simulate"\n[sweep]\n"train.period" = ["5 s", "10 s"]\n')
    code, out, err = run_main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet",
                               "--allow-model", "always_fails:simulate", "--json"], capsys)
    assert code == 3
    assert json.loads(out)["failed"] == 2  # the result is printed first
    assert "warning: 2 of 2 points: solver_error (first: this model always fails" in err
    assert "solver failure: every point of the sweep failed (2 solver_error)" in err


def test_fit_chi_for_a_j_eq_no_accepted_chi_gives_is_bad_input(capsys):
    """17db64f: ``fit-chi --J-eq 1e9`` printed chi = -4e12 with exit 0 and its warning on stdout."""
    code, out, err = run_main(["fit-chi", "--J-eq", "1e9"], capsys)
    assert code == 2 and out == ""
    line = one_error_line(err, "fit-chi")
    assert "--J-eq: got 1000000000.0" in line and "reproduces: 1.161 .. 37.3" in line
    code, out, _ = run_main(["fit-chi", "--J-eq", "2.71", "--json"], capsys)
    assert code == 0 and json.loads(out)["chi"] == pytest.approx(0.66145, abs=1e-4)


# ---------------------------------------------------------------------------
# 23: the Python API
# ---------------------------------------------------------------------------
def test_level2_callback_values_have_the_puddle_volume():
    """17db64f: fv2d's RunState.values lacked puddle_volume_m3 (docs/api.md lists it)."""
    import dropswell as ds

    seen = []
    case = ds.load_case("seed-disc", overrides=["train.count=2", "run.duration=60 s", 'run.output_times=["30 s"]'])
    result = ds.simulate(case, "fv2d", callback=lambda state: seen.append(state.values))
    assert seen and all(set(v) == {"center_displacement_m", "max_displacement_m", "absorbed_volume_m3",
                                   "puddle_volume_m3", "evaporated_volume_m3", "vapour_uptake_m3"} for v in seen)
    # the last report is the end of the run: the result's own puddle volume there
    assert seen[-1]["puddle_volume_m3"] == pytest.approx(float(result.puddle_volume[-1]), rel=1e-9, abs=1e-15)


def test_api_conveniences_that_raised():
    """17db64f: ``load_case(overrides="a.b=c")`` iterated the string's characters, ``simulate("seed-disc")``
    was an AttributeError and ``case.replace(material="preset")`` was refused."""
    import dropswell as ds

    case = ds.load_case("seed-disc", overrides="train.count=3")
    assert case.train.count == 3
    from hierarchy.case import read_case

    assert read_case("seed-disc", "train.count=4").train.count == 4
    calibrated = case.replace(material="pdms33-hexane-calibrated")
    assert calibrated.material.chi == pytest.approx(0.6614, abs=1e-4) and calibrated.train.count == 3
    result = ds.simulate("seed-disc", "fv1d")
    assert result.completed and result.case.name == "seed-disc"


def test_plot_functions_take_a_label_and_a_color():
    """17db64f: ``plot.profiles(result, ax, label=..., color=...)`` was a TypeError (two results on one axes)."""
    import dropswell as ds
    from dropswell import plot

    result = ds.simulate(ds.load_case("seed-disc", overrides=["train.count=2", "run.duration=60 s",
                                                              'run.output_times=["30 s", "60 s"]']), "fv1d")
    fig, ax = plot.subplots()
    lines = plot.profiles(result, ax, reference=False, label="fv1d", color="C3")
    assert [line.get_label() for line in lines] == ["fv1d, t = 0.5 min", "fv1d, t = 1 min"]
    assert {line.get_color() for line in lines} == {"C3"}
    lines = plot.displacement(result, ax, arrivals=False, label="fv1d", color="k")
    assert lines[0].get_label().startswith("fv1d, ") and lines[0].get_color() == "k"
    lines = plot.thickness_profiles(result, ax, label="fv1d", color="k")
    assert lines[0].get_label() == "fv1d, t = 0.5 min"


# ---------------------------------------------------------------------------
# 24: a long one-time build says so
# ---------------------------------------------------------------------------
def test_a_large_influence_matrix_build_is_announced(tmp_path, capsys, monkeypatch):
    """17db64f: the first run at numerics.resolution=2 spent 164 s building a 58 MB cache without a word.
    (The threshold is lowered so that a small grid stands for the large one.)"""
    from reduced import fv2d_elastic

    monkeypatch.setenv("DROPSWELL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(fv2d_elastic, "NOTICE_CELLS", 10, raising=False)
    fv2d_elastic._cached.cache_clear()
    try:
        code, _, err = run_main(["run", "seed-disc", "--model", "fv2d", "--quiet", "--out", str(tmp_path / "run"),
                                 "--set", "train.count=2", "--set", "run.duration=60 s", "--set",
                                 "run.output_times=[]", "--set", "numerics.resolution=0.3"], capsys)
    finally:
        fv2d_elastic._cached.cache_clear()
    assert code == 0, err
    notes = [line for line in err.splitlines() if ": note: " in line]
    assert len(notes) == 1 and "computing the level-2 influence matrix of this grid" in notes[0]
    assert "takes minutes at this size" in notes[0] and str(tmp_path / "cache") in notes[0]


@pytest.mark.parametrize("command", [
    ["regime-map", "--geometric-model", "none", "--periods", "1 s", "10 s", "2", "--volumes", "1 uL", "2 uL", "2"],
    ["report", "--quick"],
    ["run", "seed-disc", "--model", "fv1d", "--quiet"],
    ["sweep", "{sweep}", "--workers", "1", "--quiet"],
    ["calibrate", "{obs}", "--vary", "material.chi", "--no-profile"],
], ids=["regime-map", "report", "run", "sweep", "calibrate"])
def test_an_out_that_is_a_file_is_bad_input_for_every_command(command, tmp_path, capsys):
    """The rest of defect 6's class: regime-map and report died with FileExistsError / NotADirectoryError
    tracebacks at 17db64f when --out named a file; every command now checks its directory first."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    (tmp_path / "s.toml").write_text('base = "seed-disc"\nmodel = "fv1d"\n[sweep]\n"train.count" = [1]\n')
    (tmp_path / "obs.toml").write_text(_jeq_observations(2.71))
    args = [a.format(sweep=tmp_path / "s.toml", obs=tmp_path / "obs.toml") for a in command]
    code, _, err = run_main([*args, "--out", str(blocker)], capsys)
    assert code == 2
    assert "--out" in one_error_line(err, command[0]) and "writable directory" in err
