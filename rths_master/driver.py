"""The one driver of the step core: every run steps ``StepCore`` here, over its ``Sites``
(``rths_master.site``) with a pacer: ``rths simulate``, the in-process run, ``rths run`` /
``rths master`` (Zenoh, lockstep or delay-tolerant), the delay-tolerant study and the vRTHS
benchmark. Per step k -> k+1 = seq:

    seq = core.predict()
    t_mono = sites.set_trial_response(seq, core.targets)
    ok = pacer.wait(t_mono)            # lockstep: every feedback in by the deadline
    rows, got = sites.get_daq_response(seq)
    core.correct(rows, got)
    sites.after_step(seq)
    why = stop requested or (afap, not ok) a silent site or core.check() or sites.check()
    pacer.tick(seq, t_m)               # realtime: sleep to the next tick (True: overran)

The coupling is the sites' (lockstep: each row answers seq; delay-tolerant: the newest answer
compensated for its age) and the pace the pacer's: ``FreeRun`` (no clock: in-process,
simulate, studies), ``Schedule`` (the delay-tolerant master's clock), the Zenoh master's
``_Afap`` / ``_Realtime`` (``rths_master.pacers``: they wait on its feedback receiver).
``Driver.request_stop(reason)`` is the one way to stop a run (any thread; the first reason
wins); the run ends after the step in progress with that reason. Nothing is allocated per
step here: the step's lists are the core's and the sites'.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from rths_master.core import StepCore
from rths_master.site import Sites

__all__ = ["Driver", "FreeRun", "Pacer", "Schedule"]


class Pacer(Protocol):
    """When a step's feedback is due and when the next step starts."""

    def begin(self, t_start_ns: int) -> None:
        """The run starts at ``t_start_ns`` [ns, monotonic]."""
        ...

    def wait(self, t_sent_mono_ns: int) -> bool:
        """Wait for the sites' response to the trial sent at ``t_sent_mono_ns``; False: not
        every site answered in time."""
        ...

    def silent(self, got: list[bool] | None, seq: int) -> str | None:
        """Why a step without every answer stops the run (afap: a silent node), or None."""
        ...

    def tick(self, seq: int, t_m_ns: int) -> bool:
        """Until step ``seq + 1`` may start (``t_m_ns``: now, monotonic); True when the run
        was more than a period behind its clock."""
        ...


class FreeRun:
    """No clock: the next step as soon as this one is done (in-process runs, studies)."""

    __slots__ = ()

    def begin(self, t_start_ns: int) -> None:
        pass

    def wait(self, t_sent_mono_ns: int) -> bool:
        return True

    def silent(self, got: list[bool] | None, seq: int) -> str | None:
        return None

    def tick(self, seq: int, t_m_ns: int) -> bool:
        return False


class Schedule:
    """The delay-tolerant master's clock: step k at t0 + k dt, never waiting for feedback.
    Targets carry their step's scheduled time (their execution time is it plus the playout at
    each slave: a target sent late behind a stall is stale there, never executed late); after
    a stall the master catches up step by step rather than re-anchoring, so the slaves'
    schedules stay aligned. t0 is anchored at the run's first step (``stamp_ns`` or ``tick``
    of the first seq after ``begin``): that step's time is when it is sent. (Anchored at
    ``begin`` with the first seq's time one dt later, the first target was stamped a step
    ahead of its send: its lag of -dt set each slave's schedule offset, the least lag of its
    warm-up, and took a step off the playout of every target after it.)"""

    __slots__ = ("dt_ns", "spin_ns", "t0_wall", "t0_mono", "seq0")

    def __init__(self, dt_s: float, spin_s: float) -> None:
        self.dt_ns = int(round(dt_s * 1e9))
        self.spin_ns = int(spin_s * 1e9)
        self.t0_wall = self.t0_mono = 0  # anchored at the first step (``_anchor``)
        self.seq0 = -1  # the first seq, once anchored

    def begin(self, t_start_ns: int) -> None:
        self.seq0 = -1

    def _anchor(self, seq: int) -> None:
        """Step ``seq`` (the run's first) is now: t0 = now - seq dt, on both clocks."""
        back = seq * self.dt_ns
        self.t0_wall = time.time_ns() - back
        self.t0_mono = time.monotonic_ns() - back
        self.seq0 = seq

    def stamp_ns(self, seq: int) -> int:
        """Step ``seq``'s scheduled time (wall clock, ns)."""
        if self.seq0 < 0:
            self._anchor(seq)
        return self.t0_wall + seq * self.dt_ns

    def wait(self, t_sent_mono_ns: int) -> bool:
        return True

    def silent(self, got: list[bool] | None, seq: int) -> str | None:
        return None

    def tick(self, seq: int, t_m_ns: int) -> bool:
        """Until step ``seq + 1``'s time (sleep, then spin the last ``spin_s``); True when
        already more than a step behind it."""
        if self.seq0 < 0:
            self._anchor(seq)
        mono = time.monotonic_ns
        t_tick = self.t0_mono + (seq + 1) * self.dt_ns
        rem = t_tick - mono()
        if rem > self.spin_ns:
            time.sleep((rem - self.spin_ns) * 1e-9)
        while mono() < t_tick:
            pass
        return rem < -self.dt_ns


