"""Sites over an emulated delay-tolerant link, for studies: every site's slave loop (the real
servo loop or an ideal site) behind the production slave end (``rths_slave.distant.SlaveLink``:
playout buffer, extrapolation, watchdog) and the master's ``DistantCoupling``, joined by a
simulated link of ``delay_ms`` each way, +-``jitter`` (uniform, a fraction of the delay) and
``loss`` (a TCP segment lost: delivered one retransmission later, ``2 delay``, holding up the
stream behind it). No network, no clock: the production driver (``rths_master.driver``) steps
the core over it (``rths.distant_study.run_delayed``), deterministic for a seed.

Per step k = seq (time k dt, the master's own clock, never waiting):
    slaves (``set_trial_response``): targets arrived by k dt into each slave's buffer; each
            executes seq s = k - p (p = the playout in steps) or its extrapolation, and sends
            its measured response back (it arrives ``ret`` later, in order)
    master (``get_daq_response``): every feedback arrived by k dt to the coupling; each site's
            newest, of seq j, is k - j steps old, its force compensated for that age
"""

from __future__ import annotations

import math
import random

import numpy as np

from rths_core.config import Config
from rths_core.numerics.link import playout_steps
from rths_master.core import N_FB, N_TV, StepCore
from rths_master.distant import DistantCoupling, site_input
from rths_slave.distant import SlaveLink, target_orders
from rths_slave.playout import HAVE

__all__ = ["EmulatedLinkSites", "arrivals", "one_way_delays"]


def arrivals(rng: random.Random, n: int, send_s: np.ndarray, delay_s: float, jitter: float,
             loss: float) -> np.ndarray:
    """Arrival times [s] of n messages sent at ``send_s`` over one TCP stream (in order)."""
    return np.maximum.accumulate(send_s + one_way_delays(rng, n, delay_s, jitter, loss))


def one_way_delays(rng: random.Random, n: int, delay_s: float, jitter: float, loss: float
                   ) -> np.ndarray:
    """n one-way delays [s]: d (1 + U(-jitter, jitter)), plus 2 d for a lost (retransmitted)
    one."""
    out = np.empty(n)
    for i in range(n):
        x = delay_s * (1.0 + rng.uniform(-jitter, jitter))
        if loss and rng.random() < loss:
            x += 2.0 * delay_s
        out[i] = x
    return out


