"""Is a file a native rths recording (msgpack wire bytes as recorded, with its config), not an
export or another tool's MCAP? ``require_native`` says clearly which it is otherwise.
"""

from __future__ import annotations

from pathlib import Path

from recordings.mcap_format import EXPORT_METADATA, MESSAGE_ENCODING, RecordingError
from recordings.mcap_reader import read_metadata
from recordings.mcap_summary import info

__all__ = ["require_native"]


_TABLE_SUFFIXES = {".csv": "CSV", ".mat": "MATLAB", ".parquet": "Parquet"}


def require_native(path: Path | str, needed_for: str) -> None:
    """Raise a clear RecordingError unless ``path`` is a native rths recording (msgpack wire
    bytes as recorded), e.g. when an export is given to ``replay``, ``report`` or ``export``."""
    path = Path(path)
    kind = _TABLE_SUFFIXES.get(path.suffix.lower())
    if kind is not None:
        raise RecordingError(path, f"a {kind} export, not a recording; {needed_for} needs the "
                                   f"original .mcap")
    meta = read_metadata(path)
    exported = meta.get(EXPORT_METADATA)
    if exported is not None:
        raise RecordingError(path, f"an rths export ({exported.get('format', '?')} of "
                                   f"{exported.get('source', '?')}), not a native recording; "
                                   f"{needed_for} needs the original .mcap")
    encodings = {t.message_encoding for t in info(path).topics.values()}
    if encodings - {MESSAGE_ENCODING}:
        raise RecordingError(path, f"messages encoded as {', '.join(sorted(encodings))}, not "
                                   f"msgpack wire bytes: not a native rths recording; "
                                   f"{needed_for} needs the original .mcap")
    if "config" not in meta:
        raise RecordingError(path, f"no config metadata: not an rths recording ({needed_for} "
                                   f"needs one)")
