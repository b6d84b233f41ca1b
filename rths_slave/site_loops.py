"""Each site's servo loop (the code a slave daemon runs), built from the config."""

from __future__ import annotations

from rths_core.config import Config
from rths_slave.kinds import site_index, site_seed
from rths_slave.servo import ServoLoop

__all__ = ["make_loop", "site_index", "site_seed"]


def make_loop(cfg: Config, name: str) -> ServoLoop:
    """The ``ServoLoop`` of site ``name`` (PID + TSC against the site's plant), seeded with
    the site's seed; an unknown site is a ValueError."""
    seed = site_seed(cfg, name)
    return ServoLoop(cfg.sites[name], cfg.run.dt_s, seed=seed)
