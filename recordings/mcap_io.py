"""MCAP file layer of the recorder: write wire bytes verbatim, read them back, summarise.

Every message of a test run is msgpack bytes on the wire. The recorder logs those
bytes unchanged:

* message encoding ``msgpack``, one schema per message type, schema encoding
  ``jsonschema`` (the JSON schema text comes from the caller);
* ``log_time`` = receive time, ``publish_time`` = the sender's send time, both int ns;
* ``sequence`` = step index (uint32);
* run config, versions and host info as MCAP metadata records.

Crash safety: chunks are small (64 KiB uncompressed by default) and zstd-compressed, and
every finished chunk reaches the OS as soon as it is closed. A killed recorder leaves a
file whose completed chunks are all on disk but which has no summary or footer;
:func:`read_messages` refuses it with a :class:`RecordingError` and
:func:`recordings.recover.recover` (``rths recover``) salvages it into a valid file.

The writer blocks for milliseconds when it closes a chunk (compression): it belongs in
the recorder process, never in the master loop.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from time import time_ns as _time_ns
from types import TracebackType
from typing import Any, BinaryIO

import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Header
from mcap.stream_reader import StreamReader
from mcap.summary import Summary
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "MCAP_MAGIC",
    "MESSAGE_ENCODING",
    "SCHEMA_ENCODING",
    "LoggedMessage",
    "Attachment",
    "McapLogWriter",
    "RecordingError",
    "RecordingInfo",
    "TopicInfo",
    "format_info",
    "info",
    "read_attachments",
    "read_messages",
    "read_metadata",
    "read_schemas",
]

MCAP_MAGIC = b"\x89MCAP0\r\n"
MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
DEFAULT_CHUNK_SIZE = 64 * 1024
DEFAULT_PROFILE = "rths"
LIBRARY = f"rths-recordings; {LIBRARY_IDENTIFIER}"

_U32_MASK = 0xFFFF_FFFF
_U64_MAX = 0xFFFF_FFFF_FFFF_FFFF
# Footer record (opcode + length + 3 fields) followed by the closing magic.
_FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4
_TAIL_SIZE = _FOOTER_RECORD_SIZE + len(MCAP_MAGIC)
_COMPRESSIONS = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}
# Everything a damaged file can make the mcap reader (or the codecs under it) raise.
_READ_ERRORS = (
    McapError,
    zstandard.ZstdError,
    struct.error,
    ValueError,  # includes mcap's CRCValidationError and UnicodeDecodeError
    KeyError,  # a message whose channel or schema is not in the summary
    EOFError,
    MemoryError,  # a corrupt length asking for gigabytes
)


class RecordingError(Exception):
    """A recording file cannot be read as a complete MCAP.

    Parameters
    ----------
    path : Path
        The file concerned.
    reason : str
        What is wrong with it, and what to do about it.
    """

    def __init__(self, path: Path | str, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = Path(path)
        self.reason = reason


# --------------------------------------------------------------------------- writing


class _ChunkFlushingFile(io.BufferedWriter):
    """Buffered binary file whose every ``write`` is handed to the OS at once.

    mcap's ``Writer`` only writes whole records to its stream: the header, a finished
    chunk, that chunk's message indexes, a metadata record, the summary. Flushing after
    each of those writes (a few syscalls per 64 KiB chunk) means a process killed at any
    instant leaves every completed chunk on disk; nothing sits in a Python buffer.
    """

    def write(self, data: Any) -> int:  # type: ignore[override]
        n = super().write(data)
        self.flush()
        return n


class McapLogWriter:
    """Append-only MCAP writer for wire messages (msgpack payloads, jsonschema schemas).

    Parameters
    ----------
    path : Path
        Output file; created or truncated (``exclusive=True``: created, or
        ``FileExistsError`` if it exists).
    chunk_size : int, optional
        Uncompressed bytes after which a chunk is closed, compressed and written
        (default 64 KiB). A crash loses at most the chunk in progress, i.e. about
        ``chunk_size / (31 + payload bytes)`` messages.
    compression : {"zstd", "lz4", "none"}, optional
        Chunk compression (default ``"zstd"``).
    profile : str, optional
        MCAP header profile (default ``"rths"``).
    message_encoding : str, optional
        Message encoding of every channel (default ``"msgpack"``; the JSON export
        uses ``"json"``).

    Notes
    -----
    Usage: ``add_schema`` once per message type, ``add_metadata`` for the run config,
    versions and host info, then ``write`` per received message, then ``close`` (or use
    the writer as a context manager, which closes even when the run raises).

    One channel per (topic, msg type), registered the first time the pair is written.
    A topic normally carries one type; one that carries several (e.g. "Invalid" for
    undecodable messages) gets one channel per type, all with the same topic.
    """

    def __init__(
        self,
        path: Path,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "zstd",
        profile: str = DEFAULT_PROFILE,
        message_encoding: str = MESSAGE_ENCODING,
        exclusive: bool = False,
    ) -> None:
        try:
            compression_type = _COMPRESSIONS[compression]
        except KeyError:
            raise ValueError(
                f"compression must be one of 'zstd', 'lz4', 'none', got {compression!r}"
            ) from None
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {chunk_size}")
        self.path = Path(path)
        self.message_encoding = message_encoding
        self.messages_written = 0
        # topic -> (channel id, msg type) of the topic's last message: one dict lookup
        # and one str compare per message on the hot path.
        self._channels: dict[str, tuple[int, str]] = {}
        # (topic, msg type) -> channel id: every channel, consulted on a miss only.
        self._all_channels: dict[tuple[str, str], int] = {}
        # msg type -> (schema id, schema text)
        self._schemas: dict[str, tuple[int, str]] = {}
        self._closed = False
        # exclusive: created here or FileExistsError (no check-then-write race)
        self._file = _ChunkFlushingFile(io.FileIO(self.path, "xb" if exclusive else "wb"))
        try:
            self._writer = Writer(self._file, chunk_size=chunk_size, compression=compression_type)
            self._writer.start(profile=profile, library=LIBRARY)
        except BaseException:
            self._file.close()
            raise

    # -- set-up (off the hot path)

    def add_schema(self, msg_type: str, json_schema: dict[str, Any] | str) -> int:
        """Register the JSON schema of a message type; return its MCAP schema id.

        Registering the same type again with the same text returns the existing id;
        with a different text it raises ``ValueError``.
        """
        self._check_open()
        text = json_schema if isinstance(json_schema, str) else json.dumps(json_schema)
        known = self._schemas.get(msg_type)
        if known is not None:
            if known[1] != text:
                raise ValueError(f"msg type {msg_type!r} already has a different schema")
            return known[0]
        schema_id = self._writer.register_schema(
            name=msg_type, encoding=SCHEMA_ENCODING, data=text.encode()
        )
        self._schemas[msg_type] = (schema_id, text)
        return schema_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (e.g. ``"config"``, ``"versions"``, ``"host"``) now.

        Metadata records go to disk between chunks at once, so they survive a crash.
        """
        self._check_open()
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise TypeError(f"metadata {name!r}: keys and values must all be str")
        self._writer.add_metadata(name, dict(data))

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        """Write a file into the recording now (e.g. the ground motion the model used), so the
        recording needs nothing else to be replayed or reported."""
        self._check_open()
        now = _time_ns()
        self._writer.add_attachment(now, now, name, media_type, bytes(data))

    # -- hot path

    def write(
        self,
        topic: str,
        msg_type: str,
        payload: bytes,
        log_time_ns: int,
        publish_time_ns: int,
        sequence: int,
    ) -> None:
        """Log one wire message.

        Parameters
        ----------
        topic : str
            Zenoh key expression the message arrived on.
        msg_type : str
            Message type; must have been registered with :meth:`add_schema`.
        payload : bytes
            The msgpack wire bytes, logged verbatim.
        log_time_ns, publish_time_ns : int
            Receive and send times, int ns in [0, 2**64).
        sequence : int
            Step index. Stored as ``sequence & 0xFFFFFFFF`` (uint32, wraps modulo
            2**32, so differences between consecutive steps stay exact for gap
            counting; -1 becomes 4294967295).

        Raises
        ------
        ValueError
            Unknown msg type, a time outside uint64, or a closed writer.
        """
        channel = self._channels.get(topic)
        if channel is None or channel[1] != msg_type:
            channel = self._register_channel(topic, msg_type)
        # Checked because a bad value would abort mcap half-way through a record and
        # corrupt the chunk for every other message in it.
        if not (0 <= log_time_ns <= _U64_MAX and 0 <= publish_time_ns <= _U64_MAX):
            raise ValueError(
                f"times must be int ns in [0, 2**64), got {log_time_ns}, {publish_time_ns}"
            )
        self._writer.add_message(
            channel[0], log_time_ns, payload, publish_time_ns, sequence & _U32_MASK
        )
        self.messages_written += 1

    def _register_channel(self, topic: str, msg_type: str) -> tuple[int, str]:
        self._check_open()
        channel_id = self._all_channels.get((topic, msg_type))
        if channel_id is None:
            schema = self._schemas.get(msg_type)
            if schema is None:
                raise ValueError(
                    f"unknown msg type {msg_type!r} on topic {topic!r}: call add_schema first"
                )
            channel_id = self._writer.register_channel(
                topic=topic, message_encoding=self.message_encoding, schema_id=schema[0]
            )
            self._all_channels[(topic, msg_type)] = channel_id
        channel = (channel_id, msg_type)
        self._channels[topic] = channel
        return channel

    # -- lifecycle

    def flush(self, *, fsync: bool = False) -> None:
        """Close the chunk in progress and write it out now (bounds loss by time).

        Each flush ends a chunk, so flushing much more often than chunks fill up
        costs compression ratio. ``fsync=True`` also asks the OS to reach the disk
        (protects against power loss, not only process death).
        """
        self._check_open()
        self._writer.flush()
        if fsync:
            os.fsync(self._file.fileno())

    def close(self, *, fsync: bool = False) -> None:
        """Finish the file (last chunk, summary, footer) and close it (``fsync``: after an
        fsync). Idempotent."""
        if self._closed:
            return
        self._closed = True
        # An empty cache sends every later write() to _register_channel, which raises.
        self._channels = {}
        try:
            self._writer.finish()
            if fsync:
                self._file.flush()
                os.fsync(self._file.fileno())
        finally:
            self._file.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: writer is closed")

    def __enter__(self) -> McapLogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True, slots=True)
