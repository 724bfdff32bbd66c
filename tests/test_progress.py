"""Progress off a terminal (a pipe): lines at most every interval while the
model reports, and a heartbeat while it is silent."""

import io
import time

from dropswell.progress import ProgressLines, progress_display


def test_lines_are_rate_limited_and_name_the_simulated_time():
    stream = io.StringIO()
    with ProgressLines("run x", 100.0, stream, interval_s=0.2) as lines:
        for k in range(50):  # 50 reports in ~0.5 s: at most ~3 lines
            lines.update(2.0 * (k + 1), 100.0)
            time.sleep(0.01)
    text = stream.getvalue().splitlines()
    assert 1 <= len(text) <= 4
    assert all(line.startswith("run x: t = ") and "s of 100 s simulated" in line for line in text)


def test_heartbeat_speaks_while_the_model_is_silent():
    stream = io.StringIO()
    with ProgressLines("run y", 10.0, stream, interval_s=0.1) as lines:
        lines.update(3.0, 10.0)
        time.sleep(0.45)  # no report: the heartbeat prints every ~0.1 s
    text = stream.getvalue().splitlines()
    assert len(text) >= 2
    assert "(still running)" in text[-1] and "t = 3 s of 10 s" in text[-1]


def test_a_pipe_gets_lines_and_a_terminal_a_bar():
    class Pipe(io.StringIO):
        def isatty(self):
            return False

    update, close = progress_display("z", 1.0, Pipe(), interval_s=10.0)
    assert callable(update)
    close()


def test_heartbeat_speaks_while_a_compiled_level1_run_holds_the_cpu():
    """The level-1 kernel releases the GIL (nogil), so the heartbeat prints while
    one long compiled call runs (a 40000-droplet train: about a second of kernel)."""
    from hierarchy.case import load_case
    from reduced import fv1d

    case = load_case("seed-disc", ["train.contact=puddle", "train.count=40000", "train.period=2 s"])
    fv1d.simulate(load_case("seed-disc", ["train.count=2"]))  # compile (or load the cache) outside the timing
    stream = io.StringIO()
    started = time.perf_counter()
    with ProgressLines("run", case.run.duration, stream, interval_s=0.05):
        fv1d.simulate(case)
    elapsed = time.perf_counter() - started
    lines = [line for line in stream.getvalue().splitlines() if "(still running)" in line]
    # at least half of the intervals the run lasted got their line
    assert len(lines) >= max(1, int(0.5 * elapsed / 0.05) - 2), (elapsed, len(lines))
