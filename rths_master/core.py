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
from rths_master.kinds import kind_of, limit_names
from rths_master.model_build import build_model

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
        self.x = np.zeros((n, n_dof))
        self.v = np.zeros((n, n_dof))
        self.a = np.zeros((n, n_dof))
        self.a_abs = np.zeros((n, n_dof))
        self.restoring = np.zeros((n, n_dof))
        self.control = np.zeros((n, n_dof))
        self.target = {s: np.zeros((n, N_TV)) for s in sites}
        self.feedback = {s: np.zeros((n, N_FB)) for s in sites}
        self.force_corr = {s: np.zeros(n) for s in sites}
        self.u = {s: np.zeros(n) for s in sites}
        self.held = {s: np.zeros(n, dtype=bool) for s in sites}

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
        self.minus_m_iota = -(m.M @ m.iota)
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

    @property
    def x(self) -> np.ndarray:
        return self.integ.x

    def predict(self) -> int:
        """Advance to step k+1 and fill every site's targets; returns k+1 (the seq)."""
        integ = self.integ
        integ.predict()
        k1 = self.k + 1
        self.k = k1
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
        x = self.integ.x
        r = self.restoring
        c = self.control
        self.numerical.compute(x, r)
        c.fill(0.0)
        fm, fcorr = self.force_meas, self.force_corr
        for i, setup in enumerate(self.setups):
            f = forces[i]
            fm[i] = f
            fcorr[i] = setup.apply(f, r, c)
        f_ext = self.f_ext
        np.multiply(self.minus_m_iota, self.ag[k], out=f_ext)
        f_ext += c
        self.integ.correct(f_ext, r)
        self._record(k)

    def _record(self, k: int) -> None:
        integ = self.integ
        rec = self.rec
        rec.x[k] = integ.x
        rec.v[k] = integ.v
        rec.a[k] = integ.a
        a_abs = rec.a_abs[k]
        a_abs[:] = integ.a
        a_abs += self.ag[k]
        rec.restoring[k] = self.restoring
        rec.control[k] = self.control
        flags = self.flags
        for i, name in enumerate(self.names):
            rec.target[name][k] = self.targets[i]
            rec.feedback[name][k] = self.last[i]
            rec.force_corr[name][k] = self.force_corr[i]
            rec.u[name][k] = getattr(self.setups[i], "u", 0.0)
            if flags and self.consec[i]:
                rec.held[name][k] = True

    # -- the one safety policy --------------------------------------------------------------
    def check(self) -> str | None:
        """Why the test must stop after this step, or None. Misses (``timing.
        max_consecutive_misses`` in a row), a site that went safe on its own, any site's limit
        flag (``protocol.messages.FLAGS_LIMIT``: stroke, refused target, velocity, jump,
        acceleration, force), the AMD limit sensor / stopper (``amd_control.
        abort_on_limit_sensor``), and a specimen deformation beyond what its actuator's stroke
        allows (an unstable test)."""
        seq = self.k
        mm = self.max_miss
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
