"""The delay-tolerant link's figures over time (docs/distributed.md): per site, at
``link.stats_rate_hz``, a ``LinkStats`` with the forward path's figures (the site's latest
``Status``: the slave measures the targets it receives), the return path's (the master's
``LinkMonitor``), the feedback's age (now, the period's largest, the one assumed) and the
compensator's stiffness. No network, no clock: the caller passes the step, the time and the
slaves' latest statuses, and a ``put`` for the encoded messages:

    stats = LinkStatsSampler(coupling, dt_s, rate_hz, put=publisher.put)
    per step, after coupling.check():   stats.step(k, time.time_ns(), statuses)
    after the end (the slaves' final Status in):  stats.final(k, time.time_ns(), statuses)

``sent`` counts the puts (the recorder's receipt compares it per topic, ``master/link``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from protocol.codec import encode_model
from protocol.messages import LinkStats, Status
from rths_master.sample_clock import SampleClock


def forward_summary(st: Status | None) -> dict:
    """The summary's forward figures of one site from its latest Status [ms] ({} without
    one): lag p50 / p99.9 above the fastest delay, jitter, loss, and the buffer's counts."""
    if st is None:
        return {}
    return {"forward_lag_p50_ms": st.link_lag_p50_ns * 1e-6,
            "forward_lag_p999_ms": st.link_lag_p999_ns * 1e-6,
            "forward_jitter_ms": st.link_jitter_ns * 1e-6, "forward_loss": st.link_loss,
            "bridged": st.link_bridged, "held": st.link_held, "skipped": st.link_skipped}


class LinkStatsSampler:
    """Every ``1/rate_hz`` of the caller's time, one ``LinkStats`` per site of ``coupling``
    (a ``rths_master.distant.DistantCoupling``: its monitors and compensators); between
    samples it keeps each site's largest age."""

    def __init__(self, coupling, dt_s: float, rate_hz: float, *,
                 put: Callable[[bytes], object] | None = None) -> None:
        if dt_s <= 0 or rate_hz <= 0:
            raise ValueError(f"dt_s and rate_hz must be > 0, got {dt_s}, {rate_hz}")
        self.cpl = coupling
        self.dt_ns = int(round(dt_s * 1e9))
        self.clock = SampleClock(rate_hz)
        self.put = put
        self.age_max = [0] * len(coupling.monitors)  # [steps] since the last sample
        self.sent = 0

    def step(self, k: int, t_ns: int, statuses: Mapping[str, Status]) -> list[LinkStats]:
        """Step ``k`` was integrated (its ages counted) at ``t_ns``: the samples due, [] if
        none (put, when a ``put`` was given)."""
        amax = self.age_max
        for i, mon in enumerate(self.cpl.monitors):
            if mon.age > amax[i]:
                amax[i] = mon.age
        if not self.clock.due(t_ns):
            return []
        return self.final(k, t_ns, statuses)

    def final(self, k: int, t_ns: int, statuses: Mapping[str, Status]) -> list[LinkStats]:
        """One sample per site now (the last one, after the end, carries the slaves' final
        counts); resets the period's largest ages."""
        dt = self.dt_ns
        out = []
        for i, (mon, comp) in enumerate(zip(self.cpl.monitors, self.cpl.comps, strict=True)):
            st = statuses.get(mon.site)
            r = mon.ret
            age_max = max(self.age_max[i], mon.age)
            self.age_max[i] = 0
            out.append(LinkStats(
                seq=k, t_ns=t_ns, site=mon.site, status_seq=st.seq if st else 0,
                fwd_lag_p50_ns=st.link_lag_p50_ns if st else 0,
                fwd_lag_p999_ns=st.link_lag_p999_ns if st else 0,
                fwd_jitter_ns=st.link_jitter_ns if st else 0,
                fwd_loss=st.link_loss if st else 0.0,
                ret_lag_p50_ns=r.lag_quantile_ns(0.5), ret_lag_p999_ns=r.lag_quantile_ns(0.999),
                ret_jitter_ns=int(r.jitter_ns), ret_loss=float(r.loss),
                age_ns=mon.age * dt, age_max_ns=age_max * dt,
                age_assumed_ns=mon.max_age_steps * dt,
                bridged=st.link_bridged if st else 0, held=st.link_held if st else 0,
                skipped=st.link_skipped if st else 0, late=st.late if st else 0,
                stiffness=float(comp.stiff.k) if comp.kind == "stiffness" else 0.0))
        if self.put is not None:
            for m in out:
                self.put(encode_model(m))
                self.sent += 1
        return out
