"""Salvage a truncated or partly corrupt MCAP recording into a valid, indexed file.

A recorder that is killed leaves every completed chunk on disk but no summary or
footer; a damaged disk or copy can leave bad bytes in the middle. :func:`recover`
walks the source record by record (the same framing the streaming reader uses:
opcode u8, length u64, body) and keeps every schema, channel, message, metadata and
attachment it can decode:

* a chunk is kept only if it decompresses and its CRC matches, so damaged data is
  dropped, never passed on;
* a bad chunk whose framing is intact is skipped; when the framing itself is lost,
  the parser resynchronises on the next record that parses exactly (a chunk must
  also pass its CRC), so everything after the damage is kept too;
* a record cut off by the end of the file ends the walk (``truncated``).

Messages keep their original channel (topic, encoding, schema), times and sequence.
"""

from __future__ import annotations

import mmap
import os
import struct
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from recordings.mcap_format import (
    LIBRARY,
    MAX_CHUNK_BYTES,
    MCAP_MAGIC,
    ChunkDamaged,
    RecordingError,
    chunk_records,
)

__all__ = ["RecoverReport", "recover"]

# Output chunks: the recovered file is written offline, so bigger chunks compress better.
_OUT_CHUNK_SIZE = 1024 * 1024
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
# Chunk body: start u64, end u64, uncompressed size u64, crc u32, compression str, len u64.
_CHUNK_FIXED = struct.Struct("<QQQII")
_RESYNC_OPCODES = (bytes([Opcode.CHUNK]), bytes([Opcode.METADATA]))


@dataclass(frozen=True, slots=True)
class RecoverReport:
    """What :func:`recover` salvaged.

    ``bytes_read`` is the offset just past the last record that was decoded;
    ``bytes_skipped`` counts source bytes passed over while resynchronising after
    damage; ``messages_dropped`` counts decoded messages whose channel definition was
    lost with a bad chunk (their topic is unknown).
    """

    src: Path
    dst: Path
    messages_recovered: int
    chunks_ok: int
    chunks_bad: int
    bytes_read: int
    bytes_skipped: int
    truncated: bool  # no footer: the file ends before the MCAP end (killed or cut)
    metadata_recovered: int
    attachments_recovered: int
    messages_dropped: int
    source_size: int


class _Damage(Exception):
    """A record that cannot be decoded; the walk resynchronises after it."""


class _Salvage:
    """Copies decoded records into a new writer, remapping schema and channel ids."""

    def __init__(self, writer: Writer) -> None:
        self.writer = writer
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.schema_ids: dict[int, int] = {}  # source id -> output id
        self.channel_ids: dict[int, int] = {}
        self.orphans: list[Message] = []
        self.messages = 0
        self.metadata = 0
        self.attachments = 0
        self.dropped = 0

    def schema(self, s: Schema) -> None:
        self.schemas.setdefault(s.id, s)

    def channel(self, c: Channel) -> None:
        self.channels.setdefault(c.id, c)

    def _out_schema(self, source_id: int) -> int | None:
        if source_id == 0:
            return 0
        out = self.schema_ids.get(source_id)
        if out is None:
            s = self.schemas.get(source_id)
            if s is None:
                return None
            out = self.writer.register_schema(s.name, s.encoding, s.data)
            self.schema_ids[source_id] = out
        return out

    def _out_channel(self, source_id: int, *, allow_schemaless: bool = False) -> int | None:
        out = self.channel_ids.get(source_id)
        if out is not None:
            return out
        c = self.channels.get(source_id)
        if c is None:
            return None
        schema_id = self._out_schema(c.schema_id)
        if schema_id is None:
            if not allow_schemaless:
                return None
            schema_id = 0
        out = self.writer.register_channel(c.topic, c.message_encoding, schema_id, c.metadata)
        self.channel_ids[source_id] = out
        return out

    def message(self, m: Message) -> None:
        channel_id = self._out_channel(m.channel_id)
        if channel_id is None:
            # Its channel (or schema) may still turn up, e.g. in the summary section.
            self.orphans.append(m)
            return
        self.writer.add_message(channel_id, m.log_time, m.data, m.publish_time, m.sequence)
        self.messages += 1

    def finish_orphans(self) -> None:
        for m in self.orphans:
            channel_id = self._out_channel(m.channel_id, allow_schemaless=True)
            if channel_id is None:
                self.dropped += 1
                continue
            self.writer.add_message(channel_id, m.log_time, m.data, m.publish_time, m.sequence)
            self.messages += 1
        self.orphans.clear()

    def records(self, records: list[object]) -> None:
        for r in records:
            if isinstance(r, Message):
                self.message(r)
            elif isinstance(r, Channel):
                self.channel(r)
            elif isinstance(r, Schema):
                self.schema(r)


