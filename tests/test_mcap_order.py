"""``recordings.mcap_reader.read_messages`` reads an indexed file's chunks itself (``struct``,
not the mcap library's record objects): it must give exactly what the library's reader gives,
in the same order (log time, ties in file order), with the same topic and time filters, on
files whose chunks overlap in time (a bundle's items carry the master's times, a late
feedback an earlier one), and a damaged chunk must still be a ``RecordingError``."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from recordings.mcap_format import RecordingError
from recordings.mcap_reader import LoggedMessage, read_messages
from recordings.mcap_writer import McapLogWriter

TOPICS = (("rths/r/actuator/target", "Target"), ("rths/r/actuator/feedback", "Feedback"),
          ("rths/r/master/state", "State"), ("rths/r/table/feedback", "Feedback"))
T0 = 1_700_000_000_000_000_000


def _write(path: Path, rows: list[tuple[int, int, int]], chunk_size: int,
           compression: str = "zstd") -> None:
    """``rows``: (topic index, log time offset [ns], sequence), written in this order."""
    with McapLogWriter(path, chunk_size=chunk_size, compression=compression) as w:
        for _, msg_type in TOPICS:
            w.add_schema(msg_type, {"type": "array"})
        for k, (i, dt, seq) in enumerate(rows):
            topic, msg_type = TOPICS[i]
            w.write(topic, msg_type, k.to_bytes(4, "little") * (1 + k % 7), T0 + dt,
                    T0 + dt // 2, seq)


def _library(path: Path, topics=None, start_ns=None, end_ns=None) -> list[LoggedMessage]:
    """The mcap library's own reader, log-time order (the reference)."""
    with open(path, "rb") as f:
        return [LoggedMessage(c.topic, s.name if s else "", m.sequence, m.log_time,
                              m.publish_time, m.data)
                for s, c, m in make_reader(f).iter_messages(
                    topics=topics, starting_at=start_ns, ending_before=end_ns)]


rows = st.lists(st.tuples(st.integers(0, len(TOPICS) - 1), st.integers(0, 5_000),
                          st.integers(0, 2**32 - 1)), min_size=0, max_size=400)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=rows, chunk_size=st.sampled_from([64, 300, 4096, 1 << 20]),
       pick=st.lists(st.integers(0, len(TOPICS) - 1), max_size=3),
       window=st.tuples(st.integers(-10, 5_010), st.integers(-10, 5_010)),
       compression=st.sampled_from(["zstd", "lz4", "none"]))
def test_same_messages_in_the_same_order_as_the_library(tmp_path, rows, chunk_size, pick,
                                                        window, compression):
    path = tmp_path / f"r{len(rows)}-{chunk_size}-{compression}.mcap"
    _write(path, rows, chunk_size, compression)
    assert list(read_messages(path)) == _library(path)
    topics = sorted({TOPICS[i][0] for i in pick})
    lo, hi = T0 + min(window), T0 + max(window)
    for args in ((topics, None, None), (None, lo, hi), (topics, lo, hi), (None, lo, lo)):
        assert list(read_messages(path, *args)) == _library(path, *args), args


def test_many_overlapping_chunks_with_ties(tmp_path):
    """Small chunks whose times interleave (each chunk spans the whole run) and many equal log
    times: the canary that the orders agree where it is hard (every message read once)."""
    n = 3_000
    rows = [(k % len(TOPICS), (k * 7919) % 500, k) for k in range(n)]
    path = tmp_path / "overlap.mcap"
    _write(path, rows, 256)
    ours = list(read_messages(path))
    assert len(ours) == n and ours == _library(path)
    times = [m.log_time_ns for m in ours]
    assert times == sorted(times) and len(set(times)) < n  # sorted, with ties


def test_a_damaged_chunk_is_a_recording_error(tmp_path):
    path = tmp_path / "bad.mcap"
    _write(path, [(k % len(TOPICS), k, k) for k in range(2_000)], 4096, compression="none")
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        first = make_reader(f).get_summary().chunk_indexes[0]
    at = first.chunk_start_offset + first.chunk_length // 2
    data[at:at + 8] = b"\xff" * 8  # inside the first chunk's records: its CRC no longer holds
    path.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="corrupt MCAP data.*rths recover"):
        list(read_messages(path))
