"""The rths recording's MCAP format: magic, encodings (msgpack messages, jsonschema schemas),
chunking defaults, profile and library strings, the footer's size, the name of the metadata
record every export carries, and ``RecordingError``, what every reader raises.

Every message of a test run is msgpack bytes on the wire. The recorder logs those
bytes unchanged:

* message encoding ``msgpack``, one schema per message type, schema encoding
  ``jsonschema`` (the JSON schema text comes from the caller);
* ``log_time`` = receive time, ``publish_time`` = the sender's send time, both int ns;
* ``sequence`` = step index (uint32);
* run config, versions and host info as MCAP metadata records.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import lz4.frame
import zstandard
from mcap.records import Chunk
from mcap.writer import LIBRARY_IDENTIFIER

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_PROFILE",
    "EXPORT_METADATA",
    "LIBRARY",
    "MAX_CHUNK_BYTES",
    "MCAP_MAGIC",
    "MESSAGE_ENCODING",
    "OWN_LIBRARY",
    "SCHEMA_ENCODING",
    "ChunkDamaged",
    "RecordingError",
    "chunk_records",
]


MCAP_MAGIC = b"\x89MCAP0\r\n"
MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
DEFAULT_CHUNK_SIZE = 64 * 1024
DEFAULT_PROFILE = "rths"
OWN_LIBRARY = "rths-recordings"  # the header of the files McapLogWriter writes itself
LIBRARY = f"{OWN_LIBRARY}; {LIBRARY_IDENTIFIER}"  # of those the mcap library writes

_U32_MASK = 0xFFFF_FFFF
_U64_MAX = 0xFFFF_FFFF_FFFF_FFFF
# Footer record (opcode + length + 3 fields) followed by the closing magic.
_FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4
_TAIL_SIZE = _FOOTER_RECORD_SIZE + len(MCAP_MAGIC)
EXPORT_METADATA = "rths_export"  # metadata record every export carries (format, source)
# Refuse to decompress a chunk that claims more than this (a corrupt size field).
MAX_CHUNK_BYTES = 1 << 30


class ChunkDamaged(ValueError):
    """A chunk that cannot be a writer's: what is wrong with it."""


def chunk_records(chunk: Chunk) -> bytes:
    """A chunk's records, decompressed (bounded by its stated size, at most
    ``MAX_CHUNK_BYTES``), their size and CRC (where it has one) checked; ``ChunkDamaged``
    says what is wrong (the reader and ``rths recover`` both read chunks through it)."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ChunkDamaged(f"chunk claims {chunk.uncompressed_size} bytes")
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    else:
        raise ChunkDamaged(f"unknown chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ChunkDamaged("chunk size mismatch")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ChunkDamaged("chunk CRC mismatch")
    return data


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
