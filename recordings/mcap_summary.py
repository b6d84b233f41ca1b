"""What a complete recording holds, from its MCAP summary (``info``: topics and counts,
times, chunks and compression, schemas; ``RecordingInfo``) and its text (``format_info``, as
``rths info`` prints it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from mcap.records import Header
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from recordings.mcap_format import RecordingError
from recordings.mcap_reader import (
    _READ_ERRORS,
    _check_complete,
    _open,
    _open_summary,
    _recover_hint,
)

__all__ = ["RecordingInfo", "TopicInfo", "format_info", "info"]


@dataclass(frozen=True, slots=True)
class TopicInfo:
    """One topic of a recording (all its channels).

    ``msg_type`` is the topic's message type, or its types joined by ", " when it
    carries several; ``counts`` gives the message count per type.
    """

    topic: str
    msg_type: str
    message_encoding: str
    message_count: int
    counts: dict[str, int] = field(default_factory=dict)  # msg type -> messages


@dataclass(frozen=True, slots=True)
class RecordingInfo:
    """Summary of a complete recording, as shown by ``rths info``.

    Times are log times in int ns; ``duration_s = (end_ns - start_ns) * 1e-9``.
    """

    path: Path
    size_bytes: int
    profile: str
    library: str
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: dict[str, TopicInfo]  # by topic, sorted
    metadata_names: tuple[str, ...]
    chunk_count: int
    compression: str  # e.g. "zstd"; "zstd, none" if mixed; "" without chunks
    compressed_bytes: int  # sum of chunk payloads as stored
    uncompressed_bytes: int  # sum of chunk payloads after decompression
    schemas: dict[str, str] = field(default_factory=dict)  # msg type -> schema encoding


def info(path: Path | str) -> RecordingInfo:
    """Summarise a complete recording from its summary section (no chunk is read)."""
    path, f = _open(path)
    with f:
        size = _check_complete(path, f)
        try:
            header = next(StreamReader(f, skip_magic=False).records)
            if not isinstance(header, Header):
                raise RecordingError(path, "first record is not an MCAP header")
            f.seek(0)
        except _READ_ERRORS as e:
            raise RecordingError(path, f"corrupt MCAP header ({e})") from e
        _, summary = _open_summary(path, f)
    if summary is None:
        summary = Summary()
    stats = summary.statistics
    counts: dict[int, int] = dict(stats.channel_message_counts) if stats else {}
    if stats is None and summary.chunk_indexes:
        counts = _count_by_channel(path)
    by_topic: dict[str, dict[str, int]] = {}
    encodings: dict[str, set[str]] = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        msg_type = "" if schema is None else schema.name
        per_type = by_topic.setdefault(channel.topic, {})
        per_type[msg_type] = per_type.get(msg_type, 0) + counts.get(channel.id, 0)
        encodings.setdefault(channel.topic, set()).add(channel.message_encoding)
    topics = {
        topic: TopicInfo(
            topic=topic,
            msg_type=", ".join(sorted(per_type)),
            message_encoding=", ".join(sorted(encodings[topic])),
            message_count=sum(per_type.values()),
            counts=dict(sorted(per_type.items())),
        )
        for topic, per_type in sorted(by_topic.items())
    }
    chunks = summary.chunk_indexes
    if stats is not None:
        start_ns, end_ns, n = stats.message_start_time, stats.message_end_time, stats.message_count
    else:
        start_ns = min((c.message_start_time for c in chunks), default=0)
        end_ns = max((c.message_end_time for c in chunks), default=0)
        n = sum(counts.values())
    compressions = sorted({c.compression or "none" for c in chunks})
    return RecordingInfo(
        path=path,
        size_bytes=size,
        profile=header.profile,
        library=header.library,
        start_ns=start_ns,
        end_ns=end_ns,
        duration_s=(end_ns - start_ns) * 1e-9,
        message_count=n,
        topics=topics,
        metadata_names=tuple(m.name for m in summary.metadata_indexes),
        chunk_count=len(chunks),
        compression=", ".join(compressions),
        compressed_bytes=sum(c.compressed_size for c in chunks),
        uncompressed_bytes=sum(c.uncompressed_size for c in chunks),
        schemas={s.name: s.encoding for s in summary.schemas.values()},
    )


def _count_by_channel(path: Path) -> dict[int, int]:
    # Only for files written without a Statistics record (not ours).
    counts: dict[int, int] = {}
    path, f = _open(path)
    with f:
        reader, _ = _open_summary(path, f)
        try:
            for _, channel, _ in reader.iter_messages(log_time_order=False):
                counts[channel.id] = counts.get(channel.id, 0) + 1
        except _READ_ERRORS as e:
            raise RecordingError(path, f"corrupt MCAP data ({e}); " + _recover_hint(path)) from e
    return counts


def _human_bytes(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def _utc(t_ns: int) -> str:
    stamp = datetime.fromtimestamp(t_ns // 1_000_000_000, tz=UTC)
    return f"{stamp:%Y-%m-%d %H:%M:%S}.{t_ns % 1_000_000_000:09d} UTC ({t_ns})"


def format_info(recording: RecordingInfo) -> str:
    """Plain-text table in the manner of ``ros2 bag info``."""
    ratio = (
        f" ({recording.uncompressed_bytes / recording.compressed_bytes:.1f}x)"
        if recording.compressed_bytes
        else ""
    )
    rows = [
        ("Files", str(recording.path)),
        ("Bag size", _human_bytes(recording.size_bytes)),
        ("Storage id", f"mcap (profile {recording.profile!r}, {recording.library})"),
        ("Duration", f"{recording.duration_s:.9f} s"),
        ("Start", _utc(recording.start_ns) if recording.message_count else "-"),
        ("End", _utc(recording.end_ns) if recording.message_count else "-"),
        ("Messages", str(recording.message_count)),
        (
            "Chunks",
            f"{recording.chunk_count} ({recording.compression or 'none'}, "
            f"{_human_bytes(recording.uncompressed_bytes)} -> "
            f"{_human_bytes(recording.compressed_bytes)}{ratio})",
        ),
        ("Metadata", ", ".join(recording.metadata_names) or "-"),
    ]
    width = max(len(label) for label, _ in rows) + 2
    lines = [f"{label + ':':<{width}}{value}" for label, value in rows]
    topics = list(recording.topics.values())
    lines.append(f"{'Topics:':<{width}}{len(topics)} (one row per topic and type)")
    if topics:
        headers = ("Topic", "Type", "Count", "Serialization Format")
        table = [
            (t.topic, msg_type, str(n), t.message_encoding)
            for t in topics
            for msg_type, n in t.counts.items()
        ]
        widths = [max(len(r[i]) for r in (headers, *table)) for i in range(4)]

        def row(cells: tuple[str, ...]) -> str:
            return (
                " " * width
                + " | ".join(
                    c.rjust(w) if i == 2 else c.ljust(w)
                    for i, (c, w) in enumerate(zip(cells, widths, strict=True))
                ).rstrip()
            )

        lines.append(row(headers))
        lines.append(" " * width + "-+-".join("-" * w for w in widths))
        lines.extend(row(r) for r in table)
    return "\n".join(lines)
