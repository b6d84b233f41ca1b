"""Process helpers shared by the node entry points."""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any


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

    def handler(signum: int, frame: object) -> None:
        on_signal(signal.Signals(signum).name)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        th.start()
        while th.is_alive():
            th.join(0.2)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if "error" in result:
        raise result["error"]
    return result.get("value")
