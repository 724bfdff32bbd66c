"""Progress of a long run on stderr: a tqdm bar on a terminal, plain lines
elsewhere (a pipe, a log file, a batch job).

Off a terminal a line is printed at most every ``interval_s`` seconds when the
model reports (the FE after every step, level 2 at its stops), and a heartbeat
thread prints one too when the model has been silent that long (a compiled
segment runs without reporting), so a job is never silent for longer than
``interval_s``. ``--quiet`` turns both off. The clock is an argument (tests
drive it by hand; :meth:`ProgressLines.beat` is one heartbeat check).
"""

from __future__ import annotations

import sys
import threading
import time

DEFAULT_INTERVAL_S = 5.0


class ProgressLines:
    """``update(t, t_end)`` is the :class:`~hierarchy.results.RunOptions`
    ``progress`` hook; ``close()`` stops the heartbeat. A context manager.
    ``clock()`` gives seconds (default :func:`time.perf_counter`); ``heartbeat=False``
    starts no thread (then :meth:`beat` is called by hand)."""

    def __init__(self, label: str, end_time: float, stream=None, interval_s: float = DEFAULT_INTERVAL_S,
                 clock=time.perf_counter, heartbeat: bool = True):
        self.label = label
        self.end_time = float(end_time)
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = float(interval_s)
        self.clock = clock
        self.started = clock()
        self.last_line = self.started
        self.simulated = 0.0
        self._last_simulated = 0.0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        if heartbeat:
            self._thread = threading.Thread(target=self._heartbeat, name="dropswell-progress", daemon=True)
            self._thread.start()

    def _line(self, note: str = "") -> None:
        now = self.clock()
        if note and self.simulated != self._last_simulated:
            note = ""  # the time moved (a model reporting from a thread): not silent
        self._last_simulated = self.simulated
        share = 100.0 * self.simulated / self.end_time if self.end_time > 0 else 100.0
        text = (f"{self.label}: t = {self.simulated:.4g} s of {self.end_time:.4g} s simulated ({share:.0f} %), "
                f"{now - self.started:.0f} s elapsed{note}")
        print(text, file=self.stream, flush=True)
        self.last_line = now

    def update(self, t: float, t_end: float) -> None:
        with self._lock:
            self.simulated, self.end_time = float(t), float(t_end)
            if self.clock() - self.last_line >= self.interval_s:
                self._line()

    def beat(self) -> None:
        """One heartbeat check: a line when nothing was printed for ``interval_s``."""
        with self._lock:
            if self.clock() - self.last_line >= self.interval_s:
                self._line(" (still running)")

    def _heartbeat(self) -> None:
        while not self._stop.wait(self.interval_s / 4.0):
            self.beat()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class TaskLines(ProgressLines):
    """Off a terminal, a count of tasks (``total`` grows as tasks are submitted, ``update(n)`` as they
    finish: the part of tqdm's interface the maps use): a line at once, then at most every
    ``interval_s`` and when silent that long."""

    def __init__(self, label: str, stream=None, interval_s: float = DEFAULT_INTERVAL_S, first: str = "",
                 clock=time.perf_counter, heartbeat: bool = True):
        self.total = 0
        self.n = 0
        super().__init__(label, 0.0, stream, interval_s, clock, heartbeat)
        with self._lock:
            print(f"{label}: started{' ' + first if first else ''}", file=self.stream, flush=True)
            self.last_line = self.clock()

    def _line(self, note: str = "") -> None:
        now = self.clock()
        if note == " (still running)" and self.n != self._last_simulated:
            note = ""
        self._last_simulated = self.n
        print(f"{self.label}: {self.n} of {self.total} tasks done, {now - self.started:.0f} s elapsed{note}",
              file=self.stream, flush=True)
        self.last_line = now

    def update(self, n: int = 1) -> None:
        with self._lock:
            self.n += n
            if self.clock() - self.last_line >= self.interval_s or self.n == self.total:
                self._line()

    def refresh(self) -> None:
        """(tqdm's: the total changed; the next line shows it)"""


def tqdm_bar(label: str, end_time: float, stream=None):
    """A tqdm bar in simulated seconds (for a terminal; default stderr): ``(update, close)``."""
    from tqdm import tqdm

    bar = tqdm(total=float(end_time), unit="s(sim)", desc=label, leave=False, file=stream,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} s simulated [{elapsed}<{remaining}]")

    def update(t, t_end):
        bar.n = min(float(t), bar.total)
        bar.refresh()

    return update, bar.close


def progress_display(label: str, end_time: float, stream=None, interval_s: float = DEFAULT_INTERVAL_S):
    """``(update, close)`` for a run: a bar on a terminal, lines otherwise."""
    stream = stream if stream is not None else sys.stderr
    if getattr(stream, "isatty", lambda: False)():
        return tqdm_bar(label, end_time, stream)
    lines = ProgressLines(label, end_time, stream, interval_s)
    return lines.update, lines.close
