"""Tests of recordings.mcap_writer, mcap_reader, mcap_summary, native, recordings.recover and
recordings.export on real files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from recordings.export import export_json
from recordings.mcap_format import RecordingError
from recordings.mcap_reader import LoggedMessage, read_messages, read_metadata, read_schemas
from recordings.mcap_summary import format_info, info
from recordings.mcap_writer import McapLogWriter
from recordings.recover import recover

SCHEMAS = {
    "Target": {
        "type": "object",
        "properties": {"seq": {"type": "integer"}, "disp": {"type": "number"}},
    },
    "Feedback": {"type": "array", "items": {"type": "number"}},
}
TOPICS = (
    ("rths/master/target", "Target"),
    ("rths/table/feedback", "Feedback"),
    ("rths/actuator/feedback", "Feedback"),
)
METADATA = {
    "config": {"dt": "0.002", "n_steps": "5000", "config_hash": "abc123"},
    "versions": {"rths": "0.1.0", "protocol": "1"},
    "host": {"hostname": "test", "cores": "2"},
}
T0 = 1_700_000_000_000_000_000
CHUNK = 64 * 1024
MESSAGE_OVERHEAD = 31  # MCAP message record: opcode 1 + length 8 + fields 2+4+8+8


def _payload(msg_type: str, step: int, k: int) -> bytes:
    x = 1e-3 * step + k
    if msg_type == "Target":
        return msgpack.packb({"seq": step, "disp": x, "t_ns": T0 + step})
    return msgpack.packb([step, x, 2 * x, 3 * x, -x])


def make_messages(n_steps: int) -> list[LoggedMessage]:
    """Interleaved messages of every topic; log times strictly increasing."""
    out = []
    for step in range(n_steps):
        for k, (topic, msg_type) in enumerate(TOPICS):
            log_ns = T0 + (step * len(TOPICS) + k) * 1_000
            out.append(
                LoggedMessage(
                    topic, msg_type, step, log_ns, log_ns - 250, _payload(msg_type, step, k)
                )
            )
    return out


def write_all(w: McapLogWriter, messages: list[LoggedMessage]) -> None:
    for m in messages:
        w.write(m.topic, m.msg_type, m.payload, m.log_time_ns, m.publish_time_ns, m.sequence)


def open_writer(path: Path, chunk_size: int = CHUNK) -> McapLogWriter:
    w = McapLogWriter(path, chunk_size=chunk_size)
    for msg_type, schema in SCHEMAS.items():
        w.add_schema(msg_type, schema)
    for name, data in METADATA.items():
        w.add_metadata(name, data)
    return w


def write_recording(path: Path, messages: list[LoggedMessage]) -> None:
    with open_writer(path) as w:
        write_all(w, messages)


def max_lost(messages: list[LoggedMessage], chunk_size: int = CHUNK) -> int:
    """Most messages one chunk in progress can hold."""
    smallest = min(len(m.payload) for m in messages) + MESSAGE_OVERHEAD
    return chunk_size // smallest + 1


@pytest.fixture(scope="module")
def messages_15k() -> list[LoggedMessage]:
    return make_messages(5_000)


@pytest.fixture(scope="module")
def messages_21k() -> list[LoggedMessage]:
    return make_messages(7_000)


@pytest.fixture(scope="module")
def finished_21k(tmp_path_factory, messages_21k) -> Path:
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    write_recording(path, messages_21k)
    return path


def chunk_spans(path: Path) -> list[tuple[int, int]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


def summary_start(path: Path) -> int:
    data = path.read_bytes()
    return int.from_bytes(data[-8 - 20 : -8 - 12], "little")  # footer.summary_start


# --------------------------------------------------------------------------- round trip


def test_round_trip(tmp_path, messages_15k):
    path = tmp_path / "run.mcap"
    with open_writer(path) as w:
        write_all(w, messages_15k)
        assert w.messages_written == 15_000
    assert list(read_messages(path)) == messages_15k
    assert read_metadata(path) == METADATA
    assert {k: json.loads(v) for k, v in read_schemas(path).items()} == SCHEMAS

    rec = info(path)
    assert rec.message_count == 15_000
    assert rec.start_ns == messages_15k[0].log_time_ns
    assert rec.end_ns == messages_15k[-1].log_time_ns
    assert rec.duration_s == pytest.approx((rec.end_ns - rec.start_ns) * 1e-9)
    assert {t: (i.msg_type, i.message_count) for t, i in rec.topics.items()} == {
        t: (mt, 5_000) for t, mt in TOPICS
    }
    assert set(rec.metadata_names) == set(METADATA)
    assert rec.compression == "zstd"
    assert rec.chunk_count > 5  # small chunks
    assert rec.size_bytes == path.stat().st_size
    text = format_info(rec)
    for topic, msg_type in TOPICS:
        assert topic in text and msg_type in text
    assert "15000" in text and "msgpack" in text


def test_read_filters(tmp_path, messages_15k):
    path = tmp_path / "run.mcap"
    write_recording(path, messages_15k)
    topic = TOPICS[1][0]
    assert list(read_messages(path, topics=[topic])) == [
        m for m in messages_15k if m.topic == topic
    ]
    lo, hi = messages_15k[100].log_time_ns, messages_15k[200].log_time_ns
    assert list(read_messages(path, start_ns=lo, end_ns=hi)) == messages_15k[100:200]


def test_log_time_order_when_written_out_of_order(tmp_path):
    path = tmp_path / "run.mcap"
    with McapLogWriter(path) as w:
        w.add_schema("Target", SCHEMAS["Target"])
        for t in (30, 10, 20):
            w.write("a", "Target", b"\x90", t, t, t)
    assert [m.log_time_ns for m in read_messages(path)] == [10, 20, 30]


def test_writer_rejects_misuse(tmp_path):
    w = McapLogWriter(tmp_path / "run.mcap")
    w.add_schema("Target", SCHEMAS["Target"])
    assert w.add_schema("Target", SCHEMAS["Target"]) == w.add_schema("Target", SCHEMAS["Target"])
    with pytest.raises(ValueError, match="different schema"):
        w.add_schema("Target", {"type": "null"})
    with pytest.raises(ValueError, match="unknown msg type"):
        w.write("a", "Nope", b"\x90", 1, 1, 1)
    w.write("a", "Target", b"\x90", 1, 1, 1)
    with pytest.raises(ValueError, match="times"):
        w.write("a", "Target", b"\x90", -1, 1, 1)
    with pytest.raises(TypeError):
        w.add_metadata("config", {"dt": 0.002})  # type: ignore[dict-item]
    w.close()
    w.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        w.write("a", "Target", b"\x90", 3, 3, 3)
    assert len(list(read_messages(w.path))) == 1


def test_topic_with_several_types_gets_one_channel_per_type(tmp_path):
    # The recorder logs undecodable wire messages as "Invalid" on their own topic.
    path = tmp_path / "run.mcap"
    with McapLogWriter(path) as w:
        w.add_schema("Target", SCHEMAS["Target"])
        w.add_schema("Invalid", {"type": "string", "contentEncoding": "base64"})
        for i, t in enumerate(["Target", "Target", "Invalid", "Target", "Invalid"]):
            w.write("a", t, bytes([i]), i, i, i)
    got = [(m.topic, m.msg_type, m.payload) for m in read_messages(path)]
    assert got == [
        ("a", "Target", b"\x00"),
        ("a", "Target", b"\x01"),
        ("a", "Invalid", b"\x02"),
        ("a", "Target", b"\x03"),
        ("a", "Invalid", b"\x04"),
    ]
    rec = info(path)
    assert rec.topics["a"].counts == {"Invalid": 2, "Target": 3}
    assert rec.topics["a"].message_count == 5
    text = format_info(rec)
    assert "Invalid" in text and "Target" in text
    fixed = tmp_path / "fixed.mcap"
    recover(path, fixed)
    assert [(m.topic, m.msg_type, m.payload) for m in read_messages(fixed)] == got


def test_sequence_is_masked_to_uint32(tmp_path):
    path = tmp_path / "run.mcap"
    with McapLogWriter(path) as w:
        w.add_schema("T", "{}")
        for i, seq in enumerate((0, 2**32 - 1, 2**32, 2**32 + 5, -1)):
            w.write("a", "T", b"", i, i, seq)
    assert [m.sequence for m in read_messages(path)] == [0, 2**32 - 1, 0, 5, 2**32 - 1]


def test_context_manager_finishes_file_when_run_raises(tmp_path):
    path = tmp_path / "run.mcap"
    with pytest.raises(RuntimeError), McapLogWriter(path) as w:
        w.add_schema("T", "{}")
        w.write("a", "T", b"x", 1, 1, 1)
        raise RuntimeError("run aborted")
    assert [m.payload for m in read_messages(path)] == [b"x"]


def test_flush_writes_chunk_in_progress(tmp_path):
    path = tmp_path / "run.mcap"
    crash = tmp_path / "crash.mcap"
    with McapLogWriter(path) as w:
        w.add_schema("T", "{}")
        for i in range(10):
            w.write("a", "T", b"x", i, i, i)
        w.flush()
        shutil.copyfile(path, crash)
    report = recover(crash, tmp_path / "fixed.mcap")
    assert report.messages_recovered == 10 and report.truncated


# --------------------------------------------------------------------------- crash safety


def test_killed_recorder_loses_at_most_one_chunk(tmp_path, messages_21k):
    path = tmp_path / "run.mcap"
    crash = tmp_path / "crash.mcap"
    w = open_writer(path)
    write_all(w, messages_21k)
    # The bytes on disk right now are what a SIGKILL would leave: no flush, no finish.
    shutil.copyfile(path, crash)
    w.close()

    with pytest.raises(RecordingError, match="rths recover") as excinfo:
        read_messages(crash)
    assert str(crash) in str(excinfo.value)
    with pytest.raises(RecordingError):
        info(crash)

    fixed = tmp_path / "fixed.mcap"
    report = recover(crash, fixed)
    got = list(read_messages(fixed))
    assert got == messages_21k[: len(got)]
    assert len(messages_21k) - len(got) <= max_lost(messages_21k)
    assert report.messages_recovered == len(got)
    assert report.truncated and report.chunks_bad == 0 and report.chunks_ok > 10
    assert report.metadata_recovered == len(METADATA)
    assert read_metadata(fixed) == METADATA
    assert {k: json.loads(v) for k, v in read_schemas(fixed).items()} == SCHEMAS


@pytest.mark.parametrize("where", [0.3, 0.5, 0.9, "summary", "mid-footer", "no-magic"])
def test_truncated_file(tmp_path, finished_21k, messages_21k, where):
    data = finished_21k.read_bytes()
    cut = {
        "summary": summary_start(finished_21k) + 5,
        "mid-footer": len(data) - 8 - 10,
        "no-magic": len(data) - 3,
    }.get(where) or int(len(data) * where)  # type: ignore[operator]
    src = tmp_path / "cut.mcap"
    src.write_bytes(data[:cut])

    with pytest.raises(RecordingError, match="truncated"):
        read_messages(src)

    fixed = tmp_path / "fixed.mcap"
    report = recover(src, fixed)
    got = list(read_messages(fixed))
    assert got == messages_21k[: len(got)]
    # Exactly the chunks wholly before the cut survive; the cut chunk holds <= one chunk.
    spans = chunk_spans(finished_21k)
    whole = [k for k, (start, n) in enumerate(spans) if start + n <= cut]
    assert len(got) == sum(_chunk_messages(finished_21k, k) for k in whole)
    if len(whole) == len(spans):
        assert len(got) == len(messages_21k)  # only indexes/summary were lost
    else:
        assert _chunk_messages(finished_21k, len(whole)) <= max_lost(messages_21k)
    assert report.truncated
    assert report.bytes_read <= cut
    assert read_metadata(fixed) == METADATA


def test_recover_complete_file_is_lossless(tmp_path, finished_21k, messages_21k):
    report = recover(finished_21k, tmp_path / "fixed.mcap")
    assert not report.truncated and report.chunks_bad == 0
    assert list(read_messages(tmp_path / "fixed.mcap")) == messages_21k


def _corrupt(src: Path, dst: Path, offset: int, n: int = 16) -> None:
    data = bytearray(src.read_bytes())
    for i in range(offset, offset + n):
        data[i] ^= 0xFF
    dst.write_bytes(bytes(data))


def _chunk_messages(path: Path, k: int) -> int:
    """Number of messages in chunk k of a complete file."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    c = summary.chunk_indexes[k]
    return sum(len(_message_index(path, off).records) for off in c.message_index_offsets.values())


