"""Local worker processes: the one way sweeps, regime maps and calibrations start them.

Workers are forked on Linux (they start in milliseconds and inherit ``sys.path``
and the imported modules; a map forks before any numba thread starts in this
process); elsewhere the platform's default (spawn) re-imports the model once
per worker. Each worker ignores SIGINT (Ctrl-C reaches the whole process group:
the coordinating process stops the work and ends its workers, :func:`end_workers`)
and leaves when the coordinating process is gone (killed with SIGKILL it cannot
stop its pool, and the workers would wait on the task queue forever).
"""

from __future__ import annotations

import os
import sys
import time


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def worker_init(parent_pid: int) -> None:
    """Pool-worker initializer: SIGINT ignored, SIGTERM the default, exit when ``parent_pid`` is gone."""
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGTERM"):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent's handler, inherited by fork

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="dropswell-parent-watch", daemon=True).start()


def local_pool(workers: int):
    """A :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes started as above."""
    import concurrent.futures
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods and sys.platform.startswith("linux") else None)
    return concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=worker_init,
                                                  initargs=(os.getpid(),))


def end_workers(pool) -> None:
    """Stop a pool's workers now (work stopped by a signal must not wait for the tasks in flight: they
    are recomputed by the next run)."""
    processes = list(getattr(pool, "_processes", {}).values())  # (the executor keeps no public handle)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        try:
            process.terminate()
        except (OSError, AttributeError, ValueError):
            pass
