"""The step core: one RTHS step, the same for every driver (Zenoh master, in-process,
simulate, replay).

    seq = core.predict()          explicit x_{k+1}, v_{k+1}; every site's targets (its setup)
    ... the driver moves core.targets[i] to site i and its feedback back ...
    core.correct(feedbacks, got)  per site: held on a miss, force -> model (setup), equilibrium
                                  for a_{k+1}; the step's record
    reason = core.check()         the one safety policy (None = go on)

Equation of motion of the numerical substructure (relative DOFs x, ground z):

    M x'' + C x' + R(x) = -M iota z'' + F_amd,   R = R_num(x) + sum_sites R_site

Drivers own only pacing (an injected clock) and transport; everything the step computes and
records, and every reason to stop, lives here.
"""

from __future__ import annotations

import numpy as np

from protocol.messages import FEEDBACK_VALUES, FLAG_HELD, FLAG_SAFE, TARGET_VALUES
from rths_core.config import Config
from rths_core.numerics.integrators import ChenRiclesMdof
from rths_core.numerics.restoring import NumericalRestoring
from rths_master.kinds import kind_of, limit_names
from rths_master.model_build import build_model
from rths_master.quality import QualityMonitors

N_TV = len(TARGET_VALUES)
N_FB = len(FEEDBACK_VALUES)
FB_I = {name: i for i, name in enumerate(FEEDBACK_VALUES)}
TV_I = {name: i for i, name in enumerate(TARGET_VALUES)}
_F = FB_I["force_n"]
_FLAGS = FB_I["flags"]

__all__ = ["StepCore", "StepRecord", "limit_names"]


class StepRecord:
    """Per-step arrays (row = seq, 0..n; only 0..steps is filled), the record every driver
    keeps: per DOF ``x``, ``v``, ``a`` (relative), ``a_abs``, ``restoring``, ``control``; per
    site ``target[site]`` (columns ``TARGET_VALUES``), ``feedback[site]`` (``FEEDBACK_VALUES``,
    the values the model used: held ones on a miss), ``force_corr[site]`` (f~_m / q_m),
    ``held[site]``; ``u`` per site (AMD desired force on the model, tables)."""

    def __init__(self, n_steps: int, n_dof: int, sites: list[str]) -> None:
        n = n_steps + 1
        self.sites = list(sites)
        ns = len(self.sites)
        d = n_dof
        # one row per step holds everything (the step core writes it in one assignment); the
        # per-DOF arrays and the per-site dicts are views into it (column blocks)
        widths = (d, d, d, d, d, d, ns * N_TV, ns * N_FB, ns, ns)
        self.data = np.zeros((n, sum(widths)))
        cols = np.cumsum((0, *widths))
        blocks = [self.data[:, cols[j]:cols[j + 1]] for j in range(len(widths))]
        self.x, self.v, self.a, self.a_abs, self.restoring, self.control = blocks[:6]
        self.target_all = blocks[6].reshape(n, ns, N_TV)  # [step, site, value]
        self.feedback_all = blocks[7].reshape(n, ns, N_FB)
        self.force_corr_all, self.u_all = blocks[8], blocks[9]
        self.held_all = np.zeros((n, ns), dtype=bool)
        self.target = {s: self.target_all[:, i] for i, s in enumerate(self.sites)}
        self.feedback = {s: self.feedback_all[:, i] for i, s in enumerate(self.sites)}
        self.force_corr = {s: self.force_corr_all[:, i] for i, s in enumerate(self.sites)}
        self.u = {s: self.u_all[:, i] for i, s in enumerate(self.sites)}
        self.held = {s: self.held_all[:, i] for i, s in enumerate(self.sites)}

    def tgt(self, site: str, name: str) -> np.ndarray:
        """Column ``name`` (a ``Target`` value field) of ``site``'s targets."""
        return self.target[site][:, TV_I[name]]

    def fb(self, site: str, name: str) -> np.ndarray:
        """Column ``name`` (a ``Feedback`` value field) of ``site``'s feedback."""
        return self.feedback[site][:, FB_I[name]]


