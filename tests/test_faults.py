"""Fault injection: the environment around a run (docs/interface.md, "Environment").

An unusable home or cache directory (a file in its place, read-only, or a write
that fails), an output directory that is read-only or full, signals at random
instants of a run and of a sweep, and two runs or sweeps racing on one
directory. Each test names the commit where it failed before the fix (the
branch point 17db64f) and how.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import pytest

from dropswell.cli import main

sys.path.insert(0, os.path.dirname(__file__))
from cli_checks import STANDIN_MODEL, run_main  # noqa: E402
from hierarchy import disk_cache, equilibrium, sorption, units
from hierarchy.disk_cache import CACHE_ENV

ROOT = Path(disk_cache.__file__).resolve().parents[1]  # the tree under test
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _fresh_process_caches():
    """What a new process would have: no pint registry, no level-0 numbers, no probed directories."""
    units.registry.cache_clear()
    equilibrium._equilibrium_swelling.cache_clear()
    sorption._cached_numbers.cache_clear()
    if hasattr(disk_cache, "usable"):  # (not at 17db64f: the tests then fail on the behaviour, not here)
        disk_cache.usable.cache_clear()


@pytest.fixture
def fresh_caches():
    _fresh_process_caches()
    yield
    _fresh_process_caches()


def refuse_under(folder: Path, code: int, monkeypatch) -> None:
    """``os.open`` for writing and ``os.mkdir`` fail with ``code`` below ``folder`` (what a read-only
    mount, a full disk or a quota does; reading still works)."""
    real_open, real_mkdir = os.open, os.mkdir
    inside = str(folder) + os.sep

    def below(path, itself=False) -> bool:
        path = os.path.abspath(os.fspath(path))
        return path.startswith(inside) or (itself and path == str(folder))

    def refusing_open(path, flags, *args, **kwargs):
        # the folder itself too: tempfile opens the directory with O_TMPFILE
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and below(path, itself=True):
            raise OSError(code, os.strerror(code), os.fspath(path))
        return real_open(path, flags, *args, **kwargs)

    def refusing_mkdir(path, *args, **kwargs):
        if below(path):
            raise OSError(code, os.strerror(code), os.fspath(path))
        return real_mkdir(path, *args, **kwargs)

    def refusing(real):
        def call(path, *args, **kwargs):
            if below(path):
                raise OSError(code, os.strerror(code), os.fspath(path))
            return real(path, *args, **kwargs)

        return call

    monkeypatch.setattr(os, "open", refusing_open)
    monkeypatch.setattr(os, "mkdir", refusing_mkdir)
    for name in ("unlink", "remove", "rmdir", "replace", "rename"):
        monkeypatch.setattr(os, name, refusing(getattr(os, name)))
    fail_writes(lambda path: below(path, itself=True), code, monkeypatch)


def fail_writes(match, code: int, monkeypatch) -> None:
    """``open()`` for writing fails with ``code`` for the paths ``match`` accepts (Python's ``open`` does not
    go through ``os.open``)."""
    import builtins
    import io

    real = io.open

    def refusing_io_open(file, mode="r", *args, **kwargs):
        if isinstance(file, (str, bytes, os.PathLike)) and any(c in mode for c in "wax+") and match(file):
            raise OSError(code, os.strerror(code), os.fspath(file))
        return real(file, mode, *args, **kwargs)

    monkeypatch.setattr(io, "open", refusing_io_open)
    monkeypatch.setattr(builtins, "open", refusing_io_open)


def _unusable(kind: str, tmp_path: Path, monkeypatch) -> str:
    """Point the cache at a directory that cannot be used; the path the warning names."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    if kind == "HOME":
        monkeypatch.delenv(CACHE_ENV, raising=False)
        monkeypatch.setenv("HOME", str(blocker))
        return str(blocker / ".cache" / "dropswell")
    if kind == "XDG_CACHE_HOME":
        monkeypatch.delenv(CACHE_ENV, raising=False)
        monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
        return str(blocker / "dropswell")
    if kind == "DROPSWELL_CACHE_DIR":
        monkeypatch.setenv(CACHE_ENV, str(blocker))
        return str(blocker)
    target = tmp_path / "read-only"
    target.mkdir()
    monkeypatch.setenv(CACHE_ENV, str(target))
    if kind == "read-only":
        target.chmod(0o500)
    else:  # "EROFS" / "ENOSPC": every creation under it fails, as on a read-only mount or a full disk
        refuse_under(target, errno.EROFS if kind == "EROFS" else errno.ENOSPC, monkeypatch)
    return str(target)


