"""The supervisor every slave daemon shares, always on and independent of the master.

A slave node owns a ``SlaveLoop`` (pure step code: PID + TSC against a ``Plant``) and this
runtime connects it to a transport:

* serves its handshake (``rths/<run>/<node>/hello``) and a liveliness token;
* lifecycle ``waiting -> armed -> running -> safing -> safe``, published as a ``Status``
  on ``rths/<run>/<node>/status`` on every change and at ``safety.status_rate_hz``;
* blocks on ``recv()`` of its target channel (targets and control arrive in order on the one
  stream) and runs exactly one step of its loop per *valid* target, answering with a feedback
  that echoes the seq and carries its receive and send times. A target is valid when

  - the slave is armed or running, and its seq is the next one (arm seq + 1, then + 1 each);
  - in realtime it is fresh: ``lag = (t_rx - t_send) - min(t_rx - t_send)`` is at most
    ``safety.fresh_steps`` dt. The minimum since the arm is the clock offset (slave minus
    master) plus the fastest one-way delay, so the test needs no synchronised clocks: on one
    machine the offset is ~0, across machines it absorbs any constant offset (a clock drifting
    by more than dt during a test would show up as lag; NTP keeps drift to microseconds/s);
  - its nonce is the one of the arm the slave is armed for (``Control.nonce``, chosen by the
    master at random per test): a target of another test under the same run id (a replay)
    is dropped and counted (``dropped_nonce``), never executed; so is that test's ``end`` or
    ``abort`` while this one is armed or running (a second master of the run id cannot end
    the test in progress).

  Anything else is dropped and counted, never executed. An out-of-order target sends a
  running slave to safing. A *late* target (fresh by seq, older than ``fresh_steps`` dt) is
  dropped and *held*: the loop holds its previous command for that dt (``SlaveLoop.hold``; its
  feedback, late at the master, carries ``FLAG_HELD``), counted in ``late`` (Status ``late``);
  the run goes on.
  A running slave goes safing only when no valid target came for the watchdog's bound (late
  ones do not count: a backlog after a long stall or a healed link is exactly that), or when
  the first fresh target after late ones is beyond the per-step jump limit from the held
  command;
* the master's liveliness token (``rths/<run>/master/alive``) is watched: once seen, its loss
  (a killed master, noticed by Zenoh within milliseconds) sends an armed or running slave
  safing at once, in both paces;
* a target that breaks a limit of the slave (``SlaveLoop.refuse``) is not executed: the loop
  holds its previous target for that dt and the feedback carries ``FLAG_REFUSED`` and the
  limit's flag; the master aborts on it (``protocol.messages.FLAGS_LIMIT``);
* watchdog in steps of dt: running with no valid target for ``watchdog_steps`` dt
  (realtime) or ``afap_timeout_s`` (afap) -> safing at once (the master's liveliness is the
  fast path, the watchdog the bound when liveliness cannot tell, e.g. a hung master);
* safing runs ``SlaveLoop.safe_step`` once per dt, in wall time in realtime (absolute ticks,
  re-anchored after a stall rather than catching up: a ramp, never a jump), while draining and
  counting whatever still arrives; then ``safe``.
* the master's ``end`` / ``abort`` (or a signal, or a closed transport) ends the node after the
  ramp; its Status with state ``safing``/``safe`` and the reason is the acknowledgement
  (``rths_master.status_watch.abort_until_acked``). After a safing of its own (watchdog, lost
  master, a jump after late targets) the slave stays ``safe``, acknowledging aborts, until the
  master ends it or re-arms it (``safe -> waiting -> armed``, the loop's controller reset).
* the pace comes from the arm's reason ``pace=afap|realtime`` when given, else from the
  constructor (``rths node --pace`` / ``run.pace``).
* optional OS scheduling (``nice``, ``cpus``; env ``RTHS_NICE`` / ``RTHS_CPUS``) is applied to
  every thread when the loop starts (``rths_core.process.apply_os_scheduling``).
"""

from __future__ import annotations

import gc
import threading
import time
from collections.abc import Callable

