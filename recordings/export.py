"""Export a recording for other tools: ``rths export IN OUT [--format csv|mat|foxglove]``.

* ``csv``: one wide table on the step grid (:mod:`recordings.streams`): ``t_s [s]`` (simulated
  time seq·Δt) and ``seq`` first, then one column per stream and field,
  ``<stream>.<field> [unit]``; empty where a stream has no message at that step. Floats are
  written with ``repr`` (they read back bit for bit). With ``units`` (``--units lab``) the
  columns are shown in those units, a converted column without the SI suffix of its name
  (``master/state.disp[0] [mm]``).
* ``mat``: MATLAB file (``scipy.io.savemat``): one struct per stream (``master_state``,
  ``actuator_feedback``, ...; fields = message fields plus ``t_s``, list fields as n×k
  matrices, ``units`` a struct of unit strings), ``config`` (struct) and ``config_json``,
  ``summary`` (the test's results: the summary the master stored in the recording, peaks,
  tracking, latency, limit trips, with the file's status) and ``summary_json``, and ``info``
  (what ``rths info --json`` reports).
* ``foxglove``: MCAP with ``json`` message encoding (Foxglove has no msgpack decoder), one
  channel per stream on its original key, schema = the message's JSON schema plus ``t_s``;
  log time = simulated time (seq·Δt in ns) so plots run against the test's own time axis;
  publish time = the original send time; metadata and attachments copied.

Parquet is not offered: it would add pyarrow (tens of MB) for tables of a few 10,000 rows that
pandas, MATLAB and numpy already read from the CSV or the ``.mat``.

``window`` (``--start S --end S --topics ...``, :class:`recordings.window.Window`): only the
steps k with start <= k·Δt <= end, only the matching streams.

Every export carries an ``rths_export`` marker (metadata record in MCAP, ``summary.export`` in
``.mat``); the output is written to a temporary file and renamed, so a failed export leaves
nothing behind, and it never replaces its input or (without ``force``) an existing file.

:func:`export_json` is the low-level re-encoding of every message as JSON, times kept.
"""

from __future__ import annotations

import base64
import csv
import json
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from protocol.codec import DecodeError, decode, to_dict
from protocol.messages import BY_NAME, json_schema
from recordings.info import run_info
from recordings.mcap_format import EXPORT_METADATA, RecordingError
from recordings.mcap_reader import read_attachments, read_messages, read_metadata, read_schemas
from recordings.mcap_writer import McapLogWriter
from recordings.streams import load_recording, strip_unit_suffix
from recordings.window import Window
from rths_core.units import SI, Units, parse_units

__all__ = ["FORMATS", "JSON_ENCODING", "ExportError", "default_decode", "export",
           "export_json", "foxglove_schema", "format_for"]

JSON_ENCODING = "json"

Decoder = Callable[[str, bytes], Any]


def default_decode(msg_type: str, payload: bytes) -> dict[str, Any]:
    """msgpack payload -> JSON object: a map as is, an array as ``{"fields": [...]}``,
    a scalar as ``{"value": x}``."""
    return _as_object(msgpack.unpackb(payload, raw=False, strict_map_key=False))


def _as_object(value: Any) -> dict[str, Any]:
    # Foxglove wants a JSON object at the top of every message.
    if isinstance(value, dict):
        return value
    if isinstance(value, list | tuple):
        return {"fields": list(value)}
    return {"value": value}