CACHE_FAULTS = ["HOME", "XDG_CACHE_HOME", "DROPSWELL_CACHE_DIR", "EROFS", "ENOSPC",
                pytest.param("read-only", marks=pytest.mark.skipif(IS_ROOT, reason="root writes to a 0500 directory"))]


COMMANDS = {
    "classify": ["classify", "seed-disc", "--set", "sample.thickness=2.37 mm"],
    "equilibrium": ["equilibrium"],
    "fit-chi": ["fit-chi", "--J-eq", "2.71"],
    # the calibrated material: the published one's skin creases at the wetting, a warning of its own
    "run": ["run", "seed-disc", "--model", "fv1d", "--quiet", "--set", "train.count=2", "--set", "run.duration=60 s",
            "--set", "run.output_times=[]", "--set", "material.preset=pdms33-hexane-calibrated"],
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("fault", CACHE_FAULTS)
def test_commands_run_without_an_unusable_cache_with_one_warning(fault, command, tmp_path, monkeypatch, capsys,
                                                                 fresh_caches):
    """17db64f: NotADirectoryError / PermissionError traceback from pint creating its cache folder (exit 1)."""
    where = _unusable(fault, tmp_path, monkeypatch)
    argv = COMMANDS[command] + (["--out", str(tmp_path / "run")] if command == "run" else [])
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)
    lines = [line for line in captured.err.splitlines() if "warning" in line]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"dropswell {command}: warning: cache directory {where} is not usable")
    # the command's children (sweep and map workers) run without it too: no second warning
    assert os.environ[CACHE_ENV] == ""


def test_load_case_from_python_with_an_unusable_home_warns_once(tmp_path, monkeypatch, fresh_caches):
    """17db64f: ``ds.load_case`` raised NotADirectoryError from pint."""
    import dropswell as ds

    _unusable("HOME", tmp_path, monkeypatch)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        case = ds.load_case("seed-disc", overrides=["sample.thickness=2.41 mm"])
        ds.load_case("seed-disc", overrides=["sample.thickness=2.43 mm"])
    assert case.sample.thickness == pytest.approx(2.41e-3, rel=1e-12)
    assert [w.category.__name__ for w in caught] == ["CacheWarning"]


def test_numba_kernels_load_with_a_read_only_install_and_home(tmp_path):
    """A read-only install (``__pycache__`` not writable: here a file in its place) and an unusable home:
    numba refuses every cached kernel ("cannot cache function ...: no locator available", a RuntimeError
    at import on 17db64f); the package now points numba at a private temporary directory, one warning."""
    install = tmp_path / "install"
    for package in ("hierarchy", "reduced"):
        shutil.copytree(ROOT / package, install / package, ignore=shutil.ignore_patterns("__pycache__"))
        (install / package / "__pycache__").write_text("read-only install")
    home = tmp_path / "home-file"
    home.write_text("")
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    env = {key: value for key, value in os.environ.items() if not key.startswith(("NUMBA_", "XDG_"))}
    env.update(HOME=str(home), PYTHONPATH=str(install), TMPDIR=str(temporary), PYTHONDONTWRITEBYTECODE="1")
    code = "import reduced.fv1d_kernels, reduced.fv2d_kernels, os; print(os.environ['NUMBA_CACHE_DIR'])"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == str(temporary / f"dropswell-numba-{os.getuid()}")
    assert proc.stderr.count("KernelCacheWarning") == 1, proc.stderr


# ---------------------------------------------------------------------------
# output directories: read-only, full, locked
# ---------------------------------------------------------------------------
# the calibrated material: the published one's skin creases at the wetting, a warning the tests do not count
SHORT_RUN = ["--quiet", "--set", "train.count=2", "--set", "run.duration=60 s", "--set", 'run.output_times=["60 s"]',
             "--set", "material.preset=pdms33-hexane-calibrated"]


def _no_model(monkeypatch):
    """Fail the test if a model is asked to solve (the checks must come first)."""
    from dropswell.run import runner

    def refuse(name):
        raise AssertionError(f"the model {name} was looked up before the output directory was checked")

    monkeypatch.setattr(runner, "model_function", refuse)


