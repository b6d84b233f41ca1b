"""The delay-tolerant coupling's sizing, proposed from the link measured at the handshake.

Before the arm, the master asks every node's hello ``n`` times and takes each site's answer
time as a round trip (its hello handling included: an upper bound, so the proposal errs long).
``rths_core.numerics.link.propose_sizing`` turns them into ``forward_ms`` / ``playout_ms``;
a configured sizing below the proposal is said (event, summary ``link_sizing``, printed
table) with the ``--set`` that would fix it: a ``playout_ms`` of one step or a
``forward_ms`` below the link's own aborts a fault-free run on the watchdog.
"""

from __future__ import annotations

from typing import Any

from protocol import keys
from protocol.transport import Transport
from rths_core.numerics.link import propose_sizing


def measure_rtt(t: Transport, run_id: str, sites: list[str], n: int = 16,
                timeout_s: float = 1.0) -> dict[str, list[float]]:
    """Per site the round trips [s] of ``n`` hello queries (``{}`` on a transport that cannot
    time its answers: the in-process bus, whose ``query_from`` times are -1)."""
    out: dict[str, list[float]] = {s: [] for s in sites}
    for i in range(n):
        answers = t.query_from(keys.hello_all(run_id), timeout_s)
        if i == 0 and answers and all(dt_ns < 0 for *_, dt_ns in answers):
            return {}
        for key, _payload, _zid, dt_ns in answers:
            try:
                node = keys.split(key)[1]
            except ValueError:
                continue
            if node in out and dt_ns >= 0:
                out[node].append(dt_ns * 1e-9)
    return out


def sizing_report(cfg: Any, rtt_s: dict[str, list[float]]) -> dict[str, dict[str, Any]]:
    """Per measured site: the round trips' min / max [ms], the proposal, the configured sizing
    and, if the configured one is shorter, ``hint`` (what to set)."""
    dt = cfg.run.dt_s
    out = {}
    for site, r in rtt_s.items():
        if not r:
            continue
        prop = propose_sizing(r, dt)
        ls = cfg.link.site(site)
        rep: dict[str, Any] = {"rtt_min_ms": min(r) * 1e3, "rtt_max_ms": max(r) * 1e3,
                               "samples": len(r), "proposed": prop,
                               "configured": {"forward_ms": ls.forward_ms,
                                              "playout_ms": ls.playout_ms}}
        short = [k for k in ("forward_ms", "playout_ms") if getattr(ls, k) < prop[k]]
        if short:
            where = f"link.sites.{site}" if site in cfg.link.sites else "link.default"
            rep["hint"] = (f"{site}: the measured link (round trip {min(r) * 1e3:.1f}–"
                           f"{max(r) * 1e3:.1f} ms, {len(r)} hellos) needs "
                           + ", ".join(f"{k} >= {prop[k]:g}" for k in short)
                           + " (configured " + ", ".join(f"{k} {getattr(ls, k):g}"
                                                         for k in short)
                           + "): " + " ".join(f"--set {where}.{k}={prop[k]:g}"
                                              for k in ("forward_ms", "playout_ms")))
        out[site] = rep
    return out
