"""The sweep's engine: cases run on Dask distributed, rows back as they finish.

By default a ``LocalCluster`` of worker processes on this machine (one thread each: the
numerics are not thread-safe across models); ``scheduler="tcp://HOST:8786"`` uses a running
Dask scheduler and its workers (a lab's machines, or a SLURM allocation through dask-jobqueue).
Each case is pure (its row depends on its payload alone, seeded), so a case whose worker died
is simply run again (``retries``) and gives the same row. A case that raises is a row with
``status = "error"`` and its ``error``, never a lost sweep.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import os
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

Row = dict
CaseFn = Callable[[dict], dict]  # payload -> the row's outputs (status first)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the rows so far are written; ``done`` of ``total`` ran."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted after {done} of {total} cases")
        self.done, self.total = done, total


def case_hash(runner: str, payload: dict) -> str:
    """SHA-256 (16 hex) of what decides a case's row: its runner and payload."""
    text = json.dumps({"runner": runner, "payload": payload}, sort_keys=True,
                      separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_task(fn: CaseFn, case: dict) -> Row:
    """One case on a worker: its row (``case_hash``, ``index``, the params, then ``fn``'s
    outputs and ``wall_s``, the only column that differs between two runs of a case)."""
    t0 = time.monotonic()
    row: Row = {"case_hash": case["case_hash"], "index": case["index"], **case["params"]}
    try:
        out = fn(case["payload"])
        row.update({"status": "completed", "error": "", **out})
    except Exception as exc:  # the case's failure is its row
        last = traceback.extract_tb(exc.__traceback__)[-1:]
        where = f" ({last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno})" if last else ""
        row.update({"status": "error", "error": f"{type(exc).__name__}: {exc}{where}"})
    row["wall_s"] = round(time.monotonic() - t0, 4)
    return row


# a Dask task costs this VM 10 to 20 ms beyond its case (the scheduler's and the worker's
# hand-offs: a 75 ms case took 98 ms through the engine, 27 % over the 5 % target), so short
# cases go several to a task: as many as fill TARGET_TASK_S by the cases seen so far (the
# first ones go alone, to be seen), never more than MAX_BATCH nor an even share of what is
# left; each worker keeps IN_FLIGHT_PER_WORKER tasks queued (the next one ready when its
# case ends) and a worker lost costs one batch
TARGET_TASK_S = 1.0
MAX_BATCH = 16
IN_FLIGHT_PER_WORKER = 3


class Batcher:
    """Hands out the cases in order, a batch at a time (pure: no Dask, no clock).
    ``batch`` > 0: that many to a batch; else one until a case's time is known, then
    ``target_s`` / the mean case time, within 1 .. ``max_batch`` and at most an even share of
    the cases left among ``workers``."""

    def __init__(self, cases: list[dict], *, batch: int = 0, target_s: float = TARGET_TASK_S,
                 max_batch: int = MAX_BATCH) -> None:
        self.left = list(reversed(cases))
        self.batch, self.target_s, self.max_batch = batch, target_s, max_batch
        self.seen_s, self.seen_n = 0.0, 0

    def saw(self, rows: list[Row]) -> None:
        """The rows of a finished batch (their ``wall_s`` [s]; an engine's error row has 0)."""
        for r in rows:
            if r.get("wall_s", 0.0) > 0.0:
                self.seen_s += r["wall_s"]
                self.seen_n += 1

    def size(self, workers: int) -> int:
        if self.batch > 0:
            return self.batch
        if self.seen_n == 0:
            return 1
        by_time = int(self.target_s * self.seen_n / max(self.seen_s, 1e-6))
        share = -(-len(self.left) // max(1, workers))
        return max(1, min(self.max_batch, by_time, share))

    def take(self, workers: int) -> list[dict]:
        """The next batch (empty when every case is out)."""
        n = min(self.size(workers), len(self.left))
        return [self.left.pop() for _ in range(n)]


def run_batch(fn: CaseFn, cases: list[dict]) -> list[Row]:
    """Several cases in one task, back to back: their rows (each case its own ``run_task``:
    a failed case is its row, the others run)."""
    return [run_task(fn, c) for c in cases]


def error_row(case: dict, error: str) -> Row:
    """The row of a case the engine itself lost (its workers died ``retries`` + 1 times)."""
    return {"case_hash": case["case_hash"], "index": case["index"], **case["params"],
            "status": "error", "error": error, "wall_s": 0.0}


def has_dashboard() -> bool:
    """Dask's dashboard needs bokeh (not a dependency of rths[sweep])."""
    return importlib.util.find_spec("bokeh") is not None


@dataclass
class EngineRun:
    rows: list[Row] = field(default_factory=list)
    failed: int = 0
    wall_s: float = 0.0
    dashboard: str = ""
    workers: int = 0


def _client(scheduler: str, workers: int, log: Callable[[str], None]):
    from dask.distributed import Client

    if scheduler:
        client = Client(scheduler, timeout="20s")
        quiet_profiler(client)
        return client, None
    cluster = local_cluster(workers or os.cpu_count() or 1)
    return Client(cluster), cluster


# Dask's statistical profiler walks the stack of a worker's running task every 10 ms
# (distributed.worker.profile, for the dashboard's Profile page) on the worker's event loop,
# holding the GIL while it does: a sweep's case of 2 s of record ran 6 to 7 % slower on a warm
# worker than the same case back to back in one process, and 1 to 2 % slower with it off
# (bench.sweep_bench.blocked_overhead, 4 blocks of 48, A/B twice). A sweep's row carries each
# case's own wall time, so the profile is not needed to see where a sweep's time goes.
NO_PROFILER = {"distributed.worker.profile.enabled": False}


def quiet_profiler(client) -> None:
    """Stop the statistical profiler on every worker of ``client``'s cluster and on any that
    joins (a lab's own cluster, where the workers' config is not this process's):
    ``rths.sweep_worker.QuietProfiler``."""
    from rths.sweep_worker import QuietProfiler

    client.register_plugin(QuietProfiler())


def local_cluster(workers: int):
    """The local engine: a Dask ``LocalCluster`` of ``workers`` processes of one thread each
    (the numerics are not thread-safe across models), spawned with ``worker_environ()``
    and without the statistical profiler (``NO_PROFILER``), its dashboard on a free
    loopback port (the status server runs without bokeh too)."""
    import dask
    from dask.distributed import LocalCluster

    env = {"distributed.nanny.pre-spawn-environ": worker_environ(), **NO_PROFILER}
    with dask.config.set(env):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)


# glibc's allocator in a sweep worker: keep up to 256 MiB freed at the top of the heap and
# serve blocks below 64 MiB from it (Dask's default MALLOC_TRIM_THRESHOLD_ = 64 KiB gives the
# memory back after every case, and a case's arrays, allocated again by the next, are
# page-faulted in again: 3,150 minor faults and 13 ms of system time per 2 s case, its CPU
# +18 to +30 % against the same case in one process; with these, 490 to 600 faults and the
# worker's CPU per case within 3 % of the bare loop's: the case's thread CPU time and minor
# faults (getrusage) on the worker against the same case in one process, alternated)
MALLOC_ENV = {"MALLOC_TRIM_THRESHOLD_": 256 * 2**20, "MALLOC_MMAP_THRESHOLD_": 64 * 2**20}


def worker_environ() -> dict:
    """The environment Dask sets before it spawns a local worker process (its
    ``distributed.nanny.pre-spawn-environ``: one-thread BLAS kept) with ``MALLOC_ENV``."""
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env.update(MALLOC_ENV)
    return env


def execute(cases: list[dict], fn: CaseFn, *, scheduler: str = "", workers: int = 0,
            retries: int = 2, batch: int = 0, table=None,
            on_row: Callable[[Row, int, int], None] | None = None, bar: bool = True,
            title: str = "sweep", log: Callable[[str], None] | None = None,
            client=None) -> EngineRun:
    """Run every case (dicts with ``case_hash``, ``index``, ``params``, ``payload``) as
    ``fn(payload)`` on Dask; each row goes to ``table.add`` (a ``ResultTable``) and
    ``on_row(row, done, total)`` as it arrives. ``bar``: a progress bar (rich) with the
    failures counted and the ETA. Ctrl-C cancels what is left and raises
    ``SweepInterrupted`` once the rows so far are written. ``client``: a connected Dask
    client to use (left open) instead of a new cluster. ``batch``: cases per Dask task (0:
    ``Batcher``'s choice by the cases' time); the rows are the same whatever the batching."""
    log = log or (lambda m: print(m, file=sys.stderr, flush=True))
    run = EngineRun()
    if not cases:
        return run
    t0 = time.monotonic()
    own = client is None
    client, cluster = _client(scheduler, workers, log) if own else (client, None)
    futures = []
    progress = None
    try:
        from dask.distributed import as_completed

        run.workers = len(client.scheduler_info().get("workers", {}))
        if has_dashboard():
            run.dashboard = client.dashboard_link
            log(f"dask dashboard: {run.dashboard}")
        else:
            log("dask dashboard: not available (it needs bokeh: pip install bokeh)")
        by_key: dict[str, list[dict]] = {}
        batcher = Batcher(cases, batch=batch)
        workers_seen = [max(1, run.workers), time.monotonic()]
        ac = as_completed()

        def submit(group: list[dict], tag: str = "") -> None:
            f = client.submit(run_batch, fn, group, retries=retries, pure=False,
                              key=f"rths-cases-{group[0]['case_hash']}-{len(group)}{tag}")
            by_key[f.key] = group
            futures.append(f)
            ac.add(f)

        def refill() -> None:
            if time.monotonic() - workers_seen[1] > 2.0:  # a lab's cluster may grow
                workers_seen[:] = [max(1, len(client.scheduler_info().get("workers", {}))),
                                   time.monotonic()]
            while batcher.left and ac.count() < IN_FLIGHT_PER_WORKER * workers_seen[0]:
                submit(batcher.take(workers_seen[0]))

        refill()
        if bar:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                MofNCompleteColumn(), TextColumn("failed {task.fields[failed]}"),
                                TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                console=Console(stderr=True), transient=False)
            progress.start()
            task = progress.add_task(title, total=len(cases), failed=0)
        lost: dict[str, int] = {}
        for f in ac:
            group = by_key[f.key]
            try:
                if f.status == "finished":
                    rows = f.result(timeout=120)
                else:  # the engine lost it: a worker died every try, or it was cancelled
                    exc = f.exception() if f.status == "error" else None
                    rows = [error_row(c, f"{type(exc).__name__}: {exc}" if exc else f.status)
                            for c in group]
            except Exception as exc:  # its result died with its worker before it came back
                k = group[0]["case_hash"]
                lost[k] = lost.get(k, 0) + 1
                if lost[k] > retries:
                    rows = [error_row(c, f"result lost {lost[k]} times: {exc}") for c in group]
                else:
                    submit(group, f"-{lost[k]}")
                    f.release()
                    continue
            f.release()
            batcher.saw(rows)
            refill()
            for row in rows:
                if row["status"] == "error":
                    run.failed += 1
                run.rows.append(row)
                if table is not None:
                    table.add(row)
                if progress is not None:
                    progress.update(task, advance=1, failed=run.failed)
                if on_row is not None:
                    on_row(row, len(run.rows), len(cases))
    except KeyboardInterrupt:
        try:
            client.cancel(futures)
        except Exception as exc:  # the client or its workers may be going down with the Ctrl-C
            logging.getLogger(__name__).debug("cancelling the sweep's futures: %s", exc)
        raise SweepInterrupted(len(run.rows), len(cases)) from None
    finally:
        if progress is not None:
            progress.stop()
        if table is not None:
            table.flush()
        run.wall_s = time.monotonic() - t0
        if own:
            client.close(timeout=10)
        if cluster is not None:
            cluster.close(timeout=10)
    return run
