"""The Zenoh master (``MasterLoop``): its keys on the transport, the handshake, the run (arm,
the one driver, end or abort), the deadline-miss policy, the nodes' states and liveliness,
and the summary sections only it knows.

The step itself (predict, every site's targets, correct, the safety policy, the record) is
the step core's (``rths_master.core.StepCore``), stepped by the one driver
(``rths_master.driver.Driver``); this module gives it the sites over Zenoh
(``rths_master.zenoh_sites``) and a pacer (``rths_master.pacers``). Per step k -> k+1
(lockstep, ``ZenohSites``):
  1. ``core.predict()``; 2. publish every site's targets (seq = k+1, master send time; one
     ``Targets`` put for all sites by default);
  3. wait for every site's feedback until the deadline (afap: ``afap_timeout_s``; realtime:
     ``deadline_fraction * dt`` after the send); a missing one is a *miss* (held by the core);
  4. ``core.correct(...)``; 5. the step's targets, feedbacks and state into the recorder's
     bundle, sent every ``recording.bundle_period_s`` of steps and before the end or abort
     (``recording.mode = "all"``: the state on its own key instead);
  6. ``core.check()``; 7. realtime: sleep to the next tick t0 + (k+1) dt (sleep until
     ``spin_s`` before, then a short spin).
The delay-tolerant coupling (``DistantSites``, paced by ``driver.Schedule``) never waits:
each site's newest feedback, its force compensated for its age (``rths_master.distant``).

``MasterLoop.run`` arms, runs the driver and ``_finish``es; the pace is a pacer (``PACERS``:
how to wait for the feedback, what a silent step means, the tick); ``Exchange``
(``rths_master.exchange``) moves one step's targets, feedback and state; ``request_stop`` is
the one way to stop the run (the driver decides why it stops). realtime: feedback comes by
the transport's callback (``Transport.subscribe_callback``) on its receive thread, which puts
each sample in per-slave slots and sets a ``threading.Event`` the loop waits on (one thread
hand-off from the socket to the loop); afap receives from a FIFO on the loop's own thread
(``rths_master.feedback_collector.FeedbackCollector``). The handshake (version and config
hash) is ``rths_master.handshake``'s. Everything the loop stores goes into arrays
preallocated in ``__init__``, including the four time stamps of every exchange (master send,
slave receive / send, master receive): ``latency_section`` turns them into per-slave RTT,
processing time, one-way estimates and the NTP-style clock offset (``protocol.clock``) for
the summary. ``timing.nice`` / ``timing.cpus`` (optional; or env ``RTHS_NICE`` /
``RTHS_CPUS``) are applied to every thread at run start and reported in
``RunResult.os_scheduling``.
"""

from __future__ import annotations

import gc
import json
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from protocol import keys
from protocol.codec import encode_control
from protocol.transport import Transport
from rths_core.config import Config
from rths_core.process import apply_os_scheduling
from rths_master.core import StepCore
from rths_master.driver import Driver, Schedule
from rths_master.exchange import Exchange, bundle_period_s, bundle_steps
from rths_master.feedback_collector import FeedbackCollector
from rths_master.handshake import Handshake
from rths_master.pacers import PACERS
from rths_master.status_watch import StatusWatch, abort_until_acked
from rths_master.zenoh_sites import DistantSites, ZenohSites

DT_WARMUP_STEPS = 250  # the slaves' SlaveLink warm-up: no feedback is expected before


@dataclass
class RunResult:
    status: str = "completed"
    abort_reason: str | None = None
    steps: int = 0
    misses: list[int] = field(default_factory=list)  # per site, config order
    late: list[int] = field(default_factory=list)
    rejected: int = 0
    overruns: int = 0  # realtime: times the loop fell more than a period behind its clock
    wall_s: float = 0.0
    hellos: dict = field(default_factory=dict)
    amd_limit_tripped_step: int | None = None  # first step the AMD limit sensor cut the motor
    os_scheduling: dict = field(default_factory=dict)  # what apply_os_scheduling set
    # what the recorder should have logged, per topic under rths/<run>/ (through the end/abort)
    sent: dict = field(default_factory=dict)


