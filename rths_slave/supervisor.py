"""The slave supervisor's public API (``rths_slave.runtime.SlaveRuntime`` implements it): what
its two serve strategies, lockstep (``rths_slave.lockstep.LockstepServe``) and delay-tolerant
(``rths_slave.distant.DistantServe``), call. Each safety rule lives in one of these methods,
so both strategies apply it alike:

    take(rx, t_rx, on_target)   one item of the target stream: wake, target, control
    check_wake()                operator STOP, lost master, watchdog -> safing
    watchdog_expired(t)         running without a valid target for the watchdog's bound
    note_oversleep(over, t)     a timed wait returned late: a late watchdog says by how much
    admit(m, tid, gaps=)        idle, another test's nonce -> dropped; order -> safing (or,
                                with gaps, an old seq dropped)
    values(m, tid)              this site's four values of a Target / Targets
    begin(reason)               armed -> running, the watchdog from now
    execute(seq, v, o, t_rx)    refuse (limits: held) or step, answer; a jump after late
                                targets or a plant fault -> safing
    count_late(seq, lag_ns)     a late target: dropped, counted, the first one logged
    hold(seq, t_rx, flags)      (lockstep) one dt holding the command over a late target
    go_safe(reason, final)      the ramp to the safe state (then ``safe``)
    closed()                    the target channel closed: ramp and end
    status()                    the Status message of now
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from protocol.messages import Status
from protocol.transport import Channel, Received

GO, SKIP, END = 0, 1, 2  # admission: go on with the target; dropped (counted); loop ends

# a strategy's handler of one decoded Target / Targets: (message, type id, t_rx [ns]) -> True
# when the serve loop ends
OnTarget = Callable[[list, int, int], bool]


# realtime: the supervisor's thread wakes the serve loop this long before the watchdog's
# bound, and the lockstep loop polls its channel up to the bound itself: the safing then
# waits on no second thread's wake-up. That wake-up (a session-local put the loop receives)
# has a tail of 1 to 4 ms on this VM under load (a clean clone: safing 3.6 ms past the bound
# when woken 1 ms ahead, its timed waits late by 0.4 ms), so it comes 5 ms ahead: the poll's
# naps (0.1 ms) then last 5 ms of a watchdog that expires, nothing on a run that goes on
WATCHDOG_EARLY_NS = 5_000_000
# a watchdog acting this long past its bound says so in its reason, with how long the OS did
# not run the process meanwhile (its timed waits' longest oversleep): at rest it acts within
# ~0.2 ms of the bound
WATCHDOG_LATE_NS = 1_000_000


@runtime_checkable
class Supervisor(Protocol):
    """The state both strategies read and write besides the methods: the lifecycle ``state``,
    ``pace``, the counters of every Status (``dropped``, ``dropped_stale``, ``late``,
    ``max_lag_ns``...), ``expected`` (the next seq), ``floor_ns`` (min(t_rx - t_send) since
    the arm), ``fresh_ns``, ``dt_ns``, the target channel ``chan`` and the link (None in
    lockstep)."""

    state: str
    pace: str
    expected: int
    floor_ns: int
    fresh_ns: int
    dt_ns: int
    early_ns: int  # realtime: the loop is woken this long before the watchdog's bound
    dropped: int
    dropped_stale: int
    late: int
    max_lag_ns: int
    chan: Channel
    link: Any  # rths_slave.distant.SlaveLink, None in lockstep (that module imports this)

    def take(self, rx: Received, t_rx: int, on_target: OnTarget) -> bool: ...
    def check_wake(self) -> bool: ...
    def watchdog_expired(self, t_mono_ns: int) -> bool: ...
    def watchdog_left_ns(self, t_mono_ns: int) -> int | None: ...
    def watchdog_ns(self) -> int: ...
    def note_oversleep(self, over_ns: int, t_mono_ns: int) -> None: ...
    def admit(self, m: list, tid: int, *, gaps: bool = False) -> int: ...
    def values(self, m: list, tid: int) -> tuple[list, int] | None: ...
    def begin(self, reason: str) -> None: ...
    def execute(self, seq: int, v: list, o: int, t_rx: int, *, valid: bool = True) -> bool: ...
    def hold(self, seq: int, t_rx: int, flags: int) -> None: ...
    def count_late(self, seq: int, lag_ns: int | None = None) -> None: ...
    def go_safe(self, reason: str, final: bool = False) -> None: ...
    def closed(self) -> None: ...
    def status(self) -> Status: ...
