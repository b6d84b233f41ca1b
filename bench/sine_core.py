"""The per-step micro-benchmarks' step core: the config's model driven by a 2 Hz sine ground
acceleration (0.5 m/s^2; table displacement -a_g / omega^2), no record file, no plant; with one
zero feedback row per site (``N_FB`` values, the flags an int, as decoded from the wire)."""

from __future__ import annotations

import math

import numpy as np


def sine_core(cfg, samples: int, **kw) -> tuple:
    """(``StepCore`` over ``samples`` ground samples at the config's dt, its feedback rows);
    ``kw`` to ``StepCore`` (e.g. ``force_correction=False``)."""
    from rths_master.core import N_FB, StepCore

    omega = 2 * math.pi * 2.0
    ag = 0.5 * np.sin(omega * np.arange(samples) * cfg.run.dt_s)
    core = StepCore(cfg, ag, -ag / omega ** 2, **kw)
    return core, [[0.0] * (N_FB - 1) + [0] for _ in range(core.n_sites)]
