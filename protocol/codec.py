"""Fast msgpack codec for the hot path.

Wire form: a msgpack array ``[type_id, version, *fields]`` in the order of the pydantic model
(``protocol.messages``). ``decode`` validates the type id, the version, the arity, every
field's type (int vs float vs str) and that floats are finite, and raises ``DecodeError``
otherwise; callers count and log rejections (``RejectCounter``) instead of crashing.
A recording of protocol v2 still decodes (``_LEGACY``): its messages come in this version's
layout, the fields added since filled (NaN where the value was not recorded).
Decoded messages are plain lists (``[type_id, version, f0, f1, ...]``): index them with the
``*_I`` constants below; no objects are built on the hot path.
"""

from __future__ import annotations

import math
from typing import Any

import msgpack

from protocol import PROTOCOL_VERSION
from protocol.messages import (
    BY_ID,
    MESSAGE_TYPES,
    Control,
    Feedback,
    State,
    Status,
    Target,
    Targets,
)


class DecodeError(ValueError):
    """Bytes that are not a valid message of the expected kind."""


def _kind(annotation: Any) -> str:
    if annotation is bool:
        return "?"
    if annotation in (int, float, str):
        return {int: "i", float: "f", str: "s"}[annotation]
    if annotation == list[float]:
        return "F"  # list of finite floats (per DOF / per site)
    if annotation == list[int]:
        return "I"
    return "b"  # Bundle.items: list of (str, int, bytes)


def _check_floats(v: Any) -> bool:
    """A list of finite numbers (ints are made floats in place)."""
    if type(v) is not list:
        return False
    for j, x in enumerate(v):
        tx = type(x)
        if tx is not float:
            if tx is not int:
                return False
            v[j] = x = float(x)
        if not _isfinite(x):
            return False
    return True


def _check_ints(v: Any) -> bool:
    return type(v) is list and all(type(x) is int for x in v)


def _check_items(v: Any) -> bool:
    if type(v) is not list:
        return False
    for it in v:
        if (type(it) is not list or len(it) != 3 or type(it[0]) is not str
                or type(it[1]) is not int or type(it[2]) is not bytes):
            return False
    return True


_KINDS: dict[int, tuple[str, ...]] = {
    m.TYPE_ID: tuple(_kind(f.annotation) for f in m.model_fields.values()) for m in MESSAGE_TYPES
}
_FIELDS: dict[int, tuple[str, ...]] = {m.TYPE_ID: tuple(m.model_fields) for m in MESSAGE_TYPES}

# index of each field in a decoded list (offset 2 for [type_id, version])
def _index(model: type) -> dict[str, int]:
    return {name: i + 2 for i, name in enumerate(model.model_fields)}


TARGET_I = _index(Target)
FEEDBACK_I = _index(Feedback)
STATE_I = _index(State)
CONTROL_I = _index(Control)
TARGETS_I = _index(Targets)

# older versions this one still reads (recordings): per version, the types whose layout
# changed since, with their field count then; the fields added later are filled with
# ``_LEGACY_FILL`` (NaN: not recorded) or the model's default
_LEGACY: dict[int, dict[int, int]] = {
    2: {Feedback.TYPE_ID: len(Feedback.model_fields) - 2,  # v3 added exec_disp_m, exec_force_n
        Status.TYPE_ID: len(Status.model_fields) - 7},  # v3 added the link_* figures
}
_LEGACY_FILL: dict[int, tuple[Any, ...]] = {
    Feedback.TYPE_ID: (math.nan, math.nan),  # what the slave took was not on the wire
    Status.TYPE_ID: tuple(f.default for f in list(Status.model_fields.values())[-7:]),
}

_packer = msgpack.Packer(use_bin_type=True, use_single_float=False)
_pack = _packer.pack
_V = PROTOCOL_VERSION
_isfinite = math.isfinite


def encode_target(seq: int, t_ns: int, disp_m: float, vel_mps: float, accel_mps2: float,
                  force_n: float, nonce: int = 0) -> bytes:
    return _pack((1, _V, seq, t_ns, disp_m, vel_mps, accel_mps2, force_n, nonce))