class Driver:
    """Steps ``core`` over a run's sites with a pacer (``run``), until the last step or a
    reason to stop.

    ``progress(seq)``: every ``progress_every_s`` [s] of wall time; ``period_ns``: per step
    the time since the previous one [ns] (an array of ``core.n_steps + 1``, filled when
    given); ``wake``: called by ``request_stop`` to unblock the sites' wait (the Zenoh
    feedback receive). After ``run``: ``steps`` (the last corrected seq), ``overruns``."""

    def __init__(self, core: StepCore, *, progress: Callable[[int], None] | None = None,
                 progress_every_s: float = 0.25, period_ns: np.ndarray | None = None,
                 wake: Callable[[], None] | None = None) -> None:
        self.core = core
        self.progress = progress
        self.progress_every_s = progress_every_s
        self.period_ns = period_ns
        self.wake = wake
        self.stop_reason: str | None = None
        self.finished = False  # the sites' input ended early (``finish``)
        # after each completed step: on_step(seq, period_ns) (the master's monitors, samples)
        self.on_step: Callable[[int, int], None] | None = None
        self._lock = threading.Lock()
        self.steps = 0
        self.overruns = 0

    def request_stop(self, reason: str) -> bool:
        """Stop the run after the step in progress (or before its first) with ``reason``;
        True if this was the first request (a later one keeps the first reason)."""
        with self._lock:
            first = self.stop_reason is None
            if first:
                self.stop_reason = reason
        if self.wake is not None:
            self.wake()
        return first

    def finish(self) -> None:
        """The run's input ended before its last step (an OpenFresco client's DIE): the run
        completes, without a reason, before the next step."""
        self.finished = True

    def run(self, sites: Sites, pacer: Pacer) -> str | None:
        """Every step k -> k+1 until the last (returns None) or a reason to stop (returned)."""
        core = self.core
        mono = time.monotonic_ns
        periods = self.period_ns
        progress = self.progress
        prog_every_ns = int(self.progress_every_s * 1e9)
        t_prev = mono()
        next_prog = t_prev + prog_every_ns
        if self.stop_reason is not None:  # stopped before the start: no step at all
            return self.stop_reason
        pacer.begin(t_prev)
        send, receive = sites.set_trial_response, sites.get_daq_response
        after, check_sites = sites.after_step, sites.check
        targets = core.targets
        on_step = self.on_step
        for _ in range(core.n_steps):
            if self.finished or self.stop_reason is not None:  # asked during the last tick
                return self.stop_reason
            seq = core.predict()
            t_sent = send(seq, targets)
            ok = pacer.wait(t_sent)
            rows, got = receive(seq)
            core.correct(rows, got)
            after(seq)
            self.steps = seq
            # the truest reason first: a stop requested from another thread (a dead node, a
            # slave gone safe, the operator), a silent site, the core's policy, the coupling's
            reason = core.check() if self.stop_reason is None else None
            why = check_sites()
            silent = None if ok else pacer.silent(got, seq)
            abort = self.stop_reason or silent or reason or why
            if abort is not None:
                return abort
            t_m = mono()
            if periods is not None:
                periods[seq] = t_m - t_prev
            if on_step is not None:
                on_step(seq, t_m - t_prev)
            t_prev = t_m
            if progress is not None and t_m >= next_prog:
                next_prog = t_m + prog_every_ns
                progress(seq)
            if pacer.tick(seq, t_m):
                self.overruns += 1
        return None
