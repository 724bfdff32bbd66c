"""`dropswell run`: files, columns, rows, exit statuses, checkpoints."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dropswell.run import runner
from dropswell.cli import main
from hierarchy.case import read_case
from hierarchy.errors import SolverError

SUMMARY_KEYS = {
    "model", "model_note", "case", "temporal_regime", "geometric_case", "timescales", "shape",
    "center_displacement_m", "max_displacement_m", "dispensed_volume_m3", "absorbed_volume_m3",
    "puddle_volume_m3", "mass_balance_error", "final_mean_J", "final_min_J", "final_max_J",
    "train_end_max_displacement_m", "wall_time_s", "compile_time_s", "steps",
}


@pytest.fixture(scope="module")
def puddle_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    proc = subprocess.run(
        [sys.executable, "-m", "dropswell.cli", "run", "seed-disc", "--model", "fv1d", "--out", str(out),
         "--set", "train.contact=puddle", "--set", "train.count=6", "--set", "run.duration=3 min",
         "--set", 'run.output_times=["30 s", "1 min", "3 min"]', "--json"],
        capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_run_writes_the_contract_files(puddle_run):
    out, printed = puddle_run
    for name in ("summary.json", "timeseries.csv", "profiles.csv", "timeseries.png", "profiles.png"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["case"]["sample"]["thickness"] == pytest.approx(1e-3)  # inputs in SI
    assert summary["dispensed_volume_m3"] == pytest.approx(6e-8)
    assert summary["mass_balance_error"] < 1e-9
    assert summary["absorbed_volume_m3"] + summary["puddle_volume_m3"] == pytest.approx(6e-8, rel=1e-9)
    assert printed["out"] == str(out)


def test_timeseries_has_a_row_at_every_arrival_and_output_time(puddle_run):
    out, _ = puddle_run
    with open(out / "timeseries.csv") as handle:
        rows = list(csv.DictReader(handle))
    # the contract's columns first and in order; extensions (post_instability) after them
    assert list(rows[0])[:6] == ["time_s", "center_displacement_m", "max_displacement_m", "absorbed_volume_m3",
                                 "puddle_volume_m3", "wet"]
    times = np.array([float(r["time_s"]) for r in rows])
    for t in [15.0 * k for k in range(6)] + [30.0, 60.0, 180.0]:
        assert np.min(np.abs(times - t)) < 1e-9, t
    assert np.all(np.diff(times) >= 0)
    with open(out / "profiles.csv") as handle:
        profile_rows = list(csv.DictReader(handle))
    assert list(profile_rows[0]) == ["time_s", "r_m", "z_m"]
    assert {float(r["time_s"]) for r in profile_rows} == {30.0, 60.0, 180.0}


def _failing_model(case, options):
    from reduced import fv1d

    partial = fv1d.solve(case)
    partial.completed = False
    raise SolverError("Newton did not converge after 8 step cuts", time_reached=42.0, state=partial)


def test_solver_failure_exits_3_and_keeps_the_last_state(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(runner.MODELS, "fv1d", _failing_model)
    code = main(["run", "seed-disc", "--model", "fv1d", "--set", "run.duration=1 min",
                 "--set", 'run.output_times=["1 min"]', "--out", str(tmp_path), "--quiet"])
    assert code == 3
    err = capsys.readouterr().err
    assert "Newton did not converge" in err and "42" in err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["completed"] is False and "failure" in summary


def test_resume_refuses_a_checkpoint_of_another_case(tmp_path, capsys):
    import pickle

    (tmp_path / runner.CHECKPOINT).write_bytes(pickle.dumps({"key": "not-this-case", "state": None}))
    code = main(["run", "seed-disc", "--model", "fv1d", "--out", str(tmp_path), "--resume", "--quiet"])
    assert code == 2
    assert "--resume" in capsys.readouterr().err


def test_case_hash_changes_with_any_input():
    a = read_case("seed-disc")
    b = read_case("seed-disc", ["material.diffusivity=6.2e-9"])
    assert runner.case_hash(a, "fv1d") != runner.case_hash(b, "fv1d")
    assert runner.case_hash(a, "fv1d") != runner.case_hash(a, "fe")
    assert runner.case_hash(a, "fv1d") == runner.case_hash(read_case("seed-disc"), "fv1d")


def test_unknown_model_is_bad_input(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "seed-disc", "--model", "magic"])
    assert exit_info.value.code == 2


def test_fv2d_fields_open_as_an_xdmf_time_series(tmp_path, monkeypatch):
    import meshio

    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    out = tmp_path / "out"
    code = main(["run", "seed-disc", "--model", "fv2d", "--out", str(out), "--quiet",
                 "--set", "run.duration=1 min", "--set", 'run.output_times=["30 s", "1 min"]', "--set", "train.count=4"])
    assert code == 0
    assert (out / "fields.h5").exists() and not list(work.iterdir())  # heavy data beside the .xdmf, CWD untouched
    with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
        points, cells = reader.read_points_cells()
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
        _, point_data, _ = reader.read_data(reader.num_steps - 1)
    assert times == pytest.approx([30.0, 60.0])
    assert {"displacement", "J", "mu", "solvent_fraction"} <= set(point_data)
    assert point_data["J"].min() >= 1.003 - 1e-9


# ---- start-up: what one command imports (benchmarks/NOTES.md, "Start-up of one run") ----

_IMPORT_PROBE = r"""
import json, sys
from dropswell.cli import build_parser, command_named
build_parser(only=command_named(["run", "seed-disc"])).parse_args(["run", "seed-disc"])
parsed = sorted(sys.modules)
from hierarchy.case import read_case
from hierarchy.classify import classify
from reduced.fv1d import solve  # noqa: F401 (the model module, without solving)
level0 = classify(read_case("seed-disc", []))
print(json.dumps({"parsed": parsed, "level0": sorted(sys.modules), "result": level0}))
"""
# what the command line and a level-0 classification with warm caches must not
# import: the root finder and integrator (hierarchy.disk_cache holds their results),
# pint (hierarchy.units keeps its conversions), the file libraries (imported where
# files are written)
NOT_BEFORE_FILES = ("scipy.optimize", "scipy.integrate", "pint", "matplotlib", "meshio", "h5py")


def _probe_imports():
    proc = subprocess.run([sys.executable, "-c", _IMPORT_PROBE], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_the_run_path_imports_no_solver_or_plotting_library_it_does_not_use():
    """A fresh process (the session's cache directory, warmed by the first probe)
    that parses `run`, loads the case, classifies it and imports the model
    module has none of NOT_BEFORE_FILES in sys.modules: asserted on the module
    table, not on time."""
    cold = _probe_imports()  # fills the level-0 and unit caches if this session has not yet
    warm = _probe_imports()
    for name in NOT_BEFORE_FILES:
        assert name not in warm["parsed"], f"parsing `run` imported {name}"
        assert name not in warm["level0"], f"level 0 with warm caches imported {name}"
    # the parser of one command does not build the others (their arguments import their libraries)
    assert "dropswell.maps.regime_map" not in warm["parsed"]
    # the cached level 0 is the computed one, number for number (JSON of exact floats)
    assert warm["result"] == cold["result"]


def test_figures_are_written_after_the_result_with_fixed_margins(tmp_path):
    """The run's PNGs come from one Agg draw without a layout engine
    (dropswell.run.figures.save_figure); the file is a PNG of the figure's size at 110 dpi."""
    from PIL import Image

    from dropswell.run.figures import plot_run

    case = read_case("seed-disc", ["train.count=2", "run.duration=40 s", 'run.output_times=["20 s", "40 s"]'])
    written = plot_run(runner.MODELS["fv1d"](case), tmp_path)
    assert [p.name for p in written] == ["timeseries.png", "profiles.png"]
    with Image.open(tmp_path / "timeseries.png") as image:
        # 7 x 5.5 in at 110 dpi (rounded as matplotlib does): the size savefig gave
        assert image.size == (770, 605)
        assert image.info["dpi"] == pytest.approx((110, 110), abs=0.01)


SHORT_FV1D = ["run", "seed-disc", "--model", "fv1d", "--quiet", "--set", "train.count=2", "--set", "run.duration=20 s",
              "--set", 'run.output_times=["20 s"]']


def test_no_figures_writes_none_and_removes_an_earlier_runs(tmp_path):
    """``run --no-figures``: no PNG written, an earlier run's PNGs removed, summary.json lists no figure."""
    out = tmp_path / "run"
    assert main([*SHORT_FV1D, "--out", str(out)]) == 0
    assert (out / "timeseries.png").is_file() and (out / "profiles.png").is_file()
    assert main([*SHORT_FV1D, "--out", str(out), "--no-figures"]) == 0
    assert not list(out.glob("*.png"))
    files = json.loads((out / "summary.json").read_text())["files"]
    assert "timeseries.csv" in files and not [name for name in files if name.endswith(".png")]


def test_python_m_dropswell_under_a_profiler_writes_its_profile(tmp_path):
    """``run`` ends without the interpreter's teardown, except under a profiler or tracer: ``python -m
    cProfile -m dropswell run ...`` must write its statistics (before, the fast exit skipped them)."""
    stats = tmp_path / "run.prof"
    proc = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(stats), "-m", "dropswell", *SHORT_FV1D,
                           "--no-figures", "--out", str(tmp_path / "run")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "run" / "summary.json").is_file()
    import pstats

    # the profile holds the run: the level-1 model's solve among its functions
    names = {(Path(file).name, name) for file, _, name in pstats.Stats(str(stats)).stats}
    assert ("fv1d.py", "solve") in names
