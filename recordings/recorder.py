"""The recorder node: subscribes to ``rths/<run>/**`` and logs every message to one MCAP.

Wire bytes are logged verbatim (message encoding ``msgpack``, a ``jsonschema`` per message
type); log_time = receive time, publish_time = the sender's time stamp, sequence = step.
It counts what it loses: per topic, a gap in the seq of Target / Feedback / State messages is
counted as lost; undecodable messages are still logged (as type ``Invalid``) and counted.
A seq outside the plausible window (negative, or more than ``SEQ_WINDOW`` steps beyond the
highest seq seen on any topic, or that far behind its topic's highest) is not a step of this
run: it is logged as ``Invalid``, counted in ``out_of_window`` and kept out of the loss count
(one forged seq 2**63 - 1 would otherwise count 9.2e18 lost messages).
With ``recording.mode = "bundle"`` (default) it subscribes to ``rths/<run>/master/**`` only:
the master forwards each step's targets and feedbacks (their wire bytes, with its send and
receive times) in one Bundle after the exchange, which the recorder unpacks onto the
messages' own topics; the hot streams then have a single subscriber each.
The MCAP writer lives here, never in the master loop: its chunk flushes block for
milliseconds. An ``end``/``abort`` Control does not close the file (a forged one would truncate
the recording): the recorder closes on the master's receipt query (``keys.receipt``, after its
end/abort; ``serve_receipt``), after the master is gone once its queue has been empty for
``idle_after_end_s``, on SIGTERM/SIGINT, or after a transport failure, so an aborted run always
leaves a readable recording. On the receipt query it drains its FIFO until it has written every
message the master says it sent (per topic) or the queue stayed empty for ``idle_after_end_s``,
writes ``receipt`` (sent, written, missing per topic) and ``summary`` (the test's summary)
metadata and the master's pace into ``run``, closes, fsyncs file and folder, and only then
answers with its written counts (and any write error). A write error (disk full, I/O error)
stops the recorder at once with ``stats.error`` set (the node then exits 1, and the master,
watching its liveliness, aborts the test): what was written before is salvaged by
``rths recover``.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import shutil
import socket
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mcap
import msgpack

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import encode_model
from protocol.messages import (
    MESSAGE_TYPES,
    Bundle,
    Control,
    Feedback,
    Hello,
    LinkStats,
    Quality,
    State,
    Target,
    Targets,
    json_schema,
)
from protocol.transport import WAKE, Transport, TransportClosed
from protocol.zenoh_transport import zenoh_version
from recordings.mcap_writer import McapLogWriter

_log = logging.getLogger(__name__)

_NAMES = {m.TYPE_ID: m.__name__ for m in MESSAGE_TYPES}
# index of (seq, time) in the decoded array for each type
_SEQ_T = {
    Target.TYPE_ID: (2, 3),
    Feedback.TYPE_ID: (2, 4),  # t_tx_ns
    State.TYPE_ID: (2, 3),
    Control.TYPE_ID: (2, 3),
    Targets.TYPE_ID: (2, 3),
    LinkStats.TYPE_ID: (2, 3),
    Quality.TYPE_ID: (2, 3),
}
_GAP_COUNTED = (Target.TYPE_ID, Feedback.TYPE_ID, State.TYPE_ID, Targets.TYPE_ID)
INVALID_SCHEMA = {"type": "string", "description": "bytes that did not decode as a message, "
                  "or a message whose seq lies outside the run's step window"}
# Plausible distance [steps] of a seq from the highest seen: 200 s at 500 Hz. Legit messages
# are within a few steps (late feedback a few behind); a recorder that missed this many steps
# in a row has failed anyway.
SEQ_WINDOW = 100_000
_TOPICS_CACHED = 1024  # bundle items' full topics kept (a run has a few per site)


@dataclass
class RecorderStats:
    path: str
    messages: int = 0
    lost: int = 0
    invalid: int = 0
    out_of_window: int = 0
    topics: int = 0
    end: str = ""
    error: str = ""  # a write error that stopped the recording (empty: none)
    written: dict = field(default_factory=dict)  # topic (under rths/<run>/) -> messages
    sent: dict | None = None  # the master's sent counts from its receipt query (None: none)
    missing: dict = field(default_factory=dict)  # topic -> sent - written (> 0 only)
    # topic -> seqs the master says no slave answered (delay-tolerant: a slave skips due seqs
    # behind a stall): gaps in the file by design, not lost by the recording
    unanswered: dict = field(default_factory=dict)


def _unanswered(req: dict | None) -> dict[str, int]:
    """The receipt query's ``unanswered`` counts per topic (non-negative ints; else none)."""
    una = (req or {}).get("unanswered")
    if not isinstance(una, dict):
        return {}
    return {str(t): n for t, n in una.items() if type(n) is int and n > 0}


