"""Sweep machinery: grid construction, unit parsing in axes, bad files, executors, resume.

The runs use a cheap deterministic stand-in model (written into a temporary
module and named as ``"module:function"`` in the sweep file, a documented
extension point) so that the tests check the machinery, not a solver. Its
outputs depend on D, the period and the footprint, so wrongly routed overrides
show up as wrong numbers.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from dropswell.sweeps import (
    TIMING_VARIABLES,
    Store,
    load_sweep,
    make_sweep,
    open_dataset,
    parse_sweep,
    plot_bands,
    run_sweep,
)
from hierarchy.errors import InputError

REPO = Path(__file__).resolve().parents[1]

STANDIN = '''
"""Stand-in model for the sweep tests: closed-form curves, no solver."""
import os, time
import numpy as np
from hierarchy.errors import SolverError
from hierarchy.results import RunResult


def simulate(case, options=None):
    pids = os.environ.get("STANDIN_PIDS")
    if pids:
        with open(pids, "a") as handle:
            handle.write(f"{os.getpid()}\\n")
    log = os.environ.get("STANDIN_LOG")
    if log:
        with open(log, "a") as handle:
            handle.write(f"{case.material.diffusivity!r} {case.train.period!r}\\n")
    delay = float(os.environ.get("STANDIN_DELAY", "0"))
    if delay:
        time.sleep(delay)
    while case.train.period == float(os.environ.get("STANDIN_HOLD_PERIOD", "-1")):
        time.sleep(0.05)  # a point that never finishes: a kill lands while it runs
    if case.train.period == float(os.environ.get("STANDIN_FAIL_PERIOD", "-1")):
        raise SolverError("stand-in refuses this period", time_reached=1.0)
    times = np.unique(np.asarray(list(case.run.output_times) + case.train.arrival_times + [case.run.duration]))
    times = times[times <= case.run.duration]
    area = case.train.footprint_area
    absorbed = np.minimum(0.1 * np.sqrt(case.material.diffusivity * times) * area, case.train.dispensed_volume)
    u = absorbed / area
    r = np.linspace(0.0, case.sample.radius, 6)
    profiles = {t: (r, case.sample.thickness + np.interp(t, times, u) * (1.0 - 0.5 * r / r[-1]))
                for t in case.run.output_times}
    regime = "flooding" if case.train.period < 10 else "quantized"
    return RunResult(
        model="standin", model_note="stand-in", case=case, times=times, center_displacement=u,
        max_displacement=1.5 * u, absorbed_volume=absorbed, puddle_volume=np.zeros_like(times),
        wet=np.ones_like(times), profiles=profiles, final_mean_J=1.0 + u[-1] / case.sample.thickness,
        final_min_J=1.0, final_max_J=2.0, train_end_max_displacement=float(u[-1]),
        temporal_regime=regime, shape="uniform", wall_time_s=0.001, compile_time_s=0.0, steps=len(times),
        diagnostics={"inflow_volume_m3": float(absorbed[-1])},
    )
'''


@pytest.fixture
def standin(tmp_path, monkeypatch):
    """Importable stand-in model; returns its ``module:function`` name and module directory."""
    name = f"standin_{uuid.uuid4().hex[:8]}"
    module_dir = tmp_path / "standin"
    module_dir.mkdir()
    (module_dir / f"{name}.py").write_text(STANDIN)
    monkeypatch.syspath_prepend(str(module_dir))
    for variable in ("STANDIN_LOG", "STANDIN_DELAY", "STANDIN_FAIL_PERIOD", "STANDIN_PIDS", "STANDIN_HOLD_PERIOD"):
        monkeypatch.delenv(variable, raising=False)
    return f"{name}:simulate", module_dir


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def comparable(ds: xr.Dataset) -> xr.Dataset:
    """The dataset without the timing variables (the only run-to-run differences)."""
    return ds.drop_vars([v for v in TIMING_VARIABLES if v in ds])


# ---------------------------------------------------------------------------
# grid construction and units
# ---------------------------------------------------------------------------
def test_grid_is_the_product_of_the_axes_in_file_order(tmp_path, standin):
    model, _ = standin
    sweep = load_sweep(write(tmp_path / "s.toml", f'''
        base = "seed-disc"
        model = "{model}"
        set = ["train.contact=puddle"]
        [sweep]
        "material.diffusivity" = ["2.6e-9 m^2/s", "6.1e-9 m^2/s", "7.0e-9 m^2/s"]
        "train.period" = {{start = "5 s", stop = "60 s", num = 4}}
    '''), allow_models=[model])
    assert [a.key for a in sweep.axes] == ["material.diffusivity", "train.period"]
    assert sweep.shape == (3, 4)
    points = sweep.points()
    assert len(points) == 12
    # C order: the last axis varies fastest
    assert [p.index for p in points[:5]] == [(0, 0), (0, 1), (0, 2), (0, 3), (1, 0)]
    periods = np.linspace(5.0, 60.0, 4)
    for p in points:
        i, j = p.index
        assert p.case.material.diffusivity == pytest.approx([2.6e-9, 6.1e-9, 7.0e-9][i], rel=1e-12)
        assert p.case.train.period == pytest.approx(periods[j], rel=1e-12)
        assert p.case.train.contact == "puddle"  # the base override reaches every point
        assert p.case.sample.thickness == pytest.approx(1e-3)  # untouched base field
    assert len({p.key for p in points}) == 12  # content hashes differ


def test_units_in_axes_are_parsed_to_si(standin):
    model, _ = standin
    sweep = make_sweep("seed-disc", model, {
        "sample.thickness": ["0.5 mm", "12.5 mm", 0.02],  # a bare number is SI
        "train.droplet_volume": {"start": "1 uL", "stop": "100 uL", "num": 3, "spacing": "log"},
        "train.period": ["1 min", "30 s"],
        "train.count": {"start": 2, "stop": 6, "num": 3},
    })
    coords = {a.key: a.coords for a in sweep.axes}
    assert coords["sample.thickness"] == pytest.approx((5e-4, 1.25e-2, 2e-2), rel=1e-12)
    assert coords["train.droplet_volume"] == pytest.approx((1e-9, 1e-8, 1e-7), rel=1e-12)
    assert coords["train.period"] == pytest.approx((60.0, 30.0), rel=1e-12)
    assert coords["train.count"] == (2, 4, 6) and all(isinstance(c, int) for c in coords["train.count"])
    case = sweep.points()[-1].case
    assert case.train.droplet_volume == pytest.approx(1e-7, rel=1e-12) and case.train.count == 6


def test_the_same_resolved_case_has_the_same_key(standin):
    model, _ = standin
    a = make_sweep("seed-disc", model, {"sample.thickness": ["2 mm"]}).points()[0]
    b = make_sweep("seed-disc", model, {"sample.thickness": [0.002]}).points()[0]
    c = make_sweep("seed-disc", model, {"sample.thickness": ["2.001 mm"]}).points()[0]
    assert a.key == b.key != c.key
    with pytest.raises(InputError, match="distinct"):
        make_sweep("seed-disc", model, {"sample.thickness": ["2 mm", 0.002]})


BAD_FILES = {
    "unknown field": ('"material.viscosity" = ["1 Pa*s"]', "sweep.material.viscosity"),
    "unknown section": ('"solver.order" = [1, 2]', "sweep.solver.order"),
    "empty list": ('"train.period" = []', "non-empty"),
    "empty range": ('"train.period" = {start = "5 s", stop = "60 s", num = 0}', "empty"),
    "reversed range": ('"train.period" = {start = "60 s", stop = "5 s", num = 3}', "reversed"),
    "wrong units in a list": ('"train.period" = ["5 mm"]', r"sweep\.train\.period\[0\]"),
    "wrong units in a range": ('"sample.thickness" = {start = "1 s", stop = "2 mm", num = 2}', "sweep.sample.thickness.start"),
    "bad spacing": ('"train.period" = {start = "5 s", stop = "60 s", num = 3, spacing = "cubic"}', "spacing"),
    "range over text": ('"train.contact" = {start = "puddle", stop = "bath", num = 2}', "numeric"),
    "bad range key": ('"train.period" = {start = "5 s", stop = "60 s", number = 3}', "sweep.train.period.number"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_sweep_files_raise_input_error_with_the_reason(tmp_path, name):
    axis, reason = BAD_FILES[name]
    path = write(tmp_path / "bad.toml", f'base = "seed-disc"\nmodel = "fv1d"\n[sweep]\n{axis}\n')
    with pytest.raises(InputError, match=reason):
        load_sweep(path)


def test_bad_top_level_entries_raise_input_error():
    axes = {"train.period": ["5 s"]}
    with pytest.raises(InputError, match="model"):
        parse_sweep({"base": "seed-disc", "model": "fv9d", "sweep": axes})
    with pytest.raises(InputError, match="model"):
        parse_sweep({"base": "seed-disc", "model": "no_such_module_xyz:simulate", "sweep": axes},
                    allow_models=["no_such_module_xyz:simulate"])
    with pytest.raises(InputError, match="^case"):
        parse_sweep({"base": "no-such-preset", "model": "fv1d", "sweep": axes})
    with pytest.raises(InputError, match="^runs"):
        parse_sweep({"base": "seed-disc", "model": "fv1d", "runs": 3, "sweep": axes})
    with pytest.raises(InputError, match="^sweep"):
        parse_sweep({"base": "seed-disc", "model": "fv1d"})


def test_bad_sweep_file_exits_2_with_one_line(tmp_path):
    """Through the real console entry point: exit status 2, one line naming the field, no traceback."""
    path = write(tmp_path / "bad.toml", 'base = "seed-disc"\nmodel = "fv1d"\n[sweep]\n"train.period" = {start = "60 s", stop = "5 s", num = 3}\n')
    proc = subprocess.run([sys.executable, "-m", "dropswell.cli", "sweep", str(path), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "sweep.train.period" in lines[0] and "reversed" in lines[0]
    assert "Traceback" not in proc.stderr


def test_unknown_model_exits_2(tmp_path, capsys):
    from dropswell.cli import main

    path = write(tmp_path / "bad.toml", 'base = "seed-disc"\nmodel = "fv9d"\n[sweep]\n"train.period" = ["5 s"]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "model" in err[0] and "fv1d" in err[0]


# ---------------------------------------------------------------------------
# running: dataset content, executors, failures, resume
# ---------------------------------------------------------------------------
def small_sweep(model, periods=("5 s", "20 s", "60 s")):
    return make_sweep("seed-disc", model, {
        "material.diffusivity": ["2.6e-9 m^2/s", "6.1e-9 m^2/s", "7.0e-9 m^2/s"],
        "train.period": list(periods),
    })


def test_dataset_holds_summaries_series_and_profiles(tmp_path, standin):
    model, _ = standin
    ds, stats = run_sweep(small_sweep(model), tmp_path / "out", workers=1, progress=False)
    assert stats.computed == 9 and stats.reused == 0 and stats.failed == 0
    assert ds.sizes["material.diffusivity"] == 3 and ds.sizes["train.period"] == 3
    assert ds["temporal_regime"].dtype.kind == "U"
    assert list(ds["temporal_regime"].sel({"material.diffusivity": 6.1e-9}).values) == ["flooding", "quantized", "quantized"]
    # a number that the stand-in computes from the point's own D, period and footprint
    point = ds.sel({"material.diffusivity": 2.6e-9, "train.period": 20.0})
    area = np.pi * 5e-3 ** 2
    # the duration rule (docs/interface.md): the 28 droplets every 20 s in full, seed-disc's post-train time is 0
    assert float(point["end_time_s"]) == pytest.approx(28 * 20.0, rel=1e-12)
    expected = min(0.1 * np.sqrt(2.6e-9 * 560.0) * area, 28 * 1e-8)
    assert float(point["absorbed_volume_m3"]) == pytest.approx(expected, rel=1e-12)
    at_420 = min(0.1 * np.sqrt(2.6e-9 * 420.0) * area, 28 * 1e-8)
    assert float(point["series_absorbed_volume_m3"].sel(time=420.0)) == pytest.approx(at_420, rel=1e-12)
    assert float(point["profile_time_s"].isel(output_index=-1)) == pytest.approx(420.0)
    assert float(point["timescales_period_s"]) == pytest.approx(20.0)  # nested summary flattened
    assert str(point["geometric_case"].values) == "v"
    on_disk = open_dataset(tmp_path / "out" / "sweep.nc")
    xr.testing.assert_identical(on_disk, ds)
    assert json.loads(on_disk.attrs["base_case_json"])["sample"]["thickness"] == pytest.approx(1e-3)
    assert on_disk.attrs["software_version"]


def test_local_and_dask_executors_give_identical_datasets(tmp_path, standin):
    """A 2-worker pool of processes, a 2-worker Dask LocalCluster (threads: processes=False,
    for speed; the task graph and result handling are the same as with processes) and a
    serial run give the same dataset, apart from the timing variables."""
    model, _ = standin
    sweep = small_sweep(model)
    serial, _ = run_sweep(sweep, tmp_path / "serial", workers=1, progress=False)
    local, s_local = run_sweep(sweep, tmp_path / "local", workers=2, progress=False)
    dask, s_dask = run_sweep(sweep, tmp_path / "dask", executor="dask", workers=2, progress=False,
                             dask_processes=False)
    assert s_local.computed == s_dask.computed == 9
    xr.testing.assert_identical(comparable(local), comparable(dask))
    xr.testing.assert_identical(comparable(serial), comparable(local))


def test_an_existing_dask_scheduler_is_used_by_address(tmp_path, standin, monkeypatch):
    from distributed import LocalCluster

    import dropswell.sweeps

    model, _ = standin
    sweep = small_sweep(model, periods=("5 s", "20 s"))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        remote, stats = run_sweep(sweep, tmp_path / "remote", scheduler=cluster.scheduler_address, progress=False)
    assert stats.executor == "dask" and stats.computed == 6
    local, _ = run_sweep(sweep, tmp_path / "local", workers=1, progress=False)
    xr.testing.assert_identical(comparable(remote), comparable(local))
    monkeypatch.setattr(dropswell.sweeps.executors, "SCHEDULER_TIMEOUT_S", 2.0)
    with pytest.raises(InputError, match="--scheduler"):
        run_sweep(sweep, tmp_path / "nowhere", scheduler="tcp://127.0.0.1:9", progress=False)


def test_solver_failures_are_recorded_and_not_recomputed(tmp_path, standin, monkeypatch):
    model, _ = standin
    monkeypatch.setenv("STANDIN_FAIL_PERIOD", "20.0")
    sweep = small_sweep(model)
    ds, stats = run_sweep(sweep, tmp_path / "out", workers=1, progress=False)
    status = ds["status"].sel({"train.period": 20.0}).values
    assert list(status) == ["solver_error"] * 3 and stats.failed == 3
    assert np.all(np.isnan(ds["absorbed_volume_m3"].sel({"train.period": 20.0}).values))
    assert "refuses" in str(ds["error"].sel({"train.period": 20.0}).values[0])
    _, again = run_sweep(sweep, tmp_path / "out", workers=1, progress=False)
    assert again.computed == 0 and again.reused == 9
    monkeypatch.delenv("STANDIN_FAIL_PERIOD")
    ds, retried = run_sweep(sweep, tmp_path / "out", workers=1, progress=False, retry_failed=True)
    assert retried.computed == 3 and retried.failed == 0


def test_resume_after_a_kill_recomputes_only_the_unfinished_points(tmp_path, standin, monkeypatch):
    model, module_dir = standin
    sweep_file = write(tmp_path / "s.toml", f'''
        base = "seed-disc"
        model = "{model}"
        [sweep]
        "material.diffusivity" = ["2.6e-9 m^2/s", "6.1e-9 m^2/s"]
        "train.period" = ["5 s", "10 s", "20 s", "40 s"]
    ''')
    out = tmp_path / "killed"
    pid_file = tmp_path / "worker_pids.txt"
    # the two 40 s points never finish in the killed sweep, the other six do (the free worker takes them in
    # turn), so the kill lands mid-way whatever the machine's load (a timed delay raced with the poll below)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(module_dir), str(REPO)]), STANDIN_HOLD_PERIOD="40.0",
               STANDIN_PIDS=str(pid_file))
    code = ("import sys; from dropswell.sweeps import load_sweep, run_sweep; "
            "run_sweep(load_sweep(sys.argv[1], allow_models=[sys.argv[3]]), sys.argv[2], workers=2, progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(sweep_file), str(out), model], env=env, cwd=tmp_path)
    points_dir = out / "points"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if points_dir.exists() and len(list(points_dir.glob("*.json"))) >= 6:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    finished_before = {p.stem for p in points_dir.glob("*.json")}
    assert len(finished_before) == 6, "every point but the two held ones"
    assert not (out / "s.nc").exists()  # the dataset of s.toml (named by the file's stem)
    # the pool's workers leave with their killed parent (no orphans computing or waiting forever)
    worker_pids = {int(line) for line in pid_file.read_text().split()} - {proc.pid}
    assert worker_pids
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(alive(pid) for pid in worker_pids):
        time.sleep(0.1)
    assert not any(alive(pid) for pid in worker_pids)

    log = tmp_path / "calls.log"
    monkeypatch.setenv("STANDIN_LOG", str(log))  # every call of the stand-in leaves a line
    resumed, stats = run_sweep(load_sweep(sweep_file, allow_models=[model]), out, workers=1, progress=False)
    monkeypatch.delenv("STANDIN_LOG")
    assert stats.computed == 8 - len(finished_before) and stats.reused == len(finished_before)
    assert len(log.read_text().splitlines()) == 8 - len(finished_before)
    fresh, _ = run_sweep(load_sweep(sweep_file, allow_models=[model]), tmp_path / "fresh", workers=2, progress=False)
    xr.testing.assert_identical(comparable(resumed), comparable(fresh))
    xr.testing.assert_identical(comparable(open_dataset(out / "s.nc")), comparable(fresh))
    # a third run computes nothing
    _, third = run_sweep(load_sweep(sweep_file, allow_models=[model]), out, workers=1, progress=False)
    assert third.computed == 0


def alive(pid: int) -> bool:
    """Running (not gone, not a zombie waiting to be reaped)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_store_ignores_torn_files(tmp_path):
    store = Store(tmp_path)
    (store.points_dir / "abc.json").write_text('{"status": "ok", "summ')  # as if written by a non-atomic writer
    assert store.load("abc") is None and not store.finished("abc")


