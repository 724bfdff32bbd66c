"""Property-based tests over the inputs a user writes: mutations of case TOML
files, --set overrides, sweep TOML files and the PROFILES.csv of ``compare``,
all through the real CLI entry point (``dropswell.cli.main`` in-process).

Properties, for every input:
* exit status 0 or 2 (never 1 or anything else), no traceback, and an exit-2
  message is one line on stderr;
* a key the program does not know is never silently accepted (exit 2, the key
  named);
* no output file is lost or truncated (an existing figure beside ``compare``
  is unchanged unless the command succeeded; input files are never touched).

The default suite runs ~600 examples on cheap commands (``classify``,
``equilibrium``, ``sweep --dry-run``, ``compare --no-figures``), and ~380 more
on calibrate's observation files (parsed only), ``regime-map``'s arguments
(checked up to where the map would allocate its grid: nothing is computed,
tracemalloc's peak bounded), sweep grid sizes over and under the point limit,
the ``sweep`` command's arguments (a two-point stand-in model) and the API's
``load_case`` (a Case or an InputError, nothing else); the slow suite runs ten
times as many.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from dropswell.cli import main
from hierarchy.case import KNOWN_KEYS, TOP_LEVEL_KEYS

FAST = settings(max_examples=1, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])


def examples(n):
    """Settings for ``n`` examples in the default suite (the slow tests pass 10 n)."""
    return settings(FAST, max_examples=n)


# ---------------------------------------------------------------------------
# a TOML writer for the generated structures (strings, numbers, bools, lists, inline tables)
# ---------------------------------------------------------------------------
def toml_value(value) -> str:
    """As the sweep module writes overrides, plus nan/inf and inline tables."""
    from hierarchy.case import toml_value

    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    return toml_value(value)


def toml_text(raw: dict) -> str:
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    for name, table in raw.items():
        if isinstance(table, dict):
            lines.append(f"[{json.dumps(name)}]")
            lines.extend(f"{json.dumps(k)} = {toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def run_cli(args, capsys):
    try:
        code = main(args)
    except SystemExit as exit_info:  # argparse usage errors
        code = exit_info.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_clean_exit(code, err):
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err, err
    if code == 2:
        errors = [line for line in err.splitlines() if ": error: " in line]
        assert len(errors) == 1, err


# ---------------------------------------------------------------------------
# case files
# ---------------------------------------------------------------------------
TEMPLATES = {
    "preset": {"preset": "seed-disc", "train": {"count": 5}},
    "full": {
        "description": "a full case",
        "material": {"preset": "pdms33-hexane", "chi": 0.45},
        "sample": {"radius": "5 mm", "thickness": "2 mm", "bottom": "roller", "side": "free"},
        "train": {"droplet_volume": "10 uL", "period": "15 s", "count": 10, "footprint_radius": "3 mm",
                  "contact": "puddle"},
        "run": {"duration": "5 min", "output_times": ["1 min", "5 min"]},
        "numerics": {"resolution": 1.0},
    },
    "table-presets": {"sample": {"preset": "case-ii"}, "train": {"preset": "seed-cylinder", "count": 3},
                      "run": {"preset": "seed-cylinder"}},
}
SECTIONS = ("material", "sample", "train", "run", "numerics")
KEY_WORDS = sorted({k for keys in KNOWN_KEYS.values() for k in keys} | set(TOP_LEVEL_KEYS))
UNITS = ["mm", "m", "um", "uL", "mL", "s", "min", "h", "kPa", "Pa", "K", "degC", "m^2/s", "g/mol", "J/mol",
         "m/s", "furlong", "", "mm^3", "1/s"]

numbers = st.one_of(
    st.integers(-10 ** 12, 10 ** 12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 1e-300, 1e300, 0.5, 2.71, 1e9, 1000000001]),
)
quantities = st.builds(lambda x, unit: f"{x:g} {unit}".strip(), st.floats(-1e12, 1e12, allow_nan=False), st.sampled_from(UNITS))
leaves = st.one_of(numbers, quantities, st.booleans(), st.text(max_size=12),
                   st.sampled_from(["seed-disc", "pdms33-hexane", "pdms33-hexane-calibrated", "inf", "puddle",
                                    "bonded", "roller", "exponential", "hong"]))
values = st.one_of(leaves, st.lists(leaves, max_size=3), st.dictionaries(st.sampled_from(KEY_WORDS), leaves, max_size=2))
# a key the program does not know: a known word with a typo, or any text
unknown_keys = st.one_of(
    st.builds(lambda w, c: w + c, st.sampled_from(KEY_WORDS), st.sampled_from(["x", "_", "s", "2"])),
    st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10),
)


@st.composite
def mutated_cases(draw):
    """(raw case table, the unknown key inserted or None)."""
    raw = json.loads(json.dumps(TEMPLATES[draw(st.sampled_from(sorted(TEMPLATES)))]))
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(["set", "delete", "unknown", "unknown-section", "unknown-top"]))
        section = draw(st.sampled_from(SECTIONS))
        table = raw.setdefault(section, {})
        if kind == "set":
            table[draw(st.sampled_from(sorted(KNOWN_KEYS[section])))] = draw(values)
        elif kind == "delete" and table:
            table.pop(draw(st.sampled_from(sorted(table))))
        elif kind == "unknown":
            key = draw(unknown_keys)
            if key not in KNOWN_KEYS[section]:
                table[key] = draw(values)
        elif kind in ("unknown-section", "unknown-top"):
            key = draw(unknown_keys)
            if key not in TOP_LEVEL_KEYS:
                raw[key] = {"count": 3} if kind == "unknown-section" else draw(leaves)
    unknown = [k for k in raw if k not in TOP_LEVEL_KEYS]  # what is left after all the mutations
    unknown += [f"{s}.{k}" for s in SECTIONS if isinstance(raw.get(s), dict) for k in raw[s] if k not in KNOWN_KEYS[s]]
    return raw, (unknown[0] if unknown else None)


def _check_case_file(raw, inserted, tmp_path, capsys, command):
    path = tmp_path / "case.toml"
    text = toml_text(raw)
    path.write_text(text)
    code, out, err = run_cli([command, str(path), "--json"], capsys)
    assert_clean_exit(code, err)
    assert path.read_text() == text  # input untouched
    if inserted is not None:  # never silently accepted: this key or an earlier error
        assert code == 2, (inserted, text)
    if code == 0:
        json.loads(out)  # a complete JSON result


@examples(250)
@given(case=mutated_cases())
def test_mutated_case_files_through_classify(case, tmp_path, capsys):
    _check_case_file(*case, tmp_path, capsys, "classify")


@examples(60)
@given(case=mutated_cases())
def test_mutated_case_files_through_equilibrium(case, tmp_path, capsys):
    _check_case_file(*case, tmp_path, capsys, "equilibrium")


@pytest.mark.slow
@examples(2500)
@given(case=mutated_cases(), command=st.sampled_from(["classify", "equilibrium"]))
def test_mutated_case_files_slow(case, command, tmp_path, capsys):
    _check_case_file(*case, tmp_path, capsys, command)


# ---------------------------------------------------------------------------
# --set overrides
# ---------------------------------------------------------------------------
override_keys = st.one_of(
    st.builds(lambda s, k: f"{s}.{k}", st.sampled_from(SECTIONS), st.sampled_from(KEY_WORDS)),
    st.text("abcdefghijklmnopqrstuvwxyz._=", max_size=16),
)
override_values = st.one_of(quantities, st.builds(toml_value, values), st.text(max_size=10))


def _check_overrides(keys, vals, capsys):
    args = ["classify", "--json"]
    for key, value in zip(keys, vals):
        args += ["--set", f"{key}={value}"]
    code, out, err = run_cli(args, capsys)
    assert_clean_exit(code, err)
    for key in keys:
        section, _, name = key.partition(".")
        if section in KNOWN_KEYS and name and "." not in name and name not in KNOWN_KEYS[section]:
            assert code == 2, (keys, err)


@examples(100)
@given(keys=st.lists(override_keys, min_size=1, max_size=3), vals=st.lists(override_values, min_size=3, max_size=3))
def test_random_overrides(keys, vals, capsys):
    _check_overrides(keys, vals, capsys)


@pytest.mark.slow
@examples(1000)
@given(keys=st.lists(override_keys, min_size=1, max_size=3), vals=st.lists(override_values, min_size=3, max_size=3))
def test_random_overrides_slow(keys, vals, capsys):
    _check_overrides(keys, vals, capsys)


# ---------------------------------------------------------------------------
# sweep files (validated with --dry-run: nothing computed)
# ---------------------------------------------------------------------------
SWEEP_TOP = ("base", "model", "set", "description", "sweep")
axis_keys = st.one_of(st.sampled_from(["train.period", "train.count", "material.diffusivity", "sample.thickness",
                                       "train.contact", "material.chi"]),
                      st.builds(lambda s, k: f"{s}.{k}", st.sampled_from(SECTIONS + ("other",)), st.sampled_from(KEY_WORDS)),
                      st.text("abc.", max_size=6))
axis_specs = st.one_of(
    st.lists(st.one_of(quantities, numbers, st.sampled_from(["puddle", "bath", "10 s", "20 s"])), max_size=4),
    st.fixed_dictionaries({"start": st.one_of(quantities, numbers), "stop": st.one_of(quantities, numbers),
                           "num": st.one_of(st.integers(-2, 4), st.just(10 ** 9), st.floats(0, 5))},
                          optional={"spacing": st.sampled_from(["linear", "log", "cubic"]), "step": numbers}),
    leaves,
)


@st.composite
def mutated_sweeps(draw):
    raw = {"base": draw(st.sampled_from(["seed-disc", "case-ii", "nope", "missing.toml"])),
           "model": draw(st.sampled_from(["fv1d", "fv2d", "fe", "magic", "os:getcwd", "no.such:thing"])),
           "sweep": draw(st.dictionaries(axis_keys, axis_specs, max_size=2))}
    inserted = None
    if draw(st.booleans()):
        raw["set"] = draw(st.lists(st.builds(lambda k, v: f"{k}={v}", override_keys, override_values), max_size=2))
    if draw(st.integers(0, 4)) == 0:
        key = draw(unknown_keys)
        if key not in SWEEP_TOP:
            raw[key] = draw(leaves)
            inserted = key
    if draw(st.integers(0, 5)) == 0:
        raw.pop(draw(st.sampled_from(sorted(raw))))
    return raw, (inserted if inserted in raw else None)


def _check_sweep(raw, inserted, tmp_path, capsys):
    path = tmp_path / "sweep.toml"
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in raw.items() if k != "sweep"]
    if "sweep" in raw:
        lines.append("[sweep]")
        lines.extend(f"{json.dumps(k)} = {toml_value(v)}" for k, v in raw["sweep"].items())
    path.write_text("\n".join(lines) + "\n")
    code, out, err = run_cli(["sweep", str(path), "--dry-run", "--json"], capsys)
    assert_clean_exit(code, err)
    if inserted is not None:
        assert code == 2, (inserted, err)
    if code == 0:
        assert json.loads(out)["points"] >= 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.toml"]  # a dry run writes nothing


@examples(120)
@given(sweep=mutated_sweeps())
def test_mutated_sweep_files(sweep, tmp_path, capsys):
    _check_sweep(*sweep, tmp_path, capsys)


@pytest.mark.slow
@examples(1200)
@given(sweep=mutated_sweeps())
def test_mutated_sweep_files_slow(sweep, tmp_path, capsys):
    _check_sweep(*sweep, tmp_path, capsys)


# ---------------------------------------------------------------------------
# compare's PROFILES.csv
# ---------------------------------------------------------------------------
def _profile_rows():
    r = np.linspace(0.0, 5e-3, 30)
    return [f"{t!r},{float(a)!r},{float(1.1e-3 - 10 * a * a)!r}" for t in (60.0, 120.0) for a in r]


GOOD_ROWS = _profile_rows()
csv_cells = st.one_of(st.sampled_from(["", "nan", "inf", "-1", "1e400", "x", "0", "60", '"', ",", "time_s"]),
                      st.floats(allow_nan=True).map(repr), st.text(max_size=5))


@st.composite
def mutated_csvs(draw):
    header = draw(st.sampled_from(["time_s,r_m,z_m", "time_s,r_m", "r_m,z_m,time_s", "t,r,z", "", "time_s,r_m,z_m,extra"]))
    rows = list(GOOD_ROWS)
    for _ in range(draw(st.integers(0, 5))):
        kind = draw(st.sampled_from(["cell", "drop", "truncate", "junk"]))
        k = draw(st.integers(0, max(0, len(rows) - 1)))
        if kind == "cell" and rows:
            cells = rows[k].split(",")
            cells[draw(st.integers(0, len(cells) - 1))] = draw(csv_cells)
            rows[k] = ",".join(cells)
        elif kind == "drop" and rows:
            rows.pop(k)
        elif kind == "truncate":
            rows = rows[:k]
        else:
            rows.insert(k, draw(st.text(max_size=20)))
    return header + "\n" + "\n".join(rows) + "\n"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run directory as 'dropswell run' leaves it (profiles.csv, summary.json), written by hand."""
    path = tmp_path_factory.mktemp("run")
    (path / "profiles.csv").write_text("time_s,r_m,z_m\n" + "\n".join(GOOD_ROWS) + "\n")
    (path / "summary.json").write_text(json.dumps({"case": {"sample": {"thickness": 1e-3}}}))
    return path


