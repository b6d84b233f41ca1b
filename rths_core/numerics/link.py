"""A link between labs far apart: its delay measured on line, the target stream extrapolated
over a gap, and the age of the feedback compensated on the master. Pure numerics: the caller
passes every time stamp (int ns) and value; nothing here reads a clock or allocates per call.

Delay without synchronised clocks (as the slave supervisor's freshness check): a message sent
at ``t_send`` (sender's clock) and read at ``t_rx`` (receiver's clock) gives

    raw = t_rx - t_send = offset + d            (offset: receiver minus sender clock)
    floor = min raw over a sliding window       = offset + d_min
    lag = raw - floor                           >= 0: the delay beyond the fastest one

so the *jitter* (lag) is measured exactly and the absolute one-way delay needs the round trip:
with the master's own four stamps (``protocol.clock``), d_min_fwd + d_min_ret = min(rtt - p).
Jitter is also kept as RFC 3550's running mean of |Delta raw| (gain 1/16), loss from seq gaps.

Target extrapolation (the TSC idea applied to the link): a target not in the playout buffer
when due is predicted from the last ones received, h steps ahead,

    r(s + h) = r_s + h D r_s + h (h + 1) / 2 D^2 r_s     (order 0, 1, 2; D: backward
                                                        difference; Newton's form, exact on
                                                        a polynomial of its order)

Feedback-age compensation on the master: the feedback it has is n steps old (force f_j,
input u_j = the site's measured deformation, or its commanded AMD force). Three predictors of
the force at the step being integrated (input u_next = the master's own target for it):

    hold        f^ = f_j
    stiffness   f^ = f_j + K^ (u_next - u_j)      K^: on-line tangent stiffness (scalar RLS on
                                                  the increments of u and f, forgetting lambda)
    lead        f^ = f_j + f'_j n dt [+ f''_j (n dt)^2 / 2]   (a lead on the delayed force)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

_BIG = 1 << 62


class LinkDelayEstimator:
    """On-line lag, jitter and loss of one stream (``update`` per message, int ns).

    ``window`` messages are split into ``blocks`` blocks; the floor is the minimum raw delay of
    the blocks kept (a route that got slower is adopted within one window, a faster one at
    once). The lag quantile comes from a fixed histogram (``bin_ns`` wide, ``n_bins`` bins,
    the last one open) of the window's lags."""

    __slots__ = ("window", "blocks", "block_len", "bin_ns", "n_bins", "_bmin", "_bi", "_bn",
                 "_ring", "_ri", "_rn", "_hist", "floor_ns", "floor_all_ns", "raw_ns", "lag_ns",
                 "max_lag_ns", "jitter_ns", "received", "lost", "_last_seq", "_last_raw")

    def __init__(self, window: int = 5000, blocks: int = 10, bin_ns: int = 100_000,
                 n_bins: int = 2000) -> None:
        if window < blocks or blocks < 1 or bin_ns <= 0 or n_bins < 2:
            raise ValueError("need window >= blocks >= 1, bin_ns > 0, n_bins >= 2")
        self.window, self.blocks = int(window), int(blocks)
        self.block_len = max(1, self.window // self.blocks)
        self.bin_ns, self.n_bins = int(bin_ns), int(n_bins)
        self._bmin = [_BIG] * self.blocks
        self._ring = [0] * self.window  # histogram bin of each lag in the window
        self._hist = [0] * self.n_bins
        self.reset()

    def reset(self) -> None:
        for i in range(self.blocks):
            self._bmin[i] = _BIG
        for i in range(self.n_bins):
            self._hist[i] = 0
        self._bi = self._bn = self._ri = self._rn = 0
        self.floor_ns = self.floor_all_ns = _BIG
        self.raw_ns = self.lag_ns = self.max_lag_ns = 0
        self.jitter_ns = 0.0
        self.received = self.lost = 0
        self._last_seq = -1
        self._last_raw = 0

    def update(self, seq: int, t_send_ns: int, t_rx_ns: int) -> int:
        """Take one message; returns its lag [ns] above the window's floor."""
        raw = t_rx_ns - t_send_ns
        self.raw_ns = raw
        if self.received:
            d = raw - self._last_raw
            self.jitter_ns += ((d if d >= 0 else -d) - self.jitter_ns) / 16.0
            gap = seq - self._last_seq - 1
            if gap > 0:
                self.lost += gap
        if seq > self._last_seq:
            self._last_seq = seq
        self._last_raw = raw
        self.received += 1
        # sliding-window floor from block minima
        bmin = self._bmin
        bi = self._bi
        if raw < bmin[bi]:
            bmin[bi] = raw
        self._bn += 1
        if self._bn >= self.block_len:
            self._bn = 0
            bi = (bi + 1) % self.blocks
            self._bi = bi
            bmin[bi] = _BIG
        f = _BIG
        for v in bmin:
            if v < f:
                f = v
        self.floor_ns = f
        if raw < self.floor_all_ns:
            self.floor_all_ns = raw
        lag = raw - f
        self.lag_ns = lag
        if lag > self.max_lag_ns:
            self.max_lag_ns = lag
        # the window's lag histogram
        b = lag // self.bin_ns
        if b >= self.n_bins:
            b = self.n_bins - 1
        ring, hist = self._ring, self._hist
        if self._rn == self.window:
            hist[ring[self._ri]] -= 1
        else:
            self._rn += 1
        ring[self._ri] = b
        hist[b] += 1
        self._ri = (self._ri + 1) % self.window
        return lag

    @property
    def loss(self) -> float:
        """Fraction of messages never seen (seq gaps) since the reset."""
        n = self.received + self.lost
        return self.lost / n if n else 0.0

    def lag_quantile_ns(self, q: float) -> int:
        """Upper edge of the histogram bin holding the q-quantile of the window's lags [ns]."""
        if not 0.0 < q <= 1.0:
            raise ValueError("q in (0, 1]")
        n = self._rn
        if n == 0:
            return 0
        need = math.ceil(q * n)
        acc = 0
        for i, c in enumerate(self._hist):
            acc += c
            if acc >= need:
                return (i + 1) * self.bin_ns
        return self.n_bins * self.bin_ns


def playout_steps(fwd_min_s: float, lag_q_s: float, dt_s: float, margin_s: float = 0.0) -> int:
    """Steps between a target's send and its execution: the fastest forward delay plus the lag
    quantile the playout must absorb plus a margin, rounded up to whole steps [-]."""
    if dt_s <= 0 or fwd_min_s < 0 or lag_q_s < 0 or margin_s < 0:
        raise ValueError("dt_s > 0; delays and margin >= 0")
    return max(1, math.ceil((fwd_min_s + lag_q_s + margin_s) / dt_s - 1e-9))


class TargetExtrapolator:
    """The last three targets of a stream (``n_values`` each, by seq); ``predict`` fills the
    values ``h`` steps after the newest from backward differences (order 0, 1, 2: Newton's
    backward form of the TSC's Taylor series, exact on a polynomial of its order)."""

    __slots__ = ("order", "orders", "dt", "n", "_r0", "_r1", "_r2", "_seq", "_have")

    def __init__(self, order: int, dt_s: float, n_values: int,
                 orders: tuple[int, ...] | None = None) -> None:
        if order not in (0, 1, 2) or dt_s <= 0 or n_values < 1:
            raise ValueError("order in {0,1,2}, dt_s > 0, n_values >= 1")
        if orders is not None and (len(orders) != n_values
                                   or any(o not in (0, 1, 2) for o in orders)):
            raise ValueError("orders: one of 0, 1, 2 per value")
        self.order, self.dt, self.n = order, dt_s, n_values
        # per value (e.g. a target's displacement 2, velocity 1, acceleration 0: a noisy
        # signal extrapolated far amplifies its noise by h (h + 1) / 2)
        self.orders = tuple(orders) if orders is not None else (order,) * n_values
        self._r0 = [0.0] * n_values  # newest
        self._r1 = [0.0] * n_values
        self._r2 = [0.0] * n_values
        self.reset()

    def reset(self) -> None:
        self._seq = -1
        self._have = 0

    @property
    def seq(self) -> int:
        """Seq of the newest target taken (-1: none)."""
        return self._seq

    def push(self, seq: int, values) -> None:
        """Take the target of ``seq`` (consecutive ones give the derivatives; a gap restarts
        them from this target)."""
        if self._have and seq != self._seq + 1:
            self._have = 0
        r0, r1, r2 = self._r0, self._r1, self._r2
        for i in range(self.n):
            r2[i] = r1[i]
            r1[i] = r0[i]
            r0[i] = values[i]
        self._seq = seq
        if self._have < 3:
            self._have += 1

    def predict(self, h: int, out: list) -> None:
        """Fill ``out`` with the values ``h`` >= 0 steps after the newest target."""
        r0, r1, r2 = self._r0, self._r1, self._r2
        top = self._have - 1
        orders = self.orders
        for i in range(self.n):
            v = r0[i]
            order = orders[i] if orders[i] < top else top
            if order >= 1:
                d1 = r0[i] - r1[i]
                v += d1 * h
                if order == 2:
                    v += 0.5 * (r0[i] - 2.0 * r1[i] + r2[i]) * h * (h + 1)
            out[i] = v


class TangentStiffness:
    """Scalar recursive least squares of df = K du with forgetting ``lam`` (memory ~ 1/(1-lam)
    updates); an increment |du| below ``min_du`` (noise, rest) is skipped; K clamped to
    [k_min, k_max] [N/m, or N/N for a force input]."""

    __slots__ = ("k0", "lam", "min_du", "k_min", "k_max", "p0", "k", "p", "_u", "_f", "_have",
                 "updates")

    def __init__(self, k0: float, lam: float = 0.98, min_du: float = 0.0,
                 k_min: float | None = None, k_max: float | None = None) -> None:
        if not 0.0 < lam <= 1.0 or min_du < 0:
            raise ValueError("lam in (0, 1], min_du >= 0")
        self.k0, self.lam, self.min_du = float(k0), lam, min_du
        lo = 0.05 * abs(k0) if k_min is None else k_min
        hi = 2.0 * abs(k0) if k_max is None else k_max
        if lo > hi:
            raise ValueError("k_min > k_max")
        self.k_min, self.k_max = lo, hi
        self.reset()

    def reset(self) -> None:
        self.k = self.k0
        # prior weight: as if one increment of ~ min_du (or unit) had confirmed k0
        self.p0 = 1.0 / max(self.min_du, 1e-12) ** 2
        self.p = self.p0
        self._u = self._f = 0.0
        self._have = False
        self.updates = 0

    def update(self, u: float, f: float) -> None:
        """Take one measured (input, force) pair, in time order (increments between
        consecutive pairs)."""
        if not self._have:
            self._u, self._f, self._have = u, f, True
            return
        du = u - self._u
        if du < self.min_du and -du < self.min_du:
            return
        self.update_increment(du, f - self._f)
        self._u, self._f = u, f

    def update_increment(self, du: float, df: float) -> None:
        """Take one increment pair (du, df), e.g. a chord over the feedback's age."""
        if du < self.min_du and -du < self.min_du:
            return
        p = self.p
        g = p * du / (self.lam + du * du * p)
        k = self.k + g * (df - self.k * du)
        self.k = self.k_min if k < self.k_min else self.k_max if k > self.k_max else k
        self.p = (p - g * du * p) / self.lam
        if self.p > 1e6 * self.p0:  # no excitation for long: do not let the gain blow up
            self.p = 1e6 * self.p0
        self.updates += 1


class AgeCompensator:
    """The force of a site at the step being integrated, from its latest feedback ``age``
    steps old. ``kind``: ``"none"`` (hold), ``"stiffness"`` (prediction with the chord
    stiffness over the age: RLS of f_j - f_{j-n} = K (u_j - u_{j-n}), n the age last
    predicted over, so that K is the one the prediction needs on a hysteretic branch),
    ``"lead"`` (Taylor lead of ``order`` 1 or 2 on the delayed force, derivatives over
    ``span`` steps). ``history`` steps of (u, f) are kept (>= the largest age, and 2 span)."""

    KINDS = ("none", "stiffness", "lead")

    __slots__ = ("kind", "order", "span", "stiff", "_f", "_u", "_seq", "_n", "_have", "dt",
                 "horizon")

    def __init__(self, kind: str, *, dt_s: float, k0: float = 1.0, lam: float = 0.99,
                 min_du: float = 0.0, order: int = 1, span: int = 5, history: int = 256) -> None:
        if kind not in self.KINDS:
            raise ValueError(f"compensation kind {kind!r}: one of {', '.join(self.KINDS)}")
        if order not in (1, 2) or span < 1 or dt_s <= 0 or history < 2 * span + 1:
            raise ValueError("order in {1, 2}, span >= 1, dt_s > 0, history >= 2 span + 1")
        self.kind, self.order, self.span, self.dt = kind, order, span, dt_s
        self.stiff = TangentStiffness(k0, lam, min_du)
        self._n = int(history)
        self._f = [0.0] * self._n  # by seq % history
        self._u = [0.0] * self._n
        self._seq = [-1] * self._n
        self.reset()

    def reset(self) -> None:
        self.stiff.reset()
        for i in range(self._n):
            self._f[i] = self._u[i] = 0.0
            self._seq[i] = -1
        self._have = -1  # seq of the newest feedback
        self.horizon = 1  # the age the chord is taken over (the last one predicted over)

    def observe(self, seq: int, u: float, f: float) -> None:
        """A feedback of step ``seq`` arrived (newer than any before): input u, force f."""
        n = self._n
        i = seq % n
        self._f[i], self._u[i], self._seq[i] = f, u, seq
        self._have = seq
        if self.kind == "stiffness":
            h = self.horizon
            j = (seq - h) % n
            if self._seq[j] == seq - h:
                self.stiff.update_increment(u - self._u[j], f - self._f[j])

    def _force_at(self, seq: int) -> float | None:
        i = seq % self._n
        return self._f[i] if self._seq[i] == seq else None

    def predict(self, u_next: float, age: int) -> float:
        """Force at the step ``age`` steps after the newest feedback; ``u_next`` is the input
        the master sends for that step."""
        j = self._have
        if j < 0:
            return 0.0
        i = j % self._n
        f = self._f[i]
        kind = self.kind
        if kind == "none":
            return f
        if kind == "stiffness":
            self.horizon = age if age < self._n else self._n - 1
            return f + self.stiff.k * (u_next - self._u[i])
        s = self.span
        f1 = self._force_at(j - s)
        if f1 is None:
            return f
        out = f + (f - f1) / s * age
        if self.order == 2:
            f2 = self._force_at(j - 2 * s)
            if f2 is not None:
                out += 0.5 * (f - 2.0 * f1 + f2) / (s * s) * age * age
        return out


class LinkMonitor:
    """The master's view of one site's delay-tolerant link: per feedback the return path's
    lag (``LinkDelayEstimator`` on the slave's send stamp vs the master's receipt), the
    newest seq and so the age of the feedback at each step, the histogram of ages, and the
    abort rule: an age beyond ``max_age_steps`` (what the compensation was sized for). Before
    the first feedback the age counts from step ``start_steps`` (the slave's warm-up)."""

    __slots__ = ("site", "dt_s", "max_age_steps", "start_steps", "ret", "newest", "age",
                 "max_age_seen", "_ages", "_over")

    def __init__(self, site: str, dt_s: float, max_age_steps: int, window: int = 5000,
                 start_steps: int = 0) -> None:
        if dt_s <= 0 or max_age_steps < 1 or start_steps < 0:
            raise ValueError("dt_s > 0, max_age_steps >= 1, start_steps >= 0")
        self.site, self.dt_s, self.max_age_steps = site, dt_s, int(max_age_steps)
        self.start_steps = int(start_steps)
        self.ret = LinkDelayEstimator(window=window)
        self._ages = [0] * (self.max_age_steps + 2)  # the last bin: beyond the sizing
        self.reset()

    def reset(self) -> None:
        self.ret.reset()
        for i in range(len(self._ages)):
            self._ages[i] = 0
        self.newest = 0  # seq of the newest feedback (0: none yet)
        self.age = 0
        self.max_age_seen = 0
        self._over = 0

    def feedback(self, seq: int, t_tx_ns: int, t_rx_ns: int) -> bool:
        """A feedback of ``seq`` sent at ``t_tx_ns`` (slave clock), received at ``t_rx_ns``
        (master clock); True if it is newer than any before (the one to use)."""
        self.ret.update(seq, t_tx_ns, t_rx_ns)
        if seq > self.newest:
            self.newest = seq
            return True
        return False

    def step(self, k: int) -> str | None:
        """Step ``k`` is being integrated: its feedback's age; the reason to abort, or None.
        Before the first feedback the age counts from step ``start_steps``."""
        age = k - (self.newest or self.start_steps)
        if age < 0:
            age = 0
        self.age = age
        if age > self.max_age_seen:
            self.max_age_seen = age
        last = len(self._ages) - 1
        self._ages[age if age < last else last] += 1
        if age > self.max_age_steps:
            self._over += 1
            dt_ms = self.dt_s * 1e3
            return (f"{self.site}: feedback {age * dt_ms:.0f} ms old at step {k}, beyond the "
                    f"{self.max_age_steps * dt_ms:.0f} ms the compensation was sized for "
                    f"(return lag p99.9 {self.ret.lag_quantile_ns(0.999) * 1e-6:.1f} ms)")
        return None

    def age_quantile_steps(self, q: float) -> int:
        """The q-quantile of the ages seen [steps] (max_age_steps + 1: beyond the sizing)."""
        n = sum(self._ages)
        if n == 0:
            return 0
        need = math.ceil(q * n)
        acc = 0
        for i, c in enumerate(self._ages):
            acc += c
            if acc >= need:
                return i
        return len(self._ages) - 1

    def summary(self) -> dict:
        """Per-site figures for the summary [ms]: the ages against the sizing, the return
        path's lag quantiles, jitter and loss."""
        dt_ms = self.dt_s * 1e3
        r = self.ret
        return {"age_p50_ms": self.age_quantile_steps(0.5) * dt_ms,
                "age_p99_ms": self.age_quantile_steps(0.99) * dt_ms,
                "age_max_ms": self.max_age_seen * dt_ms,
                "age_assumed_max_ms": self.max_age_steps * dt_ms,
                "steps_over_sizing": self._over,
                "return_lag_p50_ms": r.lag_quantile_ns(0.5) * 1e-6,
                "return_lag_p999_ms": r.lag_quantile_ns(0.999) * 1e-6,
                "return_jitter_ms": r.jitter_ns * 1e-6,
                "return_loss": r.loss}


def propose_sizing(rtt_s: Sequence[float], dt_s: float, quantile: float = 0.999,
                   margin_steps: int = 2) -> dict[str, float]:
    """A delay-tolerant sizing (``link.<site>``: ``forward_ms``, ``playout_ms``) from round
    trips ``rtt_s`` [s] measured to a site (e.g. at the handshake), for steps of ``dt_s``.

    forward = min(rtt) / 2 (a symmetric link's fastest one way); playout = q(rtt) - min(rtt)
    (the round trip's jitter at ``quantile``, the nearest-rank quantile: an upper bound of one
    way's) + ``margin_steps`` dt, at least one step (the slave takes its targets once per
    tick). Both rounded up to 0.1 ms. Of a handful of samples the quantile is their maximum.
    """
    r = sorted(x for x in rtt_s if math.isfinite(x) and x >= 0)
    if not r or dt_s <= 0 or margin_steps < 0 or not 0 < quantile <= 1:
        raise ValueError("need round trips >= 0, dt_s > 0, margin_steps >= 0, 0 < quantile <= 1")
    q = r[min(len(r) - 1, max(0, math.ceil(quantile * len(r)) - 1))]
    fwd_ms = math.ceil(r[0] / 2 * 1e4 - 1e-6) / 10
    play_ms = math.ceil(max(dt_s, q - r[0] + margin_steps * dt_s) * 1e4 - 1e-6) / 10
    return {"forward_ms": fwd_ms, "playout_ms": play_ms}
