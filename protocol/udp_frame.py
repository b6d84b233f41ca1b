"""The UDP frame between a slave and a lab's servo controller (docs/udp_frame.md).

One command frame (slave -> controller) per inner step and one measurement frame
(controller -> slave) in answer, fixed little-endian layouts, no padding:

    command     (48 B): magic u32, version u16, type u8 = 1, kind u8, seq u64, t_ns i64,
                        disp_cmd_m f64, force_cmd_n f64, flags u32, crc32 u32
    measurement (80 B): magic u32, version u16, type u8 = 2, kind u8, seq u64, t_ns i64,
                        disp_m f64, vel_mps f64, accel_mps2 f64, force_n f64,
                        amd_stroke_m f64, amd_vel_mps f64, status u32, crc32 u32

``crc32`` is CRC-32 (IEEE 802.3, zlib) of all bytes before it. The fields are named once here
(``COMMAND_FIELDS``, ``MEASUREMENT_FIELDS``: name, struct code, unit, meaning); the struct
formats, the offsets and the table in the docs follow from them (a test checks the docs).

Pure: no sockets, no clock. ``CommandFrame`` and ``MeasurementFrame`` own a preallocated
buffer; ``pack`` writes into it with ``pack_into``; ``decode`` validates with ``unpack_from``
and returns a reason code (``OK`` = 0) instead of raising, so a bad frame on the hot path is a
counted event, never an exception.
"""

from __future__ import annotations

import struct
import zlib

MAGIC = 0x55485452  # the bytes b"RTHU" on the wire (little-endian u32)
VERSION = 1
TYPE_COMMAND = 1
TYPE_MEASUREMENT = 2
KIND_ACTUATOR = 1
KIND_TABLE = 2
KINDS = {"actuator": KIND_ACTUATOR, "table": KIND_TABLE}

# command flags (slave -> controller)
CMD_SAFE = 1 << 0  # the slave is ramping to its safe state; the command is part of that ramp
CMD_ABORT = 1 << 1  # the slave gave up (e.g. lost the controller): go to the lab's safe state
CMD_PROBE = 1 << 2  # liveness/version probe before a test: answer, do not step the plant

# measurement status bits (controller -> slave). Bits 1-6 have the values of the Feedback
# flags of the same meaning (protocol.messages.FLAG_*), so the slave ORs them in unchanged.
ST_SATURATED = 1 << 1  # a command or force saturated
ST_VEL_LIMIT = 1 << 2  # AMD velocity limit active
ST_LIMIT_SWITCH = 1 << 3  # AMD limit sensor tripped (motor off)
ST_STOPPER = 1 << 4  # AMD on a stopper
ST_STROKE = 1 << 5  # actuator / table at its stroke limit
ST_SAFE = 1 << 6  # the controller is in (or ramping to) its safe state
ST_INTERLOCK = 1 << 8  # a hardware interlock is open (e-stop, oil pressure, door ...)
ST_FAULT = 1 << 9  # the controller reports a fault; the slave must go safe
ST_FEEDBACK_BITS = (ST_SATURATED | ST_VEL_LIMIT | ST_LIMIT_SWITCH | ST_STOPPER | ST_STROKE
                    | ST_SAFE)
ST_GO_SAFE = ST_INTERLOCK | ST_FAULT

_HEAD = (
    ("magic", "I", "-", f"0x{MAGIC:08X} (the bytes \"RTHU\")"),
    ("version", "H", "-", f"frame layout version, {VERSION}"),
    ("type", "B", "-", "1 = command, 2 = measurement"),
    ("kind", "B", "-", "site kind: 1 = actuator (+ specimen), 2 = shaking table (+ AMD)"),
)
COMMAND_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    *_HEAD,
    ("seq", "Q", "-", "inner-step counter of the test, 1, 2, ...; 0 = probe"),
    ("t_ns", "q", "ns", "slave send time (its wall clock, Unix epoch)"),
    ("disp_cmd_m", "d", "m", "displacement command to the servo valve loop (PID + TSC output u)"),
    ("force_cmd_n", "d", "N", "table: desired AMD reaction on the table q_d; actuator: 0"),
    ("flags", "I", "-", "bit 0 SAFE (ramp to safe), bit 1 ABORT (go to the lab's safe state), "
                        "bit 2 PROBE (answer without stepping)"),
    ("crc32", "I", "-", "CRC-32 (IEEE 802.3, as zlib.crc32) of bytes 0 .. 43"),
)
MEASUREMENT_FIELDS: tuple[tuple[str, str, str, str], ...] = (
    *_HEAD,
    ("seq", "Q", "-", "seq of the command answered (echoed)"),
    ("t_ns", "q", "ns", "controller time at the measurement (its own clock)"),
    ("disp_m", "d", "m", "measured displacement (actuator: specimen deformation; table: y)"),
    ("vel_mps", "d", "m/s", "measured velocity"),
    ("accel_mps2", "d", "m/s^2", "measured acceleration (table: accelerometer)"),
    ("force_n", "d", "N", "measured force (actuator: load cell; table: AMD reaction)"),
    ("amd_stroke_m", "d", "m", "AMD mass stroke relative to the table (actuator: 0)"),
    ("amd_vel_mps", "d", "m/s", "AMD mass velocity relative to the table (actuator: 0)"),
    ("status", "I", "-", "bit 1 SATURATED, 2 VEL_LIMIT, 3 LIMIT_SWITCH, 4 STOPPER, 5 STROKE, "
                         "6 SAFE, 8 INTERLOCK, 9 FAULT"),
    ("crc32", "I", "-", "CRC-32 (IEEE 802.3, as zlib.crc32) of bytes 0 .. 75"),
)

