"""A window of a recording: simulated-time range and topics (``--start S --end S --topics``),
the selection ``rths slice``, ``rths export`` and ``rths diff`` share.

A step message (a type with a ``seq`` field) is kept when its step k lies in the window,
``start_s <= k·Δt <= end_s`` (the MCAP ``sequence`` of our recordings is k); the lifecycle
(``Hello``, ``Control``: a handful of messages that say how the test began and ended) is
kept whatever its step. Topics are stream names (``master/state``) or full keys
(``rths/<run>/master/state``), shell patterns allowed (``*/feedback``); none = all.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
from dataclasses import dataclass

import numpy as np

from protocol.messages import BY_NAME
from recordings.mcap_reader import LoggedMessage
from recordings.streams import NativeRecording, stream_of

__all__ = ["LIFECYCLE", "Window", "WindowError", "topic_wanted"]

LIFECYCLE = ("Hello", "Control")


class WindowError(ValueError):
    """A window that selects nothing or makes no sense (the message says what to change)."""


def topic_wanted(stream: str, key: str, patterns: tuple[str, ...]) -> bool:
    """``stream`` / ``key`` matches one of ``patterns`` (shell patterns; none: all)."""
    return not patterns or any(fnmatch.fnmatchcase(stream, p) or fnmatch.fnmatchcase(key, p)
                               for p in patterns)


def _has_seq(msg_type: str) -> bool:
    model = BY_NAME.get(msg_type)
    return model is not None and "seq" in model.model_fields


@dataclass(frozen=True)
class Window:
    """Simulated-time range [start_s, end_s] (None: the recording's start / end) and topics."""

    start_s: float | None = None  # first simulated time kept [s]
    end_s: float | None = None  # last simulated time kept [s]
    topics: tuple[str, ...] = ()  # stream names or keys, shell patterns; () = all

    def __post_init__(self) -> None:
        for name, v in (("--start", self.start_s), ("--end", self.end_s)):
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise WindowError(f"{name} must be a time >= 0 s, got {v}")
        if self.start_s is not None and self.end_s is not None and self.end_s < self.start_s:
            raise WindowError(f"--end {self.end_s:g} s is before --start {self.start_s:g} s")
        object.__setattr__(self, "topics", tuple(self.topics))

    @property
    def everything(self) -> bool:
        return self.start_s is None and self.end_s is None and not self.topics

    def steps(self, dt_s: float) -> tuple[int, int | None]:
        """(k0, k1): the first and last step kept (k1 None: to the end)."""
        eps = 1e-9  # 1.0 s at dt 0.002 s is step 500, not 499.99999
        k0 = 0 if self.start_s is None else math.ceil(self.start_s / dt_s - eps)
        k1 = None if self.end_s is None else math.floor(self.end_s / dt_s + eps)
        return k0, k1

    def keeps_step(self, k: int, dt_s: float) -> bool:
        k0, k1 = self.steps(dt_s)
        return k >= k0 and (k1 is None or k <= k1)

    def keeps(self, m: LoggedMessage, dt_s: float) -> bool:
        """Whether the window keeps the recorded message ``m``."""
        if not topic_wanted(stream_of(m.topic)[1], m.topic, self.topics):
            return False
        if m.msg_type in LIFECYCLE or not _has_seq(m.msg_type):
            return True
        return self.keeps_step(m.sequence, dt_s)

    def check_topics(self, topics: list[str], path: object) -> None:
        """A pattern that matches none of the recording's ``topics`` is a mistake: say so."""
        streams = sorted({stream_of(t)[1] for t in topics})
        for p in self.topics:
            if not any(topic_wanted(stream_of(t)[1], t, (p,)) for t in topics):
                raise WindowError(f"{path}: --topics {p!r} matches no topic; the recording has "
                                  f"{', '.join(streams) or 'none'}")

    def apply(self, rec: NativeRecording) -> NativeRecording:
        """``rec`` with only the window's steps and streams (events: the window's topics)."""
        if self.everything:
            return rec
        key = f"rths/{rec.run_id}/"
        self.check_topics([key + s for s in rec.streams] + [key + e.stream
                                                             for e in rec.events], rec.path)
        k0, k1 = self.steps(rec.dt_s)
        streams = {}
        for name, s in rec.streams.items():
            if not topic_wanted(name, key + name, self.topics):
                continue
            ok = (s.seq >= k0) & (s.seq <= (k1 if k1 is not None else np.iinfo(np.int64).max))
            streams[name] = dataclasses.replace(
                s, seq=s.seq[ok], columns={c: v[ok] for c, v in s.columns.items()})
        if not any(s.seq.size for s in streams.values()):
            raise WindowError(f"{rec.path}: the window {self.describe()} holds no step "
                              f"(the recording has steps 0..{rec.last_seq}, "
                              f"t = 0..{rec.last_seq * rec.dt_s:g} s)")
        events = [e for e in rec.events if topic_wanted(e.stream, key + e.stream, self.topics)
                  and (e.msg_type in LIFECYCLE or self.keeps_step(e.seq, rec.dt_s))]
        return dataclasses.replace(rec, streams=streams, events=events)

    def describe(self) -> str:
        """``t = 1..2 s, topics master/state`` (for messages and metadata)."""
        lo = "start" if self.start_s is None else f"{self.start_s:g}"
        hi = "end" if self.end_s is None else f"{self.end_s:g} s"
        text = f"t = {lo}..{hi}"
        return text + (f", topics {' '.join(self.topics)}" if self.topics else "")
