"""MCAP records as bytes (the MCAP specification, version 0): what ``McapLogWriter`` writes.

Pure: each function returns one record, ``opcode (u8) | length (u64) | fields``, all
little-endian; strings are ``u32 length | UTF-8``, byte arrays ``u32`` or ``u64 length |
bytes``, maps ``u32 byte length | entries``; the opcodes are the mcap library's
``Opcode``. The Message record's head is one ``struct`` (``MESSAGE_HEAD``: ``RECORD_HEAD``
then ``MESSAGE_FIELDS``) so the recorder's per-message path is one ``pack`` and two appends;
the reader unpacks a chunk's records with the same ``RECORD_HEAD`` and ``MESSAGE_FIELDS``.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable

from mcap.opcode import Opcode

__all__ = [
    "MESSAGE_FIELDS",
    "MESSAGE_HEAD",
    "RECORD_HEAD",
    "attachment",
    "attachment_index",
    "channel",
    "chunk",
    "chunk_index",
    "data_end",
    "footer_head",
    "header",
    "message_index",
    "metadata",
    "metadata_index",
    "schema",
    "statistics",
    "summary_offset",
]

RECORD_HEAD = struct.Struct("<BQ")  # every record: opcode, length of what follows
MESSAGE_FIELDS = struct.Struct("<HIQQ")  # a Message: channel id, sequence, log time, publish
# time; its data follows. Its record head and fields in one pack:
MESSAGE_HEAD = struct.Struct("<" + RECORD_HEAD.format[1:] + MESSAGE_FIELDS.format[1:])
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


def _record(op: Opcode, body: bytes) -> bytes:
    return RECORD_HEAD.pack(op, len(body)) + body


def _str(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _str_map(d: dict[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in d.items())
    return _U32.pack(len(body)) + body


def header(profile: str, library: str) -> bytes:
    return _record(Opcode.HEADER, _str(profile) + _str(library))


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return _record(Opcode.SCHEMA, _U16.pack(schema_id) + _str(name) + _str(encoding)
                   + _U32.pack(len(data)) + data)


def channel(channel_id: int, schema_id: int, topic: str, message_encoding: str) -> bytes:
    return _record(Opcode.CHANNEL, struct.pack("<HH", channel_id, schema_id) + _str(topic)
                   + _str(message_encoding) + _str_map({}))


def chunk(start_ns: int, end_ns: int, uncompressed_size: int, crc: int, compression: str,
          data: bytes) -> bytes:
    return _record(Opcode.CHUNK, struct.pack("<QQQI", start_ns, end_ns, uncompressed_size, crc)
                   + _str(compression) + _U64.pack(len(data)) + data)


def message_index(channel_id: int, flat: list[int]) -> bytes:
    """``flat``: log time, offset in the chunk's records, log time, offset, ..."""
    pairs = struct.pack(f"<{len(flat)}Q", *flat)
    return _record(Opcode.MESSAGE_INDEX, _U16.pack(channel_id) + _U32.pack(len(pairs)) + pairs)


def chunk_index(start_ns: int, end_ns: int, chunk_offset: int, chunk_length: int,
                index_offsets: Iterable[tuple[int, int]], index_length: int,
                compression: str, compressed_size: int, uncompressed_size: int) -> bytes:
    offsets = b"".join(struct.pack("<HQ", c, o) for c, o in index_offsets)
    return _record(Opcode.CHUNK_INDEX, struct.pack("<QQQQ", start_ns, end_ns, chunk_offset,
                                              chunk_length)
                   + _U32.pack(len(offsets)) + offsets + _U64.pack(index_length)
                   + _str(compression) + struct.pack("<QQ", compressed_size, uncompressed_size))


def attachment(log_ns: int, create_ns: int, name: str, media_type: str, data: bytes,
               crc: int) -> bytes:
    return _record(Opcode.ATTACHMENT, struct.pack("<QQ", log_ns, create_ns) + _str(name)
                   + _str(media_type) + _U64.pack(len(data)) + data + _U32.pack(crc))


def attachment_index(offset: int, length: int, log_ns: int, create_ns: int, data_size: int,
                     name: str, media_type: str) -> bytes:
    return _record(Opcode.ATTACHMENT_INDEX, struct.pack("<QQQQQ", offset, length, log_ns,
                                                   create_ns, data_size)
                   + _str(name) + _str(media_type))


def metadata(name: str, data: dict[str, str]) -> bytes:
    return _record(Opcode.METADATA, _str(name) + _str_map(data))


def metadata_index(offset: int, length: int, name: str) -> bytes:
    return _record(Opcode.METADATA_INDEX, struct.pack("<QQ", offset, length) + _str(name))


def statistics(message_count: int, schema_count: int, channel_count: int,
               attachment_count: int, metadata_count: int, chunk_count: int,
               start_ns: int, end_ns: int, channel_counts: dict[int, int]) -> bytes:
    counts = b"".join(struct.pack("<HQ", c, n) for c, n in channel_counts.items())
    return _record(Opcode.STATISTICS, struct.pack("<QHIIIIQQ", message_count, schema_count,
                                             channel_count, attachment_count,
                                             metadata_count, chunk_count, start_ns, end_ns)
                   + _U32.pack(len(counts)) + counts)


def summary_offset(group_op: int, group_start: int, group_length: int) -> bytes:
    return _record(Opcode.SUMMARY_OFFSET, struct.pack("<BQQ", group_op, group_start, group_length))


def data_end(crc: int) -> bytes:
    return _record(Opcode.DATA_END, _U32.pack(crc))


def footer_head(summary_start: int, summary_offset_start: int) -> bytes:
    """The Footer record up to its summary CRC (which covers the summary and these bytes)."""
    return RECORD_HEAD.pack(Opcode.FOOTER, 20) + struct.pack("<QQ", summary_start,
                                                      summary_offset_start)