COMMAND = struct.Struct("<" + "".join(f[1] for f in COMMAND_FIELDS))
MEASUREMENT = struct.Struct("<" + "".join(f[1] for f in MEASUREMENT_FIELDS))
_CMD_BODY = struct.Struct("<" + "".join(f[1] for f in COMMAND_FIELDS[:-1]))
_MEAS_BODY = struct.Struct("<" + "".join(f[1] for f in MEASUREMENT_FIELDS[:-1]))
_CRC = struct.Struct("<I")

# decode results
OK = 0
BAD_LENGTH = 1
BAD_MAGIC = 2
BAD_VERSION = 3
BAD_TYPE = 4
BAD_CRC = 5
BAD_VALUE = 6
REASONS = ("ok", "length", "magic", "version", "type/kind", "crc", "non-finite value")


def parse_udp_address(address: str) -> tuple[str, int]:
    """``udp/HOST:PORT`` -> (host, port); ValueError naming the address otherwise."""
    host, sep, port = address.removeprefix("udp/").rpartition(":")
    if (not address.startswith("udp/") or not sep or not host or not port.isdigit()
            or not 0 < int(port) < 65536):
        raise ValueError(f"address {address!r} is not of the form udp/HOST:PORT")
    return host.strip("[]"), int(port)


def field_offsets(fields: tuple[tuple[str, str, str, str], ...]) -> dict[str, int]:
    """Byte offset of each field (the layout has no padding: '<' = standard sizes)."""
    out, off = {}, 0
    for name, code, _, _ in fields:
        out[name] = off
        off += struct.calcsize("<" + code)
    return out


class _Frame:
    """A preallocated frame of one layout; ``values`` holds the last decoded fields."""

    __slots__ = ("buf", "kind", "values", "_body", "_view", "_type", "_struct", "_n_head",
                 "_size", "_head")

    def __init__(self, kind: int, body: struct.Struct, full: struct.Struct, ftype: int) -> None:
        if kind not in KINDS.values():
            raise ValueError(f"unknown site kind {kind}")
        self.kind = kind
        self._type = ftype
        self._body = body
        self._struct = full
        self._size = full.size
        self.buf = bytearray(full.size)
        self._view = memoryview(self.buf)[:body.size]
        self._head = (MAGIC, VERSION, ftype, kind)
        self.values: tuple = ()

    def _pack(self, *fields) -> bytearray:
        buf = self.buf
        self._body.pack_into(buf, 0, *self._head, *fields)
        _CRC.pack_into(buf, self._body.size, zlib.crc32(self._view))
        return buf

    def decode(self, data, nbytes: int | None = None) -> int:
        """Validate and unpack ``data[:nbytes]``; returns ``OK`` or a ``BAD_*`` code.

        Checks, in order: length, magic, version, type and kind, CRC-32, and that every float
        is finite (one test on their sum: s - s != 0 for any inf or NaN; a sum that overflows
        finite values to inf is rejected too, which no real measurement comes near).
        """
        n = len(data) if nbytes is None else nbytes
        if n != self._size:
            return BAD_LENGTH
        v = self._struct.unpack_from(data, 0)
        if v[0] != MAGIC:
            return BAD_MAGIC
        if v[1] != VERSION:
            return BAD_VERSION
        if v[2] != self._type or v[3] != self.kind:
            return BAD_TYPE
        if zlib.crc32(memoryview(data)[:self._size - 4]) != v[-1]:
            return BAD_CRC
        s = 0.0
        for x in v[6:-2]:
            s += x
        if s - s != 0.0:
            return BAD_VALUE
        self.values = v
        return OK


class CommandFrame(_Frame):
    """Slave -> controller. ``values`` after ``decode``: the ``COMMAND_FIELDS`` in order."""

    __slots__ = ()

    def __init__(self, kind: int) -> None:
        super().__init__(kind, _CMD_BODY, COMMAND, TYPE_COMMAND)

    def pack(self, seq: int, t_ns: int, disp_cmd_m: float, force_cmd_n: float,
             flags: int) -> bytearray:
        """Write the frame into ``buf`` (and return it)."""
        return self._pack(seq, t_ns, disp_cmd_m, force_cmd_n, flags)


class MeasurementFrame(_Frame):
    """Controller -> slave. ``values`` after ``decode``: the ``MEASUREMENT_FIELDS`` in order."""

    __slots__ = ()

    def __init__(self, kind: int) -> None:
        super().__init__(kind, _MEAS_BODY, MEASUREMENT, TYPE_MEASUREMENT)

    def pack(self, seq: int, t_ns: int, disp_m: float, vel_mps: float, accel_mps2: float,
             force_n: float, amd_stroke_m: float, amd_vel_mps: float, status: int) -> bytearray:
        """Write the frame into ``buf`` (and return it)."""
        return self._pack(seq, t_ns, disp_m, vel_mps, accel_mps2, force_n, amd_stroke_m,
                          amd_vel_mps, status)


# indices into ``values``, derived from the field names (no positional glue elsewhere)
C = {f[0]: i for i, f in enumerate(COMMAND_FIELDS)}
M = {f[0]: i for i, f in enumerate(MEASUREMENT_FIELDS)}
