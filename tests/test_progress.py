"""Progress off a terminal (a pipe): lines at most every interval while the
model reports, and a heartbeat while it is silent."""

import io

import numpy as np

from dropswell.run.progress import ProgressLines, progress_display


class Clock:
    """A clock the test moves: seconds as exact binary fractions (no rounding at the interval's edge)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_lines_are_rate_limited_and_name_the_simulated_time():
    clock, stream = Clock(), io.StringIO()
    with ProgressLines("run x", 100.0, stream, interval_s=5.0, clock=clock, heartbeat=False) as lines:
        for k in range(50):  # a report every 0.5 s for 25 s: a line at 5, 10, 15, 20, 25 s, none between
            clock.now = 0.5 * (k + 1)
            lines.update(2.0 * (k + 1), 100.0)
    text = stream.getvalue().splitlines()
    assert text == [f"run x: t = {t:g} s of 100 s simulated ({t:g} %), {t // 4:.0f} s elapsed"
                    for t in (20.0, 40.0, 60.0, 80.0, 100.0)]


def test_heartbeat_speaks_while_the_model_is_silent():
    clock, stream = Clock(), io.StringIO()
    with ProgressLines("run y", 10.0, stream, interval_s=2.0, clock=clock, heartbeat=False) as lines:
        lines.update(3.0, 10.0)
        clock.now = 1.5
        lines.beat()  # less than the interval since the last line: none
        assert stream.getvalue() == ""
        clock.now = 2.0
        lines.beat()  # the model reported since the last line: a plain line
        lines.beat()  # the line just printed counts: not twice
        clock.now = 4.0
        lines.beat()  # nothing reported for an interval: the heartbeat's note
        clock.now = 6.75
        lines.update(4.0, 10.0)  # a report after the interval: a line without the note
    assert stream.getvalue().splitlines() == [
        "run y: t = 3 s of 10 s simulated (30 %), 2 s elapsed",
        "run y: t = 3 s of 10 s simulated (30 %), 4 s elapsed (still running)",
        "run y: t = 4 s of 10 s simulated (40 %), 7 s elapsed"]


def test_the_heartbeat_thread_prints_without_reports():
    """The thread calls ``beat``: with a clock that jumps a minute per reading, a line comes at its first
    wake-up (every ``interval_s / 4`` = 5 ms); waited for up to 60 s, so a loaded machine cannot fail it."""
    import time

    stream, readings = io.StringIO(), iter(range(0, 10**9, 60))
    with ProgressLines("run w", 10.0, stream, interval_s=0.02, clock=lambda: float(next(readings))):
        deadline = time.monotonic() + 60.0
        while "(still running)" not in stream.getvalue() and time.monotonic() < deadline:
            time.sleep(0.01)
    assert "run w: t = 0 s of 10 s simulated (0 %)" in stream.getvalue()
    assert "(still running)" in stream.getvalue()


def test_a_pipe_gets_lines_and_a_terminal_a_bar():
    class Pipe(io.StringIO):
        def isatty(self):
            return False

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    pipe = Pipe()
    update, close = progress_display("z", 4.0, pipe, interval_s=10.0)
    lines = update.__self__  # the lines of the tests above, on this stream
    close()
    assert isinstance(lines, ProgressLines) and lines.stream is pipe and lines.interval_s == 10.0
    terminal = Terminal()
    update, close = progress_display("z", 4.0, terminal, interval_s=10.0)
    update(1.0, 4.0)
    close()
    assert "z:  25%|" in terminal.getvalue() and "1/4 s simulated" in terminal.getvalue()  # tqdm's bar, not a line
    assert "(25 %)" not in terminal.getvalue()


class Recording(io.StringIO):
    """A stream that keeps only the lines written while ``running`` is set."""

    running = False
    while_running = 0

    def write(self, text):
        if self.running and "(still running)" in text:
            self.while_running += 1
        return super().write(text)


def test_heartbeat_speaks_while_a_compiled_level1_run_holds_the_cpu():
    """The level-1 kernel releases the GIL (nogil), so the heartbeat prints while one long compiled
    call runs (a 40000-droplet train: about a second of kernel, longer under load). The clock jumps a
    second per reading, so every wake-up of the thread (every 12.5 ms) that gets the GIL prints a line:
    held by the kernel, it would get it only in the run's few milliseconds of Python."""
    from hierarchy.case import read_case
    from reduced import fv1d

    case = read_case("seed-disc", ["train.contact=puddle", "train.count=40000", "train.period=2 s"])
    fv1d.solve(read_case("seed-disc", ["train.count=2"]))  # compile (or load the cache) outside the run
    stream, readings = Recording(), iter(range(10**9))
    with ProgressLines("run", case.run.duration, stream, interval_s=0.05, clock=lambda: float(next(readings))):
        stream.running = True
        fv1d.solve(case)
        stream.running = False
    assert stream.while_running >= 5, stream.getvalue()


def test_level2_progress_moves_between_output_times(monkeypatch):
    """A long level-2 segment (here 200 droplets before the only output time) reports its progress while
    it runs: 17db64f reported at output times only ("t = 420 s of 7.5e+04 s (1 %)" for the whole of a
    5000-droplet run). The same field either way: the reports only read the running segment's rows."""
    from hierarchy.case import read_case
    from hierarchy.results import RunOptions
    from reduced import fv2d

    case = read_case("seed-disc", overrides=["train.count=200", "train.period=15 s", "run.duration=3000 s",
                                             'run.output_times=["3000 s"]', "numerics.resolution=0.5"])
    plain = fv2d.run_problem(fv2d.problem_from_case(case))
    monkeypatch.setattr(fv2d, "WATCH_INTERVAL_S", 0.005, raising=False)  # the segment takes ~0.1-0.3 s here
    seen = []
    watched = fv2d.run_problem(fv2d.problem_from_case(case), RunOptions(progress=lambda t, t_end: seen.append(t)))
    inside = [t for t in seen if 0.0 < t < 3000.0]
    assert len(set(inside)) >= 3, seen
    assert inside == sorted(inside)  # the history's times never decrease
    assert np.array_equal(watched.J, plain.J)
