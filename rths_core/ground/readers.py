"""Readers of ground-motion record files, each returning a ``GroundMotion`` in m/s² (with
``rths_core.ground.named``, the only modules of ``rths_core.ground`` that read a file).

Supported formats
-----------------
* PEER NGA ``.AT2`` (:func:`read_peer_at2`).
* JMA-style text with ``;`` comment lines, and the JMA CSV download format
  (:func:`read_jma_text`).
* Two-column time/acceleration text or CSV (:func:`read_two_column`).
* MATLAB ``.mat`` (:func:`read_mat_record`).

:func:`read_record` chooses the reader from the file's extension and content and remembers
what it read per process (keyed by the file's identity).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from rths_core.ground.record import G_MPS2, GAL_MPS2, GroundMotion, RecordError

__all__ = ["read_jma_text", "read_mat_record", "read_peer_at2", "read_record", "read_two_column"]


_UNIT_FACTORS: dict[str, float] = {"g": G_MPS2, "gal": GAL_MPS2, "mps2": 1.0}

_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[EeDd][-+]?\d+)?"


def _read_lines(path: Path) -> list[str]:
    """Read a text file as lines (CRLF or LF), or raise RecordError naming the file."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise RecordError(f"{path}: cannot read file: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        raise RecordError(f"{path.name}: file is empty")
    return lines


