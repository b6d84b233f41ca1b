"""The master's integrity monitors over the step core (``rths_core.monitors``), judged by
``[acceptance]`` (``rths_core.acceptance``). ``StepCore`` owns one (``core.monitors``) and
calls ``update()`` at the end of every step's record and ``check()`` from its safety policy,
so every driver (Zenoh master, in-process, simulate) gets the same monitors; they only read.

Per site the tracked signal: a specimen's displacement (target delta_d vs measured), a
table's acceleration (y''_d vs measured); the energy through the displacement of either
(a table's AMD reaction q_m through the table's y). Run-wide: the model's input energy

    E_in = sum_k (-M iota z''_k) . (v_k + v_k-1) / 2 dt

the miss fractions (the core's counts) and the driver's timing (``timing.period``).
"""

from __future__ import annotations

from protocol.messages import FEEDBACK_VALUES
from rths_core.acceptance import CRITERIA, FAIL, TRACKING, AcceptanceConfig, judge, verdict
from rths_core.monitors import EVENT_VALUE, RunTiming, SiteMonitor

_FB = {n: i for i, n in enumerate(FEEDBACK_VALUES)}
_D, _A, _F, _FL = _FB["disp_m"], _FB["accel_mps2"], _FB["force_n"], _FB["flags"]


class _Row:
    """The event value of a flag from a site's feedback row (bound once per site)."""

    __slots__ = ("row",)

    def __init__(self, row: list) -> None:
        self.row = row

    def __call__(self, bit: int) -> float:
        return self.row[EVENT_VALUE[bit]]


