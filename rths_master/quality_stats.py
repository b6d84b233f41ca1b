"""The integrity monitors over time (docs/monitors.md): per site, at
``acceptance.sample_rate_hz`` of the caller's time, a ``Quality`` with the site's monitors
(``rths_master.quality``), the run's timing and the verdict so far, on
``rths/<run>/master/quality``; a last one per site after the end. No network, no clock: the
caller passes the step and the time, and a ``put`` for the encoded messages:

    q = QualitySampler(core.monitors, rate_hz, put=publisher.put, held=lambda: n)
    per step, after core.check():   q.step(k, time.time_ns())
    after the end:                  q.final(k, time.time_ns())

``sent`` counts the puts (the recorder's receipt compares it per topic, ``master/quality``).
"""

from __future__ import annotations

from collections.abc import Callable

from protocol.codec import encode_model
from protocol.messages import Quality
from rths_core.acceptance import label
from rths_master.sample_clock import SampleClock


class QualitySampler:
    """Every ``1/rate_hz`` of the caller's time one ``Quality`` per site of ``monitors`` (a
    ``rths_master.quality.QualityMonitors``); ``held()``: the slaves' late targets held so
    far (the Zenoh master's Status counts; None: none known); ``skipped()``: per site the
    due steps its slave skipped so far (the delay-tolerant coupling's Status counts)."""

    def __init__(self, monitors, rate_hz: float, *, put: Callable[[bytes], object] | None = None,
                 held: Callable[[], int] | None = None,
                 skipped: Callable[[], dict[str, int]] | None = None) -> None:
        self.mon = monitors
        self.clock = SampleClock(rate_hz)
        self.put = put
        self.held = held
        self.skipped = skipped
        self.sent = 0

    def step(self, k: int, t_ns: int) -> list[Quality]:
        """Step ``k`` ended at ``t_ns``: the samples due ([] if none; put, with a ``put``)."""
        if not self.clock.due(t_ns):
            return []
        return self.final(k, t_ns)

    def final(self, k: int, t_ns: int) -> list[Quality]:
        """One sample per site now (the last one, after the end)."""
        mon = self.mon
        if self.held is not None:
            mon.timing.held = int(self.held())
        if self.skipped is not None:
            mon.set_skipped(self.skipped())
        res = mon.results()
        worst_all = max((r["code"] for r in res), default=0)
        crossed = ",".join(label(r) for r in res if r["code"] > 0)
        verdict = ("valid", "questionable", "invalid")[worst_all]
        run = mon.run_values()
        t = mon.timing
        out = []
        for i, m in enumerate(mon.sites):
            mine = [r["code"] for r in res if r["site"] in (m.name, None)]
            out.append(Quality(
                seq=k, t_ns=t_ns, site=m.name, tracking_indicator=m.ti,
                tracking_indicator_rate=m.ti_rate, energy_error_j=m.e_err,
                energy_error_ratio=m.energy_ratio(mon.e_in_max), delay_s=m.delay_s,
                j1=m.j1, j2=m.j2, j3=m.j3, saturations=m.n_events,
                misses_frac=mon.core.misses[i] / max(k, 1), held_frac=run["held"],
                stall_max_ns=int(t.stall_max_ns), period_dev_max_ns=int(t.dev_max_ns),
                worst=max(mine, default=0), verdict=verdict, crossed=crossed))
        if self.put is not None:
            for q in out:
                self.put(encode_model(q))
                self.sent += 1
        return out
