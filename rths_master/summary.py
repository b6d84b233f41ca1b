"""The run summary (the JSON contract scripts rely on) from the master's per-step records."""

from __future__ import annotations

import logging

import numpy as np

from rths_core.config import Config
from rths_core.metrics import delay_xcorr, tracking_errors
from rths_master.core import StepRecord
from rths_master.kinds import ABORT_FLAGS, KINDS, abs_peak, kind_of, limit_names
from rths_master.summary_model import SummaryError, checked

_log = logging.getLogger(__name__)


def budget_ms(cfg: Config) -> float:
    """A step's latency budget [ms]: its feedback deadline, ``deadline_fraction`` * dt."""
    return cfg.timing.deadline_fraction * cfg.run.dt_s * 1e3


def tracking(desired_m: np.ndarray, measured_m: np.ndarray, dt_s: float) -> dict:
    """J1 [mm], J2, J3 and the cross-correlation delay [s] of measured vs desired."""
    if len(desired_m) < 10 or not np.any(desired_m):
        return {"J1_mm": 0.0, "J2": 0.0, "J3": 0.0, "delay_s": 0.0}
    j = tracking_errors(desired_m, measured_m)
    return {"J1_mm": float(j["J1"] * 1e3), "J2": float(j["J2"]), "J3": float(j["J3"]),
            "delay_s": float(delay_xcorr(desired_m, measured_m, dt_s))}


def latency(rtt_ns: np.ndarray, misses: int, budget_ms: float) -> dict:
    """RTT percentiles over steps where every site answered (the step's slowest exchange);
    ``over_budget``: steps whose round trip exceeded ``budget_ms`` (the step's deadline)."""
    ok = (rtt_ns >= 0).all(axis=0)
    r = rtt_ns.max(axis=0)[ok] * 1e-6 if rtt_ns.size else np.zeros(0)
    if r.size == 0:
        p = {"rtt_p50_ms": 0.0, "rtt_p99_ms": 0.0, "rtt_p999_ms": 0.0, "rtt_max_ms": 0.0}
    else:
        p = {"rtt_p50_ms": float(np.percentile(r, 50)), "rtt_p99_ms": float(np.percentile(r, 99)),
             "rtt_p999_ms": float(np.percentile(r, 99.9)), "rtt_max_ms": float(r.max())}
    return {"budget_ms": budget_ms, **p, "deadline_misses": int(misses),
            "over_budget": int((r > budget_ms).sum())}


def story_drifts(x: np.ndarray, stories: list[tuple[int, int]]) -> np.ndarray:
    """Story drifts (rows = steps, one column per story) of floor displacements ``x``."""
    d = np.zeros((x.shape[0], len(stories)))
    for j, (below, above) in enumerate(stories):
        d[:, j] = x[:, above] - (x[:, below] if below >= 0 else 0.0)
    return d