class LoggedMessage:
    """One recorded wire message; times in int ns, payload as on the wire."""

    topic: str
    msg_type: str
    sequence: int
    log_time_ns: int
    publish_time_ns: int
    payload: bytes


def _recover_hint(path: Path) -> str:
    return f"run `rths recover {path} <fixed.mcap>` to salvage its complete chunks"


def _check_complete(path: Path, f: BinaryIO) -> int:
    """Check both magics and the footer; return the file size. Raise RecordingError."""
    try:
        size = os.fstat(f.fileno()).st_size
    except OSError as e:
        raise RecordingError(path, f"cannot stat: {e}") from e
    if size == 0:
        raise RecordingError(path, "empty file, not an MCAP recording")
    head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise RecordingError(path, "not an MCAP file (bad magic at the start)")
    if size < len(MCAP_MAGIC) + _TAIL_SIZE:
        raise RecordingError(path, f"truncated MCAP ({size} bytes); " + _recover_hint(path))
    f.seek(size - _TAIL_SIZE)
    tail = f.read(_TAIL_SIZE)
    if tail[-len(MCAP_MAGIC) :] != MCAP_MAGIC or tail[0] != 0x02:
        raise RecordingError(
            path,
            "truncated or unfinished MCAP (no footer: the recorder was killed or the "
            "file was cut); " + _recover_hint(path),
        )
    f.seek(0)
    return size


