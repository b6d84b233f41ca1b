"""The in-process run of the step core: every site's loop called directly, no network, through
the one driver (``rths_master.driver.Driver`` over ``rths_master.site.LocalSites``, no clock).

``rths/inprocess.py`` runs the real slave loops (PID + TSC against the emulated plants) this
way, ``rths simulate`` ideal sites; the Zenoh master runs the same driver over the network.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rths_core.config import Config
from rths_master.core import StepCore
from rths_master.driver import Driver, FreeRun
from rths_master.ground import prepare_ground
from rths_master.site import LocalSites, SiteLoop
from rths_master.summary import build_summary


def run_local(cfg: Config, loops: list[SiteLoop], *, pace: str, force_correction: bool = True,
              on_step: Callable[[StepCore], None] | None = None,
              progress: Callable[[int, int], None] | None = None,
              **sections: dict | None) -> tuple[dict, StepCore]:
    """Run ``cfg`` with ``loops`` (one per site, config order); returns (summary, core).
    ``on_step(core)`` after each corrected step; ``progress(seq, n_steps)`` every 0.25 s;
    ``sections``: the summary's named optional sections (``rths_master.summary``)."""
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg, force_correction=force_correction)
    n = core.n_steps
    sites = LocalSites(loops, on_step=(lambda _seq: on_step(core)) if on_step else None)
    driver = Driver(core, progress=(lambda seq: progress(seq, n)) if progress else None)
    t0 = time.monotonic()
    reason = driver.run(sites, FreeRun())
    wall = time.monotonic() - t0
    status = "completed" if reason is None else "aborted"
    if core.monitors is not None:  # the verdict (issue 21: rths_master.quality)
        sections.setdefault("verdict", core.monitors.section(status))
    summary = build_summary(cfg, core.rec, pace=pace, status=status, abort_reason=reason,
                            steps=driver.steps, wall_s=wall, stories=core.stories,
                            amd_limit_tripped_step=core.amd_limit_tripped_step, **sections)
    return summary, core