class MasterLoop:
    def __init__(self, cfg: Config, core: StepCore, transport: Transport, run: str,
                 config_hash: str, *, pace: str | None = None,
                 progress: Callable[[dict], None] | None = None,
                 progress_every_s: float = 0.25) -> None:
        self.cfg = cfg
        self.core = core
        self.t = transport
        self.run_id = run
        self.config_hash = config_hash
        self.pace = pace or cfg.run.pace
        self.progress = progress
        self.progress_every_s = progress_every_s
        self.sites = list(core.names)
        ns = len(self.sites)
        n = core.n_steps
        self.n = n
        self.rec = core.rec
        self.rtt = np.full((ns, n + 1), -1, dtype=np.int64)
        self.period_ns = np.zeros(n + 1, dtype=np.int64)
        # the four time stamps of every exchange (protocol.clock): t1 master send, t2/t3 slave
        # receive/send (slave clock), t4 = t1 + rtt
        self.t_send = np.zeros(n + 1, dtype=np.int64)
        self.t_slave_rx = np.zeros((ns, n + 1), dtype=np.int64)
        self.t_slave_tx = np.zeros((ns, n + 1), dtype=np.int64)
        # declared once
        self.pub_t = [transport.publisher(keys.target(run, s), block=True) for s in self.sites]
        self.combined = cfg.timing.combined_targets
        self.pub_all = (transport.publisher(keys.targets(run), block=True) if self.combined
                        else None)
        # the record's lane: the state, the bundle, the link figures and the quality samples
        # go on the data priority, not express (batched), lossless (BLOCK), so that they
        # never queue ahead of the targets and feedbacks on the real-time lane
        self.pub_state = transport.publisher(keys.state(run), realtime=False, block=True)
        # recording.mode = "bundle": the exchange's wire bytes go to the recorder in one message
        self.bundle = cfg.recording.mode == "bundle"
        # steps per recorder Bundle (recording.bundle_period_s by pace; None: mode "all")
        self.bundle_steps = (bundle_steps(bundle_period_s(cfg.recording.bundle_period_s,
                                                          self.pace), cfg.run.dt_s)
                             if self.bundle else None)
        self.pub_log = (transport.publisher(keys.key(run, "master", "log"), realtime=False,
                                            block=True)
                        if self.bundle else None)
        # feedback: afap receives on the loop's thread from a FIFO; realtime by the transport's
        # callback (no receiver thread of ours between the socket and the loop). Late ones are
        # kept for the recorder's bundle and the delay-tolerant intake only.
        fb_key = f"rths/{run}/*/feedback"
        keep_late = self.bundle or (cfg.link.coupling == "delay_tolerant"
                                    and self.pace == "realtime")
        self.fb_chan = (transport.subscribe(fb_key, capacity=4096) if self.pace != "realtime"
                        else None)
        self.collector = FeedbackCollector(self.fb_chan, run, self.sites, keep_late)
        if self.fb_chan is None:
            transport.subscribe_callback(fb_key, self.collector.on_sample)
        self._handshake = Handshake(transport, run, config_hash, cfg.network)
        transport.serve(keys.hello(run, "master"), self._handshake.hello)
        transport.liveliness(keys.alive(run, "master"))
        # the one driver of the step core; ``request_stop`` is the one way to stop the run
        self.driver = Driver(core, progress=self._on_progress, progress_every_s=progress_every_s,
                             period_ns=self.period_ns, wake=self._wake)
        # --wait-for-operator: called after the arm, returns once the operator's Start (or a
        # STOP: stop_reason set) came (rths.nodes with rths.operator.OperatorWatch)
        self.before_start: Callable[[], None] | None = None
        # the slaves' supervisors: a slave that goes safe on its own stops the run at once;
        # the abort's acknowledgements
        self._running = False
        self.status = StatusWatch(transport, run, on_status=self._on_status)
        self.abort_acks: dict[str, str] = {}
        self.dead: dict[str, int] = {}  # node -> time.time_ns() its liveliness token went
        self._alive: set[str] = set()
        self._ending = False  # end/abort sent: slaves leaving now are not dead nodes
        self._watched = (*self.sites, "recorder")
        transport.watch_liveliness(f"{keys.ROOT}/{run}/*/alive", self._liveliness)
        self.progress_ns = 0  # afap: monotonic time of the last completed step (watchdog)
        # this test's nonce, sent in the arm and carried by every target (random, never 0):
        # a slave executes only targets of the arm it is armed for
        self.nonce = secrets.randbelow((1 << 63) - 1) + 1
        self.hello_rejects = self._handshake.rejects  # forged hello answers refused
        self.insecure_nodes = self._handshake.insecure_nodes  # without TLS (link, or word)
        self.link_security = self._handshake.link_security  # node -> rths_master.link_security
        # link.coupling = "delay_tolerant" (realtime): the master on its own clock, never
        # waiting, each site's newest feedback compensated for its age (docs/distributed.md)
        self.distant = None
        self.link_stats = None  # delay-tolerant: the per-site LinkStats on master/link
        if cfg.link.coupling == "delay_tolerant" and self.pace == "realtime":
            from rths_master.distant import DistantCoupling
            from rths_master.link_stats import LinkStatsSampler
            self.distant = DistantCoupling(cfg, core, start_steps=DT_WARMUP_STEPS)
            self.link_stats = LinkStatsSampler(
                self.distant, cfg.run.dt_s, cfg.link.stats_rate_hz,
                put=transport.publisher(keys.link(run), realtime=False, block=True).put)
            # a slave answers the seq it ran, its target extrapolated ahead: on a link faster
            # than its sizing that answer can come before the master sent that seq's target
            self.collector.ahead = max(cfg.link.site(s).ahead_steps(cfg.run.dt_s)
                                       for s in self.sites)
            # behind a stall of the master the slaves keep their schedule and answer seqs it
            # has not sent yet: kept (the intake's ``pending``) up to the feedback age the
            # compensation is sized for, beyond which the run aborts anyway
            self.collector.stall_slack = max(cfg.link.site(s).max_age_steps(cfg.run.dt_s)
                                             for s in self.sites)
            self.dt_meas = np.zeros((ns, n + 1))  # measured deformation by feedback seq
            self.dt_got = np.zeros((ns, n + 1), dtype=bool)
            # every seq answered that reached the master (and so the recording), those beyond
            # the run's end or still waiting in the intake's ``pending`` at its end included:
            # the span ``unanswered`` counts the slaves' skipped seqs over
            self.dt_seen = np.zeros((ns, n + 2 + self.collector.ahead
                                     + self.collector.stall_slack), dtype=bool)
            self.dt_ahead = [0] * ns  # answers of a seq before its target was sent
        # issue 21: the integrity monitors over time on master/quality (QualitySampler)
        self.quality = None
        if core.monitors is not None:
            from rths_master.quality_stats import QualitySampler
            core.monitors.realtime = self.pace == "realtime"
            core.monitors.delay_tolerant = self.distant is not None
            self.quality = QualitySampler(
                core.monitors, cfg.acceptance.sample_rate_hz,
                put=transport.publisher(keys.quality(run), realtime=False, block=True).put,
                held=lambda: sum(self.late_targets().values()),
                skipped=None if self.distant is None else self.skipped_steps)
            self.driver.on_step = self._on_step_quality

    def _on_step_quality(self, seq: int, period_ns: int) -> None:
        """After each step the driver completed: its period to the monitors' timing
        (lockstep: the delay-tolerant master catches up on its schedule) and a Quality
        sample when one is due."""
        if self.distant is None:
            self.core.monitors.timing.period(period_ns, seq)
        self.quality.step(seq, time.time_ns())

    def _make_pacer(self):
        """The pacer of this run's pace (``PACERS``); a subclass may wrap it."""
        return PACERS[self.pace](self)

    def request_stop(self, reason: str) -> bool:
        """Stop the run after the step in progress (or before its first) with ``reason``,
        from any thread (a dead node, a slave gone safe, the operator's STOP, a signal); the
        first reason wins (True: this one). afap: the feedback receive is woken."""
        return self.driver.request_stop(reason)

    @property
    def stop_reason(self) -> str | None:
        """Why the run was asked to stop (``request_stop``), or None."""
        return self.driver.stop_reason

    def _wake(self) -> None:
        self.collector.stopping = True
        if self.fb_chan is not None:
            self.fb_chan.wake()  # afap: do not wait for a silent node's answer

    def _on_progress(self, seq: int) -> None:
        if self.progress is not None:
            self.progress(self._progress_dict(seq))

    def _on_status(self, st) -> None:
        """A site's supervisor reports safing/safe for a reason of its own (watchdog, lost
        master, a jump after late targets, plant fault, ...): the test cannot go on; stop with
        that reason."""
        if (self._running and st.node in self.sites and st.state in ("safing", "safe")
                and not st.reason.startswith(("abort", "end")) and self.stop_reason is None):
            # an operator's STOP reached the slave first: the operator's reason, as is
            self.request_stop(st.reason if st.reason.startswith("operator stop") else
                              f"{st.node} went safe: {st.reason} (at step {self.core.k})")

    def _liveliness(self, key: str, alive: bool) -> None:
        """A node's liveliness token came or went (Zenoh notices a dead process within ms): a
        node of the test that is gone once seen stops the run with a true reason."""
        try:
            node = keys.split(key)[1]
        except ValueError:
            return
        if node not in self._watched:
            return
        if alive:
            self._alive.add(node)
        elif node in self._alive and node not in self.dead and not self._ending:
            self.dead[node] = time.time_ns()
            if node == "recorder" and not self.cfg.recording.required:
                return
            what = "the recording stopped" if node == "recorder" else "its session is gone"
            self.request_stop(f"{node} died (liveliness lost: {what}) at step {self.core.k}")


    # -- handshake ---------------------------------------------------------------------------
    def handshake(self, need: tuple[str, ...] | None = None,
                  timeout_s: float | None = None,
                  on_event: Callable[[str, str, dict], None] | None = None,
                  cancelled: Callable[[], str | None] | None = None) -> dict[str, dict]:
        """Wait until every node in ``need`` (default: every site and the recorder) answers its
        hello with our version and hash within ``timeout_s`` (default
        ``timing.handshake_timeout_s``); ``rths_master.handshake.Handshake.wait``."""
        timeout_s = timeout_s or self.cfg.timing.handshake_timeout_s
        need = tuple(need) if need is not None else (*self.sites, "recorder")
        return self._handshake.wait(need, timeout_s, on_event, cancelled)

    # -- run ---------------------------------------------------------------------------------
    def run(self, hellos: dict | None = None) -> RunResult:
        """Arm the slaves, run every step (the driver over ``ZenohSites``, or ``DistantSites``
        on its ``Schedule``) and finish (``_finish``: end or abort, acknowledged); returns
        what happened."""
        res = RunResult(hellos=hellos or {}, misses=self.core.misses)
        pacer = self._make_pacer()
        ex = Exchange(self)
        if self.before_start is not None:  # --wait-for-operator: arm, then the operator's
            ex.arm(start=False)              # Start (or a STOP: stop_reason set)
            self._running = True  # a slave that goes safe meanwhile stops the test
            self.before_start()
            ex.start()
            pacer.start()
        else:
            pacer.start()
            ex.arm()
        res.os_scheduling = apply_os_scheduling(self.cfg.timing.nice, self.cfg.timing.cpus)
        self._running = True
        gc.collect()
        gc.freeze()
        gc.disable()
        t_start = time.monotonic_ns()
        abort = None
        try:
            if self.distant is None:
                abort = self.driver.run(ZenohSites(ex), pacer)
            else:  # the master on its own clock (the pacer's receiver thread still runs)
                schedule = Schedule(self.cfg.run.dt_s, self.cfg.timing.spin_s)
                abort = self.driver.run(DistantSites(self, ex, schedule), schedule)
        except KeyboardInterrupt:
            abort = "interrupted by the user (Ctrl-C)"
        finally:
            pacer.stop()
            gc.enable()
            gc.unfreeze()
            res.wall_s = (time.monotonic_ns() - t_start) * 1e-9
            res.steps = self.driver.steps
            res.overruns = self.driver.overruns
            self._finish(ex, res, abort)
        if self.progress is not None:
            self.progress(self._progress_dict(res.steps) | {"done": True})
        return res

    def _finish(self, ex: Exchange, res: RunResult, abort: str | None) -> None:
        """End (or abort, repeated until every live slave acknowledges it) and fill ``res``."""
        self._running = False
        self._ending = True
        ex.flush_bundle()  # the steps' record before the end or abort that follows it
        cmd, reason = ("abort", abort) if abort else ("end", "")
        live = [s for s in self.sites if s not in self.dead]
        if abort:
            self.abort_acks = abort_until_acked(
                self.status, live, lambda: ex.send_control(res.steps, cmd, reason), timeout_s=1.0)
        else:
            ex.send_control(res.steps, cmd, reason)
            # each slave's Status after the end carries its final counts (late_targets)
            self.status.wait_for(lambda st: all(
                n in st and st[n].state in ("safing", "safe")
                and st[n].reason.startswith("end") for n in live), 1.0)
        if self.link_stats is not None:  # the last sample: the slaves' final counts
            self.link_stats.final(res.steps, time.time_ns(), self.status.latest)
        if self.quality is not None:  # issue 21: the last sample, the slaves' final counts
            self.quality.final(res.steps, time.time_ns())
        self.pub_state.put(encode_control(res.steps, time.time_ns(), cmd, reason, self.nonce))
        res.sent = self._sent_counts(ex.n_steps, ex.fb_sent, ex.late_sent, ex.ctl_sends)
        if self.link_stats is not None:
            res.sent["master/link"] = self.link_stats.sent
        if self.quality is not None:
            res.sent["master/quality"] = self.quality.sent
        if abort:
            res.status = "aborted"
            res.abort_reason = abort
        res.amd_limit_tripped_step = self.core.amd_limit_tripped_step
        res.late = list(self.collector.late)
        res.rejected = self.collector.rejects.count

    def _sent_counts(self, steps: int, fb_sent: list[int], late_sent: dict[str, int],
                     ctl_sends: int) -> dict[str, int]:
        """Messages the recorder should have logged per topic (under ``rths/<run>/``): in
        bundle mode each step's targets, feedbacks (late ones included) and state, plus the
        start and the end/abort on ``master/state``; with ``recording.mode = "all"`` what the
        master put (targets, controls, states; the slaves' own messages are theirs)."""
        sent: dict[str, int] = {"master/state": steps + 2}
        if self.bundle:
            for i, s in enumerate(self.sites):
                sent[f"{s}/target"] = steps
                n_fb = fb_sent[i] + late_sent.get(f"{s}/feedback", 0)
                if n_fb:
                    sent[f"{s}/feedback"] = n_fb
            return sent
        for s in self.sites:
            sent[f"{s}/target"] = ctl_sends + (0 if self.combined else steps)
        if self.combined:
            sent["slaves/target"] = steps
        return sent

    def confirm_recording(self, sent: dict[str, int], summary: dict, timeout_s: float) -> dict:
        """Ask the recorder (``keys.receipt``) to drain, close and fsync its file and say what
        it wrote; returns the ``summary["recording"]`` section: sent, written, missing per
        topic, lost, error. No answer within ``timeout_s``: ``error`` says so."""
        from rths_master.master_sections import unanswered
        from rths_master.summary import recording_receipt
        req = json.dumps({"sent": sent, "pace": self.pace, "summary": summary,
                          "unanswered": unanswered(self)}, default=str).encode()
        t0 = time.monotonic()
        replies = self.t.query(keys.receipt(self.run_id), timeout_s=timeout_s, payload=req)
        reply = None
        for _key, payload in replies:
            try:
                reply = json.loads(payload)
            except (ValueError, TypeError):
                continue
            if isinstance(reply, dict):
                break
            reply = None
        rec = recording_receipt(sent, reply, time.monotonic() - t0, timeout_s)
        if self.bundle_steps is not None:
            rec["bundle_steps"] = self.bundle_steps
        return rec

    def _progress_dict(self, seq: int) -> dict:
        dt = self.cfg.run.dt_s
        r = self.rtt[:, seq]
        return {
            "step": int(seq), "steps": int(self.n), "t_s": seq * dt,
            "drift_mm": float(self.rec.x[seq, 0] * 1e3),
            "rtt_ms": float(r.max() * 1e-6),
            "misses": int(sum(self.core.misses)),
        }

    def summary_sections(self, res: RunResult, run_id: str) -> dict[str, dict]:
        """The summary sections only the Zenoh master knows (``build_summary(**...)``):
        ``rths_master.master_sections.master_sections``."""
        from rths_master.master_sections import master_sections
        return master_sections(self, res, run_id)

    def skipped_steps(self) -> dict[str, int]:
        """Per site: due steps its delay-tolerant slave skipped behind a stall of its own
        (Status ``link_skipped``, the latest seen)."""
        return {n: int(self.status.latest[n].link_skipped) for n in self.sites
                if n in self.status.latest}

    def late_targets(self) -> dict[str, int]:
        """Per site: late targets its supervisor dropped and held (Status ``late``, the latest
        seen; the run goes on, the master counts each as a miss)."""
        return {n: int(self.status.latest[n].late) for n in self.sites
                if n in self.status.latest}

    def close(self) -> None:
        if self.fb_chan is not None:
            self.fb_chan.close()
        self.status.close()

