"""The coupling of the master and the sites (``[link]``): lockstep, or delay-tolerant with
per-site forward delay and playout [ms] and the master's feedback-age compensation.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from rths_core.config.base import NonNeg, Positive, _Frozen


class LinkSiteConfig(_Frozen):
    """One site's link in the delay-tolerant coupling (docs/distributed.md: sizing)."""

    forward_ms: NonNeg = Field(
        0.0, description="the fastest one-way delay master -> site, measured (rths latency: "
        "half the minimum round trip on a symmetric link) [ms]")
    playout_ms: NonNeg = Field(
        0.0, description="the lag above the fastest forward delay a target may take and still "
        "run on time (the link's jitter quantile plus a margin); later ones are stale [ms]")
    max_age_ms: Positive | None = Field(
        None, description="the master aborts when this site's newest feedback is older [ms] "
        "(default: 3 forward + playout + 20 steps: the return, one TCP retransmission, margin; "
        "at least timing.max_consecutive_misses steps, lockstep's tolerance of stalls)")

    def ahead_steps(self, dt_s: float) -> int:
        """Steps between a target's send and its execution, which the slave runs ahead."""
        return max(1, math.ceil((self.forward_ms + self.playout_ms) * 1e-3 / dt_s - 1e-9))

    def max_age_steps(self, dt_s: float) -> int:
        """The feedback age [steps] the compensation is sized for."""
        if self.max_age_ms is not None:
            return max(1, math.floor(self.max_age_ms * 1e-3 / dt_s + 1e-9))
        return math.ceil((3 * self.forward_ms + self.playout_ms) * 1e-3 / dt_s - 1e-9) + 20


class LinkConfig(_Frozen):
    """How the master and the sites are coupled: ``lockstep`` (every step waits for every
    site's feedback, the default) or ``delay_tolerant`` (labs far apart: the master on its own
    clock compensating the feedback's age, each slave on its own from a playout buffer;
    docs/distributed.md)."""

    coupling: Literal["lockstep", "delay_tolerant"] = "lockstep"
    compensation: Literal["none", "stiffness", "lead"] = Field(
        "stiffness", description="the master's compensation of the feedback's age: none "
        "(hold), stiffness (on-line chord stiffness prediction, chosen by measurement), lead")
    stiffness_forgetting: float = Field(
        0.99, gt=0, le=1, description="forgetting factor of the on-line stiffness (memory "
        "~ 1/(1 - lambda) feedbacks)")
    extrapolate: bool = Field(
        True, description="the slave runs its targets ahead over the forward delay and "
        "playout, extrapolated (the TSC idea applied to the link)")
    extrapolation_order: int = Field(2, ge=0, le=2, description="order of that extrapolation")
    max_extrapolate_steps: int = Field(
        10, ge=0, le=10_000, description="a gap in the target stream (a loss, a stall) is "
        "bridged by extrapolation for at most this many steps, then the command is held")
    buffer_steps: int = Field(
        256, ge=1, le=100_000, description="the playout buffer's bound: targets more than this "
        "many steps ahead of the last executed are dropped")
    stats_rate_hz: float = Field(
        2.0, gt=0, le=1000, description="delay-tolerant: the master's per-site link figures "
        "(LinkStats on rths/<run>/master/link, both directions, the feedback's age) per second "
        "[Hz]")
    default: LinkSiteConfig = LinkSiteConfig()
    sites: dict[str, LinkSiteConfig] = Field(
        default_factory=dict, description="per-site links (by site name) instead of default")

    def site(self, name: str) -> LinkSiteConfig:
        return self.sites.get(name, self.default)