def _check_csv(text, tmp_path, run_dir, capsys, figures: bool):
    path = tmp_path / "exp.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    before = {p.name: p.read_bytes() for p in run_dir.iterdir()}
    figure_dir = tmp_path / "figs"
    figure_dir.mkdir(exist_ok=True)
    old = figure_dir / "compare_t60s.png"
    old.write_bytes(b"an older figure")
    args = ["compare", str(path), str(run_dir), "--json", "--figure-dir", str(figure_dir)]
    code, out, err = run_cli(args + ([] if figures else ["--no-figures"]), capsys)
    assert_clean_exit(code, err)
    assert {p.name: p.read_bytes() for p in run_dir.iterdir()} == before  # the run is never touched
    if code == 0:
        result = json.loads(out)
        if figures and any(e["time_s"] == 60.0 for e in result["times"]):
            assert old.read_bytes().startswith(b"\x89PNG")  # replaced by a whole PNG
    else:
        assert old.read_bytes() == b"an older figure"  # a failure loses nothing
    assert not [p for p in figure_dir.iterdir() if ".tmp" in p.name]


@examples(100)
@given(text=mutated_csvs())
def test_mutated_profiles_csv(text, tmp_path, run_dir, capsys):
    _check_csv(text, tmp_path, run_dir, capsys, figures=False)


