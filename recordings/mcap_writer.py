"""The recorder's MCAP writer (``McapLogWriter``): wire bytes written verbatim, schemas,
metadata and attachments.

Crash safety: chunks are small (64 KiB uncompressed by default) and zstd-compressed, and
every finished chunk reaches the OS as soon as it is closed. A killed recorder leaves a
file whose completed chunks are all on disk but which has no summary or footer;
:func:`recordings.mcap_reader.read_messages` refuses it with a ``RecordingError`` and
:func:`recordings.recover.recover` (``rths recover``) salvages it into a valid file.

The writer blocks for milliseconds when it closes a chunk (compression): it belongs in
the recorder process, never in the master loop.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from time import time_ns as _time_ns
from types import TracebackType
from typing import Any

from mcap.writer import CompressionType, Writer

from recordings.mcap_format import (
    _U32_MASK,
    _U64_MAX,
    DEFAULT_CHUNK_SIZE,
    DEFAULT_PROFILE,
    LIBRARY,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
)

__all__ = ["McapLogWriter"]


_COMPRESSIONS = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}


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