def _message_index(path: Path, offset: int):
    from mcap.records import MessageIndex
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        f.seek(offset)
        record = next(StreamReader(f, skip_magic=True).records)
    assert isinstance(record, MessageIndex)
    return record


@pytest.mark.parametrize("part", ["data", "framing"])
def test_corrupt_chunk_in_the_middle(tmp_path, finished_21k, messages_21k, part):
    spans = chunk_spans(finished_21k)
    k = len(spans) // 2
    start, length = spans[k]
    # "data": bytes inside the compressed payload; "framing": the record's length field.
    offset = start + length // 2 if part == "data" else start + 1
    bad = tmp_path / "bad.mcap"
    _corrupt(finished_21k, bad, offset, 16 if part == "data" else 8)

    if part == "data":
        with pytest.raises(RecordingError, match="rths recover"):
            list(read_messages(bad))  # chunk CRCs are checked
    else:
        # The indexed reader seeks by the chunk index and never reads the record length.
        assert list(read_messages(bad)) == messages_21k

    fixed = tmp_path / "fixed.mcap"
    report = recover(bad, fixed)
    got = list(read_messages(fixed))
    before = sum(_chunk_messages(finished_21k, i) for i in range(k))
    lost = _chunk_messages(finished_21k, k)
    assert got[:before] == messages_21k[:before]  # everything before the damage
    # ...and everything after it: the bad chunk is skipped, not the rest of the file.
    assert got == messages_21k[:before] + messages_21k[before + lost :]
    assert report.chunks_bad == 1
    assert report.chunks_ok == len(spans) - 1
    assert not report.truncated