@examples(8)  # figures cost ~0.2 s each
@given(text=mutated_csvs())
def test_mutated_profiles_csv_with_figures(text, tmp_path, run_dir, capsys):
    _check_csv(text, tmp_path, run_dir, capsys, figures=True)


@pytest.mark.slow
@examples(1000)
@given(text=mutated_csvs(), figures=st.booleans())
def test_mutated_profiles_csv_slow(text, figures, tmp_path, run_dir, capsys):
    _check_csv(text, tmp_path, run_dir, capsys, figures)


# ---------------------------------------------------------------------------
# observation files of calibrate (parsed only: no forward run)
# ---------------------------------------------------------------------------
OBS_TEMPLATE = {
    "name": "stretch", "case": "seed-disc", "set": ["run.duration=3 min", 'run.output_times=["3 min"]'],
    "model": "fv1d", "quantity": "max_stretch", "time": "3 min", "value": 1.2, "sigma": 0.05, "unit": "",
}
OBS_KEYS = ("name", "case", "set", "model", "quantity", "time", "value", "sigma", "unit", "source", "data",
            "relative_sigma")
OBS_WORDS = ["max_stretch", "center_stretch", "J_eq_free", "first_absorption_time", "absorbed_fraction",
             "uptake_curve", "absorbed_volume_m3", "end_time_s", "material.diffusivity", "material.chi", "level0",
             "prior", "fv1d", "fv2d", "fe", "s", "min", "mm", "m^2/s", "uptake.csv", "missing.csv", "3 min", "-1 s"]