def _open_summary(path: Path, f: BinaryIO) -> tuple[SeekingReader, Summary | None]:
    _check_complete(path, f)
    try:
        reader = SeekingReader(f, validate_crcs=True)
        return reader, reader.get_summary()
    except _READ_ERRORS as e:
        raise RecordingError(path, f"corrupt MCAP summary ({e}); " + _recover_hint(path)) from e


def _open(path: Path | str) -> tuple[Path, BinaryIO]:
    path = Path(path)
    try:
        return path, open(path, "rb")
    except OSError as e:
        raise RecordingError(path, f"cannot open: {e.strerror or e}") from e


def read_messages(
    path: Path | str,
    topics: Iterable[str] | None = None,
    start_ns: int | None = None,
    end_ns: int | None = None,
) -> Iterator[LoggedMessage]:
    """Iterate the messages of a complete recording in log-time order.

    Parameters
    ----------
    path : Path
        A finished (indexed) MCAP recording.
    topics : iterable of str, optional
        Only these topics (default: all).
    start_ns, end_ns : int, optional
        Half-open log-time window ``start_ns <= log_time < end_ns``, int ns.

    Raises
    ------
    RecordingError
        At the call for a missing, empty, non-MCAP or truncated file; during iteration
        for a damaged chunk (CRCs are checked). The message suggests ``rths recover``.
    """
    path, f = _open(path)
    try:
        reader, _ = _open_summary(path, f)
    except BaseException:
        f.close()
        raise
    topic_filter = None if topics is None else list(topics)
    return _iter_messages(path, f, reader, topic_filter, start_ns, end_ns)


