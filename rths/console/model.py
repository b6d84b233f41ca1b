"""What the operator console knows about one run, built from the messages it sees.

Pure: no network, no clock, no disk. ``rths.console.attach`` feeds it the wire bytes of every
message it receives (``ingest``); the web server (``rths.console.server``) reads it.

Decimation happens here, on the server: of the 500 Hz step stream only every ``every``-th step
becomes a chart row (``chart_hz``, default 50 Hz), with what happened in between folded in
(the worst round trip, the misses, the flags raised), so the browser never receives every
channel at the loop's rate. Limit flags are kept as events the moment a message carries them.

A chart row's values are exact values of one step (its ``seq``): a test compares them with
the recording at that seq.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import msgpack

from protocol import messages as _m
from protocol.codec import FEEDBACK_I, DecodeError, decode, to_dict
from protocol.messages import (
    FLAGS_LIMIT,
    Bundle,
    Control,
    Feedback,
    Hello,
    Operator,
    Quality,
    State,
    Status,
    Target,
    Targets,
)
from rths_master.kinds import KINDS

_FB_SEQ, _FB_DISP = FEEDBACK_I["seq"], FEEDBACK_I["disp_m"]
_FB_STROKE, _FB_FLAGS = FEEDBACK_I["amd_stroke_m"], FEEDBACK_I["flags"]
_FB_LEN = 2 + len(Feedback.model_fields)
FLAG_NAMES = {_m.FLAG_HELD: "held", _m.FLAG_STROKE: "stroke",
              _m.FLAG_LIMIT_SWITCH: "AMD limit sensor", _m.FLAG_STOPPER: "AMD stopper",
              _m.FLAG_SAFE: "safe", _m.FLAG_REFUSED: "refused", _m.FLAG_VELOCITY: "velocity",
              _m.FLAG_JUMP: "jump", _m.FLAG_ACCEL: "table acceleration", _m.FLAG_FORCE: "force"}


QUALITY_STATES = ("pass", "warn", "fail")  # Quality.worst 0, 1, 2
QUALITY_COLOURS = {"pass": "#2e7d32", "warn": "#f0a000", "fail": "#c62828"}  # green amber red
VERDICT_STATE = {"valid": "pass", "questionable": "warn", "invalid": "fail"}
QUALITY_FIELDS = ("seq", "t_ns", "tracking_indicator", "tracking_indicator_rate",
                  "energy_error_j", "energy_error_ratio", "delay_s", "j1", "j2", "j3",
                  "saturations", "misses_frac", "held_frac", "stall_max_ns",
                  "period_dev_max_ns", "worst", "verdict", "crossed")


def quality_state(worst: int) -> str:
    """``Quality.worst`` (0 pass, 1 warn, 2 fail) as its name; an unknown code is ``fail``."""
    return QUALITY_STATES[worst] if 0 <= worst < len(QUALITY_STATES) else "fail"


def flag_names(flags: int) -> list[str]:
    return [name for bit, name in FLAG_NAMES.items() if flags & bit]


@dataclass(frozen=True)
class SiteLayout:
    name: str
    kind: str  # actuator | table
    stroke_m: float  # the actuator's or table's stroke limit [m]
    amd_limit_sensor_m: float = math.nan  # table: AMD limit sensor [m]
    amd_stopper_m: float = math.nan  # table: AMD stoppers [m]


@dataclass(frozen=True)
class RunLayout:
    """What the console needs of a config (``layout_of``): names, limits, timing."""

    run_id: str
    dt_s: float
    n_steps: int
    n_dof: int
    sites: tuple[SiteLayout, ...]
    nodes: tuple[str, ...]  # every node of the test: master, sites, recorder
    deadline_ms: float  # the feedback window deadline_fraction * dt [ms]
    max_consecutive_misses: int
    config_hash: str
    pace: str

    def to_json(self) -> dict[str, Any]:
        return {"run_id": self.run_id, "dt_s": self.dt_s, "n_steps": self.n_steps,
                "n_dof": self.n_dof, "nodes": list(self.nodes), "deadline_ms": self.deadline_ms,
                "max_consecutive_misses": self.max_consecutive_misses,
                "config_hash": self.config_hash, "pace": self.pace,
                "sites": [{"name": s.name, "kind": s.kind, "stroke_m": s.stroke_m,
                           "amd_limit_sensor_m": _num(s.amd_limit_sensor_m),
                           "amd_stopper_m": _num(s.amd_stopper_m)} for s in self.sites]}


def layout_of(cfg: Any, run_id: str, n_steps: int, config_hash: str) -> RunLayout:
    """The layout of ``cfg`` (``rths_core.config.Config``) for run ``run_id``."""
    sites = []
    for name, s in cfg.sites.items():
        if KINDS[s.kind].has_amd:
            sites.append(SiteLayout(name, s.kind, s.plant.stroke_m, s.amd.limit_sensor_m,
                                    s.amd.stopper_m))
        else:
            sites.append(SiteLayout(name, s.kind, s.plant.stroke_m))
    return RunLayout(run_id, cfg.run.dt_s, n_steps, cfg.n_dof, tuple(sites),
                     ("master", *cfg.sites, "recorder"),
                     cfg.timing.deadline_fraction * cfg.run.dt_s * 1e3,
                     cfg.timing.max_consecutive_misses, config_hash, cfg.run.pace)


def _num(x: float) -> float | None:
    """JSON has no NaN: None instead."""
    return x if isinstance(x, int | float) and math.isfinite(x) else None


def chart_columns(lay: RunLayout) -> list[str]:
    """Names of a chart row's values, in order (``seq`` and ``t_s`` first)."""
    cols = ["seq", "t_s"]
    for s in lay.sites:
        n = s.name
        cols += [f"{n}.target_m", f"{n}.meas_m", f"{n}.error_m", f"{n}.force_raw_n",
                 f"{n}.force_corr_n", f"{n}.rtt_ms", f"{n}.misses"]
        if KINDS[s.kind].has_amd:
            cols += [f"{n}.amd_stroke_m"]
    cols += [f"story{j + 1}.drift_m" for j in range(lay.n_dof)]
    cols += [f"floor{j + 1}.abs_accel_mps2" for j in range(lay.n_dof)]
    cols += ["ground_accel_mps2", "rtt_max_ms", "misses", "flags"]
    return cols


