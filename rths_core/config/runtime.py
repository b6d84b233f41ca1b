"""How the test runs: the master's deadlines, timeouts and OS scheduling (``[timing]``), the
recording's part in the test (``[recording]``), the slaves' supervisor (``[safety]``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rths_core.config.base import NonNeg, _Frozen


class TimingConfig(_Frozen):
    deadline_fraction: float = Field(
        0.85, gt=0, lt=1, description="realtime: feedback deadline as a fraction of dt after send"
    )
    max_consecutive_misses: int = Field(
        250, ge=1, description="abort after N deadline misses of a site in a row (250: 0.5 s "
        "at 2 ms, measured to ride out a shared 2-core VM's stalls; docs/faults.md)")
    # always "hold" (a missed step holds the last feedback); kept so that the configs stored in
    # older recordings still load (replay, report)
    miss_policy: Literal["hold"] = "hold"
    afap_timeout_s: float = Field(5.0, gt=0, le=3600,
                                  description="afap: a slave silent this long aborts [s]")
    handshake_timeout_s: float = Field(30.0, gt=0, le=3600,
                                       description="wait for all nodes before arming [s]")
    spin_s: NonNeg = Field(0.0002, description="realtime: short spin before each tick [s]")
    combined_targets: bool = Field(
        True, description="send both slaves' targets in one put (rths/<run>/slaves/target) "
        "instead of one put per slave")
    nice: int | None = Field(
        None, ge=-20, le=19, description="optional nice value of the master and slaves' threads "
        "(< 0 needs root); also env RTHS_NICE")
    cpus: list[int] | None = Field(
        None, description="optional CPU affinity of the master and slaves (isolated cores on a "
        "lab machine); also env RTHS_CPUS=0,1")


class RecordingConfig(_Frozen):
    mode: Literal["bundle", "all"] = Field(
        "bundle", description="bundle: the master forwards each step's targets and feedbacks "
        "(wire bytes) in one message after the exchange and the recorder subscribes to "
        "rths/<run>/master/** only, keeping it off the hot streams; all: the recorder subscribes "
        "to rths/<run>/** (every message anyone publishes, at some cost in latency)")
    bundle_period_s: float | None = Field(
        None, ge=0, le=1.0, description="bundle mode: the master sends the recorder one Bundle "
        "per this many seconds of steps (round(bundle_period_s / dt_s) steps, at least one; "
        "sooner once it holds 16 KiB), each step's messages in it as they were exchanged; 0: "
        "one per step; unset (default): one per step in realtime, one per 0.02 s of steps in "
        "afap. Measured on a 2-core machine, 0.02 s cut the recorder's CPU per step by about "
        "70 us in afap (about 1/8 of all nodes' CPU), and in realtime raised the misses at "
        "1 kHz in 4 of 4 alternating pairs; a master killed outright loses at most this much "
        "of the record's end [s]")
    required: bool = Field(
        True, description="the recording is part of the test: the recorder's death (or a write "
        "error that ends it) aborts the test safely; false: the test goes on unrecorded")
    confirm_timeout_s: float = Field(
        30.0, gt=0, le=3600, description="after its end/abort the master waits up to this long "
        "for the recorder's receipt (file drained, closed and fsynced, written counts); a test "
        "without it is not completed [s]")


class SafetyConfig(_Frozen):
    """The slaves' supervisor (rths_slave.runtime), always on and independent of the master."""

    watchdog_steps: int = Field(
        250, ge=1, le=100_000, description="realtime: a running slave with no valid target for "
        "this many dt goes safe at once (late targets are not valid; afap: after "
        "timing.afap_timeout_s; both paces: at once when the master's liveliness is lost)")
    fresh_steps: float = Field(
        1.0, gt=0, le=1000, description="realtime: a target older than this many dt on arrival "
        "(its send time, through the estimated clock offset) is late: dropped, never executed, "
        "the previous command held for that dt and counted; the run goes on")
    status_rate_hz: float = Field(
        10.0, gt=0, le=1000, description="rate of the slaves' Status messages (plus one on "
        "every state change) [Hz]")