obs_values = st.one_of(leaves, st.sampled_from(OBS_WORDS), st.lists(st.one_of(leaves, st.sampled_from(OBS_WORDS)),
                                                                    max_size=2))
csv_texts = st.one_of(
    st.just("time_s,absorbed_volume_m3\n0,0\n60,1e-9\n120,2e-9\n"),
    st.builds(lambda rows: "time_s,absorbed_volume_m3,sigma_m3\n" + "\n".join(rows) + "\n",
              st.lists(st.builds(lambda *c: ",".join(c), csv_cells, csv_cells, csv_cells), max_size=4)),
    st.text(max_size=40),
)


@st.composite
def observation_files(draw):
    """(bytes of an OBS.toml, bytes of uptake.csv or None)."""
    if draw(st.integers(0, 9)) == 0:  # not text at all
        return draw(st.binary(max_size=60)), None
    items = []
    for _ in range(draw(st.integers(0, 3))):
        item = dict(OBS_TEMPLATE)
        for _ in range(draw(st.integers(0, 4))):
            kind = draw(st.sampled_from(["set", "delete", "unknown"]))
            if kind == "set":
                item[draw(st.sampled_from(OBS_KEYS))] = draw(obs_values)
            elif kind == "delete" and item:
                item.pop(draw(st.sampled_from(sorted(item))))
            else:
                item[draw(unknown_keys)] = draw(leaves)
        items.append(item)
    text = "".join("[[observation]]\n" + "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in item.items())
                   for item in items)
    if draw(st.booleans()):
        text = f"{json.dumps(draw(st.sampled_from(['description', 'extra'])))} = {toml_value(draw(leaves))}\n" + text
    encoding = draw(st.sampled_from(["utf-8", "utf-8", "utf-8", "latin-1", "utf-16"]))
    csv_text = draw(st.one_of(st.none(), csv_texts))
    return (text.encode(encoding, errors="replace"),
            None if csv_text is None else csv_text.encode(draw(st.sampled_from(["utf-8", "latin-1", "utf-16"])),
                                                          errors="replace"))