def build_summary(cfg: Config, rec: StepRecord, *, pace: str, status: str, steps: int,
                  abort_reason: str | None = None, rtt_ns: np.ndarray | None = None,
                  misses: int = 0, wall_s: float = 0.0,
                  stories: list[tuple[int, int]] | None = None,
                  amd_limit_tripped_step: int | None = None, **sections) -> dict:
    """The summary of a run from its ``StepRecord`` (rows 0..``steps``), the one builder every
    driver uses (in-process, ``rths simulate``, ``rths master``, ``rths run``): the JSON keys
    of ``rths_master.summary_model.RunSummary``, validated by it (a key it does not know in
    a closed row, a missing or mistyped one: a bug, logged and named in the returned dict's
    ``summary_schema_error``, the summary kept untyped rather than lost at the end of a test).
    Keys of the one-story paper case stay as they were; ``per_story`` and ``tracking.<site>``
    cover any model. ``rtt_ns`` (sites x steps, -1 = miss) gives the ``latency`` section, ``misses``
    its deadline misses; ``wall_s`` [s] the realtime factor; the named optional ``sections``
    are added by ``with_sections``."""
    n = steps + 1
    dt = cfg.run.dt_s
    x = rec.x[:n]
    stories = stories if stories is not None else [(i - 1, i) for i in range(x.shape[1])]
    drift = story_drifts(x, stories)
    a_abs = rec.a_abs[:n]
    s: dict = {
        "status": status,
        "abort_reason": abort_reason,
        "steps": int(steps),
        "dt_s": dt,
        "pace": pace,
        "case": cfg.run.name,
        "record": cfg.ground_motion.record,
        "scale": cfg.ground_motion.scale,
        "amd_control": cfg.amd_control.enabled,
        "force_correction": cfg.force_correction.kind,
        "sites": {name: cfg.sites[name].kind for name in rec.sites},
        "peak_drift_m": abs_peak(drift),
        # the story of that peak (1 = the lowest), so a multi-story peak names its story
        "peak_drift_story": (int(np.abs(drift).max(axis=0).argmax()) + 1 if drift.size
                             else 1),
        # the simulated time the steps cover: it starts with the lead-in at rest
        # (ground_motion.pad_s), then the record (run.duration_s counts from the lead-in too)
        "simulated_s": steps * dt,
        "lead_in_s": cfg.ground_motion.pad_s,
        "peak_abs_floor_accel_mps2": abs_peak(a_abs),
        **{k.peak_key: max((abs_peak(rec.fb(x, k.peak_field)[:n]) for x in rec.sites
                            if kind_of(cfg.sites[x]) is k), default=0.0)
           for k in KINDS.values()},
        "per_story": [{"story": j + 1, "peak_drift_m": abs_peak(drift[:, j]),
                       "peak_abs_floor_accel_mps2": abs_peak(a_abs[:, stories[j][1]])}
                      for j in range(len(stories))],
        "tracking": {name: tracking(rec.tgt(name, "disp_m")[1:n], rec.fb(name, "disp_m")[1:n],
                                    dt) for name in rec.sites},
        "wall_s": wall_s,
        "realtime_factor": (steps * dt / wall_s) if wall_s > 0 else 0.0,
    }
    s["limit_trips"] = limit_trips(cfg, rec, steps)
    s["amd_limit_tripped_step"] = amd_limit_tripped_step
    if rtt_ns is not None:
        s["latency"] = latency(rtt_ns[:, 1:n], misses, budget_ms(cfg))
    s = with_sections(s, **sections)
    try:
        return checked(s)
    except SummaryError as exc:  # a builder/model mismatch (a bug): never lose a finished
        # test's summary for it; the untyped dict, the problem named in it and in the log
        _log.error("the run summary does not match its schema (%s): written untyped", exc)
        return {**s, "summary_schema_error": str(exc)}


# the summary's named optional sections: nested under their name, or (``TOP_LEVEL``) keys of
# the summary itself
SECTIONS = ("latency", "recording", "security", "master", "run", "link", "verdict")
TOP_LEVEL = ("master", "run")


def with_sections(summary: dict, **sections: dict | None) -> dict:
    """Add named sections to ``summary`` (in place; returned): ``latency`` (merged into the
    latency section: the master's per-slave figures, counts), ``recording`` (path, messages,
    lost, the receipt), ``security``, ``master`` (the Zenoh master's own counts: late
    targets, rejected messages, abort acks, dead nodes) and ``run`` (run id, run dir, exit
    codes) as top-level keys, ``link`` (the delay-tolerant coupling's per-site figures; its
    ``tracking`` replaces the sites' tracking, measured against each feedback's own seq),
    ``verdict`` (the integrity monitors judged by ``[acceptance]``: ``rths_master.quality``).
    None leaves a section as it is; an unknown name is an error."""
    for name, sec in sections.items():
        if name not in SECTIONS:
            raise ValueError(f"unknown summary section {name!r} (known: {', '.join(SECTIONS)})")
        if sec is None:
            continue
        if name in TOP_LEVEL:
            summary.update(sec)
        elif name == "latency":
            summary.setdefault("latency", {}).update(sec)
        elif name == "link":  # the delay-tolerant coupling: its tracking is by feedback seq
            sec = dict(sec)
            summary.setdefault("tracking", {}).update(sec.pop("tracking", {}))
            summary["link"] = sec
        else:
            summary[name] = sec
    return summary


def no_latency(cfg: Config) -> dict:
    """The latency section of a run without a network (in-process, ``rths simulate``)."""
    return latency(np.zeros((0, 0), dtype=np.int64), 0, budget_ms(cfg))