class StepCore:
    """The numerical substructure, the sites' setups, the safety policy and the record."""

    def __init__(self, cfg: Config, ground_accel_mps2: np.ndarray, ground_disp_m: np.ndarray,
                 *, force_correction: bool = True) -> None:
        if len(ground_accel_mps2) != len(ground_disp_m):
            raise ValueError("ground acceleration and displacement differ in length")
        self.cfg = cfg
        dt = cfg.run.dt_s
        self.dt = dt
        m = build_model(cfg)
        self.model = m
        self.n_dof = m.n_dof
        self.integ = m.integrator
        self.numerical = m.numerical
        self.stories = m.stories
        self.minus_m_iota = -m.structure.ground_load  # -M iota (a partitioned model: full M)
        # plain Python lists: indexing them on the hot path allocates nothing new
        self.ag: list[float] = [float(v) for v in ground_accel_mps2]
        self.zg: list[float] = [float(v) for v in ground_disp_m]
        self.n_steps = len(self.ag) - 1
        self.names = cfg.site_names()
        self.kinds = [cfg.sites[n].kind for n in self.names]
        self.site_kinds = [kind_of(cfg.sites[n]) for n in self.names]
        self.setups = [sk.make_setup(n, cfg.sites[n], cfg, force_correction=force_correction)
                       for n, sk in zip(self.names, self.site_kinds, strict=True)]
        ns = len(self.names)
        self.n_sites = ns
        # the step's targets per site (disp, vel, accel, force) and all of them in one list
        self.targets = [[0.0] * N_TV for _ in range(ns)]
        self.flat = [0.0] * (N_TV * ns)
        # feedback the model used per site (held on a miss), consecutive misses, counts
        self.last = [[0.0] * (N_FB - 1) + [0] for _ in range(ns)]
        self.consec = [0] * ns
        self.misses = [0] * ns
        self.force_meas = [0.0] * ns
        self.force_corr = [0.0] * ns
        self.restoring = np.zeros(self.n_dof)
        self.control = np.zeros(self.n_dof)
        self.f_ext = np.zeros(self.n_dof)
        self.flags = 0
        self.amd_limit_tripped_step: int | None = None
        t = cfg.timing
        self.max_miss = t.max_consecutive_misses
        self.abort_on_limit = cfg.amd_control.abort_on_limit_sensor
        self.rec = StepRecord(self.n_steps, self.n_dof, self.names)
        self._row = [0.0] * self.rec.data.shape[1]  # the record's row, reused every step
        self._j_tg = 6 * self.n_dof  # where the targets start in it
        # one DOF: the step in Python floats (numpy's per-call cost on 1-element arrays was
        # most of the step); the same operations in the same order, so bit-identical
        self._scalar = _ScalarChenRicles.of(self)
        # the integrity monitors (issue 21): they only read the step, after its record
        acc = cfg.acceptance
        self.monitors = QualityMonitors(self, acc) if acc.enabled else None
        self.reset()

    def reset(self) -> None:
        self.k = 0
        # at rest: a_0 from equilibrium with R = 0, F = 0
        a0 = np.linalg.solve(self.model.M, self.minus_m_iota * self.ag[0])
        self.integ.reset(np.zeros(self.n_dof), np.zeros(self.n_dof), a0)
        self.numerical.reset()
        for s in self.setups:
            s.reset()
        self.amd_limit_tripped_step = None
        if self.monitors is not None:
            self.monitors.reset()

    @property
    def x(self) -> np.ndarray:
        return self.integ.x

    def predict(self) -> int:
        """Advance to step k+1 and fill every site's targets; returns k+1 (the seq)."""
        k1 = self.k + 1
        self.k = k1
        sc = self._scalar
        if sc is not None:
            sc.predict()
            x, v, a = sc.xs, sc.vs, sc.aps
        else:
            integ = self.integ
            integ.predict()
            x, v, a = integ.x, integ.v, integ.a_pred
        z, ag = self.zg[k1], self.ag[k1]
        flat = self.flat
        j = 0
        for setup, out in zip(self.setups, self.targets, strict=True):
            setup.targets(x, v, a, z, ag, out)
            flat[j:j + N_TV] = out
            j += N_TV
        return k1

    def correct(self, feedbacks: list, got: list[bool] | None = None) -> None:
        """Close step k+1 with each site's feedback (``FEEDBACK_VALUES`` order); a site with
        ``got[i]`` False missed its deadline: its last values are held and counted."""
        last = self.last
        flags = 0
        for i in range(self.n_sites):
            if got is None or got[i]:
                last[i][:] = feedbacks[i]
                self.consec[i] = 0
            else:
                self.misses[i] += 1
                self.consec[i] += 1
                flags |= FLAG_HELD
        self.flags = flags
        self.correct_forces([fb[_F] for fb in last])

    def correct_forces(self, forces: list[float]) -> None:
        """The model's part of ``correct``: measured force per site -> a_{k+1}; record."""
        k = self.k
        sc = self._scalar
        if sc is not None:
            r, c = sc.restoring_start(), sc.cs
            c[0] = 0.0
        else:
            r, c = self.restoring, self.control
            self.numerical.compute(self.integ.x, r)
            c.fill(0.0)
        fm, fcorr = self.force_meas, self.force_corr
        for i, setup in enumerate(self.setups):
            f = forces[i]
            fm[i] = f
            fcorr[i] = setup.apply(f, r, c)
        if sc is not None:
            sc.correct(self.ag[k], self.restoring, self.control)
        else:
            f_ext = self.f_ext
            np.multiply(self.minus_m_iota, self.ag[k], out=f_ext)
            f_ext += c
            self.integ.correct(f_ext, r)
        self._record(k)

    def _record(self, k: int) -> None:
        """Step ``k``'s row of the record, built as one list and written at once."""
        integ = self.integ
        ag = self.ag[k]
        row = self._row
        if self._scalar is not None:
            x, v, a = integ.x.item(0), integ.v.item(0), integ.a.item(0)
            row[0:6] = (x, v, a, a + ag, self.restoring.item(0), self.control.item(0))
        else:
            a = integ.a.tolist()
            row[0:self._j_tg] = [*integ.x.tolist(), *integ.v.tolist(), *a,
                                 *[ai + ag for ai in a], *self.restoring.tolist(),
                                 *self.control.tolist()]
        j = self._j_tg
        row[j:j + len(self.flat)] = self.flat
        j += len(self.flat)
        for fb in self.last:
            row[j:j + N_FB] = fb
            j += N_FB
        ns = self.n_sites
        row[j:j + ns] = self.force_corr
        row[j + ns:] = [s.u for s in self.setups]
        self.rec.data[k] = row
        if self.flags:
            self.rec.held_all[k] = [c > 0 for c in self.consec]
        if self.monitors is not None:
            self.monitors.update()

    # -- the one safety policy --------------------------------------------------------------
    def check(self) -> str | None:
        """Why the test must stop after this step, or None. Misses (``timing.
        max_consecutive_misses`` in a row), a site that went safe on its own, any site's limit
        flag (``protocol.messages.FLAGS_LIMIT``: stroke, refused target, velocity, jump,
        acceleration, force), the AMD limit sensor / stopper (``amd_control.
        abort_on_limit_sensor``), a specimen deformation beyond what its actuator's stroke
        allows (an unstable test), and an integrity monitor past its fail threshold
        (``acceptance.abort_on``, ``rths_master.quality``)."""
        seq = self.k
        mm = self.max_miss
        if self.flags & FLAG_HELD or mm <= 0:  # a site missed this step (else none counts)
            who = [self.names[i] for i, c in enumerate(self.consec) if c >= mm]
            if who:
                return f"{mm} consecutive deadline misses of {' and '.join(who)} at step {seq}"
        for i, sk in enumerate(self.site_kinds):
            fl = int(self.last[i][_FLAGS])
            if fl & FLAG_SAFE:
                return f"{self.names[i]} went to its safe state on its own at step {seq}"
            why = sk.check(self, i, fl)  # the kind's own limits (rths_master.kinds)
            if why is not None:
                return why
        if self.monitors is not None:  # acceptance.abort_on: a monitor past its fail
            return self.monitors.check()
        return None

    # -- the step as a State message --------------------------------------------------------
    def state_fields(self, t_ns: int, rtt_ns: list[int], out: list) -> list:
        """Fill ``out`` with the State fields of the step just corrected (model order)."""
        integ = self.integ
        k = self.k
        out[0] = k
        out[1] = t_ns
        out[2] = k * self.dt
        out[3] = integ.x.tolist()
        out[4] = integ.v.tolist()
        out[5] = integ.a.tolist()
        out[6] = self.rec.a_abs[k].tolist()
        out[7] = self.ag[k]
        out[8] = self.zg[k]
        out[9] = self.restoring.tolist()
        out[10] = self.control.tolist()
        out[11] = self.force_meas
        out[12] = self.force_corr
        out[13] = rtt_ns
        out[14] = self.consec
        out[15] = self.flags
        return out