def encode_fields(type_id: int, fields: list[Any] | tuple[Any, ...]) -> bytes:
    """Encode ``fields`` (model order) of message ``type_id``; no validation (hot path)."""
    return _pack((type_id, _V, *fields))


def encode_model(msg: Any) -> bytes:
    """Encode a pydantic message (slow path: handshake, control, tests)."""
    return _pack((msg.TYPE_ID, _V, *msg.model_dump().values()))


def encode_control(seq: int, t_ns: int, command: str, reason: str = "", nonce: int = 0) -> bytes:
    return _pack((Control.TYPE_ID, _V, seq, t_ns, command, reason, nonce))


def decode(data: bytes | bytearray | memoryview, expect: int | None = None) -> list[Any]:
    """Decode and validate one message; returns ``[type_id, version, *fields]``."""
    try:
        obj = msgpack.unpackb(data, raw=False, use_list=True, strict_map_key=True)
    except Exception as exc:  # msgpack raises several exception types
        raise DecodeError(f"not msgpack: {type(exc).__name__}") from None
    if type(obj) is not list or len(obj) < 2:
        raise DecodeError("not a message array")
    tid = obj[0]
    kinds = _KINDS.get(tid) if type(tid) is int else None
    if kinds is None:
        raise DecodeError(f"unknown message type {tid!r}")
    if expect is not None and tid != expect:
        raise DecodeError(f"expected type {expect}, got {tid}")
    n_old = 0
    if obj[1] != _V:
        old = _LEGACY.get(obj[1]) if type(obj[1]) is int else None
        if old is None:
            raise DecodeError(f"protocol version {obj[1]!r}, this node speaks {_V}")
        n_old = old.get(tid, 0)
        if n_old:
            kinds = kinds[:n_old]
    if len(obj) != len(kinds) + 2:
        raise DecodeError(f"type {tid}: {len(obj) - 2} fields, expected {len(kinds)}")
    i = 2
    for k in kinds:
        v = obj[i]
        tv = type(v)
        if k == "f":
            if tv is not float:
                if tv is int:  # msgpack may carry whole numbers as ints; accept, make float
                    obj[i] = v = float(v)
                else:
                    raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not a number")
            if not _isfinite(v):
                raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not finite")
        elif k == "i":
            if tv is not int:
                raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not an integer")
        elif k == "F":
            if not _check_floats(v):
                raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not a list of "
                                  f"finite numbers")
        elif k == "?":
            if tv is not bool:
                raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not a boolean")
        elif k == "I":
            if not _check_ints(v):
                raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not a list of "
                                  f"integers")
        elif k == "b":
            if not _check_items(v):
                raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not a list of "
                                  f"(key, time, bytes)")
        elif tv is not str:
            raise DecodeError(f"type {tid}: field {_FIELDS[tid][i - 2]} is not a string")
        i += 1
    if n_old:
        obj.extend(_LEGACY_FILL[tid])
    return obj


def to_model(decoded: list[Any]) -> Any:
    """Build the pydantic model of a decoded list (slow path)."""
    model = BY_ID[decoded[0]]
    return model(**dict(zip(_FIELDS[decoded[0]], decoded[2:], strict=True)))


def to_dict(decoded: list[Any]) -> dict[str, Any]:
    return dict(zip(_FIELDS[decoded[0]], decoded[2:], strict=True))


def type_name(type_id: int) -> str:
    m = BY_ID.get(type_id)
    return m.__name__ if m else f"unknown{type_id}"


class RejectCounter:
    """Counts rejected messages per reason; the first few reasons are kept for the log."""

    __slots__ = ("count", "first")

    def __init__(self) -> None:
        self.count = 0
        self.first: list[str] = []

    def add(self, reason: str) -> None:
        self.count += 1
        if len(self.first) < 10:
            self.first.append(reason)


__all__ = [
    "DecodeError", "decode", "encode_target", "encode_fields", "encode_model", "encode_control",
    "to_model", "to_dict", "type_name", "RejectCounter", "TARGET_I", "FEEDBACK_I", "STATE_I",
    "CONTROL_I", "TARGETS_I",
]