def limit_trips(cfg: Config, rec: StepRecord, steps: int) -> list[dict]:
    """Every limit a site reported in steps 1..``steps`` (first step, what, text): the AMD
    limit sensor / stopper of a table (with the peak stroke [m]) and any site's limit flags
    (``protocol.messages.FLAGS_LIMIT``)."""
    out: list[dict] = []
    n = steps + 1
    dt = cfg.run.dt_s
    for name in rec.sites:
        fl = rec.fb(name, "flags")[1:n].astype(np.int64)
        site = cfg.sites[name]
        out += kind_of(site).limit_trips(name, site, fl, rec, n, dt)
        hit = np.flatnonzero(fl & ABORT_FLAGS)
        if hit.size:
            k = int(hit[0]) + 1
            names = limit_names(int(np.bitwise_or.reduce(fl[hit])))
            out.append({"site": name, "what": names, "step": k, "t_s": k * dt,
                        "text": f"{name} at its limits ({names}) from step {k} (t = "
                                f"{k * dt:.3f} s)"})
    return out


def recording_receipt(sent: dict[str, int], reply: dict | None, waited_s: float,
                      timeout_s: float) -> dict:
    """The summary's ``recording`` section from the recorder's receipt ``reply`` (None: no
    answer): ``sent``/``written``/``missing`` per topic, ``lost`` = messages sent but not
    written (plus gaps inside the file), ``confirmed`` (written == sent, file closed and
    fsynced, no error) and ``error``. Without an answer nothing is known of the file:
    ``written``, ``lost`` and ``messages`` are None, ``unconfirmed`` = what was sent."""
    if reply is None:  # what the file holds is not known here: unknown, never 0 or "all lost"
        ended = (f"no answer within {timeout_s:g} s" if waited_s >= timeout_s - 0.5 else
                 f"no answer: the receipt query ended after {waited_s:.1f} s of the "
                 f"{timeout_s:g} s allowed, no recorder serving it")
        return {"confirmed": False, "sent": sent, "written": None, "missing": {},
                "unconfirmed": dict(sent), "lost": None, "messages": None,
                "error": f"the recorder did not confirm the recording ({ended}); what its "
                         "file holds is unknown here (rths info FILE; rths recover FILE OUT "
                         "if it was not closed)",
                "confirm_wait_s": waited_s}
    written = {str(k): int(v) for k, v in (reply.get("written") or {}).items()}
    missing = {t: n - written.get(t, 0) for t, n in sent.items() if n > written.get(t, 0)}
    err = str(reply.get("error") or "")
    # lost = missing (sent, not written) + seq_gaps (holes in a stream's seqs inside the
    # file the master did not count as sent nor as unanswered): said apart, so "lost 1" beside
    # "missing {}" reads as what it is, not as a contradiction
    n_missing = sum(missing.values())
    lost = max(int(reply.get("lost") or 0), n_missing)
    sec = {"confirmed": not missing and not err, "sent": sent, "written": written,
           "missing": missing, "lost": lost, "seq_gaps": lost - n_missing,
           "unanswered": dict(reply.get("unanswered") or {}),
           "messages": int(reply.get("messages") or 0),
           "invalid": int(reply.get("invalid") or 0),
           "out_of_window": int(reply.get("out_of_window") or 0), "confirm_wait_s": waited_s}
    if reply.get("path"):
        sec["path"] = reply["path"]
    if err:
        sec["error"] = err
    return sec


def missing_text(missing: dict[str, int]) -> str:
    """e.g. ``1,731 master/state, 1,731 table/target missing``."""
    return ", ".join(f"{n:,} {t}" for t, n in sorted(missing.items())) + " missing"


def apply_recording(summary: dict, rec: dict, required: bool = True) -> None:
    """A completed test whose recording is not confirmed (messages missing, a write error, no
    answer) becomes ``incomplete`` with the reason (``required``: recording.required)."""
    summary.setdefault("recording", {}).update(rec)
    reason = summary.get("abort_reason") or ""
    err = rec.get("error") or ""
    if (reason.startswith("recorder died") and err
            and not err.startswith("the recorder did not confirm")):
        summary["abort_reason"] = f"{reason}: {err}"  # why it died, from its receipt
    if rec.get("confirmed") or not required or summary.get("status") != "completed":
        if not rec.get("confirmed") and summary.get("status") == "aborted":
            why = rec.get("error") or missing_text(rec.get("missing") or {})
            summary["recording"]["incomplete"] = why
        return
    parts = []
    if rec.get("missing"):
        parts.append(missing_text(rec["missing"]))
    elif rec.get("unconfirmed"):
        parts.append(missing_text(rec["unconfirmed"]).replace(" missing", " unconfirmed"))
    if rec.get("error"):
        parts.append(rec["error"])
    summary["status"] = "incomplete"
    summary["abort_reason"] = "recording incomplete: " + "; ".join(parts)
