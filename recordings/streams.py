"""A native recording as tables on the step grid, built generically from the message models.

A *stream* is a key below ``rths/<run>/`` (``master/state``, ``actuator/feedback``, ...).
Every message type whose model has a ``seq`` field and only numeric fields (int, float, or
lists of them) is a *step message*; its stream becomes a table of one row per step: the
column names are the model's field names (``protocol.messages``; a list field ``f`` becomes
``f[0]``, ``f[1]``, ...), the units come from the names (``_m`` m, ``_mps`` m/s, ``_mps2``
m/s², ``_n`` N, ``_ns`` ns, ``_s`` s) or from a ``[unit]`` in the field's description.
Simulated time is t_s = seq·Δt. Lifecycle messages (``Control``) are kept as events. Nothing
here knows the names of particular fields, streams or sites.
"""

from __future__ import annotations

import json
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from protocol.codec import DecodeError, decode, to_dict
from protocol.messages import BY_NAME
from recordings.mcap_reader import read_messages, read_metadata
from recordings.native import require_native

_UNIT_SUFFIXES = (("_mps2", "m/s^2"), ("_mps", "m/s"), ("_ns", "ns"), ("_hz", "Hz"),
                  ("_kg", "kg"), ("_n", "N"), ("_m", "m"), ("_s", "s"))
_UNIT_IN_TEXT = re.compile(r"\[([^\]]+)\]\s*(?:\(.*\))?\s*;?.*$")


def unit_of(name: str, description: str | None = "") -> str:
    """Unit of a field from its name's suffix, else from a ``[unit]`` in its description."""
    base = name.split("[", 1)[0]
    for suffix, unit in _UNIT_SUFFIXES:
        if base.endswith(suffix):
            return unit
    m = _UNIT_IN_TEXT.search(description or "")
    return m.group(1) if m else ""


def strip_unit_suffix(name: str) -> str:
    """``disp_m`` -> ``disp``: the name without its SI unit suffix (shown in another unit)."""
    for suffix, _ in _UNIT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def _numeric(annotation: Any) -> bool:
    if annotation in (int, float):
        return True
    origin = typing.get_origin(annotation)
    if origin in (list, tuple):
        return all(a in (int, float) or a is Ellipsis for a in typing.get_args(annotation))
    if origin in (typing.Union, types.UnionType):
        return all(_numeric(a) or a is type(None) for a in typing.get_args(annotation))
    return False


def is_step_type(msg_type: str) -> bool:
    """A message type recorded once per step: a ``seq`` field and only numeric fields."""
    model = BY_NAME.get(msg_type)
    return (model is not None and "seq" in model.model_fields
            and all(_numeric(f.annotation) for f in model.model_fields.values()))


@dataclass(frozen=True)
class Stream:
    """One stream's step messages: ``columns[c][i]`` is the value at step ``seq[i]``."""

    name: str
    msg_type: str
    seq: np.ndarray  # int64, ascending, unique
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    descriptions: dict[str, str]
    duplicates: int = 0  # messages with a seq already seen (the first one is kept)

    def on_grid(self, column: str, n: int) -> np.ndarray:
        """``column`` on the grid seq = 0..n-1 (NaN where the stream has no message)."""
        out = np.full(n, np.nan)
        ok = self.seq < n
        out[self.seq[ok]] = self.columns[column][ok]
        return out


@dataclass(frozen=True)
class Event:
    stream: str
    msg_type: str
    seq: int
    log_time_ns: int
    fields: dict[str, Any]


@dataclass(frozen=True)
class NativeRecording:
    """A native recording's step streams, events, config and metadata."""

    path: Path
    run_id: str
    dt_s: float
    config: dict[str, Any]
    metadata: dict[str, dict[str, str]]
    streams: dict[str, Stream]
    events: list[Event] = field(default_factory=list)

    @property
    def last_seq(self) -> int:
        return max((int(s.seq[-1]) for s in self.streams.values() if s.seq.size), default=0)

    @property
    def pace(self) -> str:
        return self.metadata.get("run", {}).get("pace", self.config.get("run", {}).get("pace",
                                                                                        "?"))


def stream_of(topic: str) -> tuple[str, str]:
    """``rths/<run>/<stream...>`` -> (run, stream)."""
    parts = topic.split("/", 2)
    if len(parts) < 3:
        return "", topic
    return parts[1], parts[2]


def _flatten(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, list | tuple):
            for i, x in enumerate(v):
                out[f"{k}[{i}]"] = x
        else:
            out[k] = v
    return out


def load_recording(path: Path | str, needed_for: str = "reading it") -> NativeRecording:
    """Read a native recording (RecordingError for an export or a foreign file)."""
    path = Path(path)
    require_native(path, needed_for)
    meta = read_metadata(path)
    cfg = json.loads(meta["config"]["json"])
    dt_s = float(meta.get("run", {}).get("dt_s") or cfg["run"]["dt_s"])
    rows: dict[str, dict[int, dict[str, Any]]] = {}
    types_: dict[str, str] = {}
    dups: dict[str, int] = {}
    events: list[Event] = []
    run_id = meta.get("run", {}).get("run_id", "")
    step_type = {name: is_step_type(name) for name in BY_NAME}
    for m in read_messages(path):
        if m.msg_type not in BY_NAME:
            continue  # "Invalid": logged verbatim, counted by `rths info`
        try:
            d = to_dict(decode(m.payload))
        except DecodeError:
            continue
        run, stream = stream_of(m.topic)
        run_id = run_id or run
        if not step_type[m.msg_type]:
            events.append(Event(stream, m.msg_type, int(d.get("seq", m.sequence)),
                                m.log_time_ns, d))
            continue
        per_seq = rows.setdefault(stream, {})
        types_[stream] = m.msg_type
        if d["seq"] in per_seq:
            dups[stream] = dups.get(stream, 0) + 1
            continue
        per_seq[d["seq"]] = _flatten(d)
    streams = {}
    for name in sorted(rows):
        per_seq = rows[name]
        seqs = np.array(sorted(per_seq), dtype=np.int64)
        model = BY_NAME[types_[name]]
        keys = set().union(*per_seq.values())  # every row's columns, found in one pass
        cols: list[str] = []
        for f in model.model_fields:
            cols.extend([f] if f in keys else sorted(
                (k for k in keys if k.startswith(f + "[")), key=lambda k: int(k[len(f) + 1:-1])))
        columns = {}
        for c in cols:
            vals = [per_seq[int(s)].get(c) for s in seqs]
            integer = all(type(v) is int for v in vals)
            columns[c] = (np.array(vals, dtype=np.int64) if integer else
                          np.array([np.nan if v is None else v for v in vals], dtype=float))
        desc = {c: model.model_fields[c.split("[", 1)[0]].description or "" for c in cols}
        streams[name] = Stream(name, types_[name], seqs, columns,
                               {c: unit_of(c, desc[c]) for c in cols}, desc, dups.get(name, 0))
    return NativeRecording(path, run_id, dt_s, cfg, meta, streams, events)