def test_corrupt_first_chunk_channels_come_from_summary(tmp_path, finished_21k, messages_21k):
    start, length = chunk_spans(finished_21k)[0]
    bad = tmp_path / "bad.mcap"
    _corrupt(finished_21k, bad, start + length // 2)
    fixed = tmp_path / "fixed.mcap"
    report = recover(bad, fixed)
    lost = _chunk_messages(finished_21k, 0)
    assert list(read_messages(fixed)) == messages_21k[lost:]
    assert report.messages_dropped == 0
    assert {k: json.loads(v) for k, v in read_schemas(fixed).items()} == SCHEMAS


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("content", [b"", b"hello, this is not an mcap file at all" * 10])
def test_not_an_mcap_file(tmp_path, content):
    path = tmp_path / "junk.mcap"
    path.write_bytes(content)
    for fn in (read_messages, read_metadata, read_schemas, info):
        with pytest.raises(RecordingError) as excinfo:
            fn(path)
        assert str(path) in str(excinfo.value)
        assert excinfo.value.path == path
    with pytest.raises(RecordingError, match="junk.mcap"):
        recover(path, tmp_path / "out.mcap")


def test_missing_file(tmp_path):
    with pytest.raises(RecordingError, match="missing.mcap"):
        read_messages(tmp_path / "missing.mcap")
    with pytest.raises(RecordingError, match="missing.mcap"):
        recover(tmp_path / "missing.mcap", tmp_path / "out.mcap")


# --------------------------------------------------------------------------- export


def test_export_json_round_trip(tmp_path):
    messages = make_messages(300)
    src, dst = tmp_path / "run.mcap", tmp_path / "run.json.mcap"
    write_recording(src, messages)
    assert export_json(src, dst, None) == len(messages)

    with open(dst, "rb") as f:
        reader = make_reader(f)
        decoded = []
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            assert schema is not None and schema.encoding == "jsonschema"
            assert json.loads(schema.data) == SCHEMAS[schema.name]
            decoded.append(
                (channel.topic, message.sequence, message.log_time, json.loads(message.data))
            )
    expected = []
    for m in messages:
        value = msgpack.unpackb(m.payload)
        expected.append(
            (
                m.topic,
                m.sequence,
                m.log_time_ns,
                value if isinstance(value, dict) else {"fields": value},
            )
        )
    assert decoded == expected
    assert read_metadata(dst) == METADATA


def test_export_json_custom_decoder_and_awkward_values(tmp_path):
    src, dst = tmp_path / "run.mcap", tmp_path / "out.mcap"
    payload = msgpack.packb({1: b"\x00\xff", "x": float("nan")})
    with McapLogWriter(src) as w:
        w.add_schema("T", "{}")
        w.write("a", "T", payload, 1, 1, 1)
    assert export_json(src, dst) == 1
    [m] = read_messages(dst)
    assert json.loads(m.payload) == {"1": "AP8=", "x": None}

    assert export_json(src, dst, decode=lambda t, p: {"type": t, "n": len(p)}) == 1
    [m] = read_messages(dst)
    assert json.loads(m.payload) == {"type": "T", "n": len(payload)}


def test_export_refuses_truncated_file(tmp_path, finished_21k):
    src = tmp_path / "cut.mcap"
    src.write_bytes(finished_21k.read_bytes()[:5000])
    with pytest.raises(RecordingError, match="recover"):
        export_json(src, tmp_path / "out.mcap")


# --------------------------------------------------------------------------- property


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    st.lists(
        st.tuples(
            st.binary(max_size=300),
            st.integers(0, 2**64 - 1),
            st.integers(0, 2**64 - 1),
            st.integers(-(2**40), 2**40),
            st.sampled_from(["a", "b/c", "ü"]),
        ),
        max_size=60,
    ),
    st.sampled_from([64, 1024, 64 * 1024]),
)
def test_property_arbitrary_payloads_and_times(tmp_path, records, chunk_size):
    path = tmp_path / "prop.mcap"
    with McapLogWriter(path, chunk_size=chunk_size) as w:
        w.add_schema("T", "{}")
        for payload, log_ns, pub_ns, seq, topic in records:
            w.write(topic, "T", payload, log_ns, pub_ns, seq)
    expected = sorted(
        ((log, pub, seq & 0xFFFFFFFF, topic, p) for p, log, pub, seq, topic in records),
        key=lambda r: r[0],
    )
    got = [
        (m.log_time_ns, m.publish_time_ns, m.sequence, m.topic, m.payload)
        for m in read_messages(path)
    ]
    # Equal log times keep write order only within a chunk: compare as multisets per time.
    assert sorted(got) == sorted(expected)
    assert [g[0] for g in got] == [e[0] for e in expected]
    assert info(path).message_count == len(records)