def _jsonable(value: Any) -> Any:
    """Make a decoded msgpack value valid JSON: bytes -> base64 text, NaN/inf -> null,
    map keys -> str, extension types -> {"ext": code, "data": base64}."""
    if isinstance(value, dict):
        return {_key(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bytes | bytearray | memoryview):
        return base64.b64encode(bytes(value)).decode("ascii")
    if isinstance(value, msgpack.ExtType):
        return {"ext": value.code, "data": base64.b64encode(value.data).decode("ascii")}
    if isinstance(value, msgpack.Timestamp):
        return value.to_unix_nano()
    return value


def _key(k: Any) -> str:
    if isinstance(k, str):
        return k
    if isinstance(k, bytes):
        return k.decode("utf-8", "backslashreplace")
    return json.dumps(_jsonable(k)) if isinstance(k, list | tuple | dict) else str(k)


def export_json(src: Path | str, dst: Path | str, decode: Decoder | None = None) -> int:
    """Rewrite the complete recording ``src`` to ``dst`` with ``json`` message encoding.

    Parameters
    ----------
    src : Path
        A complete recording (run ``rths recover`` first on a truncated one).
    dst : Path
        Output MCAP; created or overwritten.
    decode : callable ``(msg_type, payload) -> dict``, optional
        Payload decoder; default :func:`default_decode` (msgpack). A list or scalar
        it returns is wrapped like the default's.

    Returns
    -------
    int
        Number of messages written.

    Raises
    ------
    RecordingError
        ``src`` is not a complete recording, or a payload cannot be decoded.
    """
    src, dst = Path(src), Path(dst)
    decode_fn: Decoder = default_decode if decode is None else decode
    schemas = read_schemas(src)
    metadata = read_metadata(src)
    encode = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
    n = 0
    with McapLogWriter(dst, chunk_size=1024 * 1024, message_encoding=JSON_ENCODING) as w:
        for msg_type, text in schemas.items():
            w.add_schema(msg_type, text)
        for name, data in metadata.items():
            w.add_metadata(name, data)
        for m in read_messages(src):
            if m.msg_type not in schemas:  # a channel whose schema was lost in recovery
                schemas[m.msg_type] = "{}"
                w.add_schema(m.msg_type, "{}")
            try:
                value = _as_object(decode_fn(m.msg_type, m.payload))
                text = encode(_jsonable(value))
            except Exception as e:
                raise RecordingError(
                    src,
                    f"cannot decode message {m.sequence} on {m.topic!r} "
                    f"({m.msg_type}): {type(e).__name__}: {e}",
                ) from e
            w.write(
                m.topic, m.msg_type, text.encode(), m.log_time_ns, m.publish_time_ns, m.sequence
            )
            n += 1
    return n


# --------------------------------------------------------------------------- rths export

FORMATS = ("csv", "mat", "foxglove")
_BY_SUFFIX = {".csv": "csv", ".mat": "mat", ".mcap": "foxglove"}


class ExportError(ValueError):
    """An export that must not or cannot be written (the message says why and what to do)."""


def format_for(dst: Path, fmt: str | None) -> str:
    """The format asked for, else the one of ``dst``'s extension."""
    if fmt is not None:
        if fmt == "parquet":
            raise ExportError("parquet is not supported (it would need pyarrow); use csv "
                              "(pandas.read_csv) or mat")
        if fmt not in FORMATS:
            raise ExportError(f"unknown format {fmt!r}; use one of {', '.join(FORMATS)}")
        return fmt
    try:
        return _BY_SUFFIX[dst.suffix.lower()]
    except KeyError:
        raise ExportError(f"{dst}: cannot tell the format from the extension "
                          f"{dst.suffix or '(none)'!r}; name it .csv, .mat or .mcap, or give "
                          f"--format") from None


def _check_destination(src: Path, dst: Path, force: bool) -> None:
    if dst.exists() and (dst.resolve() == src.resolve() or dst.samefile(src)):
        raise ExportError(f"{dst}: is the input recording; refusing to write over it")
    if dst.exists() and not force:
        raise ExportError(f"{dst}: exists; refusing to overwrite it (use --force)")
    if dst.exists() and dst.is_dir():
        raise ExportError(f"{dst}: is a folder")


def export(src: Path | str, dst: Path | str, fmt: str | None = None,
           force: bool = False, window: Window | None = None,
           units: Units | str | None = None) -> tuple[str, int]:
    """Export the native recording ``src`` to ``dst``; returns (format, rows or messages).

    ``window``: only its steps and topics (``--start/--end/--topics``); ``units``: the display
    units of the csv and mat columns (``--units lab``; the recording itself stays SI).

    Raises ``ExportError`` (destination refused, unknown format, units for foxglove),
    ``WindowError`` (a window that selects nothing) or ``RecordingError`` (``src`` is not a
    complete native recording, e.g. an export).
    """

    src, dst = Path(src), Path(dst)
    fmt = format_for(dst, fmt)
    window = window or Window()
    units = parse_units(units)
    if fmt == "foxglove" and units is not SI and units.chosen:
        raise ExportError("--units applies to csv and mat; a Foxglove MCAP stays in SI (its "
                          "schemas name SI fields)")
    _check_destination(src, dst, force)
    rec = window.apply(load_recording(src, needed_for="export"))
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.part")
    try:
        if fmt == "csv":
            n = _write_csv(rec, tmp, units)
        elif fmt == "mat":
            n = _write_mat(rec, tmp, units, window)
        else:
            n = _write_foxglove(rec, tmp, window)
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)
    return fmt, n


