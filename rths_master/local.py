"""The in-process driver of the step core: every site's loop called directly, no network.

    seq = core.predict(); loop_i.step(*core.targets[i]); core.correct([loop_i.out]);
    core.check()

``rths/inprocess.py`` runs the real slave loops (PID + TSC against the emulated plants) this
way, ``rths simulate`` ideal sites; the Zenoh master runs the same core over the network.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rths_core.config import Config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.summary import build_summary


def run_local(cfg: Config, loops: list, *, pace: str, force_correction: bool = True,
              on_step: Callable[[StepCore], None] | None = None,
              progress: Callable[[int, int], None] | None = None,
              **sections: dict | None) -> tuple[dict, StepCore]:
    """Run ``cfg`` with ``loops`` (one per site, config order); returns (summary, core).
    ``sections``: the summary's named optional sections (``rths_master.summary``)."""
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg, force_correction=force_correction)
    outs = [lp.out for lp in loops]
    steps_ = [lp.step for lp in loops]
    targets = core.targets
    status, reason, steps = "completed", None, 0
    n = core.n_steps
    t0 = time.monotonic()
    for _ in range(n):
        seq = core.predict()
        for step, t in zip(steps_, targets, strict=True):
            step(t[0], t[1], t[2], t[3])
        core.correct(outs)
        steps = seq
        if on_step is not None:
            on_step(core)
        if progress is not None and seq % 500 == 0:
            progress(seq, n)
        reason = core.check()
        if reason is not None:
            status = "aborted"
            break
    wall = time.monotonic() - t0
    if core.monitors is not None:  # the verdict (issue 21: rths_master.quality)
        sections.setdefault("verdict", core.monitors.section(status))
    summary = build_summary(cfg, pace, status, reason, steps, core.rec, None, 0, wall,
                            core.stories, amd_limit_tripped_step=core.amd_limit_tripped_step,
                            **sections)
    return summary, core