def _to_float(token: str, path: Path, lineno: int) -> float:
    try:
        value = float(token.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise RecordError(f"{path.name}: line {lineno}: not a number: {token!r}") from None
    if not math.isfinite(value):
        raise RecordError(f"{path.name}: line {lineno}: non-finite value {token!r}")
    return value


def _stem(path: Path) -> str:
    """File name up to the first dot: ``kobe_jma_1995_ns.orig.AT2`` -> ``kobe_jma_1995_ns``."""
    return path.name.split(".", 1)[0]


def _check_units(units: str, path: Path) -> float:
    try:
        return _UNIT_FACTORS[units]
    except KeyError:
        raise RecordError(
            f"{path.name}: unknown units {units!r}; use one of {sorted(_UNIT_FACTORS)}"
        ) from None


def _detect_units(text: str) -> set[str]:
    """Unit names ('g', 'gal', 'mps2') mentioned in a header or comment text."""
    t = text.lower()
    found: set[str] = set()
    if re.search(r"\bgal\b|cm/s|cm/sec|cm\s*s\^?-2", t):
        found.add("gal")
        t = re.sub(r"cm/s(?:ec)?", " ", t)  # so "cm/s/s" is not also read as m/s/s
    if re.search(r"mps2|m/s\^?2|m/s/s|m/s²|m/sec\^?2|m/sec/sec|m\s*s\^?-2", t):
        found.add("mps2")
    if re.search(r"\(g\)|\[g\]|_g\b|\bin g\b|\bunits? of g\b|\bg\s*$", t):
        found.add("g")
    return found


_AT2_NEW = re.compile(rf"NPTS\s*=\s*(\d+)\s*,?\s*DT\s*=\s*({_FLOAT})", re.IGNORECASE)
_AT2_OLD = re.compile(
    rf"^\s*(\d+)\s*,?\s*({_FLOAT})\s*(?:SEC)?\s*,?\s*NPTS\s*,\s*DT", re.IGNORECASE
)


def read_peer_at2(path: str | os.PathLike[str]) -> GroundMotion:
    """Read a PEER NGA ``.AT2`` acceleration file.

    Layout: 4 header lines (1 title, 2 event/station/component, 3 units, e.g.
    ``ACCELERATION TIME SERIES IN UNITS OF G``, 4 ``NPTS=  5372, DT=   .0100 SEC``
    with any spacing/commas; the older ``5372  .0100  NPTS, DT`` form is accepted too),
    then NPTS values, any number per line (usually 5). LF or CRLF.

    Parameters
    ----------
    path : path-like
        The ``.AT2`` file.

    Returns
    -------
    GroundMotion
        Acceleration in m/s² (g × 9.80665); name = file stem.

    Raises
    ------
    RecordError
        Missing header fields, unknown units, non-numeric values, or a value count
        different from NPTS.
    """
    path = Path(path)
    lines = _read_lines(path)
    if len(lines) < 4:
        raise RecordError(f"{path.name}: expected 4 header lines, file has {len(lines)} lines")
    m = _AT2_NEW.search(lines[3]) or _AT2_OLD.search(lines[3])
    if m is None:
        raise RecordError(f"{path.name}: line 4: cannot find NPTS/DT in header: {lines[3]!r}")
    npts = int(m.group(1))
    dt_s = _to_float(m.group(2), path, 4)
    if dt_s <= 0.0:
        raise RecordError(f"{path.name}: line 4: DT must be > 0, got {dt_s}")
    units = _detect_units(lines[2])
    if len(units) != 1:
        raise RecordError(f"{path.name}: line 3: cannot determine units from {lines[2].strip()!r}")
    factor = _UNIT_FACTORS[units.pop()]
    values = [_to_float(tok, path, i + 1) for i in range(4, len(lines)) for tok in lines[i].split()]
    if len(values) != npts:
        raise RecordError(
            f"{path.name}: field NPTS: header says {npts} points, file has {len(values)} values"
        )
    if npts == 0:
        raise RecordError(f"{path.name}: field NPTS: record has no samples")
    return GroundMotion(
        _stem(path),
        dt_s,
        np.asarray(values) * factor,
        f"{path} (PEER AT2: {lines[1].strip()})",
    )


_JMA_RATE = re.compile(r"SAMPLING\s+RATE\s*=\s*(" + _FLOAT + r")\s*Hz", re.IGNORECASE)
_JMA_UNIT = re.compile(r"^\s*UNIT\s*=\s*(\S+)", re.IGNORECASE)
_DT_IN_COMMENT = re.compile(r"\bdt\s*=\s*(" + _FLOAT + ")", re.IGNORECASE)


def read_jma_text(
    path: str | os.PathLike[str], component: str = "NS", units: str = "auto"
) -> GroundMotion:
    """Read a JMA-style acceleration text file (two layouts, detected from the content).

    1. *Commented text* (e.g. ``kobe_jma_1995_ns_uncorrected.orig.txt``)::

           ;Recorded at Kobe station, dt=0.02, time window = 60s, acc. in cm/s/s
           ;NS  component, Peak given in unit [g]
           0.02 0.50
            -0.3289795     -0.3588867  ...   (any number of values per line)

       Lines starting with ``;`` are comments. The first non-comment line holds the
       time step ``dt`` (s) and optionally a second number. That second number (0.50
       here) is *not* applied: its meaning is not documented, and the samples without
       scaling reproduce the published 818 gal peak. All following numbers are the samples.
       Units come from the comments ("cm/s/s", "gal" → gal; "m/s2" → m/s²); the
       ``[g]`` in "Peak given in unit [g]" refers to a peak value, not the samples,
       so "gal" wins when both appear. A ``dt=`` in a comment must agree with the dt line.
       ``component`` is ignored (one component per file).

    2. *JMA CSV* (strong-motion download): ``KEY= value`` header lines including
       ``SAMPLING RATE= 100Hz`` and usually ``UNIT = gal``, a column header such as
       ``NS,EW,UD``, then comma-separated rows. ``component`` selects the column
       (case-insensitive); dt = 1 / sampling rate. Units default to gal.

    Parameters
    ----------
    path : path-like
        The file.
    component : str
        Column to read in the CSV layout ("NS", "EW" or "UD").
    units : {"auto", "g", "gal", "mps2"}
        Units of the samples; "auto" reads them from the header.

    Returns
    -------
    GroundMotion
        Acceleration in m/s²; name = file stem (plus ``_<component>`` for the CSV layout).

    Raises
    ------
    RecordError
        No dt line / sampling rate, unknown units, missing component, non-numeric value.
    """
    path = Path(path)
    lines = _read_lines(path)
    if any(_JMA_RATE.search(line) for line in lines[:20]):
        return _read_jma_csv(path, lines, component, units)

    comments: list[str] = []
    dt_s: float | None = None
    values: list[float] = []
    for i, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith(";"):
            comments.append(stripped[1:])
            continue
        tokens = stripped.replace(",", " ").split()
        if dt_s is None:
            if len(tokens) > 2:
                raise RecordError(
                    f"{path.name}: line {i}: expected the 'dt [scale]' line, got {stripped!r}"
                )
            dt_s = _to_float(tokens[0], path, i)
            if dt_s <= 0.0:
                raise RecordError(f"{path.name}: line {i}: dt must be > 0, got {dt_s}")
            for tok in tokens[1:]:
                _to_float(tok, path, i)
            continue
        values.extend(_to_float(tok, path, i) for tok in tokens)
    if dt_s is None:
        raise RecordError(f"{path.name}: no 'dt' line after the ';' comments")
    if not values:
        raise RecordError(f"{path.name}: no samples after the dt line")
    comment_text = " ".join(comments)
    m = _DT_IN_COMMENT.search(comment_text)
    if m is not None and not math.isclose(float(m.group(1)), dt_s, rel_tol=1e-6):
        raise RecordError(
            f"{path.name}: field dt: comment says dt={m.group(1)} but the dt line says {dt_s:g}"
        )
    if units == "auto":
        found = _detect_units(comment_text)
        if "gal" in found:
            found = {"gal"}  # see docstring: "[g]" describes the quoted peak, not the samples
        elif "mps2" in found:
            found = {"mps2"}
        if len(found) != 1:
            raise RecordError(
                f"{path.name}: cannot determine units from the ';' comments; pass units="
            )
        units = found.pop()
    factor = _check_units(units, path)
    return GroundMotion(
        _stem(path), dt_s, np.asarray(values) * factor, f"{path} (JMA text: {comment_text.strip()})"
    )


def _read_jma_csv(path: Path, lines: list[str], component: str, units: str) -> GroundMotion:
    rate_hz: float | None = None
    file_units: str | None = None
    col: int | None = None
    values: list[float] = []
    for i, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped:
            continue
        if col is None:
            if (m := _JMA_RATE.search(stripped)) is not None:
                rate_hz = _to_float(m.group(1), path, i)
                continue
            if (m := _JMA_UNIT.search(stripped)) is not None:
                file_units = m.group(1)
                continue
            if "=" in stripped:
                continue  # other KEY= value header lines
            names = [c.strip().upper() for c in stripped.split(",")]
            if component.upper() not in names:
                raise RecordError(
                    f"{path.name}: line {i}: component {component!r} not in columns {names}"
                )
            col = names.index(component.upper())
            continue
        cells = stripped.split(",")
        if len(cells) <= col:
            raise RecordError(f"{path.name}: line {i}: expected column {col + 1}, got {stripped!r}")
        values.append(_to_float(cells[col].strip(), path, i))
    if rate_hz is None or rate_hz <= 0.0:
        raise RecordError(f"{path.name}: field SAMPLING RATE: missing or not > 0")
    if col is None or not values:
        raise RecordError(f"{path.name}: no column header / samples found")
    if units == "auto":
        if file_units is None:
            units = "gal"
        else:
            found = _detect_units(file_units)
            if len(found) != 1:
                raise RecordError(f"{path.name}: field UNIT: unknown units {file_units!r}")
            units = found.pop()
    factor = _check_units(units, path)
    return GroundMotion(
        f"{_stem(path)}_{component.upper()}",
        1.0 / rate_hz,
        np.asarray(values) * factor,
        f"{path} (JMA CSV, component {component.upper()})",
    )


_SPLIT = re.compile(r"[,;\s]+")


def read_two_column(path: str | os.PathLike[str], units: str = "auto") -> GroundMotion:
    """Read a two-column time (s) / acceleration text or CSV file.

    Columns are separated by commas, semicolons or whitespace. Non-numeric lines at
    the top are a header (e.g. ``time_s,accel_mps2`` or ``time,acc (g)``); lines
    starting with ``#`` or ``;`` are comments anywhere. The time step is the median of
    ``t[k+1] - t[k]`` and every step must be within 0.1 % of it.
    The record's time base is re-zeroed (sample 0 at t = 0).

    Parameters
    ----------
    path : path-like
        The file.
    units : {"auto", "g", "gal", "mps2"}
        Units of the acceleration column. "auto" reads them from the header
        ("(g)", "_g" → g; "gal", "cm/s2" → gal; "mps2", "m/s^2" → m/s²) and fails if
        there is no header or it is ambiguous. An explicit value overrides the header.

    Returns
    -------
    GroundMotion
        Acceleration in m/s²; name = file stem.

    Raises
    ------
    RecordError
        Wrong column count, non-numeric value, fewer than 2 rows, non-uniform or
        non-increasing time step, or undeterminable units.
    """
    path = Path(path)
    lines = _read_lines(path)
    header: list[str] = []
    t: list[float] = []
    a: list[float] = []
    row_lines: list[int] = []
    for i, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped or stripped[0] in "#;":
            if stripped and not t:
                header.append(stripped[1:])
            continue
        tokens = [tok for tok in _SPLIT.split(stripped) if tok]
        if not t and not re.fullmatch(_FLOAT, tokens[0]):
            header.append(stripped)
            continue
        if len(tokens) != 2:
            raise RecordError(
                f"{path.name}: line {i}: expected 2 columns (time, accel), got {len(tokens)}"
            )
        t.append(_to_float(tokens[0], path, i))
        a.append(_to_float(tokens[1], path, i))
        row_lines.append(i)
    if len(t) < 2:
        raise RecordError(f"{path.name}: need at least 2 data rows, found {len(t)}")
    steps = np.diff(np.asarray(t))
    dt_s = float(f"{np.median(steps):.12g}")  # the median is robust to a single gap
    if dt_s <= 0.0:
        raise RecordError(f"{path.name}: time column is not increasing")
    bad = np.flatnonzero(np.abs(steps - dt_s) > 1e-3 * dt_s)
    if bad.size:
        k = int(bad[0])
        raise RecordError(
            f"{path.name}: line {row_lines[k + 1]}: non-uniform time step "
            f"{steps[k]:.6g} s (expected {dt_s:.6g} s)"
        )
    header_text = " ".join(header)
    if units == "auto":
        found = _detect_units(header_text)
        if len(found) != 1:
            what = "no header" if not header else f"header {header_text!r}"
            raise RecordError(
                f"{path.name}: cannot determine units ({what}); pass units='g'|'gal'|'mps2'"
            )
        units = found.pop()
    factor = _check_units(units, path)
    src = f"{path} (two-column, {units}" + (f", header {header_text!r})" if header else ")")
    return GroundMotion(_stem(path), dt_s, np.asarray(a) * factor, src)


def read_mat_record(path: str | os.PathLike[str], units: str = "mps2") -> GroundMotion:
    """A MATLAB record (e.g. the vRTHS benchmark's ``ElCentro.mat``): one 2 x N (or N x 2)
    array of time [s] and acceleration (``units``, default m/s^2) at a uniform step."""
    import scipy.io  # noqa: PLC0415

    path = Path(path)
    try:
        data = scipy.io.loadmat(path)
    except (OSError, ValueError) as exc:
        raise RecordError(f"{path}: not a readable MATLAB file: {exc}") from None
    arrays = [(k, np.asarray(v)) for k, v in data.items() if not k.startswith("__")
              and isinstance(v, np.ndarray) and v.ndim == 2 and 2 in v.shape and v.size > 4]
    if len(arrays) != 1:
        raise RecordError(f"{path}: expected one 2 x N array (time, acceleration), found "
                          f"{[k for k, _ in arrays] or 'none'}")
    name, arr = arrays[0]
    arr = np.asarray(arr, dtype=float)
    t, a = (arr[0], arr[1]) if arr.shape[0] == 2 else (arr[:, 0], arr[:, 1])
    steps = np.diff(t)
    dt_s = float(np.median(steps))
    if not (dt_s > 0 and np.all(np.abs(steps - dt_s) <= 1e-6 * dt_s + 1e-9)):
        raise RecordError(f"{path}: {name}: the time row is not uniformly spaced")
    factor = _check_units(units, path)
    return GroundMotion(_stem(path), dt_s, a * factor, f"{path} ({name}, MATLAB, {units})")


_READ_CACHE: dict[tuple, GroundMotion] = {}
_READ_CACHE_MAX = 16


def _cached(reader, path: Path, **kw: str) -> GroundMotion:
    """``reader(path, **kw)``, remembered per process by the file's identity (resolved path,
    size, modification time) and the keywords: a sweep's cases read and parse a record once
    per worker, not once per case (12 ms of a 58 ms case for El Centro's text file). A
    GroundMotion is frozen with read-only arrays, so the one object serves every caller; a
    file rewritten since is read again. Errors are not remembered."""
    try:
        st = path.stat()
    except OSError:
        return reader(path, **kw)  # the reader names the file and the error
    key = (reader.__name__, str(path.resolve()), st.st_size, st.st_mtime_ns,
           tuple(sorted(kw.items())))
    gm = _READ_CACHE.get(key)
    if gm is None:
        gm = reader(path, **kw)
        if len(_READ_CACHE) >= _READ_CACHE_MAX:
            _READ_CACHE.pop(next(iter(_READ_CACHE)))
        _READ_CACHE[key] = gm
    return gm


def read_record(path: str | os.PathLike[str], **kw: str) -> GroundMotion:
    """Read a record file, choosing the reader from its extension and content.

    * ``.mat`` → :func:`read_mat_record`;
    * ``.AT2`` extension, or "PEER" in line 1, or NPTS/DT in line 4 → :func:`read_peer_at2`;
    * first non-blank line starts with ``;``, or a ``SAMPLING RATE=`` line → :func:`read_jma_text`;
    * otherwise → :func:`read_two_column`.

    Keyword arguments (``units``, ``component``) are passed to the chosen reader.
    """
    return _cached(_read_record, Path(path), **kw)


def _read_record(path: Path, **kw: str) -> GroundMotion:
    if path.suffix.lower() == ".mat":
        return read_mat_record(path, **kw)
    lines = _read_lines(path)
    head = lines[:20]
    if (
        path.suffix.lower() == ".at2"
        or "PEER" in head[0].upper()
        or (len(head) >= 4 and _AT2_NEW.search(head[3]) is not None)
    ):
        return read_peer_at2(path, **kw)
    first = next((line.strip() for line in head if line.strip()), "")
    if first.startswith(";") or any(_JMA_RATE.search(line) for line in head):
        return read_jma_text(path, **kw)
    return read_two_column(path, **kw)
