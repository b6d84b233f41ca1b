"""Reading a complete rths recording back: its messages (``LoggedMessage``, in log-time order,
filtered by topic and time), metadata, attachments and schemas. A file without its footer
(a killed recorder) or with a corrupt summary or chunk raises ``RecordingError`` with the
hint to ``rths recover`` it.

The messages of an indexed file are read chunk by chunk through its summary's chunk index, in
the order the mcap library's reader gives (ascending log time, ties in file order: chunk
offset, then the record's place in its chunk), with each chunk's records parsed by ``struct``
rather than by the library's record objects: about 4x faster (100k messages in 0.45 s instead
of 1.8 s here); the library reads the header, the summary and a file without a chunk index.
"""

from __future__ import annotations

import heapq
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Chunk
from mcap.summary import Summary

from recordings.mcap_format import _TAIL_SIZE, MCAP_MAGIC, RecordingError, chunk_records
from recordings.mcap_records import MESSAGE_FIELDS, RECORD_HEAD

__all__ = [
    "Attachment",
    "LoggedMessage",
    "read_attachments",
    "read_messages",
    "read_metadata",
    "read_schemas",
]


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
        reader, summary = _open_summary(path, f)
    except BaseException:
        f.close()
        raise
    topic_filter = None if topics is None else list(topics)
    if summary is not None and summary.chunk_indexes:
        return _iter_chunks(path, f, summary, topic_filter, start_ns, end_ns)
    return _iter_messages(path, f, reader, topic_filter, start_ns, end_ns)


_OP_MESSAGE = int(Opcode.MESSAGE)


def _iter_chunks(
    path: Path,
    f: BinaryIO,
    summary: Summary,
    topics: list[str] | None,
    start_ns: int | None,
    end_ns: int | None,
) -> Iterator[LoggedMessage]:
    """The messages of an indexed file in log-time order: one heap of the chunks not read yet
    (keyed by their first log time) and of the messages read (keyed by log time, chunk offset,
    place in the chunk), so a chunk is read only when its first message is due."""
    want = None if topics is None else set(topics)
    push, pop = heapq.heappush, heapq.heappop
    unpack_record, unpack_message = RECORD_HEAD.unpack_from, MESSAGE_FIELDS.unpack_from
    n_record, n_message = RECORD_HEAD.size, MESSAGE_FIELDS.size
    with f:
        try:
            names = {cid: (c.topic, summary.schemas[c.schema_id].name if c.schema_id else "")
                     for cid, c in summary.channels.items()}
            heap: list[tuple] = []
            for ci in summary.chunk_indexes:
                if start_ns is not None and ci.message_end_time < start_ns:
                    continue
                if end_ns is not None and ci.message_start_time >= end_ns:
                    continue
                if (want is not None and ci.message_index_offsets
                        and not any(names[c][0] in want for c in ci.message_index_offsets)):
                    continue
                heap.append((ci.message_start_time, ci.chunk_start_offset, -1, None))
            heapq.heapify(heap)
            while heap:
                _, offset, _, message = pop(heap)
                if message is not None:
                    yield message
                    continue
                f.seek(offset + n_record)  # past the chunk record's opcode and length
                data = chunk_records(Chunk.read(ReadDataStream(f)))
                pos, end, i = 0, len(data), 0
                while pos < end:
                    op, length = unpack_record(data, pos)
                    pos += n_record
                    if op == _OP_MESSAGE:
                        cid, seq, t_log, t_pub = unpack_message(data, pos)
                        topic, msg_type = names[cid]
                        if ((want is None or topic in want)
                                and (start_ns is None or t_log >= start_ns)
                                and (end_ns is None or t_log < end_ns)):
                            push(heap, (t_log, offset, i, LoggedMessage(
                                topic, msg_type, seq, t_log, t_pub,
                                data[pos + n_message:pos + length])))
                    i += 1
                    pos += length
                if pos != end:
                    raise ValueError(f"a record runs {pos - end} bytes past its chunk's end")
        except _READ_ERRORS as e:
            raise RecordingError(
                path, f"corrupt MCAP data ({type(e).__name__}: {e}); " + _recover_hint(path)
            ) from e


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