def test_band_plots_are_written(tmp_path, standin):
    model, _ = standin
    sweep = make_sweep("seed-disc", model, {"material.diffusivity": ["2.6e-9 m^2/s", "6.1e-9 m^2/s", "7.0e-9 m^2/s"]})
    ds, _ = run_sweep(sweep, tmp_path, workers=1, progress=False)
    paths = plot_bands(ds, tmp_path)
    assert [p.name for p in paths] == ["bands_displacement.png", "bands_profiles.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    two_axes, _ = run_sweep(small_sweep(model), tmp_path / "two", workers=1, progress=False)
    with pytest.raises(InputError, match="band-axis"):
        plot_bands(two_axes, tmp_path / "two")


# ---------------------------------------------------------------------------
# a sweep file is data: it never chooses code to import or run
# ---------------------------------------------------------------------------
TRAP = '''
import os
open(os.environ["TRAP_FILE"], "w").write("imported")


def simulate(case, options=None):
    open(os.environ["TRAP_FILE"], "w").write("called")
'''


@pytest.mark.parametrize("model", ["os:system", "{trap}:simulate"])
def test_a_sweep_file_cannot_import_or_call_a_module(model, tmp_path, monkeypatch, capsys):
    """17db64f: ``model = "package.module:function"`` imported the module while the file was read (and
    ``--dry-run`` exited 0 for ``os:system``); now exit 2 naming --allow-model, nothing imported."""
    from dropswell.cli import main

    name = f"trap_{uuid.uuid4().hex[:8]}"
    (tmp_path / f"{name}.py").write_text(TRAP)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("TRAP_FILE", str(tmp_path / "trap.txt"))
    model = model.format(trap=name)
    path = write(tmp_path / "evil.toml", f'base = "seed-disc"\nmodel = "{model}"\n[sweep]\n"train.period" = ["5 s"]\n')
    for extra in (["--dry-run"], ["--out", str(tmp_path / "o"), "--workers", "1", "--quiet"]):
        assert main(["sweep", str(path), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--allow-model" in err[0] and model in err[0]
    assert name not in sys.modules and not (tmp_path / "trap.txt").exists()
    with pytest.raises(InputError, match="allow-model"):
        load_sweep(path)
    if model.startswith("trap"):  # the explicit opt-in on the command line imports it
        assert main(["sweep", str(path), "--dry-run", "--allow-model", model]) == 0
        assert (tmp_path / "trap.txt").read_text() == "imported"


def test_a_registered_model_runs_by_name(tmp_path, standin, monkeypatch):
    """Installed packages register custom models in the "dropswell.models" entry-point group."""
    from importlib.metadata import EntryPoint

    from dropswell.sweeps import evaluate

    model, _ = standin
    monkeypatch.setattr(evaluate, "registered_models",
                        lambda: {"standin": EntryPoint("standin", model, evaluate.MODEL_ENTRY_POINTS)})
    sweep = load_sweep(write(tmp_path / "s.toml", 'base = "seed-disc"\nmodel = "standin"\n[sweep]\n'
                                                   '"train.period" = ["5 s", "10 s"]\n'))
    ds, stats = run_sweep(sweep, tmp_path / "out", workers=1, progress=False)
    assert stats.computed == 2 and stats.failed == 0
    assert set(ds["status"].values) == {"ok"}
