"""Ideal sites for ``rths simulate``: the specimen is deformed exactly to the target and the
table reproduces it exactly; the emulated specimen (RC column or linear) and the emulated AMD
(with its limits) still give the forces. Same ``SlaveLoop`` interface as the servo loops
(``step`` fills ``out`` in ``protocol.messages.FEEDBACK_VALUES`` order), no delay, no noise;
the driver steps them as ``rths_master.site.LocalSites``. Each kind's ideal site is its
registry entry's (``rths_slave.kinds``)."""

from __future__ import annotations

from rths_core.config import Config
from rths_slave.kinds import ideal_loop


def ideal_loops(cfg: Config) -> list:
    """Every site's ideal loop (config order)."""
    return [ideal_loop(cfg.sites[n], cfg.run.dt_s) for n in cfg.site_names()]


__all__ = ["ideal_loop", "ideal_loops"]
