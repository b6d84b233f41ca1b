"""A recording for analysis: streams of named columns, DataFrames and xarray Datasets.

A :class:`Recording` holds one :class:`Stream` per step stream of a native MCAP
(``master/state``, ``<site>/target``, ``<site>/feedback``...). Columns are the message fields
(:mod:`protocol.messages`) in SI units; a list field is split by what it lists: per site by
the site's name (``force_meas_n[actuator]``), per DOF by floor (``disp_m[floor1]``, floor 1
first). Time: ``seq`` is the step index k, ``t_s = k·dt_s``.

``to_dataframe()`` needs pandas and ``to_xarray()`` xarray (``pip install 'rths[analysis]'``);
the units go to ``DataFrame.attrs["units"]`` and to each xarray variable's ``attrs["units"]``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from recordings.streams import Event, NativeRecording, load_recording

if TYPE_CHECKING:
    import pandas as pd
    import xarray as xr

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<i>\d+)\]$")


def _optional(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"{module} is not installed: pip install 'rths[analysis]'") from e


def _labels(description: str, sites: list[str], n: int) -> list[str]:
    """What the entries of a list field are called: sites, floors, or their index."""
    text = description.lower()
    if "per site" in text and n <= len(sites):
        return sites[:n]
    if "per dof" in text:
        return [f"floor{i + 1}" for i in range(n)]
    return [str(i) for i in range(n)]


def _lookup(items: dict, key: str, missing: str):
    """``items[key]``, or a KeyError saying ``missing`` and what there is."""
    try:
        return items[key]
    except KeyError:
        raise KeyError(f"{missing} {key!r}; it has {', '.join(items)}") from None


@dataclass(frozen=True, repr=False)
class Stream:
    """One stream's messages, one row per step: ``stream["disp_m[floor1]"]`` at ``seq``.

    Attributes
    ----------
    name
        The stream, below ``rths/<run>/`` (``"master/state"``).
    msg_type
        Its message type (``"State"``, ``"Feedback"``...: :mod:`protocol.messages`).
    seq
        The step indices k (int64, ascending, unique).
    t_s
        Simulated time k·dt [s].
    columns
        Column name -> values (float64, int64 for integer fields such as ``t_ns``).
    units
        Column name -> SI unit (``"m"``, ``"m/s^2"``, ``"N"``, ``"ns"``; ``""`` for counts).
    descriptions
        Column name -> the field's description in the protocol.
    """

    name: str
    msg_type: str
    seq: np.ndarray
    t_s: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    descriptions: dict[str, str]

    def __getitem__(self, column: str) -> np.ndarray:
        return _lookup(self.columns, column, f"{self.name} has no column")

    def __len__(self) -> int:
        return int(self.seq.size)

    def __repr__(self) -> str:
        span = (f", t {self.t_s[0]:.3f}..{self.t_s[-1]:.3f} s" if self.seq.size else "")
        cols = list(self.columns)
        shown = ", ".join(cols[:4]) + (f", ... (+{len(cols) - 4})" if len(cols) > 4 else "")
        return f"<Stream {self.name} ({self.msg_type}): {len(self)} steps{span}; {shown}>"

    def to_dataframe(self) -> pd.DataFrame:
        """A pandas DataFrame indexed by ``t_s`` [s] with a ``seq`` column and one column per
        signal; ``df.attrs["units"]`` maps each column to its unit."""
        pd = _optional("pandas")
        cols = {c: v for c, v in self.columns.items() if c != "t_s"}  # State's: the index
        df = pd.DataFrame({"seq": self.seq, **cols}, index=pd.Index(self.t_s, name="t_s"))
        df.attrs["units"] = {"seq": "", **{c: self.units[c] for c in cols}}
        df.attrs["stream"] = self.name
        return df

    def to_xarray(self) -> xr.Dataset:
        """An xarray Dataset on the dimension ``t_s`` [s] (coordinate ``seq``); each variable
        carries ``attrs["units"]`` and ``attrs["description"]``."""
        xr = _optional("xarray")
        data = {c: ("t_s", v, {"units": self.units[c], "description": self.descriptions[c]})
                for c, v in self.columns.items() if c not in ("seq", "t_s")}
        coords = {"t_s": ("t_s", self.t_s, {"units": "s", "description": "k dt"}),
                  "seq": ("t_s", self.seq, {"units": "", "description": "step index k"})}
        return xr.Dataset(data, coords=coords, attrs={"stream": self.name,
                                                      "msg_type": self.msg_type})


@dataclass(frozen=True, repr=False)
class Recording:
    """A native recording's step streams, lifecycle events, config and metadata.

    Attributes
    ----------
    path
        The MCAP file.
    run_id
        The run (``rths/<run_id>/...`` on the wire).
    dt_s
        The step [s].
    sites
        Site name -> kind (``"specimen"``, ``"table"``...), in the config's order.
    config
        The test's config as recorded (a dict; ``rths.load_config`` of a JSON dump of it
        gives the ``Config``).
    metadata
        The MCAP's metadata records (``run``, ``versions``, ``host``...).
    streams
        Stream name -> :class:`Stream`.
    events
        Lifecycle messages (``Control``: arm, start, end, abort) in order.
    """

    path: Path
    run_id: str
    dt_s: float
    sites: dict[str, str]
    config: dict[str, Any]
    metadata: dict[str, dict[str, str]]
    streams: dict[str, Stream]
    events: list[Event] = field(default_factory=list)

    @classmethod
    def open(cls, path: str | Path) -> Recording:
        """Read a native recording (``RecordingError`` for an export or a foreign file)."""
        return cls.from_native(load_recording(path))

    @classmethod
    def from_native(cls, rec: NativeRecording) -> Recording:
        """The analysis view of ``recordings.streams.NativeRecording`` (renamed columns)."""
        sites = _sites(rec)
        names = list(sites)
        streams = {}
        for name, st in rec.streams.items():
            widths: dict[str, int] = {}
            for c in st.columns:
                m = _INDEXED.match(c)
                if m:
                    widths[m["base"]] = max(widths.get(m["base"], 0), int(m["i"]) + 1)
            rename = {}
            for c in st.columns:
                m = _INDEXED.match(c)
                if m:
                    labels = _labels(st.descriptions[c], names, widths[m["base"]])
                    rename[c] = f"{m['base']}[{labels[int(m['i'])]}]"
                else:
                    rename[c] = c
            streams[name] = Stream(
                name, st.msg_type, st.seq, st.seq * rec.dt_s,
                {rename[c]: v for c, v in st.columns.items()},
                {rename[c]: u for c, u in st.units.items()},
                {rename[c]: d for c, d in st.descriptions.items()})
        return cls(rec.path, rec.run_id, rec.dt_s, sites, rec.config, rec.metadata, streams,
                   rec.events)

    @property
    def steps(self) -> int:
        """The last step recorded (the number of steps of a completed run)."""
        return max((int(s.seq[-1]) for s in self.streams.values() if s.seq.size), default=0)

    @property
    def status(self) -> str:
        """``"completed"`` (an ``end`` event), ``"aborted: <reason>"``, or ``"unfinished"``."""
        for e in reversed(self.events):
            if e.msg_type == "Control" and e.fields.get("command") == "end":
                return "completed"
            if e.msg_type == "Control" and e.fields.get("command") == "abort":
                return f"aborted: {e.fields.get('reason', '')}"
        return "unfinished"

    def __getitem__(self, stream: str) -> Stream:
        return _lookup(self.streams, stream, f"{self.path.name} has no stream")

    def __repr__(self) -> str:
        sites = ", ".join(f"{n} ({k})" for n, k in self.sites.items())
        return (f"<Recording {self.path.name}: run {self.run_id}, {self.steps} steps of "
                f"{self.dt_s * 1e3:g} ms, {self.status}; sites {sites}; "
                f"{len(self.streams)} streams>")

    def to_dataframe(self, streams: list[str] | None = None) -> pd.DataFrame:
        """One pandas DataFrame of ``streams`` (default all) on ``t_s`` [s], the columns a
        MultiIndex (stream, column); ``df.attrs["units"]`` maps (stream, column) to units."""
        pd = _optional("pandas")
        frames = {n: self[n].to_dataframe().drop(columns="seq") for n in streams or self.streams}
        df = pd.concat(frames, axis=1, names=["stream", "column"])
        df.attrs["units"] = {(n, c): self[n].units[c] for n in frames for c in frames[n].columns}
        return df

    def to_xarray(self, streams: list[str] | None = None) -> xr.Dataset:
        """One xarray Dataset of ``streams`` (default all) on ``t_s`` [s], variables named
        ``<stream>:<column>`` (``master/state:disp_m[floor1]``) with their units."""
        xr = _optional("xarray")
        parts = []
        for n in streams or self.streams:
            ds = self[n].to_xarray().drop_vars("seq")
            parts.append(ds.rename({v: f"{n}:{v}" for v in ds.data_vars}))
        ds = xr.merge(parts, combine_attrs="override")  # each variable keeps its units
        ds.attrs = {}
        return ds.assign_attrs(
            run_id=self.run_id, dt_s=self.dt_s, path=str(self.path))


def _sites(rec: NativeRecording) -> dict[str, str]:
    text = rec.metadata.get("run", {}).get("sites")
    if text:
        return dict(json.loads(text))
    sites = rec.config.get("sites") or {}
    return {n: s.get("kind", "") for n, s in sites.items()}


__all__ = ["Recording", "Stream"]