def _decode_chunk(body: bytes | memoryview) -> list[object]:
    """Decompress and CRC-check a chunk body; return its records. Raise _Damage."""
    try:
        chunk = Chunk.read(ReadDataStream(BytesIO(body)))
        data = chunk_records(chunk)
        plain = Chunk(
            compression="",
            data=data,
            message_start_time=chunk.message_start_time,
            message_end_time=chunk.message_end_time,
            uncompressed_crc=0,
            uncompressed_size=len(data),
        )
        return list(breakup_chunk(plain))
    except ChunkDamaged as e:
        raise _Damage(str(e)) from e
    except Exception as e:  # anything a corrupt chunk makes the codecs raise
        raise _Damage(f"{type(e).__name__}: {e}") from e


def _plausible_chunk(buf: mmap.mmap, pos: int, size: int) -> bool:
    """Cheap check that a chunk record header starts at ``pos`` (before its CRC)."""
    if pos + 9 + _CHUNK_FIXED.size > size:
        return False
    length = int.from_bytes(buf[pos + 1 : pos + 9], "little")
    if pos + 9 + length > size:
        return False
    _, _, usize, _, clen = _CHUNK_FIXED.unpack_from(buf, pos + 9)
    if clen not in (0, 3, 4) or usize > MAX_CHUNK_BYTES:
        return False
    comp_at = pos + 9 + _CHUNK_FIXED.size
    if bytes(buf[comp_at : comp_at + clen]) not in (b"", b"lz4", b"zstd"):
        return False
    data_len_at = comp_at + clen
    if data_len_at + 8 > size:
        return False
    data_len = int.from_bytes(buf[data_len_at : data_len_at + 8], "little")
    return data_len == length - (_CHUNK_FIXED.size + clen + 8)


def _parse_exact(opcode: int, body: bytes) -> object:
    """Parse a non-chunk record body, requiring it to consume the body exactly; ``_Damage``
    (with what the codec said) when it does not."""
    try:
        return _parse_record(opcode, body)
    except _Damage:
        raise
    except Exception as e:  # anything damaged bytes make the mcap readers raise
        raise _Damage(f"{type(e).__name__}: {e}") from e


def _parse_record(opcode: int, body: bytes) -> object:
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.METADATA:
        record: object = Metadata.read(stream)
    elif opcode == Opcode.SCHEMA:
        record = Schema.read(stream)
    elif opcode == Opcode.CHANNEL:
        record = Channel.read(stream)
    elif opcode == Opcode.HEADER:
        record = Header.read(stream)
    elif opcode == Opcode.ATTACHMENT:
        record = Attachment.read(stream)
    elif opcode == Opcode.MESSAGE:
        record = Message.read(stream, len(body))
    else:
        raise _Damage(f"opcode {opcode:#04x} not parsed")
    if stream.count != len(body):
        raise _Damage(f"{type(record).__name__} record length mismatch")
    return record


def _resync(buf: mmap.mmap, start: int, size: int) -> int | None:
    """Offset of the next chunk (CRC-valid) or metadata record (exact parse) after
    ``start``, or None. Only used after damage."""
    # Next occurrence of each candidate opcode byte; only the one consumed is refreshed.
    nxt = {op: buf.find(op, start) for op in _RESYNC_OPCODES}
    while True:
        hits = [h for h in nxt.values() if h >= 0]
        if not hits:
            return None
        pos = min(hits)
        for op, h in nxt.items():
            if h == pos:
                nxt[op] = buf.find(op, pos + 1)
        opcode = buf[pos]
        if opcode == Opcode.CHUNK and _plausible_chunk(buf, pos, size):
            length = int.from_bytes(buf[pos + 1 : pos + 9], "little")
            try:
                _decode_chunk(buf[pos + 9 : pos + 9 + length])
                return pos
            except _Damage:
                pass  # not a chunk after all: search on
        elif opcode == Opcode.METADATA and pos + 9 <= size:
            length = int.from_bytes(buf[pos + 1 : pos + 9], "little")
            end = pos + 9 + length
            if 8 <= length and end <= size and (end == size or buf[end] in _KNOWN_OPCODES):
                try:
                    _parse_exact(opcode, buf[pos + 9 : end])
                    return pos
                except _Damage:
                    pass  # not a record after all: search on


