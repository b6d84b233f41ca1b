"""The master's side of the delay-tolerant coupling (docs/distributed.md), over the step core:
per site the newest feedback, its age, the compensation of that age and the abort beyond
what the compensation was sized for. No network, no clock: a driver passes each feedback
with its stamps (int ns) and calls, per step,

    seq = core.predict()
    ... coupling.feedback(i, seq_j, values, u_j, t_tx_ns, t_rx_ns) for every feedback arrived
    core.correct(coupling.rows())     each site's newest feedback, its force predicted for seq
    reason = core.check() or coupling.check()

u_j is what the site executed for step j (its target after the link's extrapolation): the
specimen deformation of an actuator, the AMD force command of a table (``site_input``).
"""

from __future__ import annotations

from protocol.codec import FEEDBACK_I
from protocol.messages import TARGET_VALUES
from rths_core.config import Config
from rths_core.numerics.link import AgeCompensator, LinkMonitor
from rths_master.core import FB_I, N_FB, StepCore
from rths_master.kinds import KINDS

_F = FB_I["force_n"]
# a target value's index -> the Feedback field of the value the slave executed
_EXEC_AT = {TARGET_VALUES.index("disp_m"): FEEDBACK_I["exec_disp_m"],
            TARGET_VALUES.index("force_n"): FEEDBACK_I["exec_force_n"]}


def site_input(kind: str, target) -> float:
    """The compensator's input in a site's target values: the specimen deformation of an
    actuator, the commanded AMD force of a table. (Not the measured deformation: that would
    also take out the servo's residual delay, which the force correction already does;
    measured, twice the lead cut the peak drift by 30 %.)"""
    return target[KINDS[kind].link_input]


def executed_input_index(kind: str) -> int:
    """Where a Feedback (decoded) carries the compensator's input the slave executed for its
    seq: ``exec_disp_m`` of an actuator, ``exec_force_n`` of a table (``site_input``'s value
    of the slave's extrapolated target)."""
    return _EXEC_AT[KINDS[kind].link_input]


def compensator_for(cfg: Config, name: str, kind: str | None = None, *,
                    lam: float | None = None, order: int = 1, span: int = 5) -> AgeCompensator:
    """Site ``name``'s compensator (``kind``: default ``link.compensation``); the stiffness
    starts from the specimen's k0 (actuator) or 1 N/N (the AMD's force per command)."""
    site = cfg.sites[name]
    dt = cfg.run.dt_s
    kind = cfg.link.compensation if kind is None else kind
    lam = cfg.link.stiffness_forgetting if lam is None else lam
    k0, min_du = KINDS[site.kind].link_stiffness(site)
    return AgeCompensator(kind, dt_s=dt, k0=k0, lam=lam, min_du=min_du, order=order, span=span)


class DistantCoupling:
    """Every site's newest feedback, compensator and ``LinkMonitor`` for ``core``.

    ``compensation``: one kind for all sites or {site: kind} (default ``link.compensation``);
    ``max_age_steps``: per site (default: ``link``'s ``max_age_ms`` when set, else its
    sizing but at least ``timing.max_consecutive_misses``, lockstep's tolerance of stalls);
    ``start_steps``: the slaves' warm-up (no feedback is expected before)."""

    def __init__(self, cfg: Config, core: StepCore, *, compensation: str | dict | None = None,
                 max_age_steps: int | list[int] | None = None, start_steps: int = 0,
                 window: int = 5000, order: int = 1) -> None:
        self.core = core
        names = core.names
        dt = cfg.run.dt_s
        comp = cfg.link.compensation if compensation is None else compensation
        per = comp if isinstance(comp, dict) else dict.fromkeys(names, comp)
        missing = [n for n in names if n not in per]
        if missing:
            raise ValueError(f"compensation: no kind for site(s) {', '.join(missing)}")
        self.comps = [compensator_for(cfg, n, per[n], order=order) for n in names]
        if max_age_steps is None:  # as configured, else at least lockstep's miss tolerance
            ages = [cfg.link.site(n).max_age_steps(dt) if cfg.link.site(n).max_age_ms
                    else max(cfg.link.site(n).max_age_steps(dt),
                             cfg.timing.max_consecutive_misses) for n in names]
        elif isinstance(max_age_steps, int):
            ages = [max_age_steps] * len(names)
        else:
            ages = list(max_age_steps)
        self.monitors = [LinkMonitor(n, dt, a, window=window, start_steps=start_steps)
                         for n, a in zip(names, ages, strict=True)]
        self.kinds = list(core.kinds)
        self._rows = [[0.0] * (N_FB - 1) + [0] for _ in names]
        self.newest = [0] * len(names)

    def feedback(self, i: int, seq: int, values, u_executed: float, t_tx_ns: int,
                 t_rx_ns: int) -> None:
        """Site ``i``'s feedback of step ``seq`` (``FEEDBACK_VALUES``), what it executed for
        that step (``site_input`` of its executed target), sent at ``t_tx_ns`` (its clock),
        received at ``t_rx_ns`` (the master's)."""
        if self.monitors[i].feedback(seq, t_tx_ns, t_rx_ns):
            self.newest[i] = seq
            self._rows[i][:] = values
            self.comps[i].observe(seq, u_executed, values[_F])

    def rows(self) -> list:
        """The rows for ``core.correct`` at the step just predicted: each site's newest
        feedback with its force predicted over its age (zeros before the first)."""
        core = self.core
        k = core.k
        for i, row in enumerate(self._rows):
            j = self.newest[i]
            if j:  # a slave ahead of its targets can answer a seq before the master is there
                row[_F] = self.comps[i].predict(site_input(self.kinds[i], core.targets[i]),
                                                k - j if k > j else 0)
        return self._rows

    def check(self) -> str | None:
        """The first site whose feedback is older than its sizing at this step, or None
        (every monitor steps: the ages are counted for all)."""
        reason = None
        k = self.core.k
        for mon in self.monitors:
            why = mon.step(k)
            if reason is None:
                reason = why
        return reason

    def summary(self, statuses: dict | None = None) -> dict:
        """Per site: ``LinkMonitor.summary`` (the return path, the ages) plus the compensation
        and its stiffness, and the forward path's final figures from the site's latest
        ``Status`` in ``statuses`` (``link_stats.forward_summary``)."""
        from rths_master.link_stats import forward_summary
        out = {}
        for mon, comp in zip(self.monitors, self.comps, strict=True):
            s = mon.summary()
            s["compensation"] = comp.kind
            if comp.kind == "stiffness":
                s["stiffness_final"] = comp.stiff.k
            s.update(forward_summary((statuses or {}).get(mon.site)))
            out[mon.site] = s
        return out
