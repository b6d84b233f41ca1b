"""The recorder's MCAP writer (``McapLogWriter``): wire bytes written verbatim, schemas,
metadata and attachments.

Its records are built here (``recordings.mcap_records``), not by the mcap library's
``Writer``: a message is one ``struct.pack`` and two appends to the chunk in progress plus
its index entry (the library's ``Writer.add_message`` builds a dataclass and three more
objects per message; it was 45 % of the recorder's Python time). The files are plain MCAP
(chunked, indexed, with a summary and CRCs), read by the mcap library as by this project.

Crash safety: chunks are small (64 KiB uncompressed by default) and zstd-compressed, and
every finished chunk (with its message indexes) reaches the OS in one write as soon as it
is closed. A killed recorder leaves a file whose completed chunks are all on disk but which
has no summary or footer; :func:`recordings.mcap_reader.read_messages` refuses it with a
``RecordingError`` and :func:`recordings.recover.recover` (``rths recover``) salvages it
into a valid file.

The writer blocks for milliseconds when it closes a chunk (compression): it belongs in
the recorder process, never in the master loop.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from pathlib import Path
from time import time_ns as _time_ns
from types import TracebackType
from typing import Any

import lz4.frame
import zstandard
from mcap.opcode import Opcode

from recordings import mcap_records as rec
from recordings.mcap_format import (
    _U32_MASK,
    DEFAULT_CHUNK_SIZE,
    DEFAULT_PROFILE,
    MCAP_MAGIC,
    MESSAGE_ENCODING,
    OWN_LIBRARY,
    SCHEMA_ENCODING,
)

__all__ = ["McapLogWriter"]


_COMPRESSIONS = ("zstd", "lz4", "none", "")
_MESSAGE_HEAD = rec.MESSAGE_HEAD
_OP_MESSAGE = int(Opcode.MESSAGE)
_MESSAGE_FIELDS = rec.MESSAGE_FIELDS.size  # a Message's length field: this + its data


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
        if compression not in _COMPRESSIONS:
            raise ValueError(
                f"compression must be one of 'zstd', 'lz4', 'none', got {compression!r}"
            )
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be > 0 bytes, got {chunk_size}")
        self.path = Path(path)
        self.message_encoding = message_encoding
        self.messages_written = 0
        self.chunk_size = int(chunk_size)
        self._compression = "" if compression == "none" else compression
        self._zstd = zstandard.ZstdCompressor() if compression == "zstd" else None
        # topic -> (channel id, msg type) of the topic's last message: one dict lookup
        # and one str compare per message on the hot path.
        self._channels: dict[str, tuple[int, str]] = {}
        # (topic, msg type) -> channel id: every channel, consulted on a miss only.
        self._all_channels: dict[tuple[str, str], int] = {}
        self._channel_records: list[bytes] = []  # for the summary, in id order (ids from 1)
        # msg type -> (schema id, schema text)
        self._schemas: dict[str, tuple[int, str]] = {}
        self._schema_records: list[bytes] = []
        # the chunk in progress: its records, per channel its index (log time, offset, ...)
        self._chunk = bytearray()
        self._index: dict[int, list[int]] = {}
        # the file so far: offset, data-section CRC, what the summary lists
        self._offset = 0
        self._crc = 0
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}  # channel id -> messages
        self._start_ns: int | None = None  # the messages' first log time
        self._end_ns = 0
        self._closed = False
        # exclusive: created here or FileExistsError (no check-then-write race)
        self._file = io.FileIO(self.path, "xb" if exclusive else "wb")
        try:
            self._emit(MCAP_MAGIC + rec.header(profile, OWN_LIBRARY))
        except BaseException:
            self._file.close()
            raise

    def _emit(self, data: bytes) -> None:
        """Write ``data`` to the file now, all of it (to the OS: a process killed at any
        instant leaves every record written before it on disk)."""
        view = memoryview(data)
        while view:
            n = self._file.write(view)
            view = view[n:]
        self._offset += len(data)
        self._crc = zlib.crc32(data, self._crc)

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
        schema_id = len(self._schemas) + 1
        record = rec.schema(schema_id, msg_type, SCHEMA_ENCODING, text.encode())
        self._schema_records.append(record)
        self._chunk += record  # in the data too, ahead of the channels that use it
        self._schemas[msg_type] = (schema_id, text)
        return schema_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (e.g. ``"config"``, ``"versions"``, ``"host"``) now.

        Metadata records go to disk at once (outside the chunk in progress), so they
        survive a crash.
        """
        self._check_open()
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise TypeError(f"metadata {name!r}: keys and values must all be str")
        record = rec.metadata(name, dict(data))
        self._metadata_indexes.append(rec.metadata_index(self._offset, len(record), name))
        self._emit(record)

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        """Write a file into the recording now (e.g. the ground motion the model used), so the
        recording needs nothing else to be replayed or reported."""
        self._check_open()
        now = _time_ns()
        blob = bytes(data)
        record = rec.attachment(now, now, name, media_type, blob, zlib.crc32(blob))
        self._attachment_indexes.append(rec.attachment_index(
            self._offset, len(record), now, now, len(blob), name, media_type))
        self._emit(record)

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
        cid = channel[0]
        try:  # packed before anything is appended: a bad value leaves the chunk whole
            head = _MESSAGE_HEAD.pack(_OP_MESSAGE, _MESSAGE_FIELDS + len(payload), cid,
                                      sequence & _U32_MASK, log_time_ns, publish_time_ns)
        except struct.error:
            raise ValueError(
                f"times must be int ns in [0, 2**64), got {log_time_ns}, {publish_time_ns}"
            ) from None
        buf = self._chunk
        index = self._index.get(cid)
        if index is None:
            index = self._index[cid] = []
        index.append(log_time_ns)
        index.append(len(buf))
        buf += head
        buf += payload
        self.messages_written += 1
        if len(buf) >= self.chunk_size:
            self._end_chunk()

    def _register_channel(self, topic: str, msg_type: str) -> tuple[int, str]:
        self._check_open()
        channel_id = self._all_channels.get((topic, msg_type))
        if channel_id is None:
            schema = self._schemas.get(msg_type)
            if schema is None:
                raise ValueError(
                    f"unknown msg type {msg_type!r} on topic {topic!r}: call add_schema first"
                )
            channel_id = len(self._all_channels) + 1
            record = rec.channel(channel_id, schema[0], topic, self.message_encoding)
            self._channel_records.append(record)
            self._chunk += record  # ahead of its first message, in the same chunk
            self._all_channels[(topic, msg_type)] = channel_id
        channel = (channel_id, msg_type)
        self._channels[topic] = channel
        return channel

    def _end_chunk(self) -> None:
        """The chunk in progress (if it holds anything), compressed, and its message indexes,
        to the file in one write; its index kept for the summary."""
        records = bytes(self._chunk)
        if not records:
            return
        if self._compression == "zstd":
            data = self._zstd.compress(records)
        elif self._compression == "lz4":
            data = lz4.frame.compress(records)
        else:
            data = records
        times = [f[0::2] for f in self._index.values()]  # each channel's log times
        n_messages = sum(len(t) for t in times)
        start = min(min(t) for t in times) if n_messages else 0
        end = max(max(t) for t in times) if n_messages else 0
        chunk = rec.chunk(start, end, len(records), zlib.crc32(records), self._compression,
                          data)
        chunk_offset = self._offset
        at = chunk_offset + len(chunk)
        offsets, indexes = [], []
        for cid, flat in self._index.items():
            record = rec.message_index(cid, flat)
            offsets.append((cid, at))
            indexes.append(record)
            at += len(record)
            self._counts[cid] = self._counts.get(cid, 0) + len(flat) // 2
        if n_messages:
            self._start_ns = start if self._start_ns is None else min(self._start_ns, start)
            self._end_ns = max(self._end_ns, end)
        index_bytes = b"".join(indexes)
        self._chunk_indexes.append(rec.chunk_index(
            start, end, chunk_offset, len(chunk), offsets, len(index_bytes),
            self._compression, len(data), len(records)))
        self._chunk = bytearray()
        self._index = {}
        self._emit(chunk + index_bytes)

    def _summary(self) -> bytes:
        """DataEnd, the summary (schemas, channels, statistics, chunk, attachment and
        metadata indexes, each group with its summary offset), the footer and the magic."""
        end = rec.data_end(self._crc)
        summary_start = self._offset + len(end)
        stats = rec.statistics(
            self.messages_written, len(self._schema_records), len(self._channel_records),
            len(self._attachment_indexes), len(self._metadata_indexes),
            len(self._chunk_indexes), self._start_ns or 0, self._end_ns, self._counts)
        groups = [(Opcode.SCHEMA, self._schema_records),
                  (Opcode.CHANNEL, self._channel_records),
                  (Opcode.STATISTICS, [stats]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
                  (Opcode.METADATA_INDEX, self._metadata_indexes)]
        summary = bytearray()
        offsets = bytearray()
        for op, records in groups:
            if records:
                at = summary_start + len(summary)
                for r in records:
                    summary += r
                offsets += rec.summary_offset(op, at, summary_start + len(summary) - at)
        offset_start = summary_start + len(summary)
        summary += offsets
        foot = rec.footer_head(summary_start, offset_start)
        crc = zlib.crc32(foot, zlib.crc32(summary))
        return end + bytes(summary) + foot + crc.to_bytes(4, "little") + MCAP_MAGIC

    # -- lifecycle

    def flush(self, *, fsync: bool = False) -> None:
        """Close the chunk in progress and write it out now (bounds loss by time).

        Each flush ends a chunk, so flushing much more often than chunks fill up
        costs compression ratio. ``fsync=True`` also asks the OS to reach the disk
        (protects against power loss, not only process death).
        """
        self._check_open()
        self._end_chunk()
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
            self._end_chunk()
            self._emit(self._summary())
            if fsync:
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
