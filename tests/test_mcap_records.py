"""The recorder's own MCAP records (``recordings.mcap_records`` through ``McapLogWriter``)
read back by the mcap library, record by record: CRCs (chunks, data section, summary),
message indexes pointing at their messages, chunk indexes at their chunks, the summary's
statistics and offsets, attachments and metadata; for every compression."""

from __future__ import annotations

import io
import zlib

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from recordings.mcap_format import MCAP_MAGIC, chunk_records
from recordings.mcap_writer import McapLogWriter

TOPICS = ("rths/r/actuator/target", "rths/r/actuator/feedback", "rths/r/master/state")


def _write(path, compression: str, n: int = 900) -> list[tuple[str, int, int, bytes]]:
    sent = []
    with McapLogWriter(path, chunk_size=4096, compression=compression) as w:
        w.add_schema("T", {"type": "object"})
        w.add_schema("S", '{"type": "array"}')
        w.add_metadata("config", {"a": "1", "b": "two"})
        for k in range(n):
            topic = TOPICS[k % 3]
            data = bytes([k % 251]) * (5 + k % 40)
            t = 1_000_000_000 + k * 2_000_000 - (3_000_000 if k % 7 == 0 else 0)
            w.write(topic, "S" if topic.endswith("state") else "T", data, t, t - 17, k // 3)
            sent.append((topic, t, k // 3, data))
            if k == 450:
                w.add_attachment("motion.txt", "text/plain", b"0.0 0.1\n" * 30)
        w.add_metadata("receipt", {"ok": "yes"})
    return sent


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_the_library_reads_every_record_and_checks_every_crc(tmp_path, compression):
    path = tmp_path / "run.mcap"
    sent = _write(path, compression)
    raw = path.read_bytes()
    assert raw.startswith(MCAP_MAGIC) and raw.endswith(MCAP_MAGIC)

    # the stream: chunk and data-section CRCs validated as it goes
    records = list(StreamReader(io.BytesIO(raw), validate_crcs=True,
                                emit_chunks=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) > 5  # the canary: several chunks, so the indexes below are exercised
    assert next(r for r in records if isinstance(r, DataEnd)).data_section_crc != 0
    # the CRCs are checked: one byte changed in a metadata record fails the data section's
    bad = bytearray(raw)
    bad[raw.index(b"two")] ^= 0x01
    with pytest.raises(Exception, match="(?i)crc"):
        list(StreamReader(io.BytesIO(bytes(bad)), validate_crcs=True, emit_chunks=True).records)
    got = [m for c in chunks for m in breakup_chunk(c, validate_crc=True)
           if isinstance(m, Message)]
    assert [(m.sequence, m.log_time, m.publish_time, m.data) for m in got] == \
        [(seq, t, t - 17, d) for _, t, seq, d in sent]

    # the summary: its CRC, statistics, schemas and channels
    footer = next(r for r in records if isinstance(r, Footer))
    summary_and_footer = raw[footer.summary_start:len(raw) - len(MCAP_MAGIC) - 4]
    assert zlib.crc32(summary_and_footer) == footer.summary_crc
    reader = make_reader(io.BytesIO(raw), validate_crcs=True)
    summary = reader.get_summary()
    st = summary.statistics
    assert st.message_count == len(sent) and st.chunk_count == len(summary.chunk_indexes)
    assert (st.schema_count, st.channel_count) == (2, 3)
    assert (st.attachment_count, st.metadata_count) == (1, 2)
    assert st.message_start_time == min(t for _, t, _, _ in sent)
    assert st.message_end_time == max(t for _, t, _, _ in sent)
    by_topic = {c.topic: c.id for c in summary.channels.values()}
    assert {by_topic[t]: n for t, n in ((t, sum(s[0] == t for s in sent)) for t in TOPICS)} \
        == dict(st.channel_message_counts)
    assert summary.schemas[summary.channels[by_topic[TOPICS[2]]].schema_id].name == "S"

    # every chunk index points at its chunk, and its message indexes at their messages
    for ci in summary.chunk_indexes:
        chunk = next(StreamReader(io.BytesIO(raw[ci.chunk_start_offset:
                                                 ci.chunk_start_offset + ci.chunk_length]),
                                  skip_magic=True, emit_chunks=True).records)
        assert isinstance(chunk, Chunk) and chunk.message_start_time == ci.message_start_time
        assert ci.compressed_size == len(chunk.data)
        data = chunk_records(chunk)  # the project's own decompression, its CRC checked
        n = 0
        for cid, at in ci.message_index_offsets.items():
            mi = next(StreamReader(io.BytesIO(raw[at:]), skip_magic=True).records)
            assert isinstance(mi, MessageIndex) and mi.channel_id == cid
            for log_time, offset in mi.records:
                m = next(StreamReader(io.BytesIO(data[offset:]), skip_magic=True).records)
                assert isinstance(m, Message) and (m.channel_id, m.log_time) == (cid, log_time)
                n += 1
        assert n == sum(isinstance(r, Message) for r in breakup_chunk(chunk))

    # indexed reading in log-time order, attachments and metadata
    ordered = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
    assert ordered == sorted(t for _, t, _, _ in sent)
    (att,) = list(reader.iter_attachments())
    assert att.name == "motion.txt" and att.data == b"0.0 0.1\n" * 30
    assert {m.name: m.metadata for m in reader.iter_metadata()} == \
        {"config": {"a": "1", "b": "two"}, "receipt": {"ok": "yes"}}


def test_an_empty_recording_is_a_valid_file(tmp_path):
    path = tmp_path / "empty.mcap"
    with McapLogWriter(path) as w:
        w.add_schema("T", {})
    summary = make_reader(io.BytesIO(path.read_bytes()), validate_crcs=True).get_summary()
    assert summary.statistics.message_count == 0 and len(summary.schemas) == 1