from protocol import keys
from protocol.codec import DecodeError, RejectCounter, decode, encode_fields
from protocol.messages import FLAG_JUMP, Feedback, Status
from protocol.pace import ARM_PACE_PREFIX
from protocol.slave_out import FLAGS
from protocol.transport import WAKE, Received, Transport, TransportClosed
from rths_core.config import LinkConfig, SafetyConfig
from rths_core.events import node_logger
from rths_core.process import apply_os_scheduling
from rths_slave.distant import DistantServe, make_slave_link
from rths_slave.lockstep import LockstepServe
from rths_slave.slave_loop import SlaveLoop
from rths_slave.slave_status import StatusPublisher, hello_payload, link_status
from rths_slave.slave_wiring import declare_slave
from rths_slave.supervisor import END, GO, SKIP, WATCHDOG_EARLY_NS, WATCHDOG_LATE_NS, OnTarget
from rths_slave.wire_fields import (
    CID,
    FB,
    FB_EXEC_D,
    FB_EXEC_F,
    FB_RX,
    FB_SEQ,
    FB_TX,
    FB_VALUES,
    FB_VALUES_END,
    I_CMD,
    I_CNONCE,
    I_CSEQ,
    I_D,
    I_NONCE,
    I_REASON,
    I_SEQ,
    I_TS_NONCE,
    I_VALUES,
    PER_SITE,
    TID,
    TSID,
)

_MAX_SAFE_STEPS = 100_000
# what a step of target handling says: go on with the target, skip it, the serve loop ends
_LIVE = ("armed", "running")


