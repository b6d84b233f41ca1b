"""protocol.codec: round trips (hypothesis) and rejection of malformed bytes."""

from __future__ import annotations

import math

import msgpack
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import PROTOCOL_VERSION
from protocol.codec import (
    FEEDBACK_I,
    TARGET_I,
    DecodeError,
    RejectCounter,
    decode,
    encode_control,
    encode_fields,
    encode_model,
    encode_target,
    to_dict,
    to_model,
)
from protocol.messages import MESSAGE_TYPES, Bundle, Control, Feedback, Hello, State, Target

i64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)
finite = st.floats(allow_nan=False, allow_infinity=False)
text = st.text(max_size=50)


items = st.lists(st.tuples(text, i64, st.binary(max_size=64)), max_size=6)


def _strategy(model):
    kinds = {int: i64, float: finite, str: text, bool: st.booleans()}

    def of(annotation):
        if annotation == list[float]:
            return st.lists(finite, max_size=6)
        if annotation == list[int]:
            return st.lists(i64, max_size=6)
        return kinds.get(annotation, items)

    return st.builds(model, **{n: of(f.annotation) for n, f in model.model_fields.items()})


@pytest.mark.parametrize("model", MESSAGE_TYPES, ids=lambda m: m.__name__)
@given(data=st.data())
def test_round_trip_every_message_type(model, data):
    msg = data.draw(_strategy(model))
    wire = encode_model(msg)
    d = decode(wire, expect=model.TYPE_ID)
    assert d[0] == model.TYPE_ID and d[1] == PROTOCOL_VERSION
    assert to_model(d) == msg
    if model is not Bundle:
        assert to_dict(d) == msg.model_dump()


@pytest.mark.parametrize("bad_items", [
    "x", [["k", 1]], [["k", "1", b"x"]], [["k", 1, "not bytes"]], [[1, 1, b"x"]], [("k", 1)],
])
def test_bundle_with_malformed_items_is_rejected(bad_items):
    wire = msgpack.packb([Bundle.TYPE_ID, PROTOCOL_VERSION, 1, 2, bad_items], use_bin_type=True)
    with pytest.raises(DecodeError, match="items"):
        decode(wire)


@given(seq=i64, t=i64, a=finite, b=finite, c=finite, f=finite)
def test_encode_target_matches_model(seq, t, a, b, c, f):
    d = decode(encode_target(seq, t, a, b, c, f), expect=Target.TYPE_ID)
    assert d[TARGET_I["seq"]] == seq and d[TARGET_I["t_ns"]] == t
    assert [d[TARGET_I[k]] for k in ("disp_m", "vel_mps", "accel_mps2", "force_n")] == [a, b, c, f]


def test_feedback_fast_path_and_control():
    fields = [7, 10, 20] + [0.5] * 11 + [3] + [0.01, 2.0]
    d = decode(encode_fields(Feedback.TYPE_ID, fields), expect=Feedback.TYPE_ID)
    assert d[FEEDBACK_I["seq"]] == 7 and d[FEEDBACK_I["flags"]] == 3
    assert d[FEEDBACK_I["exec_force_n"]] == 2.0
    c = to_model(decode(encode_control(5, 9, "abort", "why")))
    assert c == Control(seq=5, t_ns=9, command="abort", reason="why")


def test_whole_floats_sent_as_ints_are_accepted_as_floats():
    d = decode(msgpack.packb([1, PROTOCOL_VERSION, 1, 2, 3, 0.0, 0.0, 0.0, 0]))
    assert type(d[TARGET_I["disp_m"]]) is float


GOOD = encode_target(1, 2, 0.1, 0.2, 0.3, 0.4)


def _raw(*items):
    return msgpack.packb(list(items), use_bin_type=True)


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "not msgpack"),
        (GOOD[:-3], "not msgpack"),  # truncated
        (GOOD[: len(GOOD) // 2], "not msgpack"),
        (b"\xc1\x00", "not msgpack"),  # reserved byte
        (msgpack.packb({"a": 1}), "not a message array"),
        (msgpack.packb([1]), "not a message array"),
        (_raw(99, PROTOCOL_VERSION, 1, 2), "unknown message type"),
        (_raw("1", PROTOCOL_VERSION, 1, 2, 0.1, 0.2, 0.3, 0.4, 0), "unknown message type"),
        (_raw(1, PROTOCOL_VERSION + 1, 1, 2, 0.1, 0.2, 0.3, 0.4, 0), "protocol version"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, 0.1, 0.2, 0.3), "fields, expected"),  # arity
        (_raw(1, PROTOCOL_VERSION, 1, 2, 0.1, 0.2, 0.3, 0.4, 0, 0.5), "fields, expected"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, math.nan, 0.2, 0.3, 0.4, 0), "not finite"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, 0.1, math.inf, 0.3, 0.4, 0), "not finite"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, 0.1, 0.2, -math.inf, 0.4, 0), "not finite"),
        (_raw(1, PROTOCOL_VERSION, 1.0, 2, 0.1, 0.2, 0.3, 0.4, 0), "not an integer"),
        (_raw(1, PROTOCOL_VERSION, "1", 2, 0.1, 0.2, 0.3, 0.4, 0), "not an integer"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, "x", 0.2, 0.3, 0.4, 0), "not a number"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, None, 0.2, 0.3, 0.4, 0), "not a number"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, b"\x00", 0.2, 0.3, 0.4, 0), "not a number"),
        (_raw(4, PROTOCOL_VERSION, 1, 2, 3, "", 0), "not a string"),
        (_raw(1, PROTOCOL_VERSION, 1, 2, 0.1, 0.2, 0.3, 0.4, 0.5), "nonce is not an integer"),
        (_raw(5, PROTOCOL_VERSION, "n", 2, "h", 1, "x", "{}", 1), "insecure is not a boolean"),
    ],
)
def test_malformed_bytes_are_rejected(data, reason):
    with pytest.raises(DecodeError, match=reason):
        decode(data)


