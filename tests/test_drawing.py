"""The figures of `dropswell run` drawn by a child process (dropswell.drawing):
the same files as in the main process, byte for byte, and never lost when the
child cannot write them."""

import subprocess
import sys
import tempfile

import pytest

from dropswell import drawing, runner
from dropswell.outputs import write_figures
from dropswell.safe_io import OutputPathError
from hierarchy.case import load_case

SHORT = ["train.count=2", "run.duration=40 s", 'run.output_times=["20 s", "40 s"]']
NO_IDLE_CORE = drawing._no_idle_core  # the rule itself, before the fixture below replaces it


@pytest.fixture(autouse=True)
def idle_core(monkeypatch):
    """The child is started whatever the load of the machine running the tests."""
    monkeypatch.setattr(drawing, "_no_idle_core", lambda: False)


@pytest.fixture(scope="module")
def fv2d_result():
    # fv2d: the larger result (fields, 2-D profiles) to pickle to the child
    return runner.simulate(load_case("seed-disc", SHORT), "fv2d")


def _files(directory):
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def test_the_child_writes_the_files_the_main_process_writes(fv2d_result, tmp_path):
    # Agg rasterises deterministically and the PNG has no time stamp: the same
    # function on the same result gives the same bytes in either process
    write_figures(fv2d_result, tmp_path / "here")
    with drawing.DrawingProcess.start() as child:
        child.begin(fv2d_result, tmp_path / "child")()
    assert child.used_child, child.child_error
    here, there = _files(tmp_path / "here"), _files(tmp_path / "child")
    assert sorted(there) == ["profiles.png", "timeseries.png"]
    assert there == here


def _failing_child(stderr):
    code = "import sys; sys.stdin.buffer.read(); sys.stderr.write('no fonts here'); sys.exit(1)"
    return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            stderr=stderr)


def test_a_failing_child_leaves_the_files_to_the_main_process(fv2d_result, tmp_path):
    stderr = tempfile.TemporaryFile()
    process = drawing.DrawingProcess(_failing_child(stderr), stderr)
    process.begin(fv2d_result, tmp_path)()
    assert not process.used_child and "no fonts here" in process.child_error
    assert sorted(_files(tmp_path)) == ["profiles.png", "timeseries.png"]


def test_an_unwritable_directory_is_reported_by_the_main_process(fv2d_result, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with drawing.DrawingProcess.start() as child, pytest.raises(OutputPathError):
        child.begin(fv2d_result, blocker / "out")()
    assert not child.used_child and "OutputPathError" in child.child_error  # the child failed first


def test_an_unused_child_ends_with_the_run_and_writes_nothing(tmp_path):
    with drawing.DrawingProcess.start() as child:
        process = child._process
        assert process is not None and process.poll() is None
    assert process.returncode is not None  # ended, not left behind
    assert list(tmp_path.iterdir()) == []


def test_the_variable_turns_the_child_off(fv2d_result, tmp_path, monkeypatch):
    monkeypatch.setenv(drawing.IN_PROCESS_VARIABLE, "1")
    with drawing.DrawingProcess.start() as child:
        assert child._process is None
        child.begin(fv2d_result, tmp_path)()
    assert not child.used_child and (tmp_path / "timeseries.png").is_file()


def test_dropswell_run_writes_every_file_with_the_child(tmp_path, monkeypatch):
    used = []
    begin = drawing.DrawingProcess.begin

    def recording(self, result, out_dir):
        finish = begin(self, result, out_dir)

        def recorded():
            finish()
            used.append(self.used_child)

        return recorded

    monkeypatch.setattr(drawing.DrawingProcess, "begin", recording)
    from dropswell.cli import main

    assert main(["run", "seed-disc", "--model", "fv1d", "--out", str(tmp_path), "--quiet",
                 *[arg for item in SHORT for arg in ("--set", item)]]) == 0
    assert used == [True]
    assert {"summary.json", "timeseries.csv", "profiles.csv", "timeseries.png", "profiles.png"} <= set(_files(tmp_path))


def test_no_child_without_an_idle_core(monkeypatch):
    # two halves on one busy core only add the child's start-up to the run
    monkeypatch.setattr(drawing.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert NO_IDLE_CORE()
    monkeypatch.setattr(drawing.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    monkeypatch.setattr(drawing, "_busy_cores", lambda: 3)
    assert NO_IDLE_CORE()  # four cores, three kept busy by others: the run needs the fourth
    monkeypatch.setattr(drawing, "_busy_cores", lambda: 2)
    assert not NO_IDLE_CORE()


def test_the_busy_core_count_reads_the_running_tasks(monkeypatch, tmp_path):
    loadavg = tmp_path / "loadavg"
    loadavg.write_text("1.50 1.20 1.00 3/412 12345\n")  # three runnable, this process one of them
    real_path = drawing.Path
    monkeypatch.setattr(drawing, "Path", lambda name: loadavg if name == "/proc/loadavg" else real_path(name))
    assert drawing._busy_cores() == 2
    monkeypatch.setattr(drawing, "_no_idle_core", lambda: True)
    with drawing.DrawingProcess.start() as child:
        assert child._process is None


def test_a_child_with_a_result_finishes_when_the_run_fails_after_the_hand_over(fv2d_result, tmp_path):
    # e.g. the CSV could not be written after the result went to the child: the
    # context's end waits for the figures instead of killing the child mid-file
    with pytest.raises(RuntimeError), drawing.DrawingProcess.start() as child:
        child.begin(fv2d_result, tmp_path)
        raise RuntimeError("the CSV could not be written")
    assert child.child_error == ""
    assert sorted(_files(tmp_path)) == ["profiles.png", "timeseries.png"]  # complete, no .tmp- left