class QualityMonitors:
    """Every site's ``SiteMonitor``, the run's ``RunTiming`` and input energy over ``core``
    (a ``rths_master.core.StepCore``)."""

    def __init__(self, core, acc: AcceptanceConfig) -> None:
        self.core = core
        self.acc = acc
        cfg = core.cfg
        dt = core.dt
        self.dt = dt
        w = max(2, int(round(acc.window_s / dt)))
        self.window_steps = w
        self.sites: list[SiteMonitor] = []
        self.is_table: list[bool] = []
        self.rows: list[_Row] = []
        for i, name in enumerate(core.names):
            site = cfg.sites[name]
            table = core.kinds[i] == "table"
            scale = (site.amd_force_scale if table else site.force_scale / site.disp_scale)
            self.sites.append(SiteMonitor(name, dt, w, scale))
            self.is_table.append(table)
            self.rows.append(_Row(core.last[i]))
        self.units = ["m/s^2" if t else "m" for t in self.is_table]
        self.timing = RunTiming(dt)
        self.realtime = cfg.run.pace == "realtime"
        # the delay-tolerant coupling (set by its driver): each feedback is behind by design,
        # its age compensated; the tracking criteria and held targets are the link's
        self.delay_tolerant = False
        # per site the due steps its slave skipped behind a stall of its own (the
        # delay-tolerant coupling; set by its driver from the slaves' Status)
        self.skipped = [0] * len(self.sites)
        self.mmi = [float(v) for v in core.minus_m_iota]
        self.v0 = [0.0] * core.n_dof
        self.e_in = 0.0
        self.e_in_max = 0.0
        self.abort_codes = [0] * len(CRITERIA)
        self.abort_reason: str | None = None
        self.check_every = max(1, int(round(1.0 / (acc.sample_rate_hz * dt))))
        self._plan = list(zip(self.sites, self.is_table, core.targets, core.last, self.rows,
                              strict=True))

    def set_skipped(self, by_site: dict[str, int]) -> None:
        """The slaves' skipped due steps so far, by site name (sites not named: unchanged)."""
        for i, m in enumerate(self.sites):
            n = by_site.get(m.name)
            if n is not None:
                self.skipped[i] = int(n)

    def reset(self) -> None:
        for m in self.sites:
            m.reset()
        self.skipped[:] = [0] * len(self.skipped)
        self.timing.reset()
        self.v0[:] = [0.0] * len(self.v0)
        self.e_in = self.e_in_max = 0.0
        self.abort_reason = None

    # -- per step (StepCore) -----------------------------------------------------------------
    def update(self) -> None:
        """Step ``core.k`` was recorded: every site's monitors and the input energy."""
        core = self.core
        k = core.k
        ag = core.ag[k]
        v = core.integ.v
        v0 = self.v0
        e = 0.0
        h = 0.5 * self.dt * ag
        for j, mm in enumerate(self.mmi):
            vj = v.item(j)
            e += mm * h * (vj + v0[j])
            v0[j] = vj
        ei = self.e_in + e
        self.e_in = ei
        if ei > self.e_in_max:
            self.e_in_max = ei
        elif -ei > self.e_in_max:
            self.e_in_max = -ei
        fcs = core.force_corr
        for i, (mon, table, t, fb, row) in enumerate(self._plan):
            if table:
                mon.update(t[2], fb[_A], fb[_F], fcs[i], t[0], fb[_D], int(fb[_FL]), k, row)
            else:
                d = t[0]
                mon.update(d, fb[_D], fb[_F], fcs[i], d, fb[_D], int(fb[_FL]), k, row)

    def check(self) -> str | None:
        """The abort rules (``acceptance.abort_on``), evaluated every ``1 / sample_rate_hz``
        of simulated time: the first criterion that fails, named, or None."""
        if not self.acc.abort_on or self.core.k % self.check_every:
            return None
        if self.abort_reason is None:
            for r in self.results():
                if r["code"] == FAIL and r["criterion"] in self.acc.abort_on:
                    from rths_core.acceptance import describe
                    self.abort_reason = (f"acceptance monitor {describe(r)} at step "
                                         f"{self.core.k} (abort_on)")
                    break
        return self.abort_reason

    # -- read-outs ---------------------------------------------------------------------------
    def site_values(self, i: int) -> dict[str, float]:
        """Site ``i``'s criterion figures now (and the growth's largest so far)."""
        m = self.sites[i]
        k = max(self.core.k, 1)
        out = {"delay": abs(m.delay_run_s), "j2": m.j2,
               "energy_error": abs(m.energy_ratio(self.e_in_max)),
               "tracking_indicator": max(m.ti_lag_s, 0.0),
               "saturation": float(m.n_events),
               "misses": self.core.misses[i] / k}
        if self.delay_tolerant:
            out["skipped"] = self.skipped[i] / k
        return out

    def judged(self, i: int) -> bool:
        """Site ``i`` moved enough for the tracking criteria (``acceptance.min_peak_*``)."""
        acc = self.acc
        floor = acc.min_peak_accel_mps2 if self.is_table[i] else acc.min_peak_disp_m
        return self.sites[i].c_peak >= floor

    def run_values(self) -> dict[str, float]:
        t = self.timing
        k = max(self.core.k, 1)
        return {"held": t.held / k, "stall": t.stall_max_ns * 1e-9,
                "period_deviation": t.dev_max_ns * 1e-9}

    def results(self) -> list[dict]:
        """Every criterion's result now (``rths_core.acceptance.judge``)."""
        acc = self.acc
        out = []
        for i, m in enumerate(self.sites):
            vals = self.site_values(i)
            small = not self.judged(i) or self.delay_tolerant
            for name, value in vals.items():
                if name == "delay" and self.is_table[i]:
                    continue  # a table's acceleration delay is not a specimen's delay
                if small and name in TRACKING:
                    continue  # a motion at a sensor's resolution (section: not_judged)
                out.append(judge(acc, name, value, m.name))
        for name, value in self.run_values().items():
            if CRITERIA[name][2] == "realtime" and not self.realtime:
                continue  # afap: the period is the exchange's, never a fault
            if name == "held" and self.delay_tolerant:
                continue  # stale targets are the link's (its section: bridged, held, late)
            out.append(judge(acc, name, value))
        return out

    def verdict(self) -> dict:
        """The verdict now (``rths_core.acceptance.verdict``)."""
        return verdict(self.results())

    def section(self, status: str = "completed") -> dict:
        """The summary's ``verdict`` section: the verdict, the deciding criteria, every
        criterion's result, per site the monitors' final figures and saturation events, the
        run's timing. A test that did not complete is judged on the steps it ran."""
        v = self.verdict()
        sites = {}
        for i, m in enumerate(self.sites):
            sites[m.name] = {
                "signal": "accel" if self.is_table[i] else "disp",
                "tracking_indicator": m.ti, "tracking_indicator_unit": f"{self.units[i]}^2",
                "tracking_indicator_rate": m.ti_rate,
                "tracking_indicator_lag_s": m.ti_lag_s, "energy_error_j": m.e_err,
                "energy_error_ratio": m.energy_ratio(self.e_in_max),
                "site_energy_j": m.e_site, "delay_s": m.delay_run_s,
                "delay_window_s": m.delay_s, "j1": m.j1, "j2": m.j2, "j3": m.j3,
                "saturations": m.n_events,
                "saturation_events": [{"step": k, "t_s": k * self.dt, "flag": f, "value": x}
                                      for k, f, x in m.events],
                "misses_frac": self.core.misses[i] / max(self.core.k, 1)}
            if self.delay_tolerant:
                sites[m.name]["skipped"] = self.skipped[i]
                sites[m.name]["skipped_frac"] = self.skipped[i] / max(self.core.k, 1)
            if self.delay_tolerant:
                sites[m.name]["not_judged"] = (
                    f"{', '.join(TRACKING)}, held: the delay-tolerant coupling's feedback is "
                    "behind by design (its age compensated): see the link section")
            elif not self.judged(i):
                floor = (self.acc.min_peak_accel_mps2 if self.is_table[i]
                         else self.acc.min_peak_disp_m)
                sites[m.name]["not_judged"] = (
                    f"{', '.join(TRACKING)}: peak target {m.c_peak:.3g} {self.units[i]} "
                    f"below acceptance.min_peak ({floor:g} {self.units[i]})")
        t = self.timing
        v.update({
            "judged_steps": int(self.core.k), "status": status,
            "input_energy_j": self.e_in_max, "sites": sites,
            "timing": {"realtime": self.realtime,
                       "held": t.held,
                       "held_frac": t.held / max(self.core.k, 1),
                       "stall_max_s": t.stall_max_ns * 1e-9, "stall_step": t.stall_step,
                       "period_dev_max_s": t.dev_max_ns * 1e-9,
                       "feedback_age_max_s": t.age_max_ns * 1e-9, "skipped": sum(self.skipped)}})
        return v