def _iter_messages(
    path: Path,
    f: BinaryIO,
    reader: SeekingReader,
    topics: list[str] | None,
    start_ns: int | None,
    end_ns: int | None,
) -> Iterator[LoggedMessage]:
    with f:
        try:
            for schema, channel, message in reader.iter_messages(
                topics=topics, starting_at=start_ns, ending_before=end_ns
            ):
                yield LoggedMessage(
                    channel.topic,
                    "" if schema is None else schema.name,
                    message.sequence,
                    message.log_time,
                    message.publish_time,
                    message.data,
                )
        except _READ_ERRORS as e:
            raise RecordingError(
                path, f"corrupt MCAP data ({type(e).__name__}: {e}); " + _recover_hint(path)
            ) from e


def read_metadata(path: Path | str) -> dict[str, dict[str, str]]:
    """Metadata records of a complete recording, by name (repeated names are merged,
    later keys win)."""
    path, f = _open(path)
    with f:
        reader, _ = _open_summary(path, f)
        out: dict[str, dict[str, str]] = {}
        try:
            for record in reader.iter_metadata():
                out.setdefault(record.name, {}).update(record.metadata)
        except _READ_ERRORS as e:
            raise RecordingError(path, f"corrupt metadata ({e}); " + _recover_hint(path)) from e
        return out


@dataclass(frozen=True, slots=True)
class Attachment:
    """A file stored in a recording (name, media type, bytes)."""

    name: str
    media_type: str
    data: bytes


def read_attachments(path: Path | str) -> dict[str, Attachment]:
    """Attachments of a complete recording, by name (a repeated name: the last one wins)."""
    path, f = _open(path)
    with f:
        reader, _ = _open_summary(path, f)
        try:
            return {a.name: Attachment(a.name, a.media_type, bytes(a.data))
                    for a in reader.iter_attachments()}
        except _READ_ERRORS as e:
            raise RecordingError(path, f"corrupt attachment ({e}); " + _recover_hint(path)) from e


def read_schemas(path: Path | str) -> dict[str, str]:
    """Schema text by message type (schema name) of a complete recording."""
    path, f = _open(path)
    with f:
        _, summary = _open_summary(path, f)
        if summary is None:
            return {}
        try:
            return {s.name: s.data.decode() for s in summary.schemas.values()}
        except UnicodeDecodeError as e:
            raise RecordingError(path, f"schema text is not UTF-8 ({e})") from e


