"""OpenFresco's remote-site byte layout (protocol/openfresco_frame.py) and its documentation
(docs/opensees.md)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

from hypothesis import given
from hypothesis import strategies as st

from protocol import openfresco_frame as off

GC = {"ctrl_disp": 1, "ctrl_vel": 1, "ctrl_accel": 1, "ctrl_time": 1, "daq_force": 1,
      "data_size": 256}  # what OpenSees's genericClient sends for one basic DOF


def test_generic_client_setup_and_its_vectors():
    s, why = off.decode_setup(off.encode_setup(GC), 1)
    assert why == off.OK and s is not None
    assert s.n == 1 and s.data_size == 256
    assert s.slices("ctrl") == {"disp": slice(1, 2), "vel": slice(2, 3), "accel": slice(3, 4),
                                "force": slice(4, 4), "time": slice(4, 5)}
    assert s.slices("daq")["force"] == slice(0, 1)
    m = off.Message(s)
    data = struct.pack("<256d", 3.0, 0.01, 0.2, 3.0, 1.5, *[0.0] * 251)
    assert m.decode(data) == (3, off.OK)
    assert m.values[1:5] == [0.01, 0.2, 3.0, 1.5]
    out = m.encode([12.5])
    assert len(out) == 2048 and struct.unpack("<256d", out) == (12.5, *[0.0] * 255)


def test_setups_the_site_cannot_serve_are_refused_with_their_reason():
    bad = {
        "set-up of 40 bytes": off.encode_setup(GC)[:40],
        "big-endian client": struct.pack(">11i", 1, 1, 1, 0, 1, 0, 0, 0, 1, 0, 256),
        "are not sizes": struct.pack("<11i", -1, 1, 1, 0, 1, 0, 0, 0, 1, 0, 256),
        "the client has 2 basic DOF": off.encode_setup(GC | {"ctrl_disp": 2}),
        "data_size = 3": off.encode_setup(GC | {"data_size": 3}),
        "daq_force = 2": off.encode_setup(GC | {"daq_force": 2}),
        "ctrl_disp = 0": off.encode_setup(GC | {"ctrl_disp": 0}),
    }
    for reason, data in bad.items():
        s, why = off.decode_setup(data, None if "ctrl_disp = 0" in reason else 1)
        assert s is None and reason in why, (reason, why)


def test_refused_messages_change_nothing():
    s, _ = off.decode_setup(off.encode_setup(GC), 1)
    m = off.Message(s)
    good = struct.pack("<256d", 3.0, 0.01, *[0.0] * 254)
    assert m.decode(good)[0] == 3
    before = list(m.values)
    for data, reason in ((struct.pack("<256d", 42.0, *[0.0] * 255), "unknown action code 42"),
                         (struct.pack("<256d", 3.5, *[0.0] * 255), "unknown action code 3.5"),
                         (struct.pack("<256d", 3.0, math.nan, *[0.0] * 254), "non-finite"),
                         (good[:100], "message of 100 bytes")):
        code, why = m.decode(data)
        assert code == -1 and reason in why
        assert m.values == before
    # a NaN after a getForce's code is no trial: harmless, accepted
    assert m.decode(struct.pack("<256d", 10.0, math.nan, *[0.0] * 254))[0] == 10


@given(st.binary(min_size=0, max_size=2100))
def test_any_bytes_decode_to_a_reason_never_an_exception(data):
    s, _ = off.decode_setup(off.encode_setup(GC), 1)
    code, why = off.Message(s).decode(data)
    assert (code in off.ACTIONS) == (why == off.OK)
    setup, why = off.decode_setup(data[:44])
    assert (setup is None) == (why != off.OK)


def test_docs_table_matches_the_layout():
    """docs/opensees.md lists every set-up field and action code as the code has them."""
    text = (Path(__file__).parents[1] / "docs" / "opensees.md").read_text()
    assert off.doc_tables() in text
