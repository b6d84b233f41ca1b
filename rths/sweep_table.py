"""A sweep's results: rows keyed by the case's hash, written as they arrive.

``<folder>/parts/*.parquet`` takes the rows in small batches (each file written whole, then
renamed: a killed sweep leaves only complete parts); ``compact`` merges the parts into
``<folder>/table.parquet`` and writes ``<folder>/table.csv`` beside it. A rerun reads both to
know which cases are done. A case's newest row wins.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

TABLE = "table.parquet"
CSV = "table.csv"


def rows_table(rows: list[dict]) -> pa.Table:
    """The rows as one table whose columns are the union of every row's keys (in order of
    first appearance; a row without a key gets a null). ``pa.Table.from_pylist`` alone takes
    its columns from the first row and silently drops the others' extra keys."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    return pa.table({k: [r.get(k) for r in rows] for k in keys})


def _concat(tables: list[pa.Table]) -> pa.Table:
    return pa.concat_tables(tables, promote_options="permissive") if tables else pa.table({})


class ResultTable:
    """The rows of one sweep folder; ``add`` buffers, flushing every ``flush_rows`` rows or
    ``flush_s`` seconds (and on ``flush``/``compact``)."""

    def __init__(self, folder: str | Path, flush_rows: int = 32, flush_s: float = 2.0) -> None:
        self.folder = Path(folder)
        self.parts = self.folder / "parts"
        self.parts.mkdir(parents=True, exist_ok=True)
        self.path = self.folder / TABLE
        self.csv = self.folder / CSV
        self.flush_rows, self.flush_s = flush_rows, flush_s
        self._buf: list[dict] = []
        self._t_flush = time.monotonic()
        self._n_parts = 0

    def read(self) -> pa.Table:
        """Every row written so far (table and parts), one per case hash (the newest)."""
        files = ([self.path] if self.path.is_file() else []) + sorted(self.parts.glob("*.parquet"))
        t = _concat([pq.read_table(f) for f in files])
        if t.num_rows == 0 or "case_hash" not in t.column_names:
            return t
        hashes = t.column("case_hash").to_pylist()
        last = {h: i for i, h in enumerate(hashes)}
        if len(last) == len(hashes):
            return t
        return t.take(sorted(last.values()))

    def done(self, keep_errors: bool = False) -> set[str]:
        """Hashes of the cases with a row (error rows too if ``keep_errors``)."""
        t = self.read()
        if t.num_rows == 0:
            return set()
        hashes = t.column("case_hash").to_pylist()
        if keep_errors or "status" not in t.column_names:
            return set(hashes)
        return {h for h, s in zip(hashes, t.column("status").to_pylist(), strict=True)
                if s != "error"}

    def add(self, row: dict) -> None:
        self._buf.append(row)
        if len(self._buf) >= self.flush_rows or time.monotonic() - self._t_flush > self.flush_s:
            self.flush()

    def flush(self) -> None:
        self._t_flush = time.monotonic()
        if not self._buf:
            return
        self._n_parts += 1
        name = f"part-{time.time_ns()}-{os.getpid()}-{self._n_parts:05d}.parquet"
        tmp = self.parts / (name + ".tmp")
        pq.write_table(rows_table(self._buf), tmp)
        tmp.rename(self.parts / name)
        self._buf.clear()

    def compact(self) -> pa.Table:
        """Merge everything into ``table.parquet`` (sorted by case index) and ``table.csv``."""
        self.flush()
        t = self.read()
        if t.num_rows == 0:
            return t
        if "index" in t.column_names:
            t = t.sort_by("index")
        tmp = self.path.with_suffix(".parquet.tmp")
        pq.write_table(t, tmp)
        tmp.replace(self.path)
        for f in self.parts.glob("*.parquet"):
            f.unlink()
        tmp = self.csv.with_suffix(".csv.tmp")
        pacsv.write_csv(t, tmp)
        tmp.replace(self.csv)
        return t

    def clear(self) -> None:
        """Forget every row (a fresh sweep in the same folder)."""
        self._buf.clear()
        for f in [self.path, self.csv, *self.parts.glob("*.parquet")]:
            f.unlink(missing_ok=True)


def read_table(path: str | Path) -> pa.Table:
    """A sweep's table: its ``table.parquet``, the folder holding it, or its CSV copy."""
    p = Path(path)
    if p.is_dir():
        return ResultTable(p).read()
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such sweep table")
    if p.suffix == ".csv":
        return pacsv.read_csv(p)
    return pq.read_table(p)
