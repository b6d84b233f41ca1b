"""A whole RTHS test in one process: the step core and every site's own slave loop (PID + TSC
against the emulated plant), step by step, without a network: the local emulated sites
(``emulated_loops``, as ``rths_master.site.LocalSites``) through the one driver
(``rths_master.local.run_local``).

The same core, safety policy and record as the distributed run (``rths_master.loop``);
deterministic for a given config and seed. Useful for tests, parameter studies and CI.
"""

from __future__ import annotations

from rths_core.config import Config
from rths_master.core import StepRecord
from rths_master.local import run_local
from rths_slave.servo import ServoLoop
from rths_slave.site_loops import make_loop


def emulated_loops(cfg: Config) -> list[ServoLoop]:
    """Every site's real slave loop against its emulated plant (config order)."""
    return [make_loop(cfg, name) for name in cfg.site_names()]


def run_inprocess(cfg: Config) -> tuple[dict, StepRecord]:
    """Run ``cfg`` in-process; returns (summary as ``rths run`` writes it, the step record)."""
    summary, core = run_local(cfg, emulated_loops(cfg), pace="inprocess")
    return summary, core.rec