@pytest.mark.parametrize("older_run", [False, True], ids=["empty", "with-an-older-run"])
@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES, errno.ENOSPC], ids=["EROFS", "EACCES", "ENOSPC"])
def test_an_unwritable_out_directory_is_refused_before_solving(older_run, code, tmp_path, monkeypatch, capsys):
    """17db64f: with an older run inside, a PermissionError traceback from clean_run_directory (exit 1);
    empty, the whole solve ran before exit 2 and its result was lost."""
    out = tmp_path / "out"
    out.mkdir()
    if older_run:
        (out / "summary.json").write_text(json.dumps({"run_key": "another run"}))
        (out / "timeseries.csv").write_text("time_s\n")
    refuse_under(out, code, monkeypatch)
    _no_model(monkeypatch)
    status, stdout, err = run_main(["run", "seed-disc", "--model", "fv2d", "--out", str(out), *SHORT_RUN], capsys)
    assert status == 2 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dropswell run: error: --out") and str(out) in lines[0], err
    assert os.strerror(code) in lines[0]
    assert not older_run or (out / "timeseries.csv").read_text() == "time_s\n"  # nothing removed


def test_a_write_error_while_writing_leaves_no_summary_that_lists_missing_files(tmp_path, monkeypatch, capsys):
    """ENOSPC in the middle of writing the files (after the checks passed): exit 2 with one line; every file
    present is complete, and no summary.json describes files that are not there (17db64f wrote summary.json
    first, ``completed: true``, before the files that then failed)."""
    out = tmp_path / "out"
    with monkeypatch.context() as patch:
        fail_writes(lambda path: "profiles.csv" in os.fspath(path), errno.ENOSPC, patch)
        status, stdout, err = run_main(["run", "seed-disc", "--model", "fv1d", "--out", str(out), *SHORT_RUN],
                                        capsys)
    assert status == 2, err
    assert "No space left on device" in err and len(err.strip().splitlines()) == 1
    assert not (out / "summary.json").exists()
    assert not [p.name for p in out.iterdir() if p.name.startswith(".") and p.name not in (".lock",)]
    check_run_directory(out)


def check_run_directory(out: Path) -> dict | None:
    """Every file of a run that exists is complete and parses; summary.json (if any) lists exactly the
    run files present; no temporary file is left. Returns the summary."""
    import csv

    import meshio
    from matplotlib.image import imread

    from dropswell.run.outputs import RUN_FILES

    present = {p.name for p in out.iterdir()} if out.is_dir() else set()
    leftovers = [name for name in present if name.startswith(".") and name not in (".lock", ".lock.owner")]
    assert not leftovers, leftovers
    for name in present & {"timeseries.csv", "profiles.csv", "thickness_profiles.csv"}:
        with open(out / name, newline="") as handle:
            rows = list(csv.reader(handle))
        assert rows and all(len(row) == len(rows[0]) for row in rows), name
        for row in rows[1:]:
            [float(x) for x in row]
    for name in present & {"timeseries.png", "profiles.png"}:
        assert imread(out / name).ndim == 3, name
    if "fields.xdmf" in present:
        assert "fields.h5" in present
        with meshio.xdmf.TimeSeriesReader(str(out / "fields.xdmf")) as reader:
            reader.read_points_cells()
            for k in range(reader.num_steps):
                reader.read_data(k)
    if "checkpoint.pkl" in present:
        from dropswell.run.safe_io import read_pickle

        assert read_pickle(out / "checkpoint.pkl")["key"]
    if "summary.json" not in present:
        return None
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["files"]) == (present & set(RUN_FILES)) - {"summary.json"}, (summary["files"], present)
    return summary


def test_a_run_directory_is_locked_while_a_run_writes_there(tmp_path, monkeypatch, capsys):
    """17db64f: two runs into one --out both exited 0 and mixed their files; now the second is refused."""
    from dropswell.run.locking import directory_lock

    out = tmp_path / "out"
    out.mkdir()
    with directory_lock(out):
        status, _, err = run_main(["run", "seed-disc", "--model", "fv1d", "--out", str(out), *SHORT_RUN], capsys)
    assert status == 2 and "locked by pid" in err and len(err.strip().splitlines()) == 1
    assert not (out / "summary.json").exists()