class Recorder:
    def __init__(self, transport: Transport, run: str, path: Path, metadata: dict[str, dict],
                 config_hash: str, *, idle_after_end_s: float = 0.5,
                 capacity: int = 200_000, key_expr: str | None = None,
                 attachments: list[tuple[str, str, bytes]] = (),
                 serve_hello: bool = True, claimed: bool = False,
                 receipt_idle_s: float = 2.0) -> None:
        self.t = transport
        self.run_id = run
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # the file is created exclusively (an existing one is never overwritten); ``claimed``:
        # an empty file the caller created exclusively for this recording (claim_path)
        if claimed and self.path.stat().st_size:
            raise FileExistsError(f"{self.path}: exists and is not empty; refusing to "
                                  "overwrite it")
        self.writer = McapLogWriter(self.path, exclusive=not claimed)
        self.receipt_idle_s = receipt_idle_s
        for m in MESSAGE_TYPES:
            self.writer.add_schema(m.__name__, json_schema(m))
        self.writer.add_schema("Invalid", INVALID_SCHEMA)
        for name, data in metadata.items():
            self.writer.add_metadata(name, {k: str(v) for k, v in data.items()})
        for name, media_type, blob in attachments:  # recordings.meta.run_attachments
            self.writer.add_attachment(name, media_type, blob)
        self.stats = RecorderStats(path=str(self.path))
        self.config_hash = config_hash
        self.idle_after_end_s = idle_after_end_s
        self._seqs: dict[str, list[int]] = {}  # topic -> [lowest seq, highest seq, count]
        self._seq_hi = 0  # highest accepted seq over all topics (anchors the window)
        self._stop = threading.Event()
        self._closed = False
        self._closed_evt = threading.Event()
        self._receipt: dict | None = None  # the master's receipt query (sent, summary, pace)
        self._receipt_evt = threading.Event()
        self.replied = threading.Event()  # the receipt's answer went out
        self._master_gone = False
        self._run_meta = dict(metadata.get("run", {}))
        self.written: dict[str, int] = {}  # topic under the run's prefix -> messages written
        self._topics: dict[str, str] = {}  # a bundle item's topic -> the full topic
        # subscribe first, then announce: a hello answer means the subscriber is live
        self._prefix = f"{keys.ROOT}/{run}/"
        # everything of the run (recording.mode = "all"), or the master's streams only, where
        # the master forwards each step's exchange in a Bundle (recording.mode = "bundle")
        self.chan = transport.subscribe(key_expr or keys.all_of_run(run), capacity=capacity)
        if serve_hello:  # a daemon's hello is served by its rths.daemon.RunLobby instead
            transport.serve(keys.hello(run, "recorder"), self._hello)
        self.serve_receipt()
        self._token = transport.liveliness(keys.alive(run, "recorder"))

    def _hello(self) -> bytes:
        info: dict = {"path": str(self.path)}
        try:  # the free disk where the file grows (the operator's console shows it)
            info["free_bytes"] = shutil.disk_usage(Path(self.path).resolve().parent).free
        except OSError:
            pass
        return encode_model(Hello(node="recorder", config_hash=self.config_hash,
                                  pid=os.getpid(), host=socket.gethostname(),
                                  info=json.dumps(info),
                                  insecure=not self.t.secure))

    def _log_bundle(self, obj: list, t_rx: int, payload: bytes, topic: str) -> None:
        """Unpack a master's Bundle: log each message on its own topic, wire bytes as sent."""
        items = obj[4] if len(obj) > 4 else None
        if type(items) is not list:
            self._invalid(topic, payload, t_rx)
            return
        topics = self._topics
        for it in items:
            if (type(it) is not list or len(it) != 3 or type(it[0]) is not str
                    or type(it[1]) is not int or type(it[2]) is not bytes):
                self._invalid(topic, payload, t_rx)
                continue
            rel = it[0]
            full = topics.get(rel)
            if full is None:
                if len(topics) >= _TOPICS_CACHED:
                    topics.clear()  # bounded: forged bundles naming new topics
                full = topics[rel] = self._prefix + rel
            self._log(full, it[2], it[1], rel)

    def _invalid(self, topic: str, payload: bytes, t_rx: int) -> None:
        self.stats.invalid += 1
        self.writer.write(topic, "Invalid", payload, t_rx, t_rx, 0)
        self.stats.messages += 1

    def _log(self, topic: str, payload: bytes, t_rx: int, rel: str | None = None) -> str | None:
        """Write one message; returns the control command it carries, if any. ``rel``: the
        topic under the run's prefix, when the caller knows it (a bundle's item)."""
        try:
            obj = msgpack.unpackb(payload, raw=False)
            tid = obj[0]
            if tid == Bundle.TYPE_ID:
                self._log_bundle(obj, t_rx, payload, topic)
                return None
            name = _NAMES[tid]
            i_seq, i_t = _SEQ_T.get(tid, (None, None))
            seq = obj[i_seq] if i_seq is not None else 0
            t_pub = obj[i_t] if i_t is not None else t_rx
            if type(seq) is not int or type(t_pub) is not int:
                raise TypeError("seq/time not int")
        except OSError:
            raise  # the disk, not the message: stops the recording (run)
        except Exception:
            self._invalid(topic, payload, t_rx)
            return None
        if tid in _GAP_COUNTED:
            # per topic: lowest and highest seq and how many; the messages may arrive out of
            # order (a late feedback forwarded in a later bundle), so gaps are counted at the end
            span = self._seqs.get(topic)
            if (seq < 0 or seq > self._seq_hi + SEQ_WINDOW
                    or (span is not None and seq < span[1] - SEQ_WINDOW)):
                self.stats.out_of_window += 1  # logged verbatim, but not a step of this run
                self.writer.write(topic, "Invalid", payload, t_rx, t_rx, 0)
                self.stats.messages += 1
                return None
            if seq > self._seq_hi:
                self._seq_hi = seq
            if span is None:
                self._seqs[topic] = [seq, seq, 1]
            else:
                if seq < span[0]:
                    span[0] = seq
                elif seq > span[1]:
                    span[1] = seq
                span[2] += 1
        self.writer.write(topic, name, payload, t_rx, t_pub if t_pub > 0 else 0,
                          seq if seq > 0 else 0)
        self.stats.messages += 1
        if rel is None:
            rel = topic[len(self._prefix):] if topic.startswith(self._prefix) else topic
        written = self.written
        written[rel] = written.get(rel, 0) + 1
        if tid == Control.TYPE_ID and topic.endswith("/master/state"):
            return obj[4]
        return None

    def _lost(self) -> int:
        """Messages missing from the seq ranges seen (duplicates count as received once),
        less the seqs the master's receipt says were never answered (``unanswered``)."""
        una = self.stats.unanswered
        cut = len(self._prefix)
        return sum(max(0, hi - lo + 1 - n - una.get(t[cut:], 0))
                   for t, (lo, hi, n) in self._seqs.items())

    def _missing(self) -> dict[str, int]:
        sent = (self._receipt or {}).get("sent") or {}
        return {t: n - self.written.get(t, 0) for t, n in sent.items()
                if n > self.written.get(t, 0)}

    def run(self) -> RecorderStats:
        """Record until the master's receipt query (then drain what it sent), until the master
        is gone and the queue has been empty for ``idle_after_end_s``, or until stopped."""
        idle_since = None
        try:
            while not self._stop.is_set():
                draining = self._receipt is not None or self._master_gone
                if draining:
                    rx = self.chan.try_recv()
                    if rx is None:
                        if self._receipt is not None and not self._missing():
                            break  # the queue is drained and everything the master sent is
                            # written, the end/abort included
                        idle_since = idle_since or time.monotonic()
                        idle_s = (self.receipt_idle_s if self._receipt is not None
                                  else self.idle_after_end_s)
                        if time.monotonic() - idle_since > idle_s:
                            break
                        time.sleep(0.005)
                        continue
                    idle_since = None
                else:
                    rx = self.chan.recv()
                if rx is WAKE:
                    continue
                cmd = self._log(rx.key, rx.payload, rx.t_rx_ns)
                if cmd in ("end", "abort"):
                    self.stats.end = cmd  # noted; the file closes on the receipt, not here
        except TransportClosed:
            self.stats.end = self.stats.end or "transport closed"
        except OSError as exc:
            self.stats.error = f"cannot write {self.path}: {exc.strerror or exc}"
            self.stats.end = "write error"
            self.withdraw_liveliness()
        finally:
            self.close()
        return self.stats

    def serve_receipt(self) -> None:
        """Serve ``keys.receipt(run)`` (the master's query after its end/abort)."""
        self.t.serve_request(keys.receipt(self.run_id), self.on_receipt,
                             on_replied=self.replied.set)

    def wait_replied(self, timeout_s: float = 5.0) -> bool:
        """After ``run``: wait until the receipt's answer went out (if one was asked for), so
        the session is not closed under it."""
        return self._receipt is None or self.replied.wait(timeout_s)

    def on_receipt(self, payload: bytes, timeout_s: float = 60.0) -> bytes:
        """The master's receipt query (JSON ``{"sent": {topic: n}, "summary": {...}, "pace":
        str, "unanswered": {topic: n}}``): drain, close, fsync, then answer JSON
        ``{"written", "missing", "lost", "unanswered", "messages", "error"}``."""
        try:
            req = json.loads(payload or b"{}")
            if not isinstance(req, dict) or not isinstance(req.get("sent", {}), dict):
                raise ValueError("not a receipt request")
        except ValueError as exc:
            return json.dumps({"error": f"bad receipt request: {exc}"}).encode()
        if self._receipt is None and not self._closed:
            self._receipt = req
            self._receipt_evt.set()
            self.chan.wake()
        if not self._closed_evt.wait(timeout_s):
            return json.dumps({"error": "recorder did not close its file in time"}).encode()
        st = self.stats
        return json.dumps({"written": st.written, "missing": st.missing, "lost": st.lost,
                           "unanswered": st.unanswered, "messages": st.messages,
                           "invalid": st.invalid,
                           "out_of_window": st.out_of_window, "error": st.error,
                           "path": st.path, "receipt": self._receipt is req}).encode()

    def master_gone(self) -> None:
        """The master's liveliness is gone: drain what is queued, close once it is empty."""
        self._master_gone = True
        self.chan.wake()

    def stop(self) -> None:
        self._stop.set()
        self.chan.close()

    def withdraw_liveliness(self) -> None:
        """A recording that failed: the master notices at once (its liveliness watch) while the
        receipt queryable stays to tell it why."""
        tok, self._token = self._token, None
        if tok is not None:
            try:
                tok.undeclare()
            except Exception as exc:  # the session already closing: its token goes with it
                _log.warning("liveliness token not withdrawn: %s", exc)

    def _write_receipt(self) -> None:
        req = self._receipt
        if req is None:
            return
        self.stats.sent = {t: int(n) for t, n in (req.get("sent") or {}).items()}
        self.writer.add_metadata("receipt", {
            "sent": json.dumps(self.stats.sent, sort_keys=True),
            "written": json.dumps(self.written, sort_keys=True),
            "missing": json.dumps(self.stats.missing, sort_keys=True),
            "lost": str(self.stats.lost),
            "unanswered": json.dumps(self.stats.unanswered, sort_keys=True)})
        if isinstance(req.get("summary"), dict):
            self.writer.add_metadata("summary", {"json": json.dumps(req["summary"])})
        if req.get("pace"):  # the pace the master ran (a daemon recorder cannot know it)
            self.writer.add_metadata("run", {**{k: str(v) for k, v in self._run_meta.items()},
                                             "pace": str(req["pace"])})

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.stats.topics = len(self._seqs)
            self.stats.written = dict(self.written)
            self.stats.missing = self._missing()
            self.stats.unanswered = _unanswered(self._receipt)
            self.stats.lost = self._lost() + sum(self.stats.missing.values())
            try:
                if not self.stats.error:
                    self._write_receipt()
                self.writer.close(fsync=True)
                _fsync_dir(self.path.parent)
            except OSError as exc:  # the summary and footer did not fit: recover salvages
                self.stats.error = self.stats.error or (
                    f"cannot finish {self.path}: {exc.strerror or exc}")
                try:
                    self.writer.close()
                except OSError:
                    pass
        finally:
            self._closed_evt.set()


def claim_path(path: Path) -> Path:
    """Create ``path`` empty and exclusively (``FileExistsError`` with a clear message if it
    exists): the recording's file is then this run's, whoever else starts with the same
    name. Its folder is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
    except FileExistsError:
        raise FileExistsError(f"{path}: exists; refusing to overwrite it (another run's "
                              "recording? use --force or another --out)") from None
    return path


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def host_metadata() -> dict[str, str]:

    return {
        "host": socket.gethostname(), "platform": platform.platform(),
        "python": sys.version.split()[0], "protocol_version": str(PROTOCOL_VERSION),
        "zenoh": zenoh_version(), "mcap": getattr(mcap, "__version__", "?"),
        "started_ns": str(time.time_ns()),
    }


def write_stats(stats: RecorderStats, path: Path) -> None:
    Path(path).write_text(json.dumps(asdict(stats), indent=2))