class _ScalarChenRicles:
    """The one-DOF step of ``ChenRiclesMdof`` and ``NumericalRestoring`` in Python floats:
    the operations of their numpy code (1 x 1 products, the same order), so the results are
    bit-identical. The integrator's arrays stay the state (read and written each step), so
    every reader (record, State, replay) and a caller that resets them see the same.
    Setups index 1-element lists."""

    __slots__ = ("integ", "dt", "dta", "dt2a", "c", "m_inv", "kn", "springs", "mmi",
                 "xs", "vs", "aps", "rs", "cs")

    @classmethod
    def of(cls, core: StepCore) -> _ScalarChenRicles | None:
        integ = core.integ
        if (core.n_dof != 1 or type(integ) is not ChenRiclesMdof
                or type(core.numerical) is not NumericalRestoring):  # e.g. OpenSees: no K_num
            return None
        return cls(core)

    def __init__(self, core: StepCore) -> None:
        integ = core.integ
        self.integ = integ
        self.dt = float(integ.dt)
        self.dta = float(integ._dt_alpha[0, 0])
        self.dt2a = float(integ._dt2_alpha[0, 0])
        self.c = float(integ.C[0, 0])
        self.m_inv = float(integ._m_inv[0, 0])
        num = core.numerical
        self.kn = float(num.K_num[0, 0])
        self.springs = tuple(sp for _b, _a, sp in num._springs)
        self.mmi = float(core.minus_m_iota[0])
        self.xs, self.vs, self.aps, self.rs, self.cs = [0.0], [0.0], [0.0], [0.0], [0.0]

    def predict(self) -> None:
        """x, v explicit from the integrator's state (its arrays stay the state: a caller may
        reset them)."""
        integ = self.integ
        ix, iv = integ.x, integ.v
        a = integ.a.item(0)
        v0 = iv.item(0)
        x = ix.item(0) + v0 * self.dt
        x = x + self.dt2a * a
        v = v0 + self.dta * a
        self.xs[0], self.vs[0], self.aps[0] = x, v, a
        integ.a_pred[0] = a
        ix[0] = x
        iv[0] = v

    def restoring_start(self) -> list:
        """R_num(x) of the numerical part (linear plus story springs) in ``rs``."""
        x = self.integ.x.item(0)
        r = self.kn * x
        for sp in self.springs:
            r = r + sp.force(x)
        self.rs[0] = r
        return self.rs

    def correct(self, ag: float, restoring: np.ndarray, control: np.ndarray) -> None:
        """a_{k+1} = M^-1 (f_ext - C v - R) with f_ext = -M iota ag + control."""
        r, c = self.rs[0], self.cs[0]
        f = self.mmi * ag
        f = f + c
        t = f - self.c * self.integ.v.item(0)
        t = t - r
        self.integ.a[0] = self.m_inv * t
        restoring[0] = r
        control[0] = c
