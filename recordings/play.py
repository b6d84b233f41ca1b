"""``rths play``: put a recording back on the network, as if the test were running now.

Every recorded message is published again on its original key (or under another run id) with
its wire bytes unchanged, on the test's own timeline: a message of step ``seq`` goes out at
wall time ``t0 + (seq·Δt - start_s) / rate`` (the messages of one step back to back, in their
recorded order). For a realtime test that is the original timing; for an ``afap`` test it is
the timing the test would have had in real time. ``rths replay`` is something else: it re-runs
the model on the recorded measurements and checks the states bit for bit.

The player takes its transport, clock and sleep as parameters (tests and the CLI inject them);
it never imports zenoh.
"""

from __future__ import annotations

import fnmatch
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from recordings.mcap_reader import read_messages, read_metadata
from recordings.native import require_native
from recordings.streams import stream_of


@dataclass(frozen=True)
class PlayOptions:
    """How to play a recording."""

    rate: float = 1.0  # playback speed: 2 = twice as fast as the test ran [-]
    loop: bool = False  # start again at the end until stopped
    start_s: float = 0.0  # skip the messages before this simulated time [s]
    topics: tuple[str, ...] = ()  # stream names or keys, shell patterns allowed; () = all
    wait_s: float = 0.0  # wait up to this long for a subscriber before the first message [s]
    run_id: str = ""  # republish under rths/<run_id>/... ("" = the recorded run id)

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ValueError(f"--rate must be > 0, got {self.rate}")
        if self.start_s < 0 or self.wait_s < 0:
            raise ValueError("--start and --wait-s must be >= 0")


@dataclass(frozen=True)
class Scheduled:
    t_s: float  # simulated time of the message, from the start of playback [s]
    key: str
    payload: bytes


@dataclass
class PlayStats:
    messages: int = 0
    loops: int = 0
    wall_s: float = 0.0
    max_late_s: float = 0.0  # worst lateness of a publish behind its schedule [s]
    subscriber_seen: bool = True


def _wanted(stream: str, key: str, patterns: tuple[str, ...]) -> bool:
    return not patterns or any(fnmatch.fnmatchcase(stream, p) or fnmatch.fnmatchcase(key, p)
                               for p in patterns)


def schedule(path: Path | str, opts: PlayOptions) -> list[Scheduled]:
    """The messages to play, with their times on the test's timeline (seq·Δt - start_s)."""

    path = Path(path)
    require_native(path, "play")
    meta = read_metadata(path)
    cfg = json.loads(meta["config"]["json"])
    dt_s = float(meta.get("run", {}).get("dt_s") or cfg["run"]["dt_s"])
    out = []
    for m in read_messages(path):
        if m.msg_type == "Invalid":
            continue
        run, stream = stream_of(m.topic)
        key = f"rths/{opts.run_id}/{stream}" if opts.run_id else m.topic
        t_s = m.sequence * dt_s - opts.start_s
        if t_s < 0 or not _wanted(stream, m.topic, opts.topics):
            continue
        out.append(Scheduled(t_s, key, m.payload))
    out.sort(key=lambda s: s.t_s)  # stable: recorded order within a step
    return out


class Player:
    """Publishes scheduled messages on a transport at ``t0 + t_s / rate``.

    Parameters
    ----------
    transport : object with ``publisher(key, realtime=, block=)``
        ``protocol.zenoh_transport.ZenohTransport`` (CLI) or any Transport. A publisher with
        a ``matching()`` method is asked whether a subscriber is there (``--wait-s``).
    items : list of Scheduled
    opts : PlayOptions
    clock, sleep : callables, optional
        Monotonic time [s] and sleep [s] (injected; default ``time.monotonic``/``time.sleep``).
    """

    def __init__(self, transport: Any, items: list[Scheduled], opts: PlayOptions, *,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.items = items
        self.opts = opts
        self.clock = clock
        self.sleep = sleep
        self.stop_event = threading.Event()
        self.pubs = {k: transport.publisher(k, realtime=True, block=True)
                     for k in dict.fromkeys(s.key for s in items)}

    def wait_for_subscriber(self, timeout_s: float) -> bool:
        """True as soon as any publisher has a matching subscriber; False after the timeout."""
        probes = [p.matching for p in self.pubs.values()]
        if not probes:
            return True
        end = self.clock() + timeout_s
        while not self.stop_event.is_set():
            if any(probe() for probe in probes):
                return True
            if self.clock() >= end:
                return False
            self.sleep(0.01)
        return False

    def stop(self) -> None:
        self.stop_event.set()

    def run(self) -> PlayStats:
        stats = PlayStats()
        if self.opts.wait_s > 0:
            stats.subscriber_seen = self.wait_for_subscriber(self.opts.wait_s)
        t_start = self.clock()
        while not self.stop_event.is_set():
            self._play_once(stats)
            stats.loops += 1
            if not self.opts.loop or not self.items:
                break
        stats.wall_s = self.clock() - t_start
        return stats

    def _play_once(self, stats: PlayStats) -> None:
        rate, clock, sleep = self.opts.rate, self.clock, self.sleep
        t0 = clock()
        for s in self.items:
            due = t0 + s.t_s / rate
            while (wait := due - clock()) > 0:
                if self.stop_event.is_set():
                    return
                sleep(min(wait, 0.05))
            late = clock() - due
            if late > stats.max_late_s:
                stats.max_late_s = late
            if self.stop_event.is_set():
                return
            self.pubs[s.key].put(s.payload)
            stats.messages += 1