def test_sigkilled_recorder_process(tmp_path):
    """A real SIGKILL: a child writes, kills itself mid-recording, recover salvages it."""
    import signal
    import subprocess
    import sys

    path = tmp_path / "killed.mcap"
    script = f"""
import os, signal, msgpack
from pathlib import Path
from recordings.mcap_writer import McapLogWriter
w = McapLogWriter(Path({str(path)!r}))
w.add_schema("Target", "{{}}")
w.add_metadata("config", {{"dt": "0.002"}})
for i in range(20_000):
    w.write("rths/target", "Target", msgpack.packb([i, i * 1e-3]), 10**18 + i, 10**18 + i, i)
os.kill(os.getpid(), signal.SIGKILL)
"""
    proc = subprocess.run([sys.executable, "-c", script], cwd=Path(__file__).parents[1])
    assert proc.returncode == -signal.SIGKILL
    with pytest.raises(RecordingError, match="rths recover"):
        read_messages(path)
    report = recover(path, tmp_path / "fixed.mcap")
    got = list(read_messages(tmp_path / "fixed.mcap"))
    assert [m.sequence for m in got] == list(range(len(got)))
    assert 20_000 - len(got) <= CHUNK // (MESSAGE_OVERHEAD + 4) + 1
    assert report.messages_recovered == len(got) and report.metadata_recovered == 1
    assert read_metadata(tmp_path / "fixed.mcap") == {"config": {"dt": "0.002"}}


