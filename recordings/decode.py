"""Decoding recorded wire bytes into named fields (for export, replay and reports)."""

from __future__ import annotations

from typing import Any

from protocol.codec import DecodeError, decode, to_dict


def decode_for_export(msg_type: str, payload: bytes) -> dict[str, Any]:
    """Named fields of a recorded message; invalid ones as hex."""
    try:
        return to_dict(decode(payload))
    except DecodeError as exc:
        return {"invalid": str(exc), "hex": payload.hex()}