def _check_observation_file(content, csv_bytes, tmp_path):
    from dropswell.calibration.observations import load_observations
    from hierarchy.errors import InputError

    path = tmp_path / "obs.toml"
    path.write_bytes(content)
    if csv_bytes is not None:
        (tmp_path / "uptake.csv").write_bytes(csv_bytes)
    try:
        observations = load_observations(path)
    except InputError as error:
        assert str(error) and "\n" not in str(error)
        return
    for obs in observations:  # what is accepted is a measurement that can be fitted
        assert obs.value.size >= 1 and np.all(np.isfinite(obs.value)) and np.all(obs.sigma > 0)
        if obs.times is not None:
            assert obs.times[0] >= 0 and np.all(np.diff(obs.times) > 0)


@examples(120)
@given(files=observation_files())
def test_mutated_observation_files_are_observations_or_one_input_error(files, tmp_path):
    _check_observation_file(*files, tmp_path)


@pytest.mark.slow
@examples(1200)
@given(files=observation_files())
def test_mutated_observation_files_slow(files, tmp_path):
    _check_observation_file(*files, tmp_path)


# ---------------------------------------------------------------------------
# regime-map arguments (validated up to the map's first allocation; nothing computed)
# ---------------------------------------------------------------------------
class _Validated(Exception):
    """Raised where the map would start allocating its grid: the arguments passed every check."""