def recover(src: Path | str, dst: Path | str) -> RecoverReport:
    """Write to ``dst`` a valid, indexed MCAP with everything decodable from ``src``.

    Parameters
    ----------
    src : Path
        A possibly truncated or partly corrupt MCAP file (it is only read).
    dst : Path
        Output file; created or overwritten. Must differ from ``src``.

    Returns
    -------
    RecoverReport

    Raises
    ------
    RecordingError
        ``src`` is missing, empty or does not start with the MCAP magic.
    """
    src, dst = Path(src), Path(dst)
    if src.exists() and dst.exists() and os.path.samefile(src, dst):
        raise RecordingError(dst, "recover must write to a different file than it reads")
    try:
        f = open(src, "rb")
    except OSError as e:
        raise RecordingError(src, f"cannot open: {e.strerror or e}") from e
    with f:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise RecordingError(src, "empty file, nothing to recover")
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(src, "not an MCAP file (bad magic at the start)")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            return _recover(buf, size, src, dst)


_PARSED_ALONE = (Opcode.METADATA, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.HEADER,
                 Opcode.ATTACHMENT, Opcode.MESSAGE)


def _records_at(buf: mmap.mmap, pos: int, end: int, size: int) -> list:
    """The records of the top-level record at ``pos`` (``_Damage`` if it cannot be read).

    Indexes, statistics, data end and user records give none: the writer rebuilds them."""
    opcode = buf[pos]
    if opcode not in _KNOWN_OPCODES and opcode < 0x80:
        raise _Damage(f"invalid opcode {opcode:#04x} at offset {pos}")
    if end > size:
        raise _Damage("record runs past the end of the file")
    body = buf[pos + 9 : end]
    if opcode == Opcode.CHUNK:
        return _decode_chunk(body)
    return [_parse_exact(opcode, body)] if opcode in _PARSED_ALONE else []


def _copy(salvage: _Salvage, records: list, chunk: bool) -> None:
    """Into the output: a chunk's records, or one top-level record (metadata, attachment...)."""
    if chunk:
        salvage.records(records)
        return
    for r in records:
        if isinstance(r, Metadata):
            salvage.writer.add_metadata(r.name, r.metadata)
            salvage.metadata += 1
        elif isinstance(r, Attachment):
            salvage.writer.add_attachment(r.create_time, r.log_time, r.name, r.media_type,
                                          r.data)
            salvage.attachments += 1
        else:
            salvage.records([r])


def _recover(buf: mmap.mmap, size: int, src: Path, dst: Path) -> RecoverReport:
    """Scan the records from the magic on: copy every readable one, resync after damage."""
    chunks_ok = chunks_bad = skipped = 0
    footer_seen = False
    profile = ""
    pos = bytes_read = len(MCAP_MAGIC)
    with open(dst, "wb") as out:
        writer = Writer(out, chunk_size=_OUT_CHUNK_SIZE, compression=CompressionType.ZSTD)
        salvage = _Salvage(writer)
        started = False
        while pos + 9 <= size:  # else: cut inside a record header
            opcode = buf[pos]
            end = pos + 9 + int.from_bytes(buf[pos + 1 : pos + 9], "little")
            if opcode == Opcode.FOOTER and end <= size:
                # Complete only with the closing magic after the footer.
                footer_seen = bytes(buf[end : end + len(MCAP_MAGIC)]) == MCAP_MAGIC
                bytes_read = end
                break
            try:
                records = _records_at(buf, pos, end, size)
            except _Damage:
                chunks_bad += opcode == Opcode.CHUNK
                nxt = _resync(buf, pos + 1, size)
                if nxt is None:
                    break  # nothing decodable after the damage: treat as the end
                skipped += nxt - pos
                pos = nxt
                continue
            if not started:
                # The header is written first so that the output keeps the source profile.
                if records and isinstance(records[0], Header):
                    profile = records[0].profile
                writer.start(profile=profile, library=LIBRARY)
                started = True
            chunks_ok += opcode == Opcode.CHUNK
            _copy(salvage, records, opcode == Opcode.CHUNK)
            pos = bytes_read = end
        if not started:
            writer.start(profile=profile, library=LIBRARY)
        salvage.finish_orphans()
        writer.finish()
    return RecoverReport(
        src=src,
        dst=dst,
        messages_recovered=salvage.messages,
        chunks_ok=chunks_ok,
        chunks_bad=chunks_bad,
        bytes_read=bytes_read,
        bytes_skipped=skipped,
        truncated=not footer_seen,
        metadata_recovered=salvage.metadata,
        attachments_recovered=salvage.attachments,
        messages_dropped=salvage.dropped,
        source_size=size,
    )