# --------------------------------------------------------------------------- info


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic of a recording (all its channels).

    ``msg_type`` is the topic's message type, or its types joined by ", " when it
    carries several; ``counts`` gives the message count per type.
    """

    topic: str
    msg_type: str
    message_encoding: str
    message_count: int
    counts: dict[str, int] = field(default_factory=dict)  # msg type -> messages


@dataclass(frozen=True, slots=True)
class RecordingInfo:
    """Summary of a complete recording, as shown by ``rths info``.

    Times are log times in int ns; ``duration_s = (end_ns - start_ns) * 1e-9``.
    """

    path: Path
    size_bytes: int
    profile: str
    library: str
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: dict[str, TopicInfo]  # by topic, sorted
    metadata_names: tuple[str, ...]
    chunk_count: int
    compression: str  # e.g. "zstd"; "zstd, none" if mixed; "" without chunks
    compressed_bytes: int  # sum of chunk payloads as stored
    uncompressed_bytes: int  # sum of chunk payloads after decompression
    schemas: dict[str, str] = field(default_factory=dict)  # msg type -> schema encoding


def info(path: Path | str) -> RecordingInfo:
    """Summarise a complete recording from its summary section (no chunk is read)."""
    path, f = _open(path)
    with f:
        size = _check_complete(path, f)
        try:
            header = next(StreamReader(f, skip_magic=False).records)
            if not isinstance(header, Header):
                raise RecordingError(path, "first record is not an MCAP header")
            f.seek(0)
        except _READ_ERRORS as e:
            raise RecordingError(path, f"corrupt MCAP header ({e})") from e
        _, summary = _open_summary(path, f)
    if summary is None:
        summary = Summary()
    stats = summary.statistics
    counts: dict[int, int] = dict(stats.channel_message_counts) if stats else {}
    if stats is None and summary.chunk_indexes:
        counts = _count_by_channel(path)
    by_topic: dict[str, dict[str, int]] = {}
    encodings: dict[str, set[str]] = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        msg_type = "" if schema is None else schema.name
        per_type = by_topic.setdefault(channel.topic, {})
        per_type[msg_type] = per_type.get(msg_type, 0) + counts.get(channel.id, 0)
        encodings.setdefault(channel.topic, set()).add(channel.message_encoding)
    topics = {
        topic: TopicInfo(
            topic=topic,
            msg_type=", ".join(sorted(per_type)),
            message_encoding=", ".join(sorted(encodings[topic])),
            message_count=sum(per_type.values()),
            counts=dict(sorted(per_type.items())),
        )
        for topic, per_type in sorted(by_topic.items())
    }
    chunks = summary.chunk_indexes
    if stats is not None:
        start_ns, end_ns, n = stats.message_start_time, stats.message_end_time, stats.message_count
    else:
        start_ns = min((c.message_start_time for c in chunks), default=0)
        end_ns = max((c.message_end_time for c in chunks), default=0)
        n = sum(counts.values())
    compressions = sorted({c.compression or "none" for c in chunks})
    return RecordingInfo(
        path=path,
        size_bytes=size,
        profile=header.profile,
        library=header.library,
        start_ns=start_ns,
        end_ns=end_ns,
        duration_s=(end_ns - start_ns) * 1e-9,
        message_count=n,
        topics=topics,
        metadata_names=tuple(m.name for m in summary.metadata_indexes),
        chunk_count=len(chunks),
        compression=", ".join(compressions),
        compressed_bytes=sum(c.compressed_size for c in chunks),
        uncompressed_bytes=sum(c.uncompressed_size for c in chunks),
        schemas={s.name: s.encoding for s in summary.schemas.values()},
    )


def _count_by_channel(path: Path) -> dict[int, int]:
    # Only for files written without a Statistics record (not ours).
    counts: dict[int, int] = {}
    path, f = _open(path)
    with f:
        reader, _ = _open_summary(path, f)
        try:
            for _, channel, _ in reader.iter_messages(log_time_order=False):
                counts[channel.id] = counts.get(channel.id, 0) + 1
        except _READ_ERRORS as e:
            raise RecordingError(path, f"corrupt MCAP data ({e}); " + _recover_hint(path)) from e
    return counts


def _human_bytes(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def _utc(t_ns: int) -> str:
    stamp = datetime.fromtimestamp(t_ns // 1_000_000_000, tz=UTC)
    return f"{stamp:%Y-%m-%d %H:%M:%S}.{t_ns % 1_000_000_000:09d} UTC ({t_ns})"


def format_info(recording: RecordingInfo) -> str:
    """Plain-text table in the manner of ``ros2 bag info``."""
    ratio = (
        f" ({recording.uncompressed_bytes / recording.compressed_bytes:.1f}x)"
        if recording.compressed_bytes
        else ""
    )
    rows = [
        ("Files", str(recording.path)),
        ("Bag size", _human_bytes(recording.size_bytes)),
        ("Storage id", f"mcap (profile {recording.profile!r}, {recording.library})"),
        ("Duration", f"{recording.duration_s:.9f} s"),
        ("Start", _utc(recording.start_ns) if recording.message_count else "-"),
        ("End", _utc(recording.end_ns) if recording.message_count else "-"),
        ("Messages", str(recording.message_count)),
        (
            "Chunks",
            f"{recording.chunk_count} ({recording.compression or 'none'}, "
            f"{_human_bytes(recording.uncompressed_bytes)} -> "
            f"{_human_bytes(recording.compressed_bytes)}{ratio})",
        ),
        ("Metadata", ", ".join(recording.metadata_names) or "-"),
    ]
    width = max(len(label) for label, _ in rows) + 2
    lines = [f"{label + ':':<{width}}{value}" for label, value in rows]
    topics = list(recording.topics.values())
    lines.append(f"{'Topics:':<{width}}{len(topics)} (one row per topic and type)")
    if topics:
        headers = ("Topic", "Type", "Count", "Serialization Format")
        table = [
            (t.topic, msg_type, str(n), t.message_encoding)
            for t in topics
            for msg_type, n in t.counts.items()
        ]
        widths = [max(len(r[i]) for r in (headers, *table)) for i in range(4)]

        def row(cells: tuple[str, ...]) -> str:
            return (
                " " * width
                + " | ".join(
                    c.rjust(w) if i == 2 else c.ljust(w)
                    for i, (c, w) in enumerate(zip(cells, widths, strict=True))
                ).rstrip()
            )

        lines.append(row(headers))
        lines.append(" " * width + "-+-".join("-" * w for w in widths))
        lines.extend(row(r) for r in table)
    return "\n".join(lines)


# --------------------------------------------------------------------------- native or export

EXPORT_METADATA = "rths_export"  # metadata record every export carries (format, source)
_TABLE_SUFFIXES = {".csv": "CSV", ".mat": "MATLAB", ".parquet": "Parquet"}


def require_native(path: Path | str, needed_for: str) -> None:
    """Raise a clear RecordingError unless ``path`` is a native rths recording (msgpack wire
    bytes as recorded), e.g. when an export is given to ``replay``, ``report`` or ``export``."""
    path = Path(path)
    kind = _TABLE_SUFFIXES.get(path.suffix.lower())
    if kind is not None:
        raise RecordingError(path, f"a {kind} export, not a recording; {needed_for} needs the "
                                   f"original .mcap")
    meta = read_metadata(path)
    exported = meta.get(EXPORT_METADATA)
    if exported is not None:
        raise RecordingError(path, f"an rths export ({exported.get('format', '?')} of "
                                   f"{exported.get('source', '?')}), not a native recording; "
                                   f"{needed_for} needs the original .mcap")
    encodings = {t.message_encoding for t in info(path).topics.values()}
    if encodings - {MESSAGE_ENCODING}:
        raise RecordingError(path, f"messages encoded as {', '.join(sorted(encodings))}, not "
                                   f"msgpack wire bytes: not a native rths recording; "
                                   f"{needed_for} needs the original .mcap")
    if "config" not in meta:
        raise RecordingError(path, f"no config metadata: not an rths recording ({needed_for} "
                                   f"needs one)")