def test_wrong_expected_type_is_rejected():
    with pytest.raises(DecodeError, match="expected type 2, got 1"):
        decode(GOOD, expect=Feedback.TYPE_ID)


@given(st.binary(max_size=200))
def test_random_bytes_never_crash(data):
    try:
        d = decode(data)
    except DecodeError:
        return
    assert d[0] in (Target.TYPE_ID, Feedback.TYPE_ID, State.TYPE_ID, Control.TYPE_ID,
                    Hello.TYPE_ID)


def test_reject_counter_keeps_first_reasons():
    rc = RejectCounter()
    for i in range(15):
        rc.add(str(i))
    assert rc.count == 15 and rc.first == [str(i) for i in range(10)]


def test_list_fields_are_checked():
    """Per-DOF / per-site lists: numbers only, finite; ints where ints are due."""
    st_ = State(seq=1, t_ns=2, t_s=0.002, disp_m=[0.1, 0.2], vel_mps=[0.0, 0.0],
                accel_mps2=[0.0, 0.0], abs_accel_mps2=[0.0, 0.0], ground_accel_mps2=0.0,
                ground_disp_m=0.0, restoring_n=[1.0, 2.0], control_n=[0.0, 0.0],
                force_meas_n=[1.0], force_corr_n=[1.0], rtt_ns=[5], misses=[0], flags=0)
    good = decode(encode_model(st_))
    assert to_model(good) == st_
    fields = list(st_.model_dump().values())
    i = list(State.model_fields).index
    for name, bad, why in (("disp_m", [0.1, math.nan], "finite"), ("disp_m", 0.1, "list"),
                           ("disp_m", ["x"], "list"), ("rtt_ns", [1.5], "integers")):
        f = list(fields)
        f[i(name)] = bad
        with pytest.raises(DecodeError, match=why):
            decode(encode_fields(State.TYPE_ID, f))
    f = list(fields)
    f[i("disp_m")] = [1, 2]  # whole numbers may come as ints: made floats
    assert decode(encode_fields(State.TYPE_ID, f))[2 + i("disp_m")] == [1.0, 2.0]


def test_a_v2_recording_still_decodes_in_this_layout():
    """Protocol v3 added what the slave executed to the Feedback and the forward link's
    figures to the Status: a v2 message (recordings) decodes with those filled (NaN: not on
    the wire then; the Status' figures their defaults); its layout is still checked; the
    unchanged types decode as they were; v1 is refused."""
    v2_fb = [2, 2, 7, 10, 11] + [0.5] * 11 + [3]
    d = decode(msgpack.packb(v2_fb))
    assert len(d) == 2 + len(Feedback.model_fields)
    assert d[FEEDBACK_I["seq"]] == 7 and d[FEEDBACK_I["flags"]] == 3
    assert math.isnan(d[FEEDBACK_I["exec_disp_m"]]) and math.isnan(d[FEEDBACK_I["exec_force_n"]])
    v2_status = [8, 2, 4, 5, "actuator", "running", "", 4, 0, 0, 0, False, 0, 0]
    st = to_model(decode(msgpack.packb(v2_status)))
    assert st.node == "actuator" and st.executed == 4 and st.link_lag_p999_ns == 0
    v2_target = [1, 2, 1, 2, 0.1, 0.2, 0.3, 0.4, 9]
    assert decode(msgpack.packb(v2_target))[TARGET_I["nonce"]] == 9
    with pytest.raises(DecodeError, match="fields, expected"):  # a v2 Feedback of v3's arity
        decode(msgpack.packb(v2_fb + [0.1, 0.2]))
    with pytest.raises(DecodeError, match="protocol version 1"):
        decode(msgpack.packb([1, 1, 1, 2, 0.1, 0.2, 0.3, 0.4, 9]))
    # this version's Feedback carries them
    fb = Feedback(seq=1, t_rx_ns=0, t_tx_ns=0, disp_m=0, vel_mps=0, accel_mps2=0, force_n=0,
                  cmd_m=0, ctrl_p=0, ctrl_i=0, ctrl_d=0, ctrl_ff=0, amd_stroke_m=0,
                  amd_vel_mps=0, flags=0, exec_disp_m=0.012, exec_force_n=-40.0)
    d = decode(encode_model(fb))
    assert d[FEEDBACK_I["exec_disp_m"]] == 0.012 and d[FEEDBACK_I["exec_force_n"]] == -40.0
