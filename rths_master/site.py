"""The Site: the one interface between the step core and its experimental parts (OpenFresco's
``setTrialResponse`` / ``getDaqResponse``), whatever they are: ideal, emulated in process,
remote over Zenoh in lockstep, remote over the delay-tolerant link, or an emulated link.

The driver (``rths_master.driver.Driver``) talks to all of a run's sites at once, as a
``Sites``; per step k -> k+1 = seq:

    t_mono = sites.set_trial_response(seq, core.targets)   # every site's trial (targets)
    ... the pacer waits for the measured response (lockstep) or not (delay-tolerant) ...
    rows, got = sites.get_daq_response(seq)   # per site FEEDBACK_VALUES; got None = all in
    core.correct(rows, got)
    sites.after_step(seq)                     # the step's record / state out (may be a no-op)
    reason = sites.check()                    # the coupling's own reason to stop, or None

``trial`` = the site's targets for seq (``protocol.messages.TARGET_VALUES``: disp, vel,
accel, force, SI); ``daq`` = its measured response (``FEEDBACK_VALUES``: disp, vel, accel,
force, ..., flags). In lockstep a site's row is its answer to seq (``got[i]`` False: none by
the deadline, the core holds the last); in the delay-tolerant coupling it is the site's
newest answer, of an older seq, its force compensated for that age
(``rths_master.distant.DistantCoupling``). Time stamps (send, the slave's receive / send,
the master's receive; int ns) and flags travel in the Feedback and are kept by the remote
implementations (``rths_master.zenoh_sites``).

Implementations: ``LocalSites`` here (any in-process loop with the ``SlaveLoop`` interface:
``step(disp, vel, accel, force)`` fills ``out``; the ideal sites of ``rths.ideal_sites`` and
the real slave loops of ``rths.inprocess``), ``rths_master.zenoh_sites.ZenohSites`` (lockstep
over Zenoh), ``rths_master.zenoh_sites.DistantSites`` (the delay-tolerant link over Zenoh) and
``rths.emulated_link.EmulatedLinkSites`` (the delay-tolerant coupling over an emulated link,
for studies). No clock and no network here: those are the implementations' and the pacer's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

__all__ = ["LocalSites", "SiteLoop", "Sites"]


class SiteLoop(Protocol):
    """One site run in this process (``rths_slave.servo.ServoLoop``, an ideal site): ``step``
    executes one trial (targets, SI) and leaves the measured response in ``out``
    (``FEEDBACK_VALUES`` order)."""

    out: list

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        ...


class Sites(Protocol):
    """All of a run's sites as the driver sees them (see the module docstring)."""

    def set_trial_response(self, seq: int, targets: list[list[float]]) -> int:
        """Step ``seq``'s trial to every site (``targets[i]``: site i's ``TARGET_VALUES``);
        returns the send time [ns, monotonic] the pacer's feedback window starts from (0
        where there is no clock)."""
        ...

    def get_daq_response(self, seq: int) -> tuple[Sequence, list[bool] | None]:
        """Every site's measured response for ``core.correct``: the rows (``FEEDBACK_VALUES``)
        and per site whether it answered seq (None: all did)."""
        ...

    def after_step(self, seq: int) -> None:
        """After the core corrected step ``seq``: publish or record it (may do nothing)."""
        ...

    def check(self) -> str | None:
        """The coupling's own reason to stop after this step (delay-tolerant: a feedback older
        than its sizing), or None; called once per step, after ``StepCore.check``."""
        ...

    def wake(self) -> None:
        """Unblock a wait for the sites' response (a stop was requested); may do nothing."""
        ...


class LocalSites:
    """Sites stepped in this process, in lockstep: ``set_trial_response`` runs every loop on
    its target (config order), ``get_daq_response`` gives their ``out`` rows (every site
    answers every step). ``on_step(seq)``: after each corrected step (a recording)."""

    __slots__ = ("loops", "outs", "steps", "on_step")

    def __init__(self, loops: Sequence[SiteLoop],
                 on_step: Callable[[int], None] | None = None) -> None:
        self.loops = list(loops)
        self.outs = [lp.out for lp in self.loops]
        self.steps = [lp.step for lp in self.loops]
        self.on_step = on_step

    def set_trial_response(self, seq: int, targets: list[list[float]]) -> int:
        for step, t in zip(self.steps, targets, strict=True):
            step(t[0], t[1], t[2], t[3])
        return 0

    def get_daq_response(self, seq: int) -> tuple[list, None]:
        return self.outs, None

    def after_step(self, seq: int) -> None:
        if self.on_step is not None:
            self.on_step(seq)

    def check(self) -> str | None:
        return None

    def wake(self) -> None:
        pass