class SlaveRuntime:
    """The supervisor of one slave (``rths_slave.supervisor.Supervisor``: its public API, the
    safety rules both serve strategies apply); ``serve_forever`` runs it."""

    def __init__(self, node: str, run: str, loop: SlaveLoop, transport: Transport,
                 config_hash: str, *, site_index: int | None = None,
                 safety: SafetyConfig | None = None, pace: str = "afap",
                 afap_timeout_s: float = 5.0, log: Callable[[str], None] | None = None,
                 nice: int | None = None, cpus: list[int] | None = None,
                 serve_hello: bool = True, insecure: bool | None = None,
                 link: LinkConfig | None = None, end_on_master_lost: bool = False) -> None:
        """``end_on_master_lost``: a one-test node (``rths node --once``, as ``rths run``
        starts it) ends once safe after its master is lost (before the arm: at once), since no
        master of its test can come back; a daemon stays, safe, for the next test."""
        self.node = node
        self.end_on_master_lost = end_on_master_lost
        # reported in every Status and Hello; default: whether the transport runs without TLS
        self.insecure = not transport.secure if insecure is None else insecure
        self.run_id = run
        self.loop = loop
        self.t = transport
        self.config_hash = config_hash
        self.safety = safety or SafetyConfig()
        self.pace = pace
        self.afap_timeout_s = afap_timeout_s
        self.log = log or node_logger(node).info
        self.state = "waiting"
        self.reason = ""
        self.rejects = RejectCounter()
        self._init_counters()
        self.expected = 1
        self.floor_ns = 1 << 62
        self._last_valid = time.monotonic_ns()
        # the longest oversleep of this process's timed waits (the supervisor's wake-up, the
        # lockstep loop's polls up to the watchdog's bound) and when [ns, monotonic]: a
        # watchdog that acts late says how long the OS did not run it
        self._overslept_ns = 0
        self._overslept_at_ns = 0
        self._stop = threading.Event()
        self._stop_reason = ""
        self._operator_stop = ""  # an operator's STOP (rths console), from another thread
        self._done = False
        dt_ns = int(round(loop.dt * 1e9))
        self.dt_ns = dt_ns
        self.fresh_ns = int(self.safety.fresh_steps * dt_ns)
        # a Targets message holds PER_SITE values per site in the config's site order; the
        # slave's position there comes from the config (rths_slave.kinds.site_index), never
        # from its name. None: no position, the slave takes its own target stream only
        if site_index is not None and site_index < 0:
            raise ValueError(f"site_index {site_index} of {node!r}: must be >= 0")
        self.site_index = site_index
        self._slot = -1 if site_index is None else PER_SITE * site_index
        self._timing()
        self._fb = [0] * (len(Feedback.model_fields))
        self._sched = (nice, cpus)
        self.os_scheduling: dict = {}
        # link.coupling = "delay_tolerant" (realtime): the slave runs on its own clock from a
        # playout buffer (rths_slave.distant, docs/distributed.md); None: lockstep
        self.link = make_slave_link(link, node, loop.dt)
        self._declare(transport, run, node, serve_hello)

    def _init_counters(self) -> None:
        """The counters (also in every Status) and the per-test state, zeroed."""
        self.steps = 0  # targets executed (refused ones held) since the start
        self.refused = 0
        self.dropped = 0
        self.dropped_stale = 0
        self.dropped_order = 0
        self.dropped_idle = 0  # targets while waiting / safing / safe
        self.dropped_nonce = 0  # targets of another test (not the armed one's nonce)
        self.nonce: int | None = None  # the nonce of the arm the slave is armed for
        self.late = 0  # late targets dropped and held (part of dropped_stale / dropped)
        self._late_run = 0  # late targets since the last executed one
        self.exec_disp_m = self.exec_force_n = 0.0  # the target last taken (Feedback exec_*)
        self.master_lost_ns = 0  # time.time_ns() the master's liveliness went (0: present)
        self._master_seen = False
        self.max_lag_ns = 0  # largest lag of an executed target (realtime)
        self.max_gap_ns = 0  # longest time between two valid targets while running
        self.last_seq = 0
        self.end_reason = ""
        self.t_safing_ns = 0  # time.time_ns() when safing began (measurements, tests)

    def _declare(self, transport: Transport, run: str, node: str, serve_hello: bool) -> None:
        """Declared once (``rths_slave.slave_wiring.declare_slave``); then the watch of the
        master's liveliness, which may wake the channel."""
        d = declare_slave(transport, run, node, hello=self._hello if serve_hello else None)
        self.own_key, self.shared_key, self.chan, self.pub = d.own_key, d.shared_key, d.chan, d.pub
        self.status_pub = StatusPublisher(node, d.pub_status)
        transport.watch_liveliness(keys.alive(run, "master"), self._master_liveliness)

    def _master_liveliness(self, key: str, alive: bool) -> None:
        """The master's token came (a new master of this run clears a loss) or went: wake the
        loop, which goes safing if armed or running."""
        if alive:
            self._master_seen = True
            self.master_lost_ns = 0
        elif self._master_seen and not self.master_lost_ns:
            self.master_lost_ns = time.time_ns()
            self.chan.wake()

    # -- status ------------------------------------------------------------------------------
    def _hello(self) -> bytes:
        return hello_payload(self.node, self.config_hash, self.state, self.loop.limits(),
                             self.insecure)

    def status(self) -> Status:
        return Status(seq=self.last_seq, t_ns=time.time_ns(), node=self.node, state=self.state,
                      reason=self.reason, executed=self.steps, dropped=self.dropped,
                      refused=self.refused, flags=int(self.loop.out[FLAGS]),
                      insecure=self.insecure, dropped_nonce=self.dropped_nonce, late=self.late,
                      **link_status(self.link))

    def publish_status(self) -> None:
        self.status_pub.put(self.status())

    def _set(self, state: str, reason: str | None = None) -> None:
        """Idempotent, logged transition; published at once."""
        if reason is not None:
            self.reason = reason
        before = self.state
        self.state = state
        self.publish_status()  # the Status first, the log line after it
        if state != before:
            self.log(f"{before} -> {state}" + (f": {self.reason}" if self.reason else ""))

    def watchdog_ns(self) -> int:
        if self.pace == "realtime":
            return self.safety.watchdog_steps * self.dt_ns
        return int(self.afap_timeout_s * 1e9)

    def _timing(self) -> None:
        """The pace's watchdog bound, and (realtime) how long before it the loop is woken to
        poll up to it: ``WATCHDOG_EARLY_NS``, at most a quarter of the bound; afap: 0."""
        self._wd_ns = self.watchdog_ns()
        self._realtime = self.pace == "realtime"
        self.early_ns = min(WATCHDOG_EARLY_NS, self._wd_ns // 4) if self._realtime else 0

    def _supervise(self) -> None:
        """Status at ~status_rate_hz; wake the loop when the watchdog expires."""
        period_ns = int(1e9 / self.safety.status_rate_hz)
        mono = time.monotonic_ns
        next_status = mono()
        while not self._stop.is_set():
            now = mono()
            # the watchdog first: a Status put cannot delay it; realtime: woken
            # early_ns ahead, the lockstep loop polls up to the bound itself (no
            # second wake-up between the bound and its safing)
            rem = self.watchdog_left_ns(now)
            if rem is not None:
                rem -= self.early_ns
                if rem <= 0:
                    self.chan.wake()  # the loop re-checks and goes safing
                    rem = self.dt_ns
            if now >= next_status:
                self.publish_status()
                next_status = now + period_ns
            wait_ns = next_status - mono()
            if rem is not None:
                wait_ns = min(wait_ns, rem)
            wait_ns = max(wait_ns, 100_000)
            due = mono() + wait_ns
            if not self._stop.wait(wait_ns * 1e-9):
                t = mono()
                self.note_oversleep(t - due, t)

    def operator_stop(self, reason: str) -> None:
        """From another thread: an operator's STOP (``rths.operator.OperatorWatch``, the
        console's put, which reaches this supervisor directly): an armed or running slave
        goes safing at once, whatever the master does; it then stays safe, acknowledging the
        master's abort."""
        self._operator_stop = reason
        self.chan.wake()

    def stop(self, reason: str) -> None:
        """From another thread (a signal): ramp to safe and end."""
        self._stop_reason = reason
        self.chan.close()

    # -- the loop ----------------------------------------------------------------------------
    def serve_forever(self) -> str:
        """Run until end/abort (or stop); returns the reason. The hot loop allocates nothing
        it keeps."""
        sup = threading.Thread(target=self._supervise, name=f"{self.node}-supervisor",
                               daemon=True)
        sup.start()
        self.os_scheduling = apply_os_scheduling(*self._sched)
        if self.os_scheduling:
            self.log(f"OS scheduling: {self.os_scheduling}")
        self._set("waiting", "configured; waiting for the master's arm")
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            while not self._done:
                self._serve()
        finally:
            gc.enable()
            gc.unfreeze()
            self._stop.set()
        self.log(f"{self.end_reason}; {self.steps} steps, {self.refused} refused, "
                 f"{self.dropped} dropped ({self.dropped_stale} stale, {self.dropped_order} out "
                 f"of order, {self.dropped_idle} while not running, {self.dropped_nonce} of "
                 f"another test; {self.late} late held), max lag "
                 f"{self.max_lag_ns * 1e-6:.3f} ms, longest gap between valid targets "
                 f"{self.max_gap_ns * 1e-6:.1f} ms, {self.rejects.count} rejected messages"
                 + (f" (first: {self.rejects.first[0]})" if self.rejects.first else ""))
        if self.link is not None:
            self.log(self.link.report())
        return self.end_reason

    def _serve(self) -> None:
        """One strategy's serve loop until a message sends the slave safing (then ramp) or
        re-arms it (pace and watchdog are re-read by the next call): the delay-tolerant one
        (``rths_slave.distant.DistantServe``) for an armed slave of such a link in realtime,
        else lockstep (``rths_slave.lockstep.LockstepServe``)."""
        self._timing()
        if self.link is not None and self._realtime and self.state in _LIVE:
            DistantServe(self).run()
        else:
            LockstepServe(self).run()

    # -- the supervisor's public API: what both serve strategies call -------------------------
    def take(self, rx: Received, t_rx: int, on_target: OnTarget) -> bool:
        """One item of the target stream received at ``t_rx`` [ns]: a wake (``check_wake``),
        a Target / Targets (to the strategy's ``on_target(m, tid, t_rx)``), a Control; another
        slave's own stream is skipped, an undecodable or unexpected message counted. True
        when the serve loop ends."""
        if rx is WAKE:
            return self.check_wake()
        k = rx.key
        if k != self.own_key and k != self.shared_key:
            return False  # another slave's own stream
        try:
            m = decode(rx.payload)
        except DecodeError as exc:
            self.rejects.add(str(exc))
            return False
        tid = m[0]
        if tid == TID or tid == TSID:
            return on_target(m, tid, t_rx)
        if tid == CID:
            return self._control(m)
        self.rejects.add(f"unexpected message type {tid} on the target stream")
        return False

    def closed(self) -> None:
        """The target channel closed (a signal's ``stop``, or the session): ramp and end."""
        self.go_safe(self._stop_reason or "transport closed", final=True)

    def check_wake(self) -> bool:
        """The rules a wake-up checks (lockstep: on a wake; delay-tolerant: every tick): an
        operator's STOP, a lost master, the watchdog take an armed / running slave safe (True).
        """
        if self._operator_stop and self.state in _LIVE:
            self.go_safe(self._operator_stop)
            return True
        if self.master_lost_ns and self.state in _LIVE:
            self.go_safe("master lost: its liveliness token is gone (killed, or its link down "
                         "beyond Zenoh's lease)", final=self.end_on_master_lost)
            return True
        if self.master_lost_ns and self.end_on_master_lost and self.state == "waiting":
            self.end_reason = "master lost before the arm (its liveliness token is gone)"
            self._set("safe", self.end_reason)  # never armed: nothing moved, nothing to ramp
            self._done = True
            return True
        now = time.monotonic_ns()
        if self.watchdog_expired(now):
            self.go_safe(f"watchdog: no valid target for {self._wd_ns * 1e-6:.0f} ms "
                         f"({self._watchdog_why()}){self._late_note(-self.watchdog_left_ns(now))}")
            return True
        return False

    def note_oversleep(self, over_ns: int, t_mono_ns: int) -> None:
        """A timed wait of this process returned ``over_ns`` after its due time (the OS did
        not run it): kept if it is the longest since the last valid target."""
        if over_ns > self._overslept_since_valid_ns():
            self._overslept_ns, self._overslept_at_ns = over_ns, t_mono_ns

    def _overslept_since_valid_ns(self) -> int:
        """The longest oversleep noted since the last valid target [ns] (0: none)."""
        return self._overslept_ns if self._overslept_at_ns >= self._last_valid else 0

    def _late_note(self, late_ns: int) -> str:
        """A watchdog acting more than ``WATCHDOG_LATE_NS`` past its bound says by how much,
        and by how much this process's waits overslept meanwhile."""
        if late_ns <= WATCHDOG_LATE_NS:
            return ""
        return (f"; {late_ns * 1e-6:.1f} ms past its bound, its waits overslept by up to "
                f"{self._overslept_since_valid_ns() * 1e-6:.1f} ms (the OS did not run this "
                "process)")

    def watchdog_expired(self, t_mono_ns: int) -> bool:
        """The watchdog's rule: running with no valid target for ``watchdog_ns()`` (late,
        bridged and held ones are not valid)."""
        left = self.watchdog_left_ns(t_mono_ns)
        return left is not None and left <= 0

    def watchdog_left_ns(self, t_mono_ns: int) -> int | None:
        """[ns] until the watchdog's bound (<= 0: expired); None when not running."""
        if self.state != "running":
            return None
        return self._last_valid + self._wd_ns - t_mono_ns

    def _watchdog_why(self) -> str:
        """What a watchdog trip says beyond its bound: a delay-tolerant slave (realtime) what
        its playout buffer did meanwhile."""
        link = self.link
        if link is None or not self._realtime:
            return "master lost or link down"
        b = link.buf
        return (f"link cut or master lost; {b.extrapolated} bridged, {b.missing} held, "
                f"{b.stale} stale")

    def admit(self, m: list, tid: int, *, gaps: bool = False) -> int:
        """The admission rules of a Target / Targets ``m``: GO for this test's next target;
        SKIP when dropped and counted (the slave idle, another test's nonce; with ``gaps``
        (delay-tolerant: the playout buffer bridges missing seqs) a seq not newer than the
        last admitted one); END when out of order without ``gaps`` (the slave goes safing)."""
        st = self.state
        if st != "running" and st != "armed":
            self.dropped += 1
            self.dropped_idle += 1
            return SKIP
        if m[I_NONCE if tid == TID else I_TS_NONCE] != self.nonce:
            # another test's target (a replay under the same run id): never executed, and no
            # reason to leave this test either
            self._other_test()
            return SKIP
        seq = m[I_SEQ]
        if gaps:
            if seq < self.expected:  # a duplicate or older one: never executed
                self.dropped += 1
                self.dropped_order += 1
                return SKIP
            self.expected = seq + 1
            return GO
        if seq != self.expected:
            self.dropped += 1
            self.dropped_order += 1
            self.go_safe(f"target seq {seq} out of order (expected {self.expected})")
            return END
        return GO

    def _other_test(self, note: str = "") -> None:
        """A message of another test (its arm's nonce is not this one's): dropped, counted in
        ``dropped_nonce``; the first one is news (``note`` logged, the Status published)."""
        self.dropped += 1
        self.dropped_nonce += 1
        if self.dropped_nonce == 1:
            if note:
                self.log(note)
            self.publish_status()

    def values(self, m: list, tid: int) -> tuple[list, int] | None:
        """Where this site's four target values (disp_m, vel_mps, accel_mps2, force_n) start
        in ``m``: its own Target, or its slot of a Targets; None (rejected, counted) when a
        Targets has no slot for this site."""
        if tid == TID:
            return m, I_D
        v, o = m[I_VALUES], self._slot
        if o < 0 or len(v) < o + PER_SITE:
            self.rejects.add(self._no_slot(len(v)))
            return None
        return v, o

    def begin(self, reason: str) -> None:
        """An armed slave's first target: running, the watchdog from now."""
        if self.state != "running":
            self._set("running", reason)
            self._last_valid = time.monotonic_ns()

    def hold(self, seq: int, t_rx: int, flags: int) -> None:
        """One dt holding the previous command instead of the late target ``seq``, answered
        with ``flags``; not a valid target for the watchdog (and the next executed target
        must be within the jump limit of the held command: ``execute``)."""
        self._late_run += 1
        self.loop.hold(flags)
        self.answer(seq, t_rx)

    def execute(self, seq: int, v: list, o: int, t_rx: int, *, valid: bool = True) -> bool:
        """Execute target ``seq`` (``v[o:o + 4]``) or, when it breaks a limit, refuse it and
        hold; answer it. ``valid``: it counts for the watchdog (a target that came in time;
        not a bridged one). True when it sent the slave safing: a jump from a command held
        over late targets, a plant fault."""
        loop = self.loop
        flags = loop.refuse(v[o], v[o + 1], v[o + 2], v[o + 3])
        if flags & FLAG_JUMP and self._late_run:
            self.refused += 1
            self.go_safe(f"target seq {seq} is beyond the per-step jump limit from the command "
                         f"held over {self._late_run} late target(s)")
            return True
        self._late_run = 0
        if flags:
            loop.hold(flags)
            self.refused += 1
        else:
            loop.step(v[o], v[o + 1], v[o + 2], v[o + 3])
            self.exec_disp_m, self.exec_force_n = v[o], v[o + 3]
        self.last_seq = seq
        if valid:
            t_m = time.monotonic_ns()
            if self.state == "running" and t_m - self._last_valid > self.max_gap_ns:
                self.max_gap_ns = t_m - self._last_valid
            self._last_valid = t_m
        self.answer(seq, t_rx)
        self.steps += 1
        if flags and self.refused == 1:
            self.publish_status()  # the first refusal is news; the rest at 10 Hz
        if loop.fault:
            self.go_safe(f"plant fault: {loop.fault}")
            return True
        return False

    def count_late(self, seq: int, lag_ns: int | None = None) -> None:
        """A late target: dropped, never executed, counted in ``late``; the first one logged
        and published. ``lag_ns``: lockstep's lag beyond the fastest (the command is held for
        it); None: a delay-tolerant target that came after its execution time (bridged)."""
        self.dropped += 1
        self.dropped_stale += 1
        self.late += 1
        if self.late == 1:
            self.log(f"late target seq {seq}: " + (
                "after its execution time: dropped (the playout buffer bridged it)"
                if lag_ns is None else f"{lag_ns * 1e-6:.1f} ms late (> "
                f"{self.fresh_ns * 1e-6:.1f} ms): dropped, command held"))
            self.publish_status()  # the first one is news; the rest at 10 Hz

    def _no_slot(self, n_values: int) -> str:
        if self._slot < 0:
            return (f"Targets message for {self.node!r}, which has no site index (a slave "
                    "built without site_index takes its own target stream only)")
        return f"Targets with {n_values} values: no site {self.site_index}"

    def answer(self, seq: int, t_rx: int) -> None:
        """The Feedback of target ``seq``: the loop's ``out``, the target last taken
        (``exec_disp_m``, ``exec_force_n``: held over a refusal or a late target) and the
        receive / send times."""
        fb = self._fb
        fb[FB_SEQ] = seq
        fb[FB_RX] = t_rx
        fb[FB_VALUES:FB_VALUES_END] = self.loop.out
        fb[FB_EXEC_D] = self.exec_disp_m
        fb[FB_EXEC_F] = self.exec_force_n
        fb[FB_TX] = time.time_ns()
        self.pub.put(encode_fields(FB, fb))

    def _control(self, m: list) -> bool:
        """Handle a Control; True when it ended the serve loop."""
        cmd = m[I_CMD]
        reason = m[I_REASON]
        if cmd in ("end", "abort"):
            if self.state in _LIVE and m[I_CNONCE] != self.nonce:
                # another test's end or abort (a second master under the same run id, its
                # own test refused or timed out): an armed or running test never obeys it,
                # as it never executes that test's targets
                self._other_test(f"{cmd} of another test (not this arm's nonce) while "
                                 f"{self.state}: ignored")
                return False
            text = f"{cmd}: {reason}" if reason else cmd
            if self.state in _LIVE:
                self.go_safe(text, final=True)
            else:  # waiting or safe already: acknowledge and end
                self.end_reason = text
                self._set(self.state, text)
                self._done = True
            return True
        if cmd == "arm":
            if self.state in _LIVE:
                self.rejects.add("arm while armed or running (ignored)")
                return False
            if reason.startswith(ARM_PACE_PREFIX):
                self.pace = reason[len(ARM_PACE_PREFIX):]
            if self.state == "safe":
                self.loop.reset()
                self._set("waiting", "re-armed after the safe state")
            self.expected = m[I_CSEQ] + 1
            self.nonce = m[I_CNONCE]
            self.floor_ns = 1 << 62
            self._late_run = 0
            self._last_valid = time.monotonic_ns()
            if self.link is not None:
                self.link.reset()
            self._set("armed", f"armed by the master ({self.pace})")
            if self._operator_stop:  # the operator stopped this test before its arm
                self.chan.wake()
            return True  # re-read pace and watchdog in a fresh _serve
        return False

    # -- safing ------------------------------------------------------------------------------
    def go_safe(self, reason: str, final: bool = False) -> None:
        """Ramp to the safe state, one safe_step per dt (wall time in realtime), draining the
        channel meanwhile; ``final``: the node ends afterwards (else it waits, safe)."""
        self.t_safing_ns = time.time_ns()
        self._set("safing", reason)
        loop = self.loop
        mono = time.monotonic_ns
        paced = self.pace == "realtime"
        dt_ns = self.dt_ns
        t_next = mono()
        for _ in range(_MAX_SAFE_STEPS):
            if loop.safe_step():
                break
            final |= self._drain()
            if paced:
                t_next += dt_ns
                rem = t_next - mono()
                if rem > 0:
                    time.sleep(rem * 1e-9)
                elif rem < -dt_ns:
                    t_next = mono()  # re-anchor after a stall: never catch up in a burst
        final |= self._drain()
        if loop.safe_note:
            self.log(loop.safe_note)
        self._set("safe", self.reason)
        if final:
            self.end_reason = self.reason
            self._done = True

    def _drain(self) -> bool:
        """Count what arrives while safing; an end/abort is acknowledged. True if one came."""
        ended = False
        while True:
            try:
                rx = self.chan.try_recv()
            except TransportClosed:
                return True
            if rx is None:
                return ended
            if rx is WAKE or (rx.key != self.own_key and rx.key != self.shared_key):
                continue
            try:
                m = decode(rx.payload)
            except DecodeError as exc:
                self.rejects.add(str(exc))
                continue
            if m[0] == TID or m[0] == TSID:
                self.dropped += 1
                self.dropped_idle += 1
            elif m[0] == CID and m[I_CMD] in ("end", "abort"):
                r = m[I_REASON]
                self._set(self.state, f"{m[I_CMD]}: {r}" if r else m[I_CMD])  # the ack
                ended = True
