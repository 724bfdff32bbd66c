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
``equilibrium``, ``sweep --dry-run``, ``compare --no-figures``); the slow
suite runs ten times as many.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dropswell.cli import main
from hierarchy.case import _KNOWN_KEYS, TOP_LEVEL_KEYS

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
KEY_WORDS = sorted({k for keys in _KNOWN_KEYS.values() for k in keys} | set(TOP_LEVEL_KEYS))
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
            table[draw(st.sampled_from(sorted(_KNOWN_KEYS[section])))] = draw(values)
        elif kind == "delete" and table:
            table.pop(draw(st.sampled_from(sorted(table))))
        elif kind == "unknown":
            key = draw(unknown_keys)
            if key not in _KNOWN_KEYS[section]:
                table[key] = draw(values)
        elif kind in ("unknown-section", "unknown-top"):
            key = draw(unknown_keys)
            if key not in TOP_LEVEL_KEYS:
                raw[key] = {"count": 3} if kind == "unknown-section" else draw(leaves)
    unknown = [k for k in raw if k not in TOP_LEVEL_KEYS]  # what is left after all the mutations
    unknown += [f"{s}.{k}" for s in SECTIONS if isinstance(raw.get(s), dict) for k in raw[s] if k not in _KNOWN_KEYS[s]]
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
        if section in _KNOWN_KEYS and name and "." not in name and name not in _KNOWN_KEYS[section]:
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
