"""Running the points: local processes or Dask, resumable, with progress.

Part of :mod:`dropswell.sweeps` (see its docstring for the sweep file and the store)."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hierarchy.errors import InputError

from ..run.pools import default_workers, end_workers, local_pool
from .dataset import collect, write_netcdf
from .evaluate import evaluate_point
from .spec import EXECUTORS, SCHEDULER_TIMEOUT_S, Sweep
from .store import Store


def _progress(total: int, show: bool | None, desc: str):
    """A tqdm bar on stderr when it is a terminal (or when ``show`` is True)."""
    if show is None:
        show = sys.stderr.isatty()
    if not show or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="point", file=sys.stderr, leave=False)


def _stop_if_asked() -> None:
    """A SIGINT / SIGTERM asked to stop (:mod:`dropswell.run.interrupts`, deferred during a sweep): stop here,
    between points, where every file of the store is complete."""
    from ..run import interrupts

    reason = interrupts.requested()
    if reason:
        raise KeyboardInterrupt(reason)


POLL_S = 0.2  # how often the coordinating process looks for a stop while it waits for points


def _run_local(tasks, workers, on_done):
    """``tasks``: list of (point, model)."""
    if workers <= 1 or len(tasks) <= 1:
        for point, model in tasks:
            _stop_if_asked()
            on_done(point, evaluate_point(point.case, model))
        return
    import concurrent.futures

    pool = local_pool(min(workers, len(tasks)))
    try:
        futures = {pool.submit(evaluate_point, point.case, model): point for point, model in tasks}
        pending = set(futures)
        while pending:
            _stop_if_asked()
            done, pending = concurrent.futures.wait(pending, timeout=POLL_S,
                                                    return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                on_done(futures[future], future.result())
    except KeyboardInterrupt:  # SIGINT / SIGTERM: the points in flight are dropped (recomputed next time)
        end_workers(pool)
        raise
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_dask(tasks, workers, scheduler, on_done, processes=True):
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError) as error:
            raise InputError("--scheduler", scheduler, f"the address of a running Dask scheduler ({error})") from None
    else:
        # CRITICAL: the workers' heartbeats log "stream closed" errors while the cluster shuts down
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                               dashboard_address=None, silence_logs=logging.CRITICAL)
        client = Client(cluster)
    try:
        futures = {client.submit(evaluate_point, point.case, model, key=f"dropswell-point-{point.key}", pure=False): point
                   for point, model in tasks}
        pending = as_completed(list(futures))
        while not pending.is_empty():
            _stop_if_asked()
            batch = pending.next_batch(block=False)
            for future in batch:
                on_done(futures[future], future.result())
            if not batch:
                time.sleep(POLL_S)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@dataclass
class SweepStats:
    points: int
    computed: int
    reused: int
    failed: int
    wall_time_s: float
    executor: str
    workers: int


def check_executor(executor, workers, scheduler):
    if scheduler:
        executor = "dask"
    if executor not in EXECUTORS:
        raise InputError("--executor", executor, "one of: " + ", ".join(EXECUTORS))
    workers = default_workers() if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError("--workers", workers, "a positive whole number")
    return executor, workers


def compute(jobs, store: Store, executor: str = "local", workers: int | None = None, scheduler: str | None = None,
            progress: bool | None = None, retry_failed: bool = False, dask_processes: bool = True,
            desc: str = "sweep") -> dict:
    """Compute the unfinished points of several sweeps in one pool (so every core stays busy).

    ``jobs``: list of (sweep, points). Each finished point is saved in ``store`` at once.
    Returns counts ``{"computed", "failed", "executor", "workers"}``.
    """
    executor, workers = check_executor(executor, workers, scheduler)
    tasks, seen = [], set()
    for sweep, points in jobs:
        for point in points:
            if point.key in seen or store.finished(point.key, retry_failed):
                continue
            seen.add(point.key)
            tasks.append((point, sweep.model))
    bar = _progress(len(tasks), progress, desc)
    counts = {"computed": 0, "failed": 0, "executor": executor, "workers": workers}

    def on_done(point, record):
        record = record | {"key": point.key, "overrides": list(point.overrides), "case": point.case.to_dict()}
        store.save(point.key, record)
        counts["computed"] += 1
        counts["failed"] += record["status"] != "ok"
        if bar is not None:
            bar.update(1)

    try:
        if tasks:
            if executor == "dask":
                _run_dask(tasks, workers, scheduler, on_done, processes=dask_processes)
            else:
                _run_local(tasks, workers, on_done)
    finally:
        if bar is not None:
            bar.close()
    return counts


def run_sweep(sweep: Sweep, out_dir: Path | str, executor: str = "local", workers: int | None = None,
              scheduler: str | None = None, progress: bool | None = None, retry_failed: bool = False,
              dask_processes: bool = True, write_dataset: bool = True):
    """Compute every unfinished point of ``sweep`` into the store in ``out_dir``;
    return ``(dataset, stats)`` (the dataset is also written to ``DIR/sweep.nc``).

    ``workers``: processes (default: the cores available); 1 runs in this process.
    ``executor="dask"`` starts a LocalCluster of ``workers`` single-threaded worker
    processes (threads with ``dask_processes=False``) unless ``scheduler`` names a
    running scheduler, whose workers are then used as they are.
    """
    started = time.perf_counter()
    executor, workers = check_executor(executor, workers, scheduler)
    store = Store(out_dir)
    points = sweep.points()
    with store.lock():
        store.write_json(f"{sweep.name}.json", sweep.to_dict() | {"points": [
            {"index": list(p.index), "key": p.key, "overrides": list(p.overrides)} for p in points]})
        counts = compute([(sweep, points)], store, executor, workers, scheduler, progress, retry_failed,
                         dask_processes)
        dataset = collect(sweep, store, points)
        if write_dataset:
            write_netcdf(dataset, Path(out_dir) / sweep.dataset_name)
    failed_total = int(np.sum(dataset["status"].values != "ok"))
    stats = SweepStats(points=len(points), computed=counts["computed"], reused=len(points) - counts["computed"],
                       failed=failed_total, wall_time_s=time.perf_counter() - started,
                       executor=executor, workers=workers)
    return dataset, stats