range_words = st.one_of(quantities, numbers.map(str), st.sampled_from(["1 s", "30000 s", "1 uL", "0.07", "11", "-1"]))
range_nums = st.one_of(st.integers(-2, 50), st.sampled_from([10 ** 5, 10 ** 8, 317, 400]), st.text(max_size=3))
regime_options = st.fixed_dictionaries({}, optional={
    "--periods": st.tuples(range_words, range_words, range_nums),
    "--volumes": st.tuples(range_words, range_words, range_nums),
    "--thickness-ratios": st.tuples(range_words, range_words, range_nums),
    "--width-ratios": st.tuples(range_words, range_words, range_nums),
    "--refine-levels": st.one_of(st.integers(-3, 40), st.text(max_size=3)),
    "--count": st.one_of(st.integers(-2, 12), st.text(max_size=3)),
    "--geometric-count": st.one_of(st.integers(-2, 12), st.text(max_size=3)),
    "--material": st.sampled_from(["pdms33-hexane", "pdms33-hexane-calibrated", "nope", ""]),
    "--geometric-model": st.sampled_from(["fv2d", "fe", "none", "fv9d"]),
    "--temporal-model": st.sampled_from(["fv1d", "fv2d", "x"]),
    "--contact": st.sampled_from(["continuous", "puddle", "bath", "wet"]),
    "--workers": st.one_of(st.integers(-2, 3), st.text(max_size=2)),
    "--temporal-resolution": st.one_of(st.floats(-1, 10), st.text(max_size=3)),
    "--droplet-volume": range_words,
    "--footprint": range_words,
    "--geometric-period": range_words,
    "--set": override_values.map(lambda v: f"material.chi={v}"),
})


def _check_regime_map_arguments(options, tmp_path, capsys, monkeypatch):
    import tracemalloc

    from dropswell.maps import regime_map

    def stop(store_dir, base, periods, volumes, *rest):
        nodes = math.prod(len(tree_axis) for tree_axis in (periods, volumes))
        raise _Validated(nodes)

    monkeypatch.setattr(regime_map, "TemporalStore", stop)
    # the paper's two experiments at the map's material: level-0 solves per material (seconds each), no
    # argument of the map's is checked there
    monkeypatch.setattr(regime_map, "experiment_marks", lambda options, thresholds: ())
    monkeypatch.setattr(regime_map, "experiment_cases", lambda options: {})
    args = ["regime-map", "--out", str(tmp_path / "map"), "--quiet"]
    for key, value in options.items():
        args += [key, *map(str, value)] if isinstance(value, tuple) else [key, str(value)]
    tracemalloc.start()
    try:
        code, out, err = run_cli(args, capsys)
    except _Validated as validated:  # every check passed: the grid within its documented limit
        assert validated.args[0] <= regime_map.MAX_TEMPORAL_POINTS
        code, err = 0, ""
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert_clean_exit(code, err)
    # nothing near the sizes that were refused is ever allocated (the map itself is not built here)
    assert peak < 64 * 2 ** 20, peak


@examples(60)
@given(options=regime_options)
def test_random_regime_map_arguments(options, tmp_path, capsys, monkeypatch):
    _check_regime_map_arguments(options, tmp_path, capsys, monkeypatch)


