"""``rths slice IN OUT --start S --end S [--topics ...]``: a window of a recording as a new,
self-contained recording (``ros2 bag convert`` with a time range and topics).

The slice holds the window's messages as they were recorded (wire bytes, log and publish
times, sequence), every schema, every metadata record of the source (config, run, versions,
host, receipt, summary) plus a ``slice`` record (source, window, first and last step), and
every attachment (ground motion, record file). ``rths info``, ``report``, ``export``, ``play``
and ``replay`` read it as any recording.

Replay needs the model's state at the window's first step, which depends on every step
before it; the slice therefore attaches ``replay_prefix.npy``: the measured forces
``force_meas_n`` of steps 1..k0-1 (an (k0-1, 1 + n_sites) float64 array: seq, then one column
per site, the master's ``State`` values bit for bit). ``rths replay`` of the slice runs those
steps first, then checks every state of the window bit for bit. Slicing a slice extends the
prefix. Without ``master/state`` in ``--topics`` there is nothing to replay (the slice says so).

The output is written to a temporary file and renamed: a failed slice leaves nothing behind,
and it never replaces its input or (without ``force``) an existing file.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.codec import STATE_I, decode
from recordings.mcap_format import RecordingError
from recordings.mcap_reader import (
    Attachment,
    read_attachments,
    read_messages,
    read_metadata,
    read_schemas,
)
from recordings.mcap_summary import info
from recordings.meta import NPY_MEDIA_TYPE, npy_bytes
from recordings.native import require_native
from recordings.rewrite import write_recording
from recordings.window import Window, WindowError

__all__ = ["PREFIX_ATTACHMENT", "SLICE_METADATA", "SliceReport", "attached_prefix",
           "slice_recording"]

PREFIX_ATTACHMENT = "replay_prefix.npy"
SLICE_METADATA = "slice"


@dataclass(frozen=True)
class SliceReport:
    messages: int  # messages written
    first_seq: int  # first step of the window kept
    last_seq: int  # last step kept
    prefix_steps: int  # steps before the window attached for replay (0: none needed/possible)


def attached_prefix(path: Path | str) -> np.ndarray | None:
    """The (k0-1, 1 + n_sites) replay prefix of a slice (seq, force_meas_n...), or None."""
    att = read_attachments(path).get(PREFIX_ATTACHMENT)
    if att is None:
        return None
    return np.load(io.BytesIO(att.data), allow_pickle=False)


def _dt(meta: dict) -> float:
    cfg = json.loads(meta["config"]["json"])
    return float(meta.get("run", {}).get("dt_s") or cfg["run"]["dt_s"])


def slice_recording(src: Path | str, dst: Path | str, window: Window,
                    force: bool = False) -> SliceReport:
    """Write the ``window`` of the native recording ``src`` to ``dst`` (see the module doc).

    Raises ``WindowError`` (empty window, unknown topic), ``FileExistsError`` / ``ValueError``
    (destination refused) or ``RecordingError`` (``src`` not a complete native recording).
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and dst.resolve() == src.resolve():
        raise ValueError(f"{dst}: is the input recording; refusing to write over it")
    if dst.exists() and not force:
        raise FileExistsError(f"{dst}: exists; refusing to overwrite it (use --force)")
    require_native(src, "slice")
    meta = read_metadata(src)
    dt_s = _dt(meta)
    window.check_topics(list(info(src).topics), src)
    k0, k1 = window.steps(dt_s)
    old = attached_prefix(src)
    prefix = [] if old is None else [row for row in old if row[0] < k0]
    kept, first, last = [], None, None
    state_seen = False
    i_seq, i_f = STATE_I["seq"], STATE_I["force_meas_n"]
    for m in read_messages(src):
        if m.msg_type == "State" and m.sequence < k0:  # before the window: the replay prefix
            st = decode(m.payload)
            prefix.append(np.array([st[i_seq], *st[i_f]], dtype=float))
        if not window.keeps(m, dt_s):
            continue
        kept.append(m)
        if m.msg_type == "State":
            state_seen = True
        if m.msg_type not in ("Hello", "Control") and window.keeps_step(m.sequence, dt_s):
            first = m.sequence if first is None else min(first, m.sequence)
            last = m.sequence if last is None else max(last, m.sequence)
    if first is None:
        raise WindowError(f"{src}: the window {window.describe()} holds no step message")
    prefix_arr = _prefix(prefix, first, src) if state_seen and first > 1 else None
    metadata = {name: data for name, data in meta.items() if name != SLICE_METADATA}
    metadata[SLICE_METADATA] = {
        "source": str(src), "window": window.describe(), "start_s": repr(window.start_s),
        "end_s": repr(window.end_s), "topics": json.dumps(list(window.topics)),
        "first_seq": str(first), "last_seq": str(last),
        "prefix_steps": str(0 if prefix_arr is None else len(prefix_arr))}
    attachments = [a for a in read_attachments(src).values() if a.name != PREFIX_ATTACHMENT]
    if prefix_arr is not None:
        attachments.append(Attachment(PREFIX_ATTACHMENT, NPY_MEDIA_TYPE, npy_bytes(prefix_arr)))
    write_recording(dst, read_schemas(src), metadata, attachments, kept)
    return SliceReport(len(kept), int(first), int(last),
                       0 if prefix_arr is None else len(prefix_arr))


def _prefix(rows: list[np.ndarray], first: int, src: Path) -> np.ndarray:
    """Steps 1..first-1 in order, one row each, or a RecordingError naming the gap."""
    by_seq = {int(r[0]): r for r in rows}
    missing = [k for k in range(1, first) if k not in by_seq]
    if missing:
        raise RecordingError(src, f"the master's state of step {missing[0]} is not in the "
                                  f"recording ({len(missing)} steps before the window missing): "
                                  f"the slice could not be replayed; give --topics without "
                                  f"master/state, or slice from step {missing[-1] + 1}")
    return np.array([by_seq[k] for k in range(1, first)])

