"""Structured node logs through ``logging``: one line per event on stderr, with the node's name.

Each node logs to the logger ``rths.node.<node>`` (``node_logger``); its handler writes

``text``: ``[node] event key=value ...`` (a free-text ``msg`` field is printed as is);
``json``: one JSON object per line, ``{"ts": <ISO 8601 UTC>, "t_ns": <int ns>, "node": ...,
"event": ..., <fields>}`` (``rths node ... --log-format json``), for a log collector.

A record of any other logger (a module's ``logging.getLogger(__name__)``: a failed callback,
a step that could not be undone) reaches the same handler once the node set it up as the root
logger's (``setup_node_logging``), under the node's name, event ``warning`` / ``error`` /...
Never called per step: only on transitions, handshakes and ends.
"""

from __future__ import annotations

import json
import logging
import sys
import time
from datetime import UTC, datetime
from typing import IO, Literal

LogFormat = Literal["text", "json"]

_PREFIX = "rths.node."


class NodeFormatter(logging.Formatter):
    """A record as one line of the node log format. The event and the fields come from the
    record's ``rths_event`` / ``rths_fields`` (``EventLog``); a plain record's event is its
    level name, lower case, unless INFO (then a free-text ``message``)."""

    def __init__(self, node: str, fmt: LogFormat = "text") -> None:
        if fmt not in ("text", "json"):
            raise ValueError(f"log format {fmt!r}: use text or json")
        super().__init__()
        self.node, self.fmt = node, fmt

    def format(self, record: logging.LogRecord) -> str:
        event = getattr(record, "rths_event", None)
        fields: dict[str, object] = dict(getattr(record, "rths_fields", None) or {})
        msg = record.getMessage()
        tb = ""
        if event is None:
            event = "message" if record.levelno == logging.INFO else record.levelname.lower()
            if not record.name.startswith(_PREFIX) and event != "message":
                fields["logger"] = record.name
            if record.exc_info:
                tb = self.formatException(record.exc_info)
        if self.fmt == "json":
            t_ns = getattr(record, "rths_t_ns", None) or int(record.created * 1e9)
            rec: dict[str, object] = {
                "ts": datetime.fromtimestamp(t_ns / 1e9, UTC).isoformat(timespec="microseconds"),
                "t_ns": t_ns, "node": self.node, "event": event}
            if msg:
                rec["msg"] = msg
            rec.update(fields)
            if tb:
                rec["traceback"] = tb
            return json.dumps(rec, default=str)
        kv = " ".join(f"{k}={v}" for k, v in fields.items())
        if getattr(record, "rths_event", None) is not None:
            shown = "" if msg else event  # an event with a text: the text says it
        else:
            shown = "" if event == "message" else event
        line = " ".join(p for p in (f"[{self.node}]", shown, msg, kv) if p)
        return f"{line}\n{tb}" if tb else line


class _StderrHandler(logging.Handler):
    """Writes to ``stream``, or to the ``sys.stderr`` of the moment (a test's capture, a
    redirected one), flushed per line."""

    def __init__(self, stream: IO[str] | None = None, key: tuple = ()) -> None:
        super().__init__()
        self.stream = stream
        self.key = key  # (format, stream) it was made for (node_logger)

    def emit(self, record: logging.LogRecord) -> None:
        try:
            out = self.stream or sys.stderr
            out.write(self.format(record) + "\n")
            out.flush()
        except (OSError, ValueError):  # a closed stream (a node ending): nothing to tell
            return


def node_logger(node: str, fmt: LogFormat | None = None,
                stream: IO[str] | None = None) -> logging.Logger:
    """The logger ``rths.node.<node>``, writing the node log format to ``stream`` (default:
    stderr). ``fmt`` None: the format it has (text when new); a ``fmt`` or ``stream`` other than
    its own replaces its handler. It does not propagate (the root's handler of
    ``setup_node_logging`` would print the line twice)."""
    log = logging.getLogger(_PREFIX + node)
    mine = [h for h in log.handlers if isinstance(h, _StderrHandler)]
    if mine and (fmt is None or mine[0].key == (fmt, stream)):
        return log
    for h in mine:
        log.removeHandler(h)
    h = _StderrHandler(stream, (fmt or "text", stream))
    h.setFormatter(NodeFormatter(node, fmt or "text"))
    log.addHandler(h)
    log.setLevel(logging.INFO)
    log.propagate = False
    return log


def setup_node_logging(node: str, fmt: LogFormat = "text") -> None:
    """In a node's process: every logger's WARNING and above (a module's) printed as a line of
    ``node``'s log, in ``fmt``."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if isinstance(h, _StderrHandler):
            root.removeHandler(h)
    h = _StderrHandler()
    h.setFormatter(NodeFormatter(node, fmt))
    h.setLevel(logging.WARNING)
    root.addHandler(h)


class EventLog:
    """Events of one node in one format, through its logger (``node_logger``); ``log(msg)``
    is the free-text form the slave supervisor and the recorder use (event ``message``)."""

    def __init__(self, node: str, fmt: LogFormat = "text", stream: IO[str] | None = None) -> None:
        if fmt not in ("text", "json"):
            raise ValueError(f"log format {fmt!r}: use text or json")
        self.node = node
        self.fmt = fmt
        self.stream = stream
        self.logger = node_logger(node, fmt, stream)

    def event(self, event: str, msg: str = "", **fields: object) -> None:
        self.logger.info(msg, extra={"rths_event": event, "rths_fields": fields,
                                     "rths_t_ns": time.time_ns()})

    def log(self, msg: str) -> None:
        self.event("message", msg)