def _grid(rec) -> np.ndarray:
    seqs = [s.seq for s in rec.streams.values() if s.seq.size]
    if not seqs:
        raise RecordingError(rec.path, "no step messages to export")
    return np.arange(min(int(s[0]) for s in seqs), max(int(s[-1]) for s in seqs) + 1)


def _shown(c: str, v: np.ndarray, si_unit: str, units: Units) -> tuple[str, np.ndarray, str]:
    """(column name, values, unit) as ``units`` shows them: a converted column loses the SI
    suffix of its name (``disp_m[0]`` in mm is ``disp[0] [mm]``); SI columns stay as recorded."""
    k, unit = units.of_si(si_unit)
    if unit == si_unit:
        return c, v, unit
    base, sep, idx = c.partition("[")
    return strip_unit_suffix(base) + sep + idx, v * k, unit


def _write_csv(rec, path: Path, units: Units = SI) -> int:
    grid = _grid(rec)
    lo = int(grid[0])
    kt, t_unit = units.factor("t"), units.unit("t")
    header = ["t_s [s]" if t_unit == "s" else f"t [{t_unit}]", "seq"]
    cols: list[list[Any]] = []
    for sname, s in rec.streams.items():
        idx = s.seq - lo
        for c, v in s.columns.items():
            if c == "seq":
                continue
            name, v, unit = _shown(c, v, s.units[c], units)
            header.append(f"{sname}.{name}" + (f" [{unit}]" if unit else ""))
            col: list[Any] = [""] * len(grid)
            for i, x in zip(idx.tolist(), v.tolist(), strict=True):
                col[i] = x
            cols.append(col)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r, seq in enumerate(grid.tolist()):
            t = seq * rec.dt_s
            w.writerow([repr(t if kt == 1 else t * kt), seq, *(c[r] for c in cols)])
    return len(grid)


def _mat_name(stream: str) -> str:
    name = re.sub(r"[^0-9A-Za-z_]", "_", stream)
    return (name if name[:1].isalpha() else "s_" + name)[:63]