def _cli(*args, env=None):
    return subprocess.Popen([sys.executable, "-m", "dropswell.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_for(path: Path, process, timeout=120.0):
    import time as clock

    deadline = clock.monotonic() + timeout
    while not path.exists():
        assert process.poll() is None, process.communicate()
        assert clock.monotonic() < deadline, f"{path} never appeared"
        clock.sleep(0.02)


def test_two_runs_racing_on_one_directory(tmp_path):
    """A level-2 run and a level-1 run into one --out at once (the issue's reproduction): the one that comes
    second is refused with exit 2, the directory holds the first run's files only (17db64f: both 0, mixed)."""
    out = tmp_path / "out"
    first = _cli("run", "seed-disc", "--model", "fv2d", "--out", str(out), "--quiet", "--set", "train.count=4",
                 "--set", "run.duration=80 s", "--set", 'run.output_times=["80 s"]', "--set", "numerics.resolution=0.5")
    _wait_for(out / ".lock.owner", first)
    second = _cli("run", "seed-disc", "--model", "fv1d", "--out", str(out), "--quiet", "--set", "train.count=4",
                  "--set", "run.duration=80 s", "--set", 'run.output_times=["80 s"]')
    err2 = second.communicate(timeout=300)[1]
    err1 = first.communicate(timeout=300)[1]
    assert second.returncode == 2 and "locked by pid" in err2, err2
    assert first.returncode == 0, err1
    summary = check_run_directory(out)
    assert summary["model"] == "fv2d" and "fields.xdmf" in summary["files"]
    assert not (out / "thickness_profiles.csv").exists()  # nothing of the level-1 run


def test_two_sweeps_racing_on_one_store(tmp_path):
    """Two sweeps into one store at once: the second is refused (exit 2), the first completes."""
    module = tmp_path / "standin_race.py"
    module.write_text(textwrap.dedent(RACE_MODEL))
    sweep = tmp_path / "race.toml"
    sweep.write_text('base = "seed-disc"\nmodel = "standin_race:simulate"\n[sweep]\n"train.period" = ["5 s", "10 s"]\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]), STANDIN_DELAY="1.0")
    args = ("sweep", str(sweep), "--out", str(tmp_path / "store"), "--workers", "1", "--quiet",
            "--allow-model", "standin_race:simulate")
    first = _cli(*args, env=env)
    _wait_for(tmp_path / "store" / ".lock.owner", first)
    second = _cli(*args, env=env)
    err2 = second.communicate(timeout=120)[1]
    err1 = first.communicate(timeout=120)[1]
    assert second.returncode == 2 and "locked by pid" in err2, err2
    assert first.returncode == 0, err1
    assert len(list((tmp_path / "store" / "points").glob("*.json"))) == 2


RACE_MODEL = STANDIN_MODEL  # (its delay from STANDIN_DELAY)


def test_a_killed_runs_temporary_files_are_removed_by_the_next_run(tmp_path, capsys):
    """17db64f: SIGTERM (or SIGKILL) left an empty .tmp-XXXX/ that later runs never removed."""
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    (out / ".tmp-abcd1234").mkdir()  # an older version's name: no process named, empty
    (out / f".tmp-{dead}-xyz").mkdir()
    (out / f".tmp-{dead}-xyz" / "fields.h5").write_bytes(b"half")
    (out / f".summary.json.{dead}.tmp").write_text("{")
    live = out / f".tmp-{os.getpid()}-live"  # a writer that is still running: left alone
    live.mkdir()
    status, _, err = run_main(["run", "seed-disc", "--model", "fv1d", "--out", str(out), *SHORT_RUN], capsys)
    assert status == 0, err
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".lock", live.name]


# ---------------------------------------------------------------------------
# SIGINT and SIGTERM at random instants of a run and of a sweep
# ---------------------------------------------------------------------------
SIGNAL_RUN = ["run", "seed-disc", "--model", "fv2d", "--quiet", "--set", "train.count=6", "--set", "run.duration=120 s",
              "--set", 'run.output_times=["40 s", "80 s", "120 s"]', "--set", "numerics.resolution=0.5", "--json"]
FINAL_KEYS = ("absorbed_volume_m3", "center_displacement_m", "max_displacement_m", "final_mean_J")


def _signal_instants(count: int, seed: int, span: float):
    """``count`` (instant, signal) pairs, seeded: the same every time (no flaky test). From 0.3 s on:
    the interpreter's own start-up (~0.15 s here, before any code of this program runs and can handle
    a signal) is outside what the program can answer for."""
    import random
    import signal

    rng = random.Random(seed)
    return [(rng.uniform(0.3, span), (signal.SIGINT, signal.SIGTERM)[k % 2]) for k in range(count)]


def _interrupt(args, instant, number, env=None):
    import time as clock

    process = _cli(*args, env=env)
    clock.sleep(instant)
    if process.poll() is None:
        process.send_signal(number)
    out, err = process.communicate(timeout=300)
    return process.returncode, out, err


def _timed(args, env=None):
    import time as clock

    started = clock.monotonic()
    process = _cli(*args, env=env)
    out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err
    return json.loads(out), clock.monotonic() - started


def check_signals_on_runs(tmp_path, count, seed):
    reference, span = _timed([*SIGNAL_RUN, "--out", str(tmp_path / "reference")])
    for k, (instant, number) in enumerate(_signal_instants(count, seed, 1.1 * span)):
        out = tmp_path / f"run-{k}"
        status, stdout, err = _interrupt([*SIGNAL_RUN, "--out", str(out)], instant, number)
        name = "SIGINT" if number == 2 else "SIGTERM"
        assert "Traceback" not in err, err
        assert status in (0, 128 + number), (instant, name, status, err)
        summary = check_run_directory(out)
        if status != 0 and summary is not None:  # stopped with its last good state written
            assert summary["completed"] is False and summary["interrupted"] == name
            assert "checkpoint.pkl" in summary["files"]
        resumed, _ = _timed([*SIGNAL_RUN, "--out", str(out), "--resume"])
        final = check_run_directory(out)
        assert final["completed"] is True and "checkpoint.pkl" not in final["files"]
        for key in FINAL_KEYS:
            # a run continued from a stop between two output times starts that segment without the
            # stage predictor's history: the same solution to the Newton tolerance (stages stop within
            # 1e-10 of it), measured <= 3e-9 relative here
            assert resumed[key] == pytest.approx(reference[key], rel=1e-7), (k, instant, name, key)


def test_sigint_and_sigterm_at_random_instants_of_a_run(tmp_path):
    """17db64f: SIGTERM ended the process at once (an empty .tmp-XXXX/ left), SIGINT after summary.json
    said ``completed: true`` before fields and figures existed; neither left a checkpoint of a short run."""
    check_signals_on_runs(tmp_path, count=4, seed=27)


@pytest.mark.slow
def test_sigint_and_sigterm_at_twenty_random_instants_of_a_run(tmp_path):
    check_signals_on_runs(tmp_path, count=20, seed=2027)


def check_signals_on_sweeps(tmp_path, count, seed):
    (tmp_path / "standin_signals.py").write_text(textwrap.dedent(RACE_MODEL))
    sweep = tmp_path / "signals.toml"
    sweep.write_text('base = "seed-disc"\nmodel = "standin_signals:simulate"\n[sweep]\n'
                     '"train.period" = ["5 s", "10 s", "20 s", "40 s", "80 s", "160 s"]\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)]), STANDIN_DELAY="0.3")
    args = ["sweep", str(sweep), "--workers", "2", "--quiet", "--allow-model", "standin_signals:simulate", "--json"]
    import xarray as xr

    from dropswell.sweeps import TIMING_VARIABLES, open_dataset

    _, span = _timed([*args, "--out", str(tmp_path / "reference")], env=env)
    reference = open_dataset(tmp_path / "reference" / "signals.nc").drop_vars(list(TIMING_VARIABLES), errors="ignore")
    for k, (instant, number) in enumerate(_signal_instants(count, seed, 1.1 * span)):
        store = tmp_path / f"store-{k}"
        status, _, err = _interrupt([*args, "--out", str(store)], instant, number, env=env)
        assert "Traceback" not in err, err
        assert status in (0, 128 + number), (instant, status, err)
        leftovers = [p for p in store.rglob(".*") if p.name not in (".lock", ".lock.owner")] if store.exists() else []
        assert not leftovers, leftovers
        for point in (store / "points").glob("*.json") if store.exists() else ():
            assert json.loads(point.read_text())["status"] == "ok"
        if (store / "signals.json").exists():
            json.loads((store / "signals.json").read_text())
        if (store / "signals.nc").exists():
            open_dataset(store / "signals.nc")
        result, _ = _timed([*args, "--out", str(store)], env=env)
        assert result["points"] == 6 and result["failed"] == 0
        resumed = open_dataset(store / "signals.nc").drop_vars(list(TIMING_VARIABLES), errors="ignore")
        xr.testing.assert_identical(resumed, reference)


def test_sigint_and_sigterm_at_random_instants_of_a_sweep(tmp_path):
    check_signals_on_sweeps(tmp_path, count=4, seed=72)


@pytest.mark.slow
def test_sigint_and_sigterm_at_twenty_random_instants_of_a_sweep(tmp_path):
    check_signals_on_sweeps(tmp_path, count=20, seed=7227)


# ---------------------------------------------------------------------------
# checkpoints: an interrupted FE run keeps one, --resume says when there is none, a checkpoint is data
# ---------------------------------------------------------------------------
def test_an_fe_run_stopped_with_ctrl_c_keeps_a_checkpoint_and_resumes(tmp_path):
    """17db64f: Ctrl-C before the FE's first 30 s checkpoint interval left no checkpoint.pkl (docs/interface.md
    promised one); now the stop is taken at the next accepted step, which is saved."""
    import signal

    out = tmp_path / "fe"
    args = ["run", "seed-disc", "--model", "fe", "--out", str(out), "--set", "numerics.resolution=0.3",
            "--set", "numerics.time_tolerance=1e-6", "--set", "train.count=3", "--set", "run.duration=60 s",
            "--set", 'run.output_times=["60 s"]']
    # the tight tolerance makes the run last ~10 s, so that the first progress line off a terminal (after
    # dropswell.run.progress.DEFAULT_INTERVAL_S = 5 s) comes before its end (at t = 0.25 s of 60 s on an idle core;
    # at the default tolerance the whole run takes less than those 5 s)
    process = _cli(*args)
    for line in process.stderr:  # the first progress line: the FE is stepping
        if "simulated" in line:
            break
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=300)
    assert process.returncode == 130, err
    summary = check_run_directory(out)
    assert summary["completed"] is False and summary["interrupted"] == "SIGINT"
    stopped_at = summary["end_time_s"]
    assert 0 < stopped_at < 60
    assert "checkpoint.pkl" in summary["files"]
    resumed = subprocess.run([sys.executable, "-m", "dropswell.cli", *args, "--resume", "--quiet", "--json"],
                             capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    # the checkpoint was there and used: no --resume warning (the published skin's crease warning aside)
    assert "--resume" not in resumed.stderr and "checkpoint" not in resumed.stderr, resumed.stderr
    final = check_run_directory(out)
    assert final["completed"] is True and final["end_time_s"] == 60.0


def test_resume_without_a_checkpoint_says_so(tmp_path, capsys):
    """17db64f: ``run --resume`` without a checkpoint started from zero without a word."""
    out = tmp_path / "out"
    status, _, err = run_main(["run", "seed-disc", "--model", "fv1d", "--out", str(out), "--resume", *SHORT_RUN],
                               capsys)
    assert status == 0
    lines = [line for line in err.splitlines() if "warning" in line]
    assert len(lines) == 1 and "--resume: no checkpoint" in lines[0] and "t = 0" in lines[0]


def test_a_checkpoint_that_names_code_is_refused_without_running_it(tmp_path, capsys):
    """A checkpoint.pkl is a pickle: loading one from someone else could run any function. 17db64f loaded it
    with ``pickle.load`` (this one would have called os.system); now only data is rebuilt, exit 2."""
    import pickle

    out = tmp_path / "out"
    out.mkdir()
    marker = tmp_path / "ran"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    (out / "checkpoint.pkl").write_bytes(pickle.dumps({"key": "k", "state": Evil()}))
    status, _, err = run_main(["run", "seed-disc", "--model", "fv2d", "--out", str(out), "--resume", *SHORT_RUN],
                               capsys)
    assert status == 2 and not marker.exists()
    assert "--resume" in err and "could run code" in err and len(err.strip().splitlines()) == 1


def test_a_regime_map_stopped_by_sigterm_ends_its_workers_and_resumes(tmp_path):
    """The rest of the class (signals): regime-map's pool waited for the blocks in flight (its workers ignore
    SIGINT; SIGTERM reaches only the parent); now they are ended, and the store resumes the map."""
    import signal
    import time as clock

    args = ["regime-map", "--out", str(tmp_path / "map"), "--geometric-model", "none", "--workers", "2",
            "--periods", "1 s", "3000 s", "24", "--volumes", "1 uL", "100 uL", "24"]
    process = _cli(*args)
    assert process.stderr.readline().startswith("dropswell regime-map: started")
    clock.sleep(1.0)
    process.send_signal(signal.SIGTERM)
    stopped = clock.monotonic()
    _, err = process.communicate(timeout=120)
    assert process.returncode == 143 and "interrupted (SIGTERM)" in err, err
    assert clock.monotonic() - stopped < 10.0  # not the blocks in flight (a block of 256 points takes longer)
    resumed = subprocess.run([sys.executable, "-m", "dropswell.cli", *args, "--json"], capture_output=True, text=True,
                             timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["temporal_points"] == 24 * 24
