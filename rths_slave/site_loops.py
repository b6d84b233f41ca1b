"""Each site's slave loop by kind (the code a slave daemon runs), built from the config."""

from __future__ import annotations

from rths_core.config import Config


def site_seed(cfg: Config, name: str) -> int:
    """Noise seed of site ``name``: run.seed + 100 x its position in the config."""
    return cfg.run.seed + 100 * cfg.site_names().index(name)


def make_loop(cfg: Config, name: str):
    """The ``SlaveLoop`` of site ``name`` (PID + TSC against the site's plant)."""
    site = cfg.sites[name]
    if site.kind == "actuator":
        from rths_slave_actuator.loop import ActuatorLoop
        return ActuatorLoop(site, cfg.run.dt_s, seed=site_seed(cfg, name))
    if site.kind == "table":
        from rths_slave_table.loop import TableLoop
        return TableLoop(site, cfg.run.dt_s, seed=site_seed(cfg, name))
    raise ValueError(f"site {name!r}: unknown kind {site.kind!r}")
