"""The UDP frame codec (protocol/udp_frame.py) and its documentation (docs/udp_frame.md)."""

import math
import re
import struct
import zlib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import udp_frame as uf

finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
u64 = st.integers(0, 2**64 - 1)
i64 = st.integers(-(2**63), 2**63 - 1)
u32 = st.integers(0, 2**32 - 1)
kinds = st.sampled_from([uf.KIND_ACTUATOR, uf.KIND_TABLE])


def test_layout_sizes_and_offsets():
    assert uf.COMMAND.size == 48 and uf.MEASUREMENT.size == 80
    co, mo = uf.field_offsets(uf.COMMAND_FIELDS), uf.field_offsets(uf.MEASUREMENT_FIELDS)
    assert co["disp_cmd_m"] == 24 and co["crc32"] == 44
    assert mo["disp_m"] == 24 and mo["status"] == 72 and mo["crc32"] == 76
    # the magic reads "RTHU" on the wire
    f = uf.CommandFrame(uf.KIND_ACTUATOR)
    assert bytes(f.pack(1, 2, 0.0, 0.0, 0))[:4] == b"RTHU"


@given(kinds, u64, i64, finite, finite, u32)
def test_command_round_trip(kind, seq, t_ns, u, q, flags):
    tx, rx = uf.CommandFrame(kind), uf.CommandFrame(kind)
    buf = tx.pack(seq, t_ns, u, q, flags)
    assert rx.decode(bytes(buf)) == uf.OK
    v = rx.values
    assert (v[uf.C["seq"]], v[uf.C["t_ns"]], v[uf.C["disp_cmd_m"]], v[uf.C["force_cmd_n"]],
            v[uf.C["flags"]]) == (seq, t_ns, u, q, flags)
    assert v[uf.C["crc32"]] == zlib.crc32(bytes(buf[:44]))


@given(kinds, u64, i64, st.lists(finite, min_size=6, max_size=6), u32)
def test_measurement_round_trip(kind, seq, t_ns, vals, status):
    tx, rx = uf.MeasurementFrame(kind), uf.MeasurementFrame(kind)
    assert rx.decode(tx.pack(seq, t_ns, *vals, status), 80) == uf.OK
    v = rx.values
    assert v[uf.M["seq"]] == seq and v[uf.M["t_ns"]] == t_ns and v[uf.M["status"]] == status
    assert list(v[uf.M["disp_m"]:uf.M["amd_vel_mps"] + 1]) == vals


def _good() -> bytearray:
    return bytearray(uf.MeasurementFrame(uf.KIND_TABLE).pack(7, 8, 0.1, 0.2, 0.3, 4.0, 0.5,
                                                             0.6, uf.ST_STROKE))


def _recrc(b: bytearray) -> bytearray:
    struct.pack_into("<I", b, len(b) - 4, zlib.crc32(bytes(b[:-4])))
    return b


@pytest.mark.parametrize("mutate, code", [
    (lambda b: b[:-1], uf.BAD_LENGTH),
    (lambda b: b + b"\0", uf.BAD_LENGTH),
    (lambda b: bytearray(), uf.BAD_LENGTH),
    (lambda b: _recrc(bytearray(b"XTHU") + b[4:]), uf.BAD_MAGIC),
    (lambda b: _recrc(b[:4] + struct.pack("<H", 2) + b[6:]), uf.BAD_VERSION),
    (lambda b: _recrc(b[:6] + bytes([uf.TYPE_COMMAND]) + b[7:]), uf.BAD_TYPE),
    (lambda b: _recrc(b[:7] + bytes([uf.KIND_ACTUATOR]) + b[8:]), uf.BAD_TYPE),
    (lambda b: b[:30] + bytes([b[30] ^ 0x10]) + b[31:], uf.BAD_CRC),
    (lambda b: _recrc(b[:24] + struct.pack("<d", math.nan) + b[32:]), uf.BAD_VALUE),
    (lambda b: _recrc(b[:48] + struct.pack("<d", -math.inf) + b[56:]), uf.BAD_VALUE),
])
def test_bad_frames_are_reason_codes_not_exceptions(mutate, code):
    rx = uf.MeasurementFrame(uf.KIND_TABLE)
    assert rx.decode(_good()) == uf.OK
    before = rx.values
    assert rx.decode(mutate(_good())) == code
    assert rx.values is before  # a rejected frame never replaces the last good one


@given(st.integers(0, 80 * 8 - 1))
def test_any_single_bit_flip_is_rejected(bit):
    b = _good()
    b[bit >> 3] ^= 1 << (bit & 7)
    assert uf.MeasurementFrame(uf.KIND_TABLE).decode(b) != uf.OK


@given(st.binary(max_size=100))
def test_arbitrary_bytes_never_raise(data):
    assert uf.MeasurementFrame(uf.KIND_ACTUATOR).decode(data) in range(len(uf.REASONS))
    assert uf.CommandFrame(uf.KIND_ACTUATOR).decode(data) in range(len(uf.REASONS))


def test_status_bits_share_the_feedback_flag_values():
    from protocol import messages as m
    assert (uf.ST_SATURATED, uf.ST_VEL_LIMIT, uf.ST_LIMIT_SWITCH, uf.ST_STOPPER, uf.ST_STROKE,
            uf.ST_SAFE) == (m.FLAG_SATURATED, m.FLAG_VEL_LIMIT, m.FLAG_LIMIT_SWITCH,
                            m.FLAG_STOPPER, m.FLAG_STROKE, m.FLAG_SAFE)
    assert not uf.ST_FEEDBACK_BITS & m.FLAG_HELD


@pytest.mark.parametrize("bad", ["", "udp/host", "tcp/1.2.3.4:5", "udp/:80", "udp/h:0",
                                 "udp/h:70000", "udp/h:x"])
def test_bad_addresses(bad):
    with pytest.raises(ValueError, match="udp/HOST:PORT"):
        uf.parse_udp_address(bad)
    assert uf.parse_udp_address("udp/10.0.0.2:9100") == ("10.0.0.2", 9100)


def test_docs_table_matches_the_layout():
    """docs/udp_frame.md lists every field with its offset, type and unit, as the code has them."""
    text = (Path(__file__).parents[1] / "docs" / "udp_frame.md").read_text()
    types = {"I": "u32", "H": "u16", "B": "u8", "Q": "u64", "q": "i64", "d": "f64"}
    for title, fields in (("Command frame", uf.COMMAND_FIELDS),
                          ("Measurement frame", uf.MEASUREMENT_FIELDS)):
        section = text.split(f"## {title}")[1].split("\n## ")[0]
        rows = re.findall(r"^\| *(\d+) *\| *`(\w+)` *\| *(\w+) *\| *([^|]+?) *\|", section, re.M)
        offs = uf.field_offsets(fields)
        assert [(int(o), n, t, u) for o, n, t, u in rows] == [
            (offs[n], n, types[c], u) for n, c, u, _ in fields], title
    assert f"0x{uf.MAGIC:08X}" in text
