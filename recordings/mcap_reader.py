"""Reading a complete rths recording back: its messages (``LoggedMessage``, in log-time order,
filtered by topic and time), metadata, attachments and schemas. A file without its footer
(a killed recorder) or with a corrupt summary or chunk raises ``RecordingError`` with the
hint to ``rths recover`` it.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.summary import Summary

from recordings.mcap_format import _TAIL_SIZE, MCAP_MAGIC, RecordingError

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
