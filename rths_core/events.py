"""Structured node logs: one line per event on stderr.

``text``: ``[node] event key=value ...`` (a free-text ``msg`` field is printed as is);
``json``: one JSON object per line, ``{"ts": <ISO 8601 UTC>, "t_ns": <int ns>, "node": ...,
"event": ..., <fields>}`` (``rths node ... --log-format json``), for a log collector.
Never called per step: only on transitions, handshakes and ends.
"""

from __future__ import annotations

import json
import sys
import time
from datetime import UTC, datetime
from typing import IO, Literal

LogFormat = Literal["text", "json"]


class EventLog:
    """Writes events of one node in one format; ``log(msg)`` is the free-text form the slave
    supervisor and the recorder use (event ``message``)."""

    def __init__(self, node: str, fmt: LogFormat = "text", stream: IO[str] | None = None) -> None:
        if fmt not in ("text", "json"):
            raise ValueError(f"log format {fmt!r}: use text or json")
        self.node = node
        self.fmt = fmt
        self.stream = stream

    def event(self, event: str, msg: str = "", **fields: object) -> None:
        out = self.stream or sys.stderr
        t_ns = time.time_ns()
        if self.fmt == "json":
            rec: dict[str, object] = {
                "ts": datetime.fromtimestamp(t_ns / 1e9, UTC).isoformat(timespec="microseconds"),
                "t_ns": t_ns, "node": self.node, "event": event}
            if msg:
                rec["msg"] = msg
            rec.update(fields)
            line = json.dumps(rec, default=str)
        else:
            kv = " ".join(f"{k}={v}" for k, v in fields.items())
            line = " ".join(p for p in (f"[{self.node}]", event if not msg else "", msg, kv) if p)
        print(line, file=out, flush=True)

    def log(self, msg: str) -> None:
        self.event("message", msg)
