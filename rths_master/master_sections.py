"""The summary sections only the Zenoh master knows, read off a finished
``rths_master.loop.MasterLoop`` (``loop``; not imported here: it imports this module lazily):
the latency figures per slave, the master's own counts, the delay-tolerant link's figures and
sizing hints, and the seqs no slave answered (the recorder's receipt query). Each takes the
loop and reads it only.
"""

from __future__ import annotations

import numpy as np

__all__ = ["latency_section", "link_section", "master_sections", "sizing_hints", "unanswered"]


def master_sections(loop, res, run_id: str) -> dict[str, dict]:
    """The summary sections only the Zenoh master knows (``build_summary(**...)``): the
    latency section's per-slave figures and counts, the master's own counts (late
    targets, rejected messages, abort acks, insecure and dead nodes) and the run id."""
    lat = latency_section(loop, res.steps)
    lat.update(os_scheduling=res.os_scheduling, late_feedback=int(sum(res.late)),
               overruns=res.overruns)
    master = {
        "late_targets": loop.late_targets(),  # per site: dropped by its slave and held
        "rejected_messages": res.rejected,
        "abort_acks": loop.abort_acks,
        # a Status or hello answer whose node is not the one of its key (forged): refused
        "rejected_status": loop.status.rejects.count,
        "rejected_hellos": loop.hello_rejects.count,
        "link_security": {n: d["how"] for n, d in sorted(loop.link_security.items())},
        "insecure_nodes": sorted(set(loop.insecure_nodes)
                                 | (set() if loop.t.secure else {"master"})),
        "dead_nodes": sorted(loop.dead),
        "dead_nodes_t_ns": dict(loop.dead),  # when the master noticed (time.time_ns())
    }
    return {"latency": lat, "master": master, "run": {"run_id": run_id},
            "link": link_section(loop, res.steps)}


def latency_section(loop, steps: int) -> dict:
    """Per-slave RTT, processing time, one-way estimates and clock offset (protocol.clock)
    over steps 1..``steps``; the summary's ``latency.per_slave``."""
    from protocol.clock import exchange_stats
    per = {}
    for i, name in enumerate(loop.sites):
        r = loop.rtt[i, 1:steps + 1]
        ok = r >= 0
        t1 = loop.t_send[1:steps + 1][ok]
        per[name] = exchange_stats(t1, loop.t_slave_rx[i, 1:steps + 1][ok],
                                   loop.t_slave_tx[i, 1:steps + 1][ok], t1 + r[ok])
    p = loop.period_ns[1:steps + 1]
    p = p[p > 0] * 1e-6
    jitter = {"period_jitter_ms": float(np.std(p)) if p.size else 0.0,
              "period_max_dev_ms": (float(np.abs(p - loop.cfg.run.dt_s * 1e3).max())
                                    if p.size else 0.0)}
    return {"per_slave": per, **jitter}


def link_section(loop, steps: int) -> dict | None:
    """The summary's ``link`` section (delay-tolerant coupling; None in lockstep): per
    site the age of the feedback against its sizing, the return path's lag, jitter and
    loss, the compensation; the actuators' tracking by feedback seq."""
    if loop.distant is None:
        if loop.cfg.link.coupling == "delay_tolerant":  # afap: no clock to run on
            return {"coupling": "lockstep", "configured": "delay_tolerant",
                    "why": f"the delay-tolerant coupling runs in realtime; {loop.pace} "
                           "is lockstep"}
        return None
    from rths_master.summary import tracking
    out = {"coupling": "delay_tolerant", "sites": loop.distant.summary(loop.status.latest),
           "tracking": {}}
    n = steps + 1
    out["sizing"] = sizing_hints(loop, out["sites"])
    for i, s in enumerate(loop.sites):
        if loop.core.kinds[i] != "actuator":
            continue
        ok = loop.dt_got[i, 1:n]
        d = loop.core.rec.tgt(s, "disp_m")[1:n][ok]
        out["tracking"][s] = tracking(d, loop.dt_meas[i, 1:n][ok], loop.cfg.run.dt_s)
    return out

def sizing_hints(loop, sites: dict) -> list[str]:
    """Per site ``answered_ahead`` (into ``sites``) and a hint where the link's sizing does
    not fit the link: more than a tenth of a site's answers came before the master sent
    their target (its slave runs ahead of the model: forward_ms + playout_ms exceeds the
    link's delay)."""
    hints = []
    dt = loop.cfg.run.dt_s
    for i, s in enumerate(loop.sites):
        early, answered = loop.dt_ahead[i], int(loop.dt_got[i].sum())
        sites[s]["answered_ahead"] = early
        if answered and early > 0.1 * answered:
            ls = loop.cfg.link.site(s)
            hints.append(
                f"{s}: {early:,} of {answered:,} answers came before the master sent their "
                f"target: the link is faster than its sizing (forward_ms + playout_ms = "
                f"{ls.forward_ms + ls.playout_ms:g} ms, {ls.ahead_steps(dt)} steps ahead), "
                "so the slave runs ahead of the model; size forward_ms to the link's "
                "fastest one-way delay (rths latency)")
    return hints


def unanswered(loop) -> dict[str, int]:
    """Per feedback topic, the seqs between a site's first and last answer (every answer
    that reached the master, the recording's span) that it never answered: in the
    delay-tolerant coupling a slave runs the newest due seq behind a
    stall and skips the others (none in lockstep, where every step waits for its
    answer)."""
    if loop.distant is None:
        return {}
    out = {}
    for i, s in enumerate(loop.sites):
        got = np.flatnonzero(loop.dt_seen[i])
        if got.size:
            n = int(got[-1] - got[0] + 1 - got.size)
            if n:
                out[f"{s}/feedback"] = n
    return out
