"""A whole RTHS test in one process: the master's model and both slaves' loops, step by step.

The same sequence as the distributed afap run (``rths_master.loop``), without a network:

    seq = model.predict()                       targets for step k+1
    actuator.step(*model.act_target)            the slaves' own loop code
    table.step(*model.tab_target)
    model.correct(f_m, q_m)                     force correction, equilibrium for a_{k+1}

with the same safety checks (AMD limit sensor, drift beyond what the actuator stroke allows,
actuator stroke flag): an unstable test is stopped and reported as ``aborted``. Deterministic
for a given config and seed. Useful for tests, parameter studies and CI.
"""

from __future__ import annotations

import time

import numpy as np

from protocol.messages import FLAG_LIMIT_SWITCH, FLAG_STROKE
from rths.config import Config
from rths_master.ground import prepare_ground
from rths_master.model import MasterModel
from rths_master.summary import REC_KEYS, build_summary
from rths_slave_actuator.loop import ActuatorLoop
from rths_slave_table.loop import TableLoop


def run_inprocess(cfg: Config) -> tuple[dict, dict[str, np.ndarray]]:
    """Run ``cfg`` in-process; returns (summary as ``rths run`` writes it, per-step records).

    Records (index = seq, arrays of n + 1; only [0, steps] is filled): as the master's.
    """
    dt = cfg.run.dt_s
    ag, zg = prepare_ground(cfg)
    model = MasterModel(cfg, ag, zg)
    act = ActuatorLoop(cfg.actuator, dt, cfg.run.seed)
    tab = TableLoop(cfg.table, dt, cfg.run.seed + 100)
    n = model.n_steps
    rec = {k: np.zeros(n + 1) for k in REC_KEYS}
    r = [rec[k] for k in REC_KEYS]
    at, tt = model.act_target, model.tab_target
    fa, ft = act.out, tab.out
    stroke_x = cfg.actuator.plant.stroke_m / cfg.coupling.disp_scale
    status, reason, steps = "completed", None, 0
    t0 = time.monotonic()
    for _ in range(n):
        seq = model.predict()
        act.step(at[0], at[1], at[2], at[3])
        tab.step(tt[0], tt[1], tt[2], tt[3])
        model.correct(fa[3], ft[3])
        integ = model.integ
        x = integ.x
        for arr, val in zip(r, (x, integ.v, integ.a, integ.a + model.ag[seq], at[0], fa[0],
                                model.f_m, model.f_corr, tt[0], ft[0], ft[2], tt[3], ft[3],
                                ft[9], model.u), strict=True):
            arr[seq] = val
        steps = seq
        if int(ft[11]) & FLAG_LIMIT_SWITCH:
            status, reason = "aborted", f"AMD limit sensor tripped at step {seq}"
            break
        if abs(x) > stroke_x or int(fa[11]) & FLAG_STROKE:
            status, reason = "aborted", (
                f"drift {x * 1e3:+.1f} mm exceeds what the actuator stroke allows "
                f"({stroke_x * 1e3:.0f} mm) at step {seq}: unstable test stopped")
            break
    wall = time.monotonic() - t0
    summary = build_summary(cfg, "inprocess", status, reason, steps, rec, None, 0, wall)
    return summary, rec