@dataclass
class NodeView:
    """One node as the console sees it."""

    name: str
    alive: bool | None = None  # Zenoh liveliness (None: not known yet)
    state: str = ""  # Status.state (slaves), or the master's/recorder's known phase
    reason: str = ""
    host: str = ""
    pid: int = 0
    config_hash: str = ""
    insecure: bool | None = None
    protocol_version: int = 0
    info: dict = field(default_factory=dict)
    status: dict = field(default_factory=dict)  # the last Status (slaves)

    def to_json(self, config_hash: str) -> dict[str, Any]:
        return {"name": self.name, "alive": self.alive, "state": self.state,
                "reason": self.reason, "host": self.host, "pid": self.pid,
                "config_hash": self.config_hash,
                "hash_match": (self.config_hash == config_hash) if self.config_hash else None,
                "insecure": self.insecure, "protocol_version": self.protocol_version,
                "info": self.info, "status": self.status}


class ConsoleModel:
    """The console's state of one run. Thread-safe: ``ingest`` (the Zenoh receive thread)
    and the readers (HTTP threads) share one lock; readers get copies."""

    def __init__(self, layout: RunLayout, chart_hz: float = 50.0) -> None:
        if not chart_hz > 0:
            raise ValueError(f"chart_hz must be > 0, got {chart_hz}")
        self.layout = layout
        self.every = max(1, int(round(1.0 / (chart_hz * layout.dt_s))))
        self.columns = chart_columns(layout)
        self.rows: list[list[float | None]] = []
        self.events: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        self.changed = threading.Condition(self.lock)
        self.nodes = {n: NodeView(n) for n in layout.nodes}
        self.phase = "waiting"  # waiting | armed | running | completed | aborted
        self.end_reason = ""
        self.last_seq = 0
        self.steps_seen = 0
        self.rejected = 0
        self.limit_flags: dict[str, int] = {}  # site -> every limit flag it has raised
        self.summary: dict[str, Any] = {}
        self.recording: dict[str, Any] = {}  # path, figures (after the test)
        self.preflight: dict[str, Any] = {}  # latency pre-flight, free disk
        self.ground: dict[str, list[float]] = {}
        self.operator_actions: list[dict[str, Any]] = []
        self.quality: dict[str, dict[str, Any]] = {}  # site -> its last Quality (+ state)
        self.verdict = ""  # the run's verdict so far (the last Quality's), "" before any
        ns = len(layout.sites)
        self._site_i = {s.name: i for i, s in enumerate(layout.sites)}
        self._tables = [i for i, s in enumerate(layout.sites) if KINDS[s.kind].has_amd]
        self._target: list[tuple[int, float]] = [(-1, math.nan)] * ns
        self._fb: list[tuple[int, float, float, int]] = [(-1, math.nan, math.nan, 0)] * ns
        self._bucket_rtt = [-1] * ns
        self._bucket_miss = [0] * ns
        self._bucket_flags = 0
        self._stat_rtt_ns: list[list[int]] = [[] for _ in range(ns)]  # every rtt (summary)
        self._stat_miss = [0] * ns
        self._peak_drift = [0.0] * layout.n_dof
        self._peak_accel = [0.0] * layout.n_dof
        self._peak_stroke = [0.0] * ns

    # -- input -------------------------------------------------------------------------------
    def ingest(self, stream: str, payload: bytes, t_rx_ns: int = 0) -> None:
        """One message on ``rths/<run>/<stream>`` (wire bytes)."""
        try:
            m = decode(payload)
        except DecodeError:
            with self.lock:
                self.rejected += 1
            return
        with self.changed:
            self._ingest(stream, m, t_rx_ns)
            self.changed.notify_all()

    def _ingest(self, stream: str, m: list, t_rx_ns: int) -> None:
        tid = m[0]
        node, _, name = stream.partition("/")
        if tid == Bundle.TYPE_ID:
            # one or more steps, from seq m[2] on: each step's items end with its state.
            seq, every = m[2], self.every  # between chart rows only what folds into them:
            for key, t, data in m[4]:      # the state, a feedback's flags and AMD stroke
                state = key == "master/state"
                if not state and seq % every:
                    if key.endswith("/target"):
                        continue
                    if key.endswith("/feedback"):
                        self._feedback_flags(key.partition("/")[0], data)
                        continue
                try:
                    self._ingest(key, decode(data), t)
                except DecodeError:
                    self.rejected += 1
                if state:
                    seq += 1
        elif tid == State.TYPE_ID:
            self._state(to_dict(m))
        elif tid == Target.TYPE_ID:
            i = self._site_i.get(node)
            if i is not None:
                self._target[i] = (m[2], m[4])
        elif tid == Targets.TYPE_ID:
            vals = m[4]
            for i in range(len(self.layout.sites)):
                if 4 * i < len(vals):
                    self._target[i] = (m[2], vals[4 * i])
        elif tid == Feedback.TYPE_ID:
            self._feedback(node, m[_FB_SEQ], m[_FB_DISP], m[_FB_STROKE], m[_FB_FLAGS])
        elif tid == Control.TYPE_ID:
            self._control(node, to_dict(m))
        elif tid == Status.TYPE_ID:
            self._status(node, to_dict(m))
        elif tid == Hello.TYPE_ID:
            self._hello(node, to_dict(m))
        elif tid == Quality.TYPE_ID:
            self._quality(to_dict(m))
        elif tid == Operator.TYPE_ID:
            d = to_dict(m)
            self.operator_actions.append(d)
            self._event("operator", d["command"], f"{d['command']} by {d['who']} at "
                        f"{d['where']}" + (f": {d['reason']}" if d["reason"] else ""))

    def _event(self, kind: str, what: str, text: str, **extra: Any) -> None:
        self.events.append({"i": len(self.events), "kind": kind, "what": what, "text": text,
                            "seq": self.last_seq, "t_s": self.last_seq * self.layout.dt_s,
                            **extra})

    def _feedback_flags(self, node: str, data: bytes) -> None:
        """A feedback between chart rows: only its flags (limit events) and AMD stroke (the
        peak) count, read without validating every field (a full decode is 6 us a message;
        the console's ingest of a 500 Hz run stays a few % of a core)."""
        try:
            m = msgpack.unpackb(data, raw=False)
            ok = (type(m) is list and len(m) == _FB_LEN and m[0] == Feedback.TYPE_ID
                  and type(m[_FB_SEQ]) is int and type(m[_FB_FLAGS]) is int
                  and type(m[_FB_STROKE]) in (float, int) and math.isfinite(m[_FB_STROKE]))
        except Exception:
            ok = False
        if not ok:
            self.rejected += 1
            return
        self._feedback(node, m[_FB_SEQ], math.nan, float(m[_FB_STROKE]), m[_FB_FLAGS])

    def _feedback(self, node: str, seq: int, disp_m: float, stroke_m: float,
                  flags: int) -> None:
        i = self._site_i.get(node)
        if i is None:
            return
        self._fb[i] = (seq, disp_m, stroke_m, flags)
        self._peak_stroke[i] = max(self._peak_stroke[i], abs(stroke_m))
        lim = flags & FLAGS_LIMIT
        new = lim & ~self.limit_flags.get(node, 0)
        if new:
            self.limit_flags[node] = self.limit_flags.get(node, 0) | lim
            self._event("limit", node, f"{node}: {', '.join(flag_names(new))} at step "
                        f"{seq} (t = {seq * self.layout.dt_s:.3f} s)",
                        site=node, flags=flag_names(new), step=seq)

    def _state(self, d: dict) -> None:
        seq = d["seq"]
        lay = self.layout
        self.last_seq = seq
        self.steps_seen += 1
        if self.phase in ("waiting", "armed"):
            self.phase = "running"
        ns = len(lay.sites)
        for i in range(ns):
            r = d["rtt_ns"][i] if i < len(d["rtt_ns"]) else -1
            if r < 0:
                self._bucket_miss[i] += 1
                self._stat_miss[i] += 1
            else:
                self._stat_rtt_ns[i].append(r)
                if r > self._bucket_rtt[i]:
                    self._bucket_rtt[i] = r
        self._bucket_flags |= d["flags"]
        x = d["disp_m"]
        drift = [x[j] - (x[j - 1] if j else 0.0) for j in range(len(x))]
        for j in range(min(len(drift), lay.n_dof)):
            self._peak_drift[j] = max(self._peak_drift[j], abs(drift[j]))
            self._peak_accel[j] = max(self._peak_accel[j], abs(d["abs_accel_mps2"][j]))
        if seq % self.every:
            return
        row: list[float | None] = [seq, seq * lay.dt_s]
        for i, s in enumerate(lay.sites):
            ts, tv = self._target[i]
            fs, fv, stroke, fflags = self._fb[i]
            tv = tv if ts == seq else math.nan
            fv = fv if fs == seq else math.nan
            self._bucket_flags |= fflags if fs == seq else 0
            r = self._bucket_rtt[i]
            row += [tv, fv, fv - tv, _at(d["force_meas_n"], i), _at(d["force_corr_n"], i),
                    r * 1e-6 if r >= 0 else math.nan, self._bucket_miss[i]]
            if KINDS[s.kind].has_amd:
                row.append(stroke if fs == seq else math.nan)
        row += [drift[j] if j < len(drift) else math.nan for j in range(lay.n_dof)]
        row += [_at(d["abs_accel_mps2"], j) for j in range(lay.n_dof)]
        rtts = [r for r in self._bucket_rtt if r >= 0]
        row += [d["ground_accel_mps2"], max(rtts) * 1e-6 if rtts else math.nan,
                sum(self._bucket_miss), self._bucket_flags]
        self.rows.append([_num(v) for v in row])
        self._bucket_rtt = [-1] * ns
        self._bucket_miss = [0] * ns
        self._bucket_flags = 0

    def _control(self, node: str, d: dict) -> None:
        cmd = d["command"]
        if node != "master":
            if cmd == "arm" and self.phase == "waiting":
                self.phase = "armed"
                self._event("lifecycle", "arm", "armed by the master")
            return
        if cmd == "start":
            self.phase = "running"
            self._event("lifecycle", "start", "test started")
        elif cmd in ("end", "abort"):
            self.phase = "completed" if cmd == "end" else "aborted"
            self.end_reason = d["reason"]
            self._event("lifecycle", cmd, "test completed" if cmd == "end"
                        else f"test aborted: {d['reason']}")
            self.summary = self._summary()

    def _quality(self, d: dict) -> None:
        """One site's monitors (``Quality``, the master's ~10 Hz per site): the panel's row,
        an event each time the site's state (pass/warn/fail) or the run's verdict turns."""
        site = d["site"]
        if site not in self._site_i:
            self.rejected += 1  # a site this run does not have
            return
        old = self.quality.get(site)
        if old is not None and d["seq"] < old["seq"]:
            return  # an older sample arriving late: keep the newest
        q = {k: d[k] for k in QUALITY_FIELDS}
        q["state"] = quality_state(d["worst"])
        q["colour"] = QUALITY_COLOURS[q["state"]]
        q["crossed_list"] = [c for c in d["crossed"].split(",") if c]
        self.quality[site] = q
        if old is None or old["state"] != q["state"] or old["crossed"] != q["crossed"]:
            if old is not None or q["state"] != "pass":
                self._event("quality", site, f"{site}: {q['state']}" + (
                    f" ({', '.join(q['crossed_list'])})" if q["crossed_list"] else "")
                    + f" at step {d['seq']}", site=site, state=q["state"], step=d["seq"])
        if d["verdict"] != self.verdict:
            if self.verdict or d["verdict"] != "valid":
                self._event("verdict", d["verdict"], f"verdict so far: {d['verdict']}",
                            step=d["seq"])
            self.verdict = d["verdict"]

    def quality_view(self) -> dict[str, Any]:
        """The live quality panel: per site its monitors, state and colour; the verdict so far
        (``""`` before the first Quality) with its state and colour. Caller holds the lock."""
        v = self.verdict
        st = VERDICT_STATE.get(v, "")
        return {"verdict": v, "state": st, "colour": QUALITY_COLOURS.get(st, ""),
                "sites": {n: dict(q) for n, q in self.quality.items()}}

    def _status(self, node: str, d: dict) -> None:
        v = self.nodes.get(node)
        if v is None:
            return
        if v.state != d["state"]:
            self._event("status", node, f"{node}: {d['state']}"
                        + (f" ({d['reason']})" if d["reason"] else ""))
        v.state, v.reason = d["state"], d["reason"]
        if d["state"] == "armed" and self.phase == "waiting":  # a live console sees no arm
            self.phase = "armed"                               # Control (a slave's key)
            self._event("lifecycle", "arm", f"armed ({node} says so)")
        v.insecure = d["insecure"]
        v.status = {k: d[k] for k in ("seq", "executed", "dropped", "refused", "late",
                                       "dropped_nonce", "flags")}

    def _hello(self, node: str, d: dict) -> None:
        v = self.nodes.get(node)
        if v is None:
            return
        v.host, v.pid, v.config_hash, v.insecure = d["host"], d["pid"], d["config_hash"], \
            d["insecure"]
        v.protocol_version = d["protocol_version"]
        try:
            info = json.loads(d["info"])
        except ValueError:
            info = {}
        v.info = info if isinstance(info, dict) else {}
        if node != "master" and node not in self._site_i and "state" in v.info:
            v.state = str(v.info["state"])
        if node == "recorder" and v.info.get("path"):
            self.recording.setdefault("path", str(v.info["path"]))

    def hello(self, node: str, payload: bytes) -> None:
        """A node's answer to the console's hello query."""
        self.ingest(f"{node}/hello", payload)

    def liveliness(self, node: str, alive: bool) -> None:
        with self.changed:
            v = self.nodes.get(node)
            if v is None:
                return
            if v.alive and not alive:
                self._event("liveliness", node, f"{node}: liveliness lost")
            v.alive = alive
            self.changed.notify_all()

    # -- output ------------------------------------------------------------------------------
    def _summary(self) -> dict[str, Any]:
        import numpy as np

        lat = {}
        for i, s in enumerate(self.layout.sites):
            r = np.asarray(self._stat_rtt_ns[i], dtype=float) * 1e-6
            lat[s.name] = {"p50_ms": _num(float(np.percentile(r, 50))) if r.size else None,
                           "p99_ms": _num(float(np.percentile(r, 99))) if r.size else None,
                           "max_ms": _num(float(r.max())) if r.size else None,
                           "misses": self._stat_miss[i]}
        return {"status": self.phase, "reason": self.end_reason, "steps": self.last_seq,
                "t_s": self.last_seq * self.layout.dt_s,
                "peak_drift_m": self._peak_drift, "peak_abs_accel_mps2": self._peak_accel,
                "peak_amd_stroke_m": {self.layout.sites[i].name: self._peak_stroke[i]
                                      for i in self._tables},
                "latency": lat, "deadline_ms": self.layout.deadline_ms,
                "verdict": self.verdict,  # the last Quality's ("" if the master sent none)
                "limit_flags": {k: flag_names(v) for k, v in self.limit_flags.items()}}

    def snapshot(self) -> dict[str, Any]:
        """Everything but the chart rows and events (small; the page polls it)."""
        lay = self.layout
        with self.lock:
            left = max(0, lay.n_steps - self.last_seq) * lay.dt_s if lay.n_steps else None
            return {"layout": lay.to_json(), "phase": self.phase, "end_reason": self.end_reason,
                    "seq": self.last_seq, "t_s": self.last_seq * lay.dt_s, "time_left_s": left,
                    "steps_seen": self.steps_seen, "rows": len(self.rows),
                    "events": len(self.events), "rejected": self.rejected,
                    "every": self.every, "chart_hz": 1.0 / (self.every * lay.dt_s),
                    "nodes": [v.to_json(lay.config_hash) for v in self.nodes.values()],
                    "limit_flags": {k: flag_names(v) for k, v in self.limit_flags.items()},
                    "summary": self.summary, "recording": dict(self.recording),
                    "preflight": dict(self.preflight),
                    "operator_actions": list(self.operator_actions),
                    "quality": self.quality_view()}

    def rows_since(self, cursor: int) -> tuple[int, list[list[float | None]]]:
        with self.lock:
            return len(self.rows), self.rows[cursor:]

    def events_since(self, cursor: int) -> tuple[int, list[dict[str, Any]]]:
        with self.lock:
            return len(self.events), self.events[cursor:]

    def wait_change(self, timeout_s: float) -> None:
        with self.changed:
            self.changed.wait(timeout_s)

    def set_ground(self, t_s: Iterable[float], accel_mps2: Iterable[float],
                   max_points: int = 2000) -> None:
        """The processed ground motion to plot (decimated to at most ``max_points``)."""
        t, a = list(t_s), list(accel_mps2)
        step = max(1, math.ceil(len(t) / max_points))
        with self.lock:
            self.ground = {"t_s": t[::step], "accel_mps2": a[::step]}

    def set_info(self, *, preflight: dict | None = None, recording: dict | None = None,
                 summary: dict | None = None) -> None:
        with self.changed:
            if preflight:
                self.preflight.update(preflight)
            if recording:
                self.recording.update(recording)
            if summary:
                self.summary.update(summary)
            self.changed.notify_all()


def _at(v: list, i: int) -> float:
    return v[i] if i < len(v) else math.nan
