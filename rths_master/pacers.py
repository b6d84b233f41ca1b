"""The Zenoh master's pacers, one per pace (``PACERS``, config ``run.pace``; the driver's
``Pacer``): how to wait for a step's feedback, what a silent step means, when the next step
starts. ``_Afap``: as soon as every feedback is in (received on the loop's thread, a
watchdog against a silent slave); ``_Realtime``: a window of ``deadline_fraction * dt``
after the send, the next step at t0 + (k+1) dt.

Each takes the ``rths_master.loop.MasterLoop`` (not imported here: it imports this module):
its config, its ``FeedbackCollector``, its site names; afap also its feedback channel and
``progress_ns`` (monotonic ns of the last completed step).
"""

from __future__ import annotations

import threading
import time

__all__ = ["PACERS"]


class _Afap:
    """afap pacing: the next step as soon as every feedback is in, received on the loop's
    thread; a watchdog wakes the receive when no step completed for ``afap_timeout_s``."""

    def __init__(self, loop) -> None:
        self.loop = loop
        self.timeout_s = loop.cfg.timing.afap_timeout_s
        self.stopped = threading.Event()

    def start(self) -> None:
        self.loop.progress_ns = time.monotonic_ns()
        threading.Thread(target=self._watchdog, args=(self.stopped,), daemon=True,
                         name="afap-watchdog").start()

    def _watchdog(self, stop: threading.Event) -> None:
        """Wake the blocked feedback receive once no step has completed for
        ``afap_timeout_s``, so a dead or hung slave is noticed (``collect`` then times out)."""
        loop = self.loop
        timeout_ns = int(self.timeout_s * 1e9)
        period = min(0.05, self.timeout_s / 5)
        while not stop.wait(period):
            if time.monotonic_ns() - loop.progress_ns > timeout_ns:
                loop.fb_chan.wake()
                loop.progress_ns = time.monotonic_ns()

    def begin(self, t_start_ns: int) -> None:
        pass

    def wait(self, t_sent_mono_ns: int) -> bool:
        ok = self.loop.collector.collect(self.timeout_s)
        self.loop.progress_ns = time.monotonic_ns()
        return ok

    def silent(self, got: list[bool], seq: int) -> str | None:
        """Why a step without every feedback stops the run (afap: a silent node)."""
        names = self.loop.sites
        silent = [names[i] for i in range(len(names)) if not got[i]]
        return (f"{' and '.join(silent)} silent for {self.timeout_s:.1f} s at step {seq} "
                f"(node died or hung?)") if silent else None

    def tick(self, seq: int, t_m_ns: int) -> bool:
        return False

    def stop(self) -> None:
        self.stopped.set()


class _Realtime:
    """realtime pacing: each feedback window is ``deadline_fraction * dt`` after the send (a
    receiver thread hands the feedback over); the next step at t0 + (k+1) dt (sleep until
    ``spin_s`` before, then spin); more than a period behind re-anchors the clock."""

    def __init__(self, loop) -> None:
        self.col = loop.collector
        t = loop.cfg.timing
        self.dt_ns = int(round(loop.cfg.run.dt_s * 1e9))
        self.deadline_ns = int(t.deadline_fraction * self.dt_ns)
        self.spin_ns = int(t.spin_s * 1e9)
        self.t_tick = 0

    def start(self) -> None:
        pass  # the feedback comes by the transport's callback (FeedbackCollector.on_sample)

    def begin(self, t_start_ns: int) -> None:
        self.t_tick = t_start_ns

    def wait(self, t_sent_mono_ns: int) -> bool:
        # the window is measured from the send, so a step that starts late (the master was
        # descheduled) still gives the slaves their window
        rem = (t_sent_mono_ns + self.deadline_ns - time.monotonic_ns()) * 1e-9
        return self.col.event.wait(rem) if rem > 0 else self.col.event.is_set()

    def silent(self, got: list[bool], seq: int) -> str | None:
        return None  # a miss is held by the step core (timing.max_consecutive_misses)

    def tick(self, seq: int, t_m_ns: int) -> bool:
        dt_ns = self.dt_ns
        self.t_tick += dt_ns
        overran = t_m_ns - self.t_tick > dt_ns
        if overran:
            # more than a period behind: re-anchor the clock instead of running catch-up
            # steps back to back (each step keeps its full window)
            self.t_tick = t_m_ns
        mono = time.monotonic_ns
        rem = self.t_tick - mono()
        if rem > self.spin_ns:
            time.sleep((rem - self.spin_ns) * 1e-9)
        while mono() < self.t_tick:
            pass
        return overran

    def stop(self) -> None:
        pass


PACERS = {"afap": _Afap, "realtime": _Realtime}  # one pacer per pace (config run.pace)