class _Small:
    """A small recording with many chunks (kept out of hypothesis' example repr)."""

    def __init__(self, path: Path, messages: list[LoggedMessage]) -> None:
        self.raw = path.read_bytes()
        self.messages = messages
        # (end offset of chunk k, messages in chunks 0..k)
        total = 0
        self.chunk_ends: list[tuple[int, int]] = []
        for k, (start, length) in enumerate(chunk_spans(path)):
            total += _chunk_messages(path, k)
            self.chunk_ends.append((start + length, total))


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory) -> _Small:
    path = tmp_path_factory.mktemp("small") / "small.mcap"
    messages = make_messages(400)
    with open_writer(path, chunk_size=2048) as w:
        write_all(w, messages)
    return _Small(path, messages)


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.data())
def test_property_recover_any_cut_is_a_prefix(tmp_path, small_recording, data):
    rec = small_recording
    cut = data.draw(st.integers(0, len(rec.raw)), label="cut")
    src, dst = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    src.write_bytes(rec.raw[:cut])
    if cut < 8:
        with pytest.raises(RecordingError):
            recover(src, dst)
        return
    report = recover(src, dst)
    got = list(read_messages(dst))
    assert got == rec.messages[: len(got)]
    # Every chunk wholly before the cut survives, and nothing of the cut chunk.
    assert len(got) == max((n for end, n in rec.chunk_ends if end <= cut), default=0)
    assert report.truncated == (cut < len(rec.raw))
