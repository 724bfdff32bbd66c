"""The level-0 commands through the real console script, and bad input."""

import json
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dropswell.cli import main


def dropswell(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "dropswell.cli", *args], capture_output=True, text=True, cwd=cwd)


def json_of(*args):
    proc = dropswell(*args, "--json")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_published_numbers_through_the_cli():
    # the issue quotes 9.708, 3.835, 0.661; asserted to 1e-4 against the exact digits
    assert json_of("equilibrium")["J_eq"] == pytest.approx(9.7083, abs=1e-4)
    lateral = json_of("equilibrium", "--constraint", "lateral")
    assert lateral["J_eq"] == pytest.approx(3.8355, abs=1e-4)
    # lateral stretch is the thickness stretch J / l0^2
    assert lateral["stretch_eq"] == pytest.approx(lateral["J_eq"] / 1.003 ** (2 / 3), rel=1e-12)
    assert json_of("equilibrium", "--set", "material.preset=pdms33-hexane-calibrated")["J_eq"] == pytest.approx(2.71, rel=1e-9)


def test_fit_chi_value_to_1e4():
    # the issue asks 1e-4 on chi ~ 0.661: the exact value is 0.66145
    assert json_of("fit-chi", "--J-eq", "2.71")["chi"] == pytest.approx(0.66145, abs=1e-4)


@pytest.mark.parametrize("preset, case", [("seed-cylinder", "iii"), ("seed-disc", "v"), ("case-ii", "ii"),
                                          ("case-iii", "iii"), ("case-iv", "iv"), ("case-v", "v"), ("case-vi", "vi")])
def test_classify_presets(preset, case, capsys):
    assert main(["classify", preset, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["geometric_case"] == case
    for key in ("absorption_s", "absorption_scaling_s", "period_s", "spreading_s"):
        assert result["timescales"][key] > 0
    assert result["temporal_regime"] in ("flooding", "matched", "quantized")


def test_presets_and_help():
    listing = json_of("presets")
    assert {"pdms33-hexane", "pdms33-hexane-calibrated"} <= set(listing["materials"])
    assert {"seed-cylinder", "seed-disc", "case-ii", "case-iii", "case-iv", "case-v", "case-vi"} <= set(listing["cases"])
    for command in ("equilibrium", "fit-chi", "classify", "presets", "run"):
        proc = dropswell(command, "--help")
        assert proc.returncode == 0 and "usage" in proc.stdout


BAD_TOML = {
    "unknown key": ('[sample]\nradius = "5 mm"\nthickness = "1 mm"\ncolour = "red"\n[train]\nperiod = "15 s"\ncount = 3\n', "sample.colour"),
    "malformed": ('[sample\nradius = "5 mm"\n', "case"),
}

BAD_SETS = [
    ("wrong dimension", ["--set", "sample.thickness=10 uL"], "sample.thickness"),
    ("non-numeric", ["--set", "material.chi=abc"], "material.chi"),
    ("negative length", ["--set", "sample.thickness=-1 mm"], "sample.thickness"),
    ("zero volume", ["--set", "train.droplet_volume=0 uL"], "train.droplet_volume"),
    ("negative time", ["--set", "train.period=-5 s"], "train.period"),
    ("zero count", ["--set", "train.count=0"], "train.count"),
    ("fractional count", ["--set", "train.count=2.5"], "train.count"),
    ("chi out of range", ["--set", "material.chi=3"], "material.chi"),
    ("J0 <= 1", ["--set", "material.reference_swelling=1.0"], "material.reference_swelling"),
    ("footprint > sample", ["--set", "train.footprint_radius=20 mm"], "train.footprint_radius"),
    ("output beyond duration", ["--set", 'run.output_times=["1 min", "2 h"]'], "run.output_times[1]"),
    ("unknown material preset", ["--set", "material.preset=rubber"], "material.preset"),
    ("unknown section", ["--set", "solver.cells=10"], "solver"),
    ("bad contact", ["--set", "train.contact=spray"], "train.contact"),
    ("temperature", ["--set", "material.temperature=0 K"], "material.temperature"),
    ("no equals", ["--set", "sample.thickness"], "--set"),
]


def _assert_clean_failure(proc, field):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert field in lines[0], lines[0]
    assert proc.stdout == ""


@pytest.mark.parametrize("name", list(BAD_TOML))
def test_bad_case_files(name, tmp_path):
    text, field = BAD_TOML[name]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    _assert_clean_failure(dropswell("classify", str(path), "--json"), field)


@pytest.mark.parametrize("name, args, field", BAD_SETS, ids=[b[0] for b in BAD_SETS])
def test_bad_values(name, args, field):
    _assert_clean_failure(dropswell("classify", "seed-disc", *args), field)


def test_unknown_case_preset():
    _assert_clean_failure(dropswell("classify", "seed-moon"), "case")


def test_good_case_file_with_units_and_presets(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        '[material]\npreset = "pdms33-hexane"\nshear_modulus = "150 kPa"\n'
        '[sample]\nradius = "10 mm"\nthickness = 0.002\n'
        '[train]\ndroplet_volume = "5 uL"\nperiod = "30 s"\ncount = 10\nfootprint_radius = "4 mm"\n'
        '[run]\nduration = "10 min"\noutput_times = ["1 min", 300]\n'
    )
    proc = dropswell("classify", str(path), "--json", "--set", "train.period=1 min")
    assert proc.returncode == 0, proc.stderr
    from hierarchy.case import read_case

    case = read_case(path, ["train.period=1 min"])
    assert case.material.shear_modulus == 150e3 and case.material.chi == 0.4
    assert case.sample.thickness == 0.002 and case.train.period == 60.0
    assert case.run.output_times == (60.0, 300.0)
    assert case.train.contact == "puddle"  # the default


# --- random TOML-like input never produces a traceback ------------------------
scalar = st.one_of(
    st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True), st.booleans(),
    st.text(max_size=12), st.sampled_from(["5 mm", "10 uL", "-1 s", "abc", "0.4", "1e400 m", "nan", "3 kPa", "(("]),
)
value = st.one_of(scalar, st.lists(scalar, max_size=3), st.dictionaries(st.text(max_size=5), scalar, max_size=2))
keys = st.sampled_from([
    "radius", "thickness", "bottom", "side", "droplet_volume", "period", "count", "footprint_radius", "contact",
    "duration", "output_times", "chi", "shear_modulus", "diffusivity", "preset", "reference_swelling", "junk",
])
table = st.dictionaries(keys, value, max_size=6)
case_like = st.dictionaries(
    st.sampled_from(["material", "sample", "train", "run", "numerics", "preset", "description", "other"]),
    st.one_of(table, scalar), max_size=5,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(raw=case_like)
def test_random_case_tables_never_raise_anything_but_input_error(raw):
    from hierarchy.case import build_case
    from hierarchy.classify import classify
    from hierarchy.errors import InputError

    try:
        case = build_case(raw)
    except InputError as error:
        assert str(error)
        return
    try:
        classify(case)
    except InputError:
        pass


@settings(max_examples=40, deadline=None)
@given(text=st.lists(st.sampled_from(list('[]="\n.ab5 mu L-s,') + ["sample", "train", "radius", "count", "preset"]),
                     max_size=30).map("".join))
def test_random_toml_text_through_main_exits_0_or_2(text, tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "case.toml"
    path.write_text(text)
    assert main(["classify", str(path), "--json"]) in (0, 2)
