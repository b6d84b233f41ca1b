"""``rths info FILE [--json]``: what a recording holds, without anything but the file.

Status: ``completed`` only when the file holds the recorder's ``receipt`` (written at the
master's receipt query: the master's sent counts and the recorder's written counts per topic)
with nothing missing and the test's ``summary`` (also stored then) says completed; a receipt
with messages missing is ``incomplete`` (the reason names them); an aborted test is
``aborted`` with its reason; no receipt (the recorder never confirmed: master or recorder
killed, file truncated) is ``incomplete``. An ``end`` Control in the stream is not enough
(anyone can publish one). The pace is the master's (``run`` metadata, rewritten at the
receipt). Steps = the
last step of the state stream; simulated duration = steps·Δt; wall duration = the span of
the log (receive) times. Per channel: message count, rate over the wall duration, and the
messages lost, counted from the gaps in the step sequence (MCAP ``sequence`` = seq).
Works on exports too (it then says so); JSON-encoded messages are decoded as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgpack

from protocol.codec import DecodeError, decode, to_dict
from recordings.mcap_format import EXPORT_METADATA
from recordings.mcap_reader import read_attachments, read_messages, read_metadata
from recordings.mcap_summary import info
from recordings.streams import is_step_type, stream_of
from rths_core.units import Units, parse_units

__all__ = ["format_run_info", "run_info"]


def _control(payload: bytes, encoding: str) -> tuple[str, str] | None:
    try:
        if encoding == "json":
            d = json.loads(payload)
            return d.get("command", ""), d.get("reason", "")
        obj = msgpack.unpackb(payload, raw=False)
        return obj[4], obj[5]
    except (ValueError, TypeError, IndexError, KeyError, AttributeError,
            msgpack.UnpackException):  # not a readable control: not one to describe
        return None


def _fields(payload: bytes, encoding: str) -> dict[str, Any] | None:
    """A message's fields by name (msgpack wire or a JSON export), None if it does not
    decode."""
    try:
        if encoding == "json":
            d = json.loads(payload)
            return d if isinstance(d, dict) else None
        return to_dict(decode(payload))
    except (DecodeError, ValueError):
        return None


def _link_rows(samples: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """Per site, from its ``LinkStats`` (the delay-tolerant link over time): the last
    sample's forward and return lag p50 / p99.9 and loss, the buffer's counts, the largest
    feedback age of the run against the assumed one [ms]."""
    rows = {}
    for site, ls in samples.items():
        last = ls[-1]
        rows[site] = {
            "samples": len(ls),
            **{f"{d}_lag_{q}_ms": last[f"{w}_lag_{q}_ns"] * 1e-6
               for d, w in (("forward", "fwd"), ("return", "ret")) for q in ("p50", "p999")},
            "forward_loss": last["fwd_loss"], "return_loss": last["ret_loss"],
            "age_max_ms": max(x["age_max_ns"] for x in ls) * 1e-6,
            "age_assumed_ms": last["age_assumed_ns"] * 1e-6,
            **{k: last[k] for k in ("bridged", "held", "skipped", "late")}}
    return rows


def _scan(path: Path, encodings: dict[str, str], quality: dict | None = None
          ) -> tuple[dict, str, str, str, dict]:
    """Per (topic, type): count, first/last log time, step seqs; the master's last control
    (``end`` or ``abort`` with its reason); the run id of the first topic; per site its
    ``LinkStats`` (delay-tolerant coupling); into ``quality`` per site its last ``Quality``
    (the integrity monitors, issue 21)."""
    quality = {} if quality is None else quality
    per: dict[tuple[str, str], dict[str, Any]] = {}
    links: dict[str, list[dict[str, Any]]] = {}
    last_control = reason = run_id = ""
    for m in read_messages(path):
        c = per.setdefault((m.topic, m.msg_type), {"count": 0, "first_log_ns": m.log_time_ns,
                                                    "seqs": set()})
        c["count"] += 1
        c["last_log_ns"] = m.log_time_ns
        if is_step_type(m.msg_type):
            c["seqs"].add(m.sequence)
        if m.msg_type == "Control" and m.topic.endswith("/master/state"):
            ctl = _control(m.payload, encodings.get(m.topic, "msgpack"))
            if ctl and ctl[0] == "end":
                last_control, reason = "end", ""
            elif ctl and ctl[0] == "abort":
                last_control, reason = "abort", ctl[1]
        elif m.msg_type in ("LinkStats", "Quality"):  # per site over time; Quality: the last
            d = _fields(m.payload, encodings.get(m.topic, "msgpack"))
            if d is not None and isinstance(d.get("site"), str):
                if m.msg_type == "Quality":
                    quality[d["site"]] = d
                else:
                    links.setdefault(d["site"], []).append(d)
        run_id = run_id or stream_of(m.topic)[0]
    return per, last_control, reason, run_id, links


def _channels(per: dict[tuple[str, str], dict[str, Any]], encodings: dict[str, str],
              wall_s: float) -> list[dict]:
    """One row per (topic, type), with first/last seq and the gaps (``lost``) of step types."""
    channels = []
    for (topic, msg_type), c in sorted(per.items()):
        seqs = c.pop("seqs")
        row = {"topic": topic, "stream": stream_of(topic)[1], "type": msg_type,
               "encoding": encodings.get(topic, ""), "count": c["count"],
               "rate_hz": c["count"] / wall_s if wall_s > 0 else 0.0}
        if seqs:
            row.update(first_seq=min(seqs), last_seq=max(seqs),
                       lost=max(seqs) - min(seqs) + 1 - len(seqs))
        channels.append(row)
    return channels


def run_info(path: Path | str) -> dict[str, Any]:
    """Everything ``rths info`` shows, as a JSON-ready dict (keys documented in the README)."""
    path = Path(path)
    rec = info(path)
    meta = read_metadata(path)
    cfg = json.loads(meta.get("config", {}).get("json", "{}"))
    run = meta.get("run", {})
    dt_s = float(run.get("dt_s") or cfg.get("run", {}).get("dt_s", 0.0) or 0.0)
    encodings = {t.topic: t.message_encoding for t in rec.topics.values()}
    quality: dict[str, dict[str, Any]] = {}
    per, last_control, reason, first_run, links = _scan(path, encodings, quality)
    run_id = run.get("run_id", "") or first_run
    wall_s = rec.duration_s
    channels = _channels(per, encodings, wall_s)
    receipt = _receipt(meta)
    for ch in channels:  # a gap no slave answered (the master says so) is not lost here
        una = (receipt or {}).get("unanswered", {}).get(ch["stream"], 0)
        if una and "lost" in ch and ch["type"] == "Feedback":
            ch["unanswered"] = min(una, ch["lost"])
            ch["lost"] -= ch["unanswered"]
    state = [ch for ch in channels if ch["stream"] == "master/state" and "last_seq" in ch]
    steps = state[0]["last_seq"] if state else 0
    sites = json.loads(run["sites"]) if "sites" in run else {
        n: n for n in sorted({ch["stream"].split("/")[0] for ch in channels
                              if ch["stream"].endswith("/feedback")})}
    gm = cfg.get("ground_motion", {})
    export = meta.get(EXPORT_METADATA)
    summary = _json(meta.get("summary", {}).get("json"))
    status, reason = _status(receipt, summary, last_control, reason)
    return {
        "file": str(path), "size_bytes": rec.size_bytes,
        "native": export is None and set(encodings.values()) <= {"msgpack"},
        "export": export, "run_id": run_id, "name": run.get("name", cfg.get("run", {}).get(
            "name", "")), "pace": run.get("pace", ""), "security": run.get("security", ""),
        "status": status, "abort_reason": reason, "steps": steps, "dt_s": dt_s,
        "sim_duration_s": steps * dt_s, "wall_duration_s": wall_s,
        "record": run.get("record", gm.get("record", "")),
        "scale": float(run.get("scale") or gm.get("scale", 0.0) or 0.0),
        "amd_control": cfg.get("amd_control", {}).get("enabled"),
        "sites": sites, "messages": rec.message_count,
        # gaps inside the file, plus what the master sent that never reached it (the tail)
        "lost": sum(ch.get("lost", 0) for ch in channels) + (
            sum(receipt["missing"].values()) if receipt else 0),
        "channels": channels, "config_hash": meta.get("config", {}).get("hash", ""),
        "versions": meta.get("versions", {}), "host": meta.get("host", {}),
        "attachments": [{"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
                        for a in read_attachments(path).values()],
        "receipt": receipt, "limit_trips": (summary or {}).get("limit_trips", []),
        "link": _link_rows(links),
        "verdict": verdict_of(summary, quality),
        "slice": meta.get("slice"),  # a slice (rths slice): its source and window
        "peaks": {k: summary[k] for k in PEAKS if isinstance(summary, dict) and k in summary},
    }


def verdict_of(summary: dict | None, quality: dict[str, dict[str, Any]]) -> dict | None:
    """The test's verdict from its recording: the summary's ``verdict`` section (stored with
    the receipt), else the last ``Quality`` per site (an aborted or unconfirmed run's file),
    else None (a recording from before the monitors)."""
    v = (summary or {}).get("verdict")
    if isinstance(v, dict) and "verdict" in v:
        return {"verdict": v["verdict"], "reason": v.get("reason", ""),
                "deciding": v.get("deciding", []), "source": "summary",
                "judged_steps": v.get("judged_steps"), "criteria": v.get("criteria", [])}
    if not quality:
        return None
    last = max(quality.values(), key=lambda q: q.get("seq", 0))
    crossed = [c for c in str(last.get("crossed") or "").split(",") if c]
    return {"verdict": last.get("verdict", ""), "reason": ", ".join(crossed) or
            "every criterion passes", "deciding": crossed, "source": "quality",
            "judged_steps": last.get("seq"), "criteria": []}


# the test's peaks the master's summary stores (SI): key -> (label, rths_core.units quantity)
PEAKS = {"peak_drift_m": ("drift", "disp"), "peak_abs_floor_accel_mps2": ("abs. floor accel.",
                                                                          "accel"),
         "peak_specimen_force_n": ("specimen force", "force"),
         "peak_amd_stroke_m": ("AMD stroke", "disp")}


def _json(text: str | None) -> Any:
    try:
        return json.loads(text) if text else None
    except ValueError:
        return None


def _receipt(meta: dict[str, dict[str, str]]) -> dict[str, Any] | None:
    """The recorder's receipt (sent, written, missing per topic), or None."""
    r = meta.get("receipt")
    if not r:
        return None
    sent = _json(r.get("sent")) or {}
    written = _json(r.get("written")) or {}
    missing = {t: n - written.get(t, 0) for t, n in sent.items() if n > written.get(t, 0)}
    unanswered = _json(r.get("unanswered")) or {}  # seqs no slave answered (delay-tolerant)
    return {"sent": sent, "written": written, "missing": missing, "unanswered": unanswered}


def _status(receipt: dict | None, summary: dict | None, last_control: str,
            reason: str) -> tuple[str, str]:
    """(status, reason) of a recording; see the module docstring."""
    test = (summary or {}).get("status") or {"end": "completed", "abort": "aborted"}.get(
        last_control, "")
    why = (summary or {}).get("abort_reason") or reason or ""
    if receipt is None:
        if test == "aborted":
            return "aborted", why
        return "incomplete", ("no receipt of the recorder: the recording was never confirmed "
                              "complete (master or recorder stopped before the end?)")
    if receipt["missing"]:
        text = ", ".join(f"{n:,} {t}" for t, n in sorted(receipt["missing"].items()))
        return "incomplete", f"recording incomplete: {text} missing"
    if test == "completed":
        return "completed", ""
    return (test or "incomplete"), why


def format_run_info(d: dict[str, Any], units: Units | str = "lab") -> str:
    """Human-readable text of :func:`run_info`, quantities in ``units`` (default lab)."""
    u = parse_units(units)
    status = d["status"] + (f" ({d['abort_reason']})" if d["abort_reason"] else "")
    if d.get("limit_trips"):
        status += " — " + "; ".join(t["text"] for t in d["limit_trips"])
    v = d["versions"] or {k: d["host"][k] for k in ("python", "zenoh", "mcap") if k in
                          d["host"]}
    kind = "" if d["native"] else f"  [export: {(d['export'] or {}).get('format', 'json')}]"
    rows = [
        ("File", f"{d['file']} ({d['size_bytes'] / 1024:.1f} KiB){kind}"),
        ("Run", f"{d['run_id']} ({d['name']}, pace {d['pace'] or '?'}"
                + (f", {d['security']}" if d.get("security") else "") + ")"),
        ("Status", status),
        ("Verdict", _verdict_text(d.get("verdict"))),
        ("Steps", f"{d['steps']} x {u.fmt(d['dt_s'], 'time')}"),
        ("Duration", f"{u.show(d['sim_duration_s'], 't'):.3f} {u.text('t')} simulated, "
                     f"{u.show(d['wall_duration_s'], 't'):.3f} {u.text('t')} wall"),
        *((("Peaks", ("of the whole test: " if d.get("slice") else "")
             + ", ".join(f"{PEAKS[k][0]} {u.fmt(v, PEAKS[k][1])}"
                         for k, v in d["peaks"].items())),) if d.get("peaks") else ()),
        ("Record", f"{d['record']} x {d['scale']:g}"
                   + ("" if d["amd_control"] is None else
                      f", AMD control {'on' if d['amd_control'] else 'off'}")),
        ("Sites", ", ".join(f"{n} ({k})" for n, k in d["sites"].items()) or "-"),
        ("Messages", f"{d['messages']} ({d['lost']} lost{_unanswered_text(d)})"),
        *((("Slice", slice_text(d["slice"])),) if d.get("slice") else ()),
        ("Receipt", ("of the whole test: " if d.get("slice") else "")
         + _receipt_text(d.get("receipt"))),
        ("Versions", ", ".join(f"{k} {x}" for k, x in v.items() if x) or "-"),
        ("Attachments", ", ".join(f"{a['name']} ({a['bytes']} B)" for a in d["attachments"])
         or "-"),
    ]
    width = max(len(k) for k, _ in rows) + 2
    lines = [f"{k + ':':<{width}}{x}" for k, x in rows]
    # afap runs as fast as it can: a channel's rate is over the wall time, not the step rate
    head = ("stream", "type", "count", "wall rate [Hz]" if d["pace"] == "afap" else "rate [Hz]",
            "seq", "lost")
    table = [(c["stream"], c["type"], str(c["count"]), f"{c['rate_hz']:.1f}",
              f"{c['first_seq']}..{c['last_seq']}" if "last_seq" in c else "-",
              str(c.get("lost", "-"))) for c in d["channels"]]
    lines.append("Channels:")
    lines += _table(head, table, 2)
    if d.get("link"):
        lines.append("Link (delay-tolerant; lag above the fastest delay, at the end):")
        tu = u.text("time")

        def ms(v: float) -> float:
            return u.show(v, "time", "ms")
        head = ("site", f"fwd lag p50/p99.9 [{tu}]", f"ret lag p50/p99.9 [{tu}]",
                "loss fwd/ret", f"age max/assumed [{tu}]", "bridged/held/skipped/late")
        table = [(site, f"{ms(r['forward_lag_p50_ms']):.4g} / {ms(r['forward_lag_p999_ms']):.4g}",
                  f"{ms(r['return_lag_p50_ms']):.4g} / {ms(r['return_lag_p999_ms']):.4g}",
                  f"{r['forward_loss']:.2%} / {r['return_loss']:.2%}",
                  f"{ms(r['age_max_ms']):g} / {ms(r['age_assumed_ms']):g}",
                  f"{r['bridged']}/{r['held']}/{r['skipped']}/{r['late']}")
                 for site, r in d["link"].items()]
        lines += _table(head, table, 1)
    return "\n".join(lines)


def _verdict_text(v: dict | None) -> str:
    if not v:
        return "- (no integrity monitors in this recording)"
    why = "" if v["verdict"] == "valid" else f" — {v['reason']}"
    return f"{v['verdict'].upper()}{why}" + (" (from the last Quality samples)"
                                             if v.get("source") == "quality" else "")


def slice_text(d: dict[str, str]) -> str:
    """The ``Slice`` row: which steps of which recording (the ``slice`` metadata record)."""
    n = int(d.get("prefix_steps", "0"))
    return (f"steps {d.get('first_seq')}..{d.get('last_seq')} ({d.get('window')}) of "
            f"{d.get('source')}" + (f"; the {n} steps before it attached for replay" if n else ""))


def _unanswered_text(d: dict[str, Any]) -> str:
    n = sum(c.get("unanswered", 0) for c in d["channels"])
    return (f"; {n} steps no slave answered: skipped behind a stall of a delay-tolerant slave"
            if n else "")


def _table(head: tuple[str, ...], rows: list[tuple[str, ...]], left: int) -> list[str]:
    """Aligned lines: the first ``left`` columns to the left, the others to the right."""
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
    return ["  " + "  ".join(c.ljust(w) if i < left else c.rjust(w)
                             for i, (c, w) in enumerate(zip(r, widths, strict=True)))
            for r in (head, *rows)]


def _receipt_text(r: dict[str, Any] | None) -> str:
    if r is None:
        return "none (the recording was never confirmed complete)"
    if r["missing"]:
        return ("incomplete: " + ", ".join(f"{n:,} {t}" for t, n in sorted(r["missing"].items()))
                + " missing")
    return f"every message the master sent is here ({sum(r['sent'].values()):,})"