@pytest.mark.slow
@examples(600)
@given(options=regime_options)
def test_random_regime_map_arguments_slow(options, tmp_path, capsys, monkeypatch):
    _check_regime_map_arguments(options, tmp_path, capsys, monkeypatch)


# ---------------------------------------------------------------------------
# sweep sizes (refused before they are resolved) and the sweep command's arguments
# ---------------------------------------------------------------------------
@st.composite
def sweep_sizes(draw):
    """A grid that is either far over the point limit or tiny (so that an accepted one resolves fast)."""
    big = draw(st.booleans())
    lengths = [draw(st.integers(2, 4)) for _ in range(draw(st.integers(1, 3)))]
    if big:  # one axis long enough that the product of all is over the limit
        k = draw(st.integers(0, len(lengths) - 1))
        others = math.prod(lengths) // lengths[k]
        lengths[k] = draw(st.integers(100_000 // others + 1, 10 ** 7))
    return lengths


def _check_sweep_size(lengths, tmp_path, capsys):
    import time
    import tracemalloc

    keys = ["train.period", "sample.thickness", "train.droplet_volume"]
    ends = {"train.period": ('"5 s"', '"60 s"'), "sample.thickness": ('"1 mm"', '"2 mm"'),
            "train.droplet_volume": ('"5 uL"', '"15 uL"')}
    lines = ['base = "seed-disc"', 'model = "fv1d"', "[sweep]"]
    lines += [f'"{key}" = {{start = {ends[key][0]}, stop = {ends[key][1]}, num = {n}}}' for key, n in zip(keys, lengths)]
    path = tmp_path / "sweep.toml"
    path.write_text("\n".join(lines) + "\n")
    tracemalloc.start()
    started = time.perf_counter()
    try:
        code, out, err = run_cli(["sweep", str(path), "--dry-run", "--json"], capsys)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert_clean_exit(code, err)
    total = math.prod(lengths)
    assert total > 100_000 or total <= 64  # (the strategy's two kinds)
    if total > 100_000:
        assert code == 2 and "grid points" in err
        assert time.perf_counter() - started < 5.0  # refused before any of its cases is built
        assert peak < 16 * 2 ** 20, peak
    else:
        assert code == 0 and json.loads(out)["points"] == total


@examples(40)
@given(lengths=sweep_sizes())
def test_sweep_grid_sizes(lengths, tmp_path, capsys):
    _check_sweep_size(lengths, tmp_path, capsys)


SWEEP_STANDIN = '''
import numpy as np
from hierarchy.results import RunResult


def simulate(case, options=None):
    times = np.array([0.0, case.run.duration])
    u = np.array([0.0, 1e-6])
    r = np.linspace(0.0, case.sample.radius, 3)
    return RunResult(model="standin", model_note="", case=case, times=times, center_displacement=u,
                     max_displacement=u, absorbed_volume=u, puddle_volume=np.zeros(2), wet=np.ones(2),
                     profiles={case.run.duration: (r, case.sample.thickness + 0 * r)}, final_mean_J=1.0,
                     final_min_J=1.0, final_max_J=1.0, train_end_max_displacement=0.0, temporal_regime="matched",
                     shape="uniform", wall_time_s=0.0, compile_time_s=0.0, steps=1,
                     diagnostics={"inflow_volume_m3": 0.0})
'''
sweep_arguments = st.fixed_dictionaries({}, optional={
    "--workers": st.one_of(st.sampled_from(["1", "0", "-1", "x", "1.5"]), st.text(max_size=2)),
    "--executor": st.sampled_from(["local", "bogus"]),
    "--retry-failed": st.just(None),
    "--plot": st.just(None),
    "--band-axis": st.sampled_from(["train.period", "sample.thickness", "nope", ""]),
    "--dry-run": st.just(None),
    "--quiet": st.just(None),
    "--out": st.sampled_from(["store", "a-file", "a-file/below", ""]),
    "--allow-model": st.sampled_from(["{standin}", "os:system", "nope:fn", "{standin}x"]),
})


@pytest.fixture(scope="module")
def sweep_standin(tmp_path_factory):
    folder = tmp_path_factory.mktemp("standin")
    name = f"fuzz_standin_{folder.name[-8:].replace('-', '_')}"
    (folder / f"{name}.py").write_text(SWEEP_STANDIN)
    (folder / "s.toml").write_text(f'base = "seed-disc"\nmodel = "{name}:simulate"\n[sweep]\n'
                                   '"train.period" = ["5 s", "10 s"]\n')
    (folder / "a-file").write_text("not a directory")
    return folder, f"{name}:simulate"


def _check_sweep_arguments(arguments, folder, model, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(folder))
    args = ["sweep", str(folder / "s.toml"), "--json"]
    for key, value in arguments.items():
        if value is None:
            args.append(key)
        elif key == "--out":
            args += [key, str(folder / value) if value else ""]
        else:
            args += [key, value.replace("{standin}", model)]  # not str.format: generated text may hold braces
    if "--workers" not in arguments:
        args += ["--workers", "1"]  # (a pool of processes per example is not what is tested)
    code, out, err = run_cli(args, capsys)
    assert_clean_exit(code, err)
    if code == 0:
        result = json.loads(out)
        assert result["points"] == 2
        assert arguments.get("--allow-model") == "{standin}"  # nothing else may run the file's model


@examples(60)
@given(arguments=sweep_arguments)
@example(arguments={"--workers": "{"})  # the harness's own substitution once failed on a brace
def test_random_sweep_arguments(arguments, sweep_standin, capsys, monkeypatch):
    _check_sweep_arguments(arguments, *sweep_standin, capsys, monkeypatch)


# ---------------------------------------------------------------------------
# the API's load_case
# ---------------------------------------------------------------------------
api_overrides = st.one_of(
    st.none(), st.text(max_size=20), st.integers(), st.binary(max_size=8),
    st.builds(lambda k, v: f"{k}={v}", override_keys, override_values),
    st.lists(st.one_of(st.builds(lambda k, v: f"{k}={v}", override_keys, override_values), st.integers(),
                       st.none()), max_size=3),
    st.tuples(st.builds(lambda v: f"train.count={v}", st.integers(-2, 5))),
    st.dictionaries(st.text(max_size=5), st.text(max_size=5), max_size=2),
)
api_changes = st.dictionaries(
    st.one_of(st.sampled_from(["train.count", "sample.thickness", "material.chi", "run.duration", "train.contact",
                               "sample", "nope", "train.nope", "material.preset"]), st.text("abc.", max_size=6)),
    st.one_of(leaves, st.lists(leaves, max_size=2)), max_size=2)


def _check_load_case(source, overrides, material, changes):
    import dropswell as ds
    from hierarchy.case import Case
    from hierarchy.errors import InputError

    try:
        case = ds.load_case(source, material=material, overrides=overrides, **changes)
    except InputError as error:
        assert str(error) and "\n" not in str(error)
        return
    assert isinstance(case, Case)


LOAD_CASE_ARGUMENTS = dict(
    source=st.sampled_from(["seed-disc", "case-ii", "nope", "missing.toml", ""]), overrides=api_overrides,
    material=st.one_of(st.none(), st.sampled_from(["pdms33-hexane-calibrated", "nope", ""]), st.integers()),
    changes=api_changes)


@examples(100)
@given(**LOAD_CASE_ARGUMENTS)
@example(source="seed-disc", overrides="\n", material=None, changes={})  # its message was two lines
def test_random_load_case_calls_return_a_case_or_raise_input_error(source, overrides, material, changes):
    _check_load_case(source, overrides, material, changes)


@pytest.mark.slow
@examples(1000)
@given(**LOAD_CASE_ARGUMENTS)
def test_random_load_case_calls_slow(source, overrides, material, changes):
    _check_load_case(source, overrides, material, changes)
