"""Process helpers shared by the node entry points."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def signals_noted(on_signal: Callable[[str], None]) -> Iterator[None]:
    """SIGINT / SIGTERM call ``on_signal(name)`` for the block (main thread only): between the
    phases ``run_with_signals`` covers (it restores this handler after each), a signal is
    noted for the next phase to act on, never the default's KeyboardInterrupt or death
    without a summary. The previous handlers after the block."""
    def handler(signum: int, frame: object) -> None:
        on_signal(signal.Signals(signum).name)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def run_with_signals(work: Callable[[], Any], on_signal: Callable[[str], None]) -> Any:
    """Run ``work`` in a thread while the main thread stays responsive to SIGINT/SIGTERM.

    A thread blocked in a native ``recv()`` never runs Python signal handlers, so the blocking
    work runs off the main thread and ``on_signal(name)`` is called to make it stop cleanly.
    """
    result: dict[str, Any] = {}

    def target() -> None:
        try:
            result["value"] = work()
        except BaseException as exc:  # re-raised in the main thread
            result["error"] = exc

    th = threading.Thread(target=target, name="node-main", daemon=True)
    with signals_noted(on_signal):
        th.start()
        while th.is_alive():
            th.join(0.2)
    if "error" in result:
        raise result["error"]
    return result.get("value")


def apply_os_scheduling(nice: int | None = None, cpus: list[int] | None = None) -> dict:
    """Optional OS scheduling for a node's timed loop: nice value and CPU affinity of *every*
    thread of this process (Linux applies both per thread; Zenoh's I/O threads matter as much
    as the Python loop). Reported, never required: what the OS refuses is returned as an error.

    ``nice`` < 0 (root or CAP_SYS_NICE) lets the loop preempt ordinary work on a shared
    machine; unlike SCHED_FIFO it cannot livelock Zenoh's spin-then-yield I/O threads (on this
    VM, whole Zenoh processes under SCHED_FIFO spun at 95 % CPU and starved each other).
    ``cpus``: e.g. isolated cores on a lab machine (``isolcpus=``); on two shared cores pinning
    only removes choices from the scheduler. ``None`` leaves a setting alone. The environment
    variables ``RTHS_NICE`` (int) and ``RTHS_CPUS`` (comma list) override the arguments.
    """

    env_nice = os.environ.get("RTHS_NICE")
    env_cpus = os.environ.get("RTHS_CPUS")
    if env_nice:
        nice = int(env_nice)
    if env_cpus:
        cpus = [int(c) for c in env_cpus.split(",") if c]
    out: dict = {}
    if nice is None and not cpus:
        return out
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for what, value in (("nice", nice), ("cpus", cpus)):
        if value is None or value == []:
            continue
        try:
            for tid in tids:
                if what == "nice":
                    os.setpriority(os.PRIO_PROCESS, tid, int(value))
                else:
                    os.sched_setaffinity(tid, value)
            out[what] = value
        except (OSError, AttributeError) as exc:
            out[f"{what}_error"] = f"{type(exc).__name__}: {exc}"
    return out


PARENT_ENV = "RTHS_PARENT_PID"  # set by ``rths run`` for its children


def die_with_parent() -> None:
    """In a child of ``rths run`` (env ``RTHS_PARENT_PID``): ask the kernel to send SIGTERM
    when the parent dies (``prctl(PR_SET_PDEATHSIG)``; a slave then ramps to safe and exits),
    and exit at once if the parent is already gone (the race before the prctl). No-op
    elsewhere and on systems without prctl."""

    want = os.environ.get(PARENT_ENV)
    if not want:
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if str(os.getppid()) != want:
        print(f"rths: parent {want} is gone; not starting", file=sys.stderr)
        sys.exit(1)


def stop_children(procs: list, grace_s: float = 10.0) -> None:
    """SIGTERM every child still running (a slave ramps to safe on it), SIGKILL those still
    there after ``grace_s``; reaps them all."""

    live = [p for p in procs if p.poll() is None]
    for p in live:
        try:
            p.terminate()
        except OSError:
            pass
    t_end = time.monotonic() + grace_s
    for p in live:
        try:
            p.wait(max(0.05, t_end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)
