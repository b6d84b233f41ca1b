"""Export a recording with ``json`` message encoding, for Foxglove (no msgpack decoder).

The schemas (jsonschema) and metadata are copied unchanged; each message becomes the
JSON text of ``decode(msg_type, payload)``; times, sequences and topics are kept.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack

from recordings.mcap_io import (
    McapLogWriter,
    RecordingError,
    read_messages,
    read_metadata,
    read_schemas,
)

__all__ = ["JSON_ENCODING", "default_decode", "export_json"]

JSON_ENCODING = "json"

Decoder = Callable[[str, bytes], Any]


def default_decode(msg_type: str, payload: bytes) -> dict[str, Any]:
    """msgpack payload -> JSON object: a map as is, an array as ``{"fields": [...]}``,
    a scalar as ``{"value": x}``."""
    return _as_object(msgpack.unpackb(payload, raw=False, strict_map_key=False))


def _as_object(value: Any) -> dict[str, Any]:
    # Foxglove wants a JSON object at the top of every message.
    if isinstance(value, dict):
        return value
    if isinstance(value, list | tuple):
        return {"fields": list(value)}
    return {"value": value}


def _jsonable(value: Any) -> Any:
    """Make a decoded msgpack value valid JSON: bytes -> base64 text, NaN/inf -> null,
    map keys -> str, extension types -> {"ext": code, "data": base64}."""
    if isinstance(value, dict):
        return {_key(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bytes | bytearray | memoryview):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, msgpack.ExtType):
        return {"ext": value.code, "data": base64.b64encode(value.data).decode("ascii")}
    if isinstance(value, msgpack.Timestamp):
        return value.to_unix_nano()
    return value


def _key(k: Any) -> str:
    if isinstance(k, str):
        return k
    if isinstance(k, bytes):
        return k.decode("utf-8", "backslashreplace")
    return json.dumps(_jsonable(k)) if isinstance(k, list | tuple | dict) else str(k)


def export_json(src: Path | str, dst: Path | str, decode: Decoder | None = None) -> int:
    """Rewrite the complete recording ``src`` to ``dst`` with ``json`` message encoding.

    Parameters
    ----------
    src : Path
        A complete recording (run ``rths recover`` first on a truncated one).
    dst : Path
        Output MCAP; created or overwritten.
    decode : callable ``(msg_type, payload) -> dict``, optional
        Payload decoder; default :func:`default_decode` (msgpack). A list or scalar
        it returns is wrapped like the default's.

    Returns
    -------
    int
        Number of messages written.

    Raises
    ------
    RecordingError
        ``src`` is not a complete recording, or a payload cannot be decoded.
    """
    src, dst = Path(src), Path(dst)
    decode_fn: Decoder = default_decode if decode is None else decode
    schemas = read_schemas(src)
    metadata = read_metadata(src)
    encode = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
    n = 0
    with McapLogWriter(dst, chunk_size=1024 * 1024, message_encoding=JSON_ENCODING) as w:
        for msg_type, text in schemas.items():
            w.add_schema(msg_type, text)
        for name, data in metadata.items():
            w.add_metadata(name, data)
        for m in read_messages(src):
            if m.msg_type not in schemas:  # a channel whose schema was lost in recovery
                schemas[m.msg_type] = "{}"
                w.add_schema(m.msg_type, "{}")
            try:
                value = _as_object(decode_fn(m.msg_type, m.payload))
                text = encode(_jsonable(value))
            except Exception as e:
                raise RecordingError(
                    src,
                    f"cannot decode message {m.sequence} on {m.topic!r} "
                    f"({m.msg_type}): {type(e).__name__}: {e}",
                ) from e
            w.write(
                m.topic, m.msg_type, text.encode(), m.log_time_ns, m.publish_time_ns, m.sequence
            )
            n += 1
    return n