def _mat_value(v: Any) -> Any:
    """JSON-like value -> something savemat stores (None -> empty, dict -> struct)."""
    if v is None:
        return np.zeros((0, 0))
    if isinstance(v, dict):
        return {_mat_name(str(k)): _mat_value(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        if all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
            return np.asarray(v, dtype=float)
        return np.array([_mat_value(x) for x in v], dtype=object)
    return v


def _stored_summary(path: Path) -> dict | None:
    """The test's summary stored in the recording (``summary`` metadata), or None."""
    text = read_metadata(path).get("summary", {}).get("json")
    try:
        d = json.loads(text) if text else None
    except ValueError:
        return None
    return d if isinstance(d, dict) else None


def _write_mat(rec, path: Path, units_of: Units = SI, window: Window | None = None) -> int:
    import scipy.io

    out: dict[str, Any] = {}
    t_name = "t_s" if units_of.unit("t") == "s" else "t"
    for sname, s in rec.streams.items():
        struct: dict[str, Any] = {t_name: units_of.show(s.seq * rec.dt_s, "t"),
                                  "seq": s.seq.astype(np.float64)}
        units: dict[str, str] = {t_name: units_of.unit("t"), "seq": ""}
        lists: dict[str, list[str]] = {}
        for c in s.columns:
            if "[" in c:
                lists.setdefault(c.split("[", 1)[0], []).append(c)
        for c, v in s.columns.items():
            base = c.split("[", 1)[0]
            if c == "seq":
                continue
            if base in lists:
                if c == lists[base][0]:
                    name, _, unit = _shown(base, v, s.units[c], units_of)
                    k = units_of.of_si(s.units[c])[0]
                    struct[name] = np.column_stack([s.columns[x] for x in lists[base]]) * k
                    units[name] = unit
                continue
            name, v, unit = _shown(c, v, s.units[c], units_of)
            struct[name] = v.astype(np.float64)
            units[name] = unit
        struct["units"] = units
        out[_mat_name(sname)] = struct
    info = run_info(rec.path)
    info["export"] = {"format": "mat", "source": str(rec.path), "units": units_of.describe(),
                      "window": (window or Window()).describe()}
    # the test's results as the master summarized them (stored in the recording at its
    # receipt); a recording without one: what the file itself says (status, steps)
    summary = _stored_summary(rec.path) or {k: info[k] for k in (
        "status", "abort_reason", "steps", "dt_s", "pace", "record", "scale")}
    summary["status"], summary["abort_reason"] = info["status"], info["abort_reason"]
    summary["export"] = info["export"]
    out["config"] = _mat_value(rec.config)
    out["config_json"] = json.dumps(rec.config)
    out["summary"] = _mat_value(summary)
    out["summary_json"] = json.dumps(summary, default=str)
    out["info"] = _mat_value(info)
    with open(path, "wb") as f:
        scipy.io.savemat(f, out, long_field_names=True, do_compression=True, oned_as="column")
    return len(_grid(rec))


def foxglove_schema(msg_type: str) -> dict[str, Any]:
    """The JSON schema of a Foxglove channel of ``msg_type`` (export and live bridge)."""

    schema = json_schema(BY_NAME[msg_type])
    schema.setdefault("properties", {})
    schema["properties"] = {"t_s": {"type": "number", "description": "simulated time seq*dt "
                                    "[s]"}, **schema["properties"]}
    return schema


def _write_foxglove(rec, path: Path, window: Window | None = None) -> int:
    window = window or Window()
    dt_ns = rec.dt_s * 1e9
    encode = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
    items = []
    for i, m in enumerate(read_messages(rec.path)):
        model = BY_NAME.get(m.msg_type)
        if model is None or "seq" not in model.model_fields:
            continue  # Invalid bytes, Hello: nothing to plot
        if not window.keeps(m, rec.dt_s):
            continue
        try:
            d = to_dict(decode(m.payload))
        except DecodeError:
            continue
        t_ns = int(round(d["seq"] * dt_ns))
        items.append((t_ns, i, m, {"t_s": d["seq"] * rec.dt_s, **_jsonable(d)}))
    items.sort(key=lambda it: (it[0], it[1]))
    with McapLogWriter(path, chunk_size=1024 * 1024, message_encoding=JSON_ENCODING,
                       profile="") as w:
        for t in sorted({it[2].msg_type for it in items}):
            w.add_schema(t, foxglove_schema(t))
        for name, data in rec.metadata.items():
            w.add_metadata(name, data)
        w.add_metadata(EXPORT_METADATA, {"format": "foxglove", "source": str(rec.path),
                                         "log_time": "simulated time seq*dt",
                                         "window": window.describe()})
        for a in read_attachments(rec.path).values():
            w.add_attachment(a.name, a.media_type, a.data)
        for t_ns, _, m, obj in items:
            w.write(m.topic, m.msg_type, encode(obj).encode(), t_ns, m.publish_time_ns,
                    m.sequence)
    return len(items)