class EmulatedLinkSites:
    """The delay-tolerant coupling over an emulated link (``rths_master.site.Sites``).

    ``loops``: one per site (config order); ``compensation``: the master's
    (``DistantCoupling``); the playout p is the slowest forward delay the jitter allows plus
    ``margin_steps``; each slave executes ``h = round(ahead p)`` steps ahead of it, its
    targets extrapolated h steps (0: none). ``max_age_steps`` (default: the slowest return, one
    retransmission and 20 steps) is the feedback age beyond which the master aborts.
    ``executed_input``: the compensator's input u_j is what the slave executed for step j
    (else the master's own target of j). ``cut_s = (start, duration)``: every link is cut then
    (TCP holds what is sent and delivers it when the link is back); after the master's abort
    (``drain``) the slaves keep ticking and go safe on their watchdog."""

    def __init__(self, cfg: Config, core: StepCore, loops: list, delay_ms: float,
                 compensation: str, *, jitter: float = 0.2, loss: float = 0.001, seed: int = 1,
                 order: int = 1, margin_steps: int = 1, max_extrapolate: int | None = None,
                 max_age_steps: int | None = None, ahead: float = 1.0,
                 executed_input: bool = True,
                 cut_s: tuple[float, float] | None = None) -> None:
        dt = cfg.run.dt_s
        self.dt = dt
        self.core = core
        self.kinds = core.kinds
        ns, n = core.n_sites, core.n_steps
        self.ns, self.n = ns, n
        self.loops = loops
        d = delay_ms * 1e-3
        p = playout_steps(d * (1 - jitter), 2 * jitter * d, dt, margin_steps * dt)
        h = int(round(ahead * p))
        self.playout, self.ahead = p, h
        if max_age_steps is None:
            # the slowest return, one retransmission (2 d) and 20 steps of margin
            max_age_steps = p - h + math.ceil(d * (3 + jitter) / dt) + 20
        rng = random.Random(seed)
        send = np.arange(n + 1) * dt
        self.send_ns = [int(round(x * 1e9)) for x in send]
        self.fwd = [arrivals(rng, n + 1, send, d, jitter, loss) for _ in range(ns)]
        c0, c1 = (math.inf, math.inf) if cut_s is None else (cut_s[0], cut_s[0] + cut_s[1])
        self.c0, self.c1 = c0, c1
        for fa in self.fwd:  # held by the cut, delivered when it ends
            fa[(fa >= c0) & (fa < c1)] = c1
        # each feedback's return delay (the stream keeps it in order: max with the one before)
        self.ret_d = [one_way_delays(rng, n + 1, d, jitter, loss) for _ in range(ns)]
        # what the master sent, what each slave executed and measured (by seq)
        self.sent = np.zeros((ns, n + 1, N_TV))
        self.done = np.zeros((ns, n + 1, N_TV))
        self.meas = np.zeros((ns, n + 1, N_FB))
        lk = cfg.link  # the slave's extrapolation and bounds as configured
        mx = lk.max_extrapolate_steps if max_extrapolate is None else max_extrapolate
        playout_ms = (2 * jitter * d + margin_steps * dt) * 1e3  # the lag above the fastest
        self.links = [SlaveLink(dt, playout_ms, h, N_TV, capacity=max(lk.buffer_steps, p + 8),
                                order=lk.extrapolation_order, max_extrapolate=mx,
                                window=20000, orders=target_orders(lk.extrapolation_order))
                      for _ in range(ns)]
        self.cmd = [[0.0] * N_TV for _ in range(ns)]
        self.coupling = DistantCoupling(cfg, core, compensation=compensation,
                                        max_age_steps=max_age_steps,
                                        start_steps=self.links[0].warmup, window=20000,
                                        order=order)
        self.skew = [rng.randrange(-10**12, 10**12) for _ in range(ns)]  # slave clocks [ns]
        self.pushed = [0] * ns  # targets handed to the slave so far (by arrival)
        # per site the feedbacks sent: (arrival [s], seq, t_tx [ns, the slave's clock])
        self.ran: list[list[tuple[float, int, int]]] = [[] for _ in range(ns)]
        self.head = [0] * ns  # the master's position in ``ran``
        self.last_ret = [-math.inf] * ns
        self.watchdog_steps = cfg.safety.watchdog_steps
        self.no_valid = [0] * ns  # slave ticks in a row without a target of its own
        self.safe_at: list[float | None] = [None] * ns
        self.stale_executed = [0] * ns
        self.sent_upto = 0  # the master's last target (it stops at its abort)
        self.executed_input = executed_input

    # -- the slaves ------------------------------------------------------------------------
    def tick_slaves(self, k: int) -> None:
        """Targets arrived by k dt into each slave's buffer; one tick of its own clock."""
        t = k * self.dt
        t_ns = int(round(t * 1e9))
        n, c0, c1 = self.n, self.c0, self.c1
        for i in range(self.ns):
            if self.safe_at[i] is not None:
                continue
            lnk = self.links[i]
            fa = self.fwd[i]
            skew = self.skew[i]
            while self.pushed[i] < self.sent_upto and fa[self.pushed[i] + 1] <= t:
                s = self.pushed[i] + 1
                self.pushed[i] = s
                lnk.receive(s, self.send_ns[s], int(round(fa[s] * 1e9)) + skew,
                            self.sent[i, s])
            c = self.cmd[i]
            e = lnk.tick(t_ns + skew, c)
            if e and lnk.last_code == HAVE:
                self.no_valid[i] = 0
                if fa[lnk.seq_base] > t:
                    self.stale_executed[i] += 1  # (never: the buffer drops it)
            elif lnk.offset_ns is not None:
                self.no_valid[i] += 1
                if self.no_valid[i] >= self.watchdog_steps:
                    self.safe_at[i] = t
                    continue
            if 1 <= e <= n:
                lp = self.loops[i]
                lp.step(c[0], c[1], c[2], c[3])
                self.meas[i, e] = lp.out
                self.done[i, e] = c
                r = t + self.ret_d[i][e]
                if c0 <= r < c1:
                    r = c1
                self.last_ret[i] = max(self.last_ret[i], r)
                self.ran[i].append((self.last_ret[i], e, t_ns + skew))

    def drain(self, max_s: float = 3.0) -> None:
        """After the master's abort (which cannot reach them): the slaves go on, on their own,
        until each is safe (at most ``max_s`` more)."""
        k0 = kk = self.core.k
        while kk < k0 + int(max_s / self.dt) and any(x is None for x in self.safe_at):
            kk += 1
            self.tick_slaves(kk)

    # -- Sites -----------------------------------------------------------------------------
    def set_trial_response(self, seq: int, targets: list[list[float]]) -> int:
        self.sent_upto = seq - 1
        self.tick_slaves(seq)  # the slaves' tick at seq dt sees the targets sent before
        for i in range(self.ns):
            self.sent[i, seq] = targets[i]
        self.sent_upto = seq
        return 0

    def get_daq_response(self, seq: int) -> tuple[list, None]:
        """Every feedback arrived by seq dt to the coupling; its rows (the newest per site,
        its force predicted over its age)."""
        t = seq * self.dt
        cpl = self.coupling
        u_of = self.done if self.executed_input else self.sent
        for i in range(self.ns):
            q = self.ran[i]
            while self.head[i] < len(q) and q[self.head[i]][0] <= t:
                t_arr, j, t_tx = q[self.head[i]]
                self.head[i] += 1
                cpl.feedback(i, j, self.meas[i, j], site_input(self.kinds[i], u_of[i, j]),
                             t_tx, int(round(t_arr * 1e9)))
        return cpl.rows(), None

    def after_step(self, seq: int) -> None:
        pass

    def check(self) -> str | None:
        return self.coupling.check()
