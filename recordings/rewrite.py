"""Write a recording from parts of others (``rths slice``, ``rths merge``): schemas, metadata,
attachments and wire messages as given, into a temporary file renamed at the end, so a
failure leaves nothing behind."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from recordings.mcap_reader import Attachment, LoggedMessage
from recordings.mcap_writer import McapLogWriter

__all__ = ["write_recording"]


def write_recording(dst: Path, schemas: dict[str, str], metadata: dict[str, dict[str, str]],
                    attachments: Iterable[Attachment],
                    messages: Iterable[LoggedMessage]) -> None:
    """Write ``dst`` (msgpack messages verbatim: topic, type, bytes, times, sequence)."""
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.part")
    try:
        with McapLogWriter(tmp, chunk_size=1024 * 1024) as w:
            for msg_type, text in schemas.items():
                w.add_schema(msg_type, text)
            for name, data in metadata.items():
                w.add_metadata(name, data)
            for a in attachments:
                w.add_attachment(a.name, a.media_type, a.data)
            for m in messages:
                w.write(m.topic, m.msg_type, m.payload, m.log_time_ns, m.publish_time_ns,
                        m.sequence)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)
