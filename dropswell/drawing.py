"""The figures of ``dropswell run``, drawn by a second process.

Importing matplotlib and drawing two figures costs as much as importing numba,
loading the compiled kernels and solving a level-1 train (0.6-0.7 s each;
docs/performance.md, "Start-up: a second process for the figures, no
teardown"). The two halves do not depend on
each other until the result exists, so ``dropswell run`` starts this module as
a child process first (:meth:`DrawingProcess.start`): the child imports
:data:`dropswell.outputs.FIGURE_MODULES` while the parent imports the model and
solves; the parent then hands over the result (a pickle on the child's stdin)
and writes the other files (summary, CSV, the ParaView fields) while the child
draws the figures with the function the parent would use
(:func:`dropswell.outputs.write_figures`). On two cores the run waits for the
longer half, not for their sum.

The figures never depend on the child: if it did not start, failed, or did not
finish in :data:`CHILD_TIMEOUT_S`, the parent draws them itself (so an output
error is reported by the parent, as without the child). A child that is never
handed a result (bad input found by the runner, a solver failure before any
state) is killed when the run ends; it has written nothing.
Without an idle core (one usable core, or as many other running processes as
cores less one) there is no child: the figures are then drawn in the parent, last.
``DROPSWELL_DRAW_IN_PROCESS=1`` turns the child off, ``=0`` starts it whatever
the load (for benchmarks).
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from hierarchy.results import RunResult

# a child slower than this (a machine swapping, a hung font cache) is killed
# and the parent draws; two figures take well under a second
CHILD_TIMEOUT_S = 120.0
# "1": the figures always in the parent, "0": always in the child, unset: the child when a core is idle
IN_PROCESS_VARIABLE = "DROPSWELL_DRAW_IN_PROCESS"


def _source_roots() -> list[str]:
    """The directories the parent imported ``dropswell`` and ``hierarchy`` from,
    first on the child's path: the child runs the same code (a source checkout
    on PYTHONPATH, an editable or a regular install alike)."""
    import hierarchy

    import dropswell

    roots = [str(Path(module.__file__).resolve().parents[1]) for module in (dropswell, hierarchy)]
    return list(dict.fromkeys(roots))


def _busy_cores() -> float:
    """How many cores other processes keep busy now: the runnable tasks of
    /proc/loadavg less this one (an instant count: a one-minute load average
    would still count the run that just ended), else the load average."""
    try:
        return int(Path("/proc/loadavg").read_text().split()[3].split("/")[0]) - 1
    except (OSError, ValueError, IndexError):  # not Linux
        try:
            return os.getloadavg()[0]
        except (AttributeError, OSError):  # no load average (Windows)
            return 0.0


def _no_idle_core() -> bool:
    """Would the child find no core of its own? One usable core, or all but
    one busy (then the child only adds its interpreter's start-up to a busy
    machine: measured slower, docs/performance.md "Start-up: a second process
    for the figures, no teardown")."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return cores < 2 or _busy_cores() > cores - 1.5


class DrawingProcess:
    """A child process that draws a run's figures.

    Use as a context manager around the run: :meth:`begin` is the
    ``figures`` argument of :func:`dropswell.runner.run_case`; leaving the
    block ends a child that was not used.
    """

    def __init__(self, process: subprocess.Popen | None, stderr=None):
        self._process = process
        self._stderr = stderr  # the file the child's stderr goes to (None: not kept)
        self.used_child = False  # did the child draw the last figures (for tests and benchmarks)
        self.child_error = ""  # the end of a failed child's stderr (the parent drew the figures then)
        self._handed_over = False  # the child has a result: let it finish, never kill it mid-file

    @classmethod
    def start(cls) -> DrawingProcess:
        """The child, started now; none (the parent draws) when it is turned off,
        when no core is idle (two halves on one core are slower than one after
        the other), or when no interpreter can be started."""
        choice = os.environ.get(IN_PROCESS_VARIABLE, "")
        if choice not in ("", "0") or not sys.executable or (choice == "" and _no_idle_core()):
            return cls(None)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([*_source_roots(), *filter(None, [env.get("PYTHONPATH")])])
        # drawing needs no BLAS threads: their start-up is CPU time the solve could use
        env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = "1"
        # stderr to a file, not a pipe: a chatty child can never block on a full pipe
        stderr = tempfile.TemporaryFile()
        try:
            process = subprocess.Popen([sys.executable, "-m", "dropswell.drawing"], stdin=subprocess.PIPE,
                                       stdout=subprocess.DEVNULL, stderr=stderr, env=env)
        except OSError:
            stderr.close()
            return cls(None)
        return cls(process, stderr)

    def begin(self, result: RunResult, out_dir: Path) -> Callable[[], None]:
        """Hand ``result`` to the child, which draws its figures into ``out_dir``
        meanwhile; returns the call that waits for them (and draws them here
        if the child could not)."""
        from .outputs import write_figures

        process = self._process
        self.used_child = False
        if process is not None:
            try:
                process.stdin.write(pickle.dumps((result, str(out_dir)), protocol=pickle.HIGHEST_PROTOCOL))
                process.stdin.close()
                self._handed_over = True
            except OSError as error:  # a child that died early closed its stdin
                self._end(f"{type(error).__name__}: {error}")
                process = None

        def finish() -> None:
            if process is not None and self._wait(process):
                self.used_child = True
            else:
                write_figures(result, out_dir)

        return finish

    def _wait(self, process: subprocess.Popen) -> bool:
        try:
            process.wait(timeout=CHILD_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._end(f"no figures after {CHILD_TIMEOUT_S:g} s")
            return False
        if process.returncode != 0:
            self._end(self._child_stderr())
            return False
        self._end("")
        return True

    def _child_stderr(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        return self._stderr.read()[-2000:].decode(errors="replace")

    def _end(self, error: str) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        self.child_error = error
        if process.poll() is None:
            process.kill()  # not the end of its stdin: it would finish its imports first
            process.wait()
        if process.stdin and not process.stdin.closed:
            process.stdin.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    def close(self) -> None:
        """End the child: one that has a result (the run failed after handing it
        over) finishes its figures first; one that has none is killed."""
        if self._process is not None and self._handed_over:
            self._wait(self._process)
        self._end(self.child_error)

    def __enter__(self) -> DrawingProcess:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def child_main() -> int:
    """The child: import matplotlib, wait for the result, draw the figures.
    Exit status 0 when they are written or there was nothing to draw."""
    import importlib

    from .outputs import FIGURE_MODULES, write_figures

    for name in FIGURE_MODULES:  # while the parent solves
        importlib.import_module(name)
    payload = sys.stdin.buffer.read()
    if not payload:
        return 0
    result, out_dir = pickle.loads(payload)
    write_figures(result, Path(out_dir))
    return 0


def _child() -> None:
    status = child_main()  # an exception exits the ordinary way, with its traceback, status 1
    sys.stderr.flush()
    # the figures are renamed into place and closed: the parent waits for this exit,
    # not for the teardown of matplotlib
    os._exit(status)


if __name__ == "__main__":  # pragma: no cover (run as the child, see DrawingProcess.start)
    _child()
