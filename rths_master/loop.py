"""The master's step loop: pacing, target/feedback exchange, deadline-miss policy, states.

Per step k -> k+1:
  1. ``model.predict()``; 2. publish both targets (seq = k+1, master send time);
  3. wait for both feedbacks until the deadline (afap: ``afap_timeout_s``; realtime:
     ``deadline_fraction * dt`` after the tick); a missing one is a *miss*: hold its last value;
  4. ``model.correct(f_m, q_m)``; 5. publish the state; 6. realtime: sleep to the next tick
     t0 + (k+1) dt (sleep until ``spin_s`` before, then a short spin).

Feedback is received by one thread blocking on the feedback channel (``recv()`` releases the
GIL); it hands each sample to the loop through per-slave slots and a ``threading.Event``.
Everything the loop stores goes into arrays preallocated in ``__init__``, including the four
time stamps of every exchange (master send, slave receive / send, master receive):
``latency_section`` turns them into per-slave RTT, processing time, one-way estimates and the
NTP-style clock offset (``protocol.clock``) for the summary. ``timing.nice`` / ``timing.cpus``
(optional; or env ``RTHS_NICE`` / ``RTHS_CPUS``) are applied to every thread at run start and
reported in ``RunResult.os_scheduling``.
"""

from __future__ import annotations

import gc
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import (
    FEEDBACK_I,
    DecodeError,
    RejectCounter,
    decode,
    encode_control,
    encode_fields,
    encode_target,
    to_model,
)
from protocol.messages import (
    FLAG_HELD,
    FLAG_LIMIT_SWITCH,
    FLAG_STROKE,
    Bundle,
    Feedback,
    Hello,
    State,
    Targets,
)
from protocol.transport import WAKE, Transport, TransportClosed
from rths.config import Config
from rths.process import apply_os_scheduling
from rths_master.model import MasterModel
from rths_master.summary import REC_KEYS

_FB = Feedback.TYPE_ID
_ST = State.TYPE_ID
_BUNDLE = Bundle.TYPE_ID
_TARGETS = Targets.TYPE_ID
_SEQ = FEEDBACK_I["seq"]
_FB_BASE = FEEDBACK_I["disp_m"]
_TRX = FEEDBACK_I["t_rx_ns"]
_TTX = FEEDBACK_I["t_tx_ns"]
N_FB = len(Feedback.model_fields) - 3  # disp_m .. flags
SLAVES = ("actuator", "table")


class HandshakeError(RuntimeError):
    pass


class FeedbackCollector:
    """Receiver thread: decodes feedback, keeps the one for the expected seq per slave."""

    def __init__(self, channel, run: str) -> None:
        self.ch = channel
        self.index = {keys.feedback(run, s): i for i, s in enumerate(SLAVES)}
        self.lock = threading.Lock()
        self.event = threading.Event()
        self.expected = -1
        self.got = [False, False]
        self.slot: list[list | None] = [None, None]
        self.raw: list[bytes] = [b"", b""]
        self.t_rx = [0, 0]
        self.late = [0, 0]
        self.streams = tuple(f"{s}/feedback" for s in SLAVES)
        # feedback that came too late (or twice): still forwarded to the recorder
        self.late_items: list[list] = []
        self.rejects = RejectCounter()
        self.thread = threading.Thread(target=self._run, name="feedback-rx", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def arm(self, seq: int) -> None:
        with self.lock:
            self.expected = seq
            self.got[0] = self.got[1] = False
            self.event.clear()

    def _take(self, rx, t: int) -> None:
        """Decode one sample and keep it if it answers the expected seq (caller holds the lock
        where another thread reads the slots)."""
        i = self.index.get(rx.key)
        if i is None:
            return
        try:
            m = decode(rx.payload, expect=_FB)
        except DecodeError as exc:
            self.rejects.add(f"{rx.key}: {exc}")
            return
        if m[_SEQ] != self.expected or self.got[i]:
            self.late[i] += 1
            self.late_items.append([self.streams[i], t, rx.payload])
            return
        self.slot[i] = m
        self.raw[i] = rx.payload
        self.t_rx[i] = t
        self.got[i] = True
        if self.got[0] and self.got[1]:
            self.event.set()

    def _run(self) -> None:
        """Receiver thread (realtime pacing): hands the feedback to the loop via the slots."""
        now = time.time_ns
        lock = self.lock
        while True:
            try:
                rx = self.ch.recv()
            except TransportClosed:
                return
            t = now()
            with lock:
                self._take(rx, t)

    def collect(self, timeout_s: float) -> bool:
        """afap pacing: receive on the calling thread (no hand-off between threads) until both
        feedbacks of the expected seq are in; False after ``timeout_s`` without them (a
        watchdog ``wake()``s the channel so a silent slave cannot block this forever)."""
        now = time.time_ns
        mono = time.monotonic
        t_end = mono() + timeout_s
        got = self.got
        recv = self.ch.recv
        while not (got[0] and got[1]):
            try:
                rx = recv()
            except TransportClosed:
                return False
            if rx is WAKE:
                if mono() >= t_end:
                    return False
                continue
            self._take(rx, now())
        return True


@dataclass
class RunResult:
    status: str = "completed"
    abort_reason: str | None = None
    steps: int = 0
    misses: list[int] = field(default_factory=lambda: [0, 0])
    late: list[int] = field(default_factory=lambda: [0, 0])
    rejected: int = 0
    overruns: int = 0  # realtime: times the loop fell more than a period behind its clock
    wall_s: float = 0.0
    hellos: dict = field(default_factory=dict)
    amd_limit_tripped_step: int | None = None  # first step the AMD limit sensor cut the motor
    os_scheduling: dict = field(default_factory=dict)  # what apply_os_scheduling set


class MasterLoop:
    def __init__(self, cfg: Config, model: MasterModel, transport: Transport, run: str,
                 config_hash: str, *, pace: str | None = None,
                 progress: Callable[[dict], None] | None = None,
                 progress_every_s: float = 0.25) -> None:
        self.cfg = cfg
        self.model = model
        self.t = transport
        self.run_id = run
        self.config_hash = config_hash
        self.pace = pace or cfg.run.pace
        self.progress = progress
        self.progress_every_s = progress_every_s
        n = model.n_steps
        self.n = n
        # per-step records (index = seq); preallocated
        self.rec = {name: np.zeros(n + 1) for name in REC_KEYS}
        self.rtt = np.full((2, n + 1), -1, dtype=np.int64)
        self.period_ns = np.zeros(n + 1, dtype=np.int64)
        # the four time stamps of every exchange (protocol.clock): t1 master send, t2/t3 slave
        # receive/send (slave clock), t4 = t1 + rtt
        self.t_send = np.zeros(n + 1, dtype=np.int64)
        self.t_slave_rx = np.zeros((2, n + 1), dtype=np.int64)
        self.t_slave_tx = np.zeros((2, n + 1), dtype=np.int64)
        # declared once
        self.pub_t = [transport.publisher(keys.target(run, s), block=True) for s in SLAVES]
        self.combined = cfg.timing.combined_targets
        self.pub_both = (transport.publisher(keys.targets(run), block=True) if self.combined
                         else None)
        self.pub_state = transport.publisher(keys.state(run), block=True)
        # recording.mode = "bundle": the exchange's wire bytes go to the recorder in one message
        self.bundle = cfg.recording.mode == "bundle"
        self.pub_log = (transport.publisher(keys.key(run, "master", "log"), block=True)
                        if self.bundle else None)
        self.fb_chan = transport.subscribe(f"rths/{run}/*/feedback", capacity=4096)
        self.collector = FeedbackCollector(self.fb_chan, run)
        transport.serve(keys.hello(run, "master"), self._hello)
        transport.liveliness(keys.alive(run, "master"))
        self._state = [0] * len(State.model_fields)
        self.stop_reason: str | None = None  # set from another thread to stop the run
        self._progress_ns = 0  # afap: monotonic time of the last completed step (watchdog)

    def _hello(self) -> bytes:
        import os
        import socket

        from protocol.codec import encode_model
        return encode_model(Hello(node="master", config_hash=self.config_hash, pid=os.getpid(),
                                  host=socket.gethostname(), info="{}"))

    # -- handshake ---------------------------------------------------------------------------
    def handshake(self, need: tuple[str, ...] = ("actuator", "table", "recorder"),
                  timeout_s: float | None = None) -> dict[str, dict]:
        """Wait until every node in ``need`` answers its hello with our version and hash."""
        timeout_s = timeout_s or self.cfg.timing.handshake_timeout_s
        t_end = time.monotonic() + timeout_s
        seen: dict[str, dict] = {}
        while True:
            for _key, payload in self.t.query(keys.hello_all(self.run_id), timeout_s=1.0):
                try:
                    h = to_model(decode(payload, expect=Hello.TYPE_ID))
                except DecodeError:
                    continue
                if h.node == "master":
                    continue
                if h.protocol_version != PROTOCOL_VERSION:
                    raise HandshakeError(
                        f"{h.node} (pid {h.pid} on {h.host}) speaks protocol "
                        f"v{h.protocol_version}, the master v{PROTOCOL_VERSION}: refusing to start")
                if h.config_hash != self.config_hash:
                    raise HandshakeError(
                        f"{h.node} (pid {h.pid} on {h.host}) runs config {h.config_hash}, the "
                        f"master {self.config_hash}: the nodes were given different configs; "
                        f"refusing to start")
                seen[h.node] = h.model_dump()
            missing = [n for n in need if n not in seen]
            if not missing:
                return seen
            if time.monotonic() > t_end:
                raise HandshakeError(
                    f"no answer from {', '.join(missing)} within {timeout_s:.0f} s "
                    f"(run {self.run_id!r}); check that they run with the same run id and that "
                    f"the endpoints {self.cfg.network.endpoints} are reachable")
            time.sleep(0.05)

    # -- run ---------------------------------------------------------------------------------
    def run(self, hellos: dict | None = None) -> RunResult:
        cfg = self.cfg
        res = RunResult(hellos=hellos or {})
        model = self.model
        col = self.collector
        realtime = self.pace == "realtime"
        wd_stop = threading.Event()
        if realtime:
            col.start()
        else:
            self._progress_ns = time.monotonic_ns()
            threading.Thread(target=self._afap_watchdog, args=(wd_stop,), daemon=True,
                             name="afap-watchdog").start()
        for p in self.pub_t:
            p.put(encode_control(0, time.time_ns(), "arm"))
        self.pub_state.put(encode_control(0, time.time_ns(), "start"))
        rec = self.rec
        r_x, r_v, r_a, r_aabs = rec["x"], rec["v"], rec["a"], rec["a_abs"]
        r_dd, r_dm, r_fm, r_fc = rec["delta_d"], rec["delta_m"], rec["f_m"], rec["f_corr"]
        r_yd, r_ym, r_at, r_qd, r_qm = rec["y_d"], rec["y_m"], rec["a_table_m"], rec["q_d"], \
            rec["q_m"]
        r_st, r_u = rec["amd_stroke"], rec["u"]
        rtt0, rtt1 = self.rtt[0], self.rtt[1]
        t_sends = self.t_send
        srx0, srx1 = self.t_slave_rx[0], self.t_slave_rx[1]
        stx0, stx1 = self.t_slave_tx[0], self.t_slave_tx[1]
        periods = self.period_ns
        act_t, tab_t = model.act_target, model.tab_target
        put_a, put_t = self.pub_t[0].put, self.pub_t[1].put
        put_s = self.pub_state.put
        bundle = self.bundle
        combined = self.combined
        put_both = self.pub_both.put if self.pub_both is not None else None
        put_log = self.pub_log.put if self.pub_log is not None else None
        state = self._state
        now = time.time_ns
        mono = time.monotonic_ns
        dt_ns = int(round(cfg.run.dt_s * 1e9))
        deadline_ns = int(cfg.timing.deadline_fraction * dt_ns)
        spin_ns = int(cfg.timing.spin_s * 1e9)
        afap_timeout = cfg.timing.afap_timeout_s
        max_miss = cfg.timing.max_consecutive_misses
        abort_on_limit = cfg.amd_control.abort_on_limit_sensor
        stroke_x = cfg.actuator.plant.stroke_m / cfg.coupling.disp_scale
        last = [[0.0] * N_FB, [0.0] * N_FB]
        consec = [0, 0]
        misses = res.misses
        wait = col.event.wait
        sleep = time.sleep
        progress = self.progress
        prog_every_ns = int(self.progress_every_s * 1e9)
        next_prog = mono() + prog_every_ns
        n = self.n
        abort = None
        res.os_scheduling = apply_os_scheduling(cfg.timing.nice, cfg.timing.cpus)
        gc.collect()
        gc.freeze()
        gc.disable()
        t_start = mono()
        t_tick = t_start
        t_prev = t_start
        try:
            for _ in range(n):
                seq = model.predict()
                col.arm(seq)
                t_send = now()
                t_sent_mono = mono()
                if combined:
                    put_both(encode_fields(_TARGETS, (seq, t_send, act_t[0], act_t[1], act_t[2],
                                                      act_t[3], tab_t[0], tab_t[1], tab_t[2],
                                                      tab_t[3])))
                else:
                    b_a = encode_target(seq, t_send, act_t[0], act_t[1], act_t[2], act_t[3])
                    put_a(b_a)
                    b_t = encode_target(seq, t_send, tab_t[0], tab_t[1], tab_t[2], tab_t[3])
                    put_t(b_t)
                if realtime:
                    # the feedback window is measured from the send, so a step that starts
                    # late (the master was descheduled) still gives the slaves their window
                    rem = (t_sent_mono + deadline_ns - mono()) * 1e-9
                    ok = wait(rem) if rem > 0 else col.event.is_set()
                else:
                    ok = col.collect(afap_timeout)
                    self._progress_ns = mono()
                with col.lock:
                    col.expected = -1  # anything arriving from now on is late
                    got0, got1 = col.got[0], col.got[1]
                    m0, m1 = col.slot[0], col.slot[1]
                    tr0, tr1 = col.t_rx[0], col.t_rx[1]
                    raw0, raw1 = col.raw[0], col.raw[1]
                    if bundle and col.late_items:
                        late_items, col.late_items = col.late_items, []
                    else:
                        late_items = None
                flags = 0
                t_sends[seq] = t_send
                if got0:
                    last[0][:] = m0[_FB_BASE:]
                    rtt0[seq] = tr0 - t_send
                    srx0[seq] = m0[_TRX]
                    stx0[seq] = m0[_TTX]
                    consec[0] = 0
                else:
                    misses[0] += 1
                    consec[0] += 1
                    flags |= FLAG_HELD
                if got1:
                    last[1][:] = m1[_FB_BASE:]
                    rtt1[seq] = tr1 - t_send
                    srx1[seq] = m1[_TRX]
                    stx1[seq] = m1[_TTX]
                    consec[1] = 0
                else:
                    misses[1] += 1
                    consec[1] += 1
                    flags |= FLAG_HELD
                fa, ft = last[0], last[1]
                model.correct(fa[3], ft[3])
                integ = model.integ
                x = integ.x
                r_x[seq] = x
                r_v[seq] = integ.v
                r_a[seq] = integ.a
                a_abs = integ.a + model.ag[seq]
                r_aabs[seq] = a_abs
                r_dd[seq] = act_t[0]
                r_dm[seq] = fa[0]
                r_fm[seq] = model.f_m
                r_fc[seq] = model.f_corr
                r_yd[seq] = tab_t[0]
                r_ym[seq] = ft[0]
                r_at[seq] = ft[2]
                r_qd[seq] = tab_t[3]
                r_qm[seq] = ft[3]
                r_st[seq] = ft[9]
                r_u[seq] = model.u
                state[0] = seq
                state[1] = now()
                state[2] = x
                state[3] = integ.v
                state[4] = integ.a
                state[5] = model.ag[seq]
                state[6] = model.zg[seq]
                state[7] = model.f_m
                state[8] = model.f_corr
                state[9] = model.restoring
                state[10] = model.f_amd
                state[11] = model.u
                state[12] = int(rtt0[seq])
                state[13] = int(rtt1[seq])
                state[14] = consec[0]
                state[15] = consec[1]
                state[16] = flags
                # published here, after the exchange: a put while the slaves answer competes
                # with them for the two cores (measured: deferring it into the next step's
                # wait made afap 0-25 % slower)
                put_s(encode_fields(_ST, state))
                if bundle:
                    if combined:  # the recording keeps one Target per slave and step
                        b_a = encode_target(seq, t_send, act_t[0], act_t[1], act_t[2],
                                            act_t[3])
                        b_t = encode_target(seq, t_send, tab_t[0], tab_t[1], tab_t[2],
                                            tab_t[3])
                    items = [["actuator/target", t_send, b_a], ["table/target", t_send, b_t]]
                    if got0:
                        items.append(["actuator/feedback", tr0, raw0])
                    if got1:
                        items.append(["table/feedback", tr1, raw1])
                    if late_items:
                        items.extend(late_items)
                    put_log(encode_fields(_BUNDLE, (seq, now(), items)))
                res.steps = seq
                # safety: misses, AMD limit sensor, drift beyond the actuator's stroke
                if consec[0] >= max_miss or consec[1] >= max_miss:
                    who = [SLAVES[i] for i in (0, 1) if consec[i] >= max_miss]
                    if not ok and not realtime:
                        abort = (f"{' and '.join(who)} silent for {afap_timeout:.1f} s "
                                 f"at step {seq} (node died or hung?)")
                    else:
                        abort = (f"{max_miss} consecutive deadline misses of {' and '.join(who)} "
                                 f"at step {seq}")
                    break
                if int(ft[11]) & FLAG_LIMIT_SWITCH and res.amd_limit_tripped_step is None:
                    res.amd_limit_tripped_step = seq
                    if abort_on_limit:
                        abort = f"AMD limit sensor tripped (stroke {ft[9]:+.3f} m) at step {seq}"
                        break
                if abs(x) > stroke_x or int(fa[11]) & FLAG_STROKE:
                    abort = (f"drift {x * 1e3:+.1f} mm exceeds what the actuator stroke allows "
                             f"({stroke_x * 1e3:.0f} mm) at step {seq}: unstable test stopped")
                    break
                if self.stop_reason is not None:
                    abort = self.stop_reason
                    break
                t_m = mono()
                periods[seq] = t_m - t_prev
                t_prev = t_m
                if progress is not None and t_m >= next_prog:
                    next_prog = t_m + prog_every_ns
                    progress(self._progress_dict(seq, misses))
                if realtime:
                    t_tick += dt_ns
                    if t_m - t_tick > dt_ns:
                        # more than a period behind: re-anchor the clock instead of running
                        # catch-up steps back to back (each step keeps its full window)
                        res.overruns += 1
                        t_tick = t_m
                    rem = t_tick - mono()
                    if rem > spin_ns:
                        sleep((rem - spin_ns) * 1e-9)
                    while mono() < t_tick:
                        pass
        except KeyboardInterrupt:
            abort = "interrupted by the user (Ctrl-C)"
        finally:
            wd_stop.set()
            gc.enable()
            gc.unfreeze()
            res.wall_s = (mono() - t_start) * 1e-9
            cmd, reason = ("abort", abort) if abort else ("end", "")
            t = now()
            for p in self.pub_t:
                p.put(encode_control(res.steps, t, cmd, reason or ""))
            self.pub_state.put(encode_control(res.steps, t, cmd, reason or ""))
        if abort:
            res.status = "aborted"
            res.abort_reason = abort
        res.late = list(col.late)
        res.rejected = col.rejects.count
        if progress is not None:
            progress(self._progress_dict(res.steps, misses) | {"done": True})
        return res

    def latency_section(self, steps: int) -> dict:
        """Per-slave RTT, processing time, one-way estimates and clock offset (protocol.clock)
        over steps 1..``steps``; the summary's ``latency.per_slave``."""
        from protocol.clock import exchange_stats
        per = {}
        for i, name in enumerate(SLAVES):
            r = self.rtt[i, 1:steps + 1]
            ok = r >= 0
            t1 = self.t_send[1:steps + 1][ok]
            per[name] = exchange_stats(t1, self.t_slave_rx[i, 1:steps + 1][ok],
                                       self.t_slave_tx[i, 1:steps + 1][ok], t1 + r[ok])
        p = self.period_ns[1:steps + 1]
        p = p[p > 0] * 1e-6
        jitter = {"period_jitter_ms": float(np.std(p)) if p.size else 0.0,
                  "period_max_dev_ms": (float(np.abs(p - self.cfg.run.dt_s * 1e3).max())
                                        if p.size else 0.0)}
        return {"per_slave": per, **jitter}

    def _afap_watchdog(self, stop: threading.Event) -> None:
        """afap: wake the blocked feedback receive once no step has completed for
        ``afap_timeout_s``, so a dead or hung slave is noticed (``collect`` then times out)."""
        timeout_ns = int(self.cfg.timing.afap_timeout_s * 1e9)
        period = min(0.05, self.cfg.timing.afap_timeout_s / 5)
        while not stop.wait(period):
            if time.monotonic_ns() - self._progress_ns > timeout_ns:
                self.fb_chan.wake()
                self._progress_ns = time.monotonic_ns()

    def _progress_dict(self, seq: int, misses: list[int]) -> dict:
        dt = self.cfg.run.dt_s
        r0, r1 = self.rtt[0][seq], self.rtt[1][seq]
        return {
            "step": int(seq), "steps": int(self.n), "t_s": seq * dt,
            "drift_mm": float(self.rec["x"][seq] * 1e3),
            "rtt_ms": float(max(r0, r1) * 1e-6),
            "misses": int(misses[0] + misses[1]),
        }

    def close(self) -> None:
        self.fb_chan.close()


def dump_progress_jsonl(d: dict) -> None:
    print(json.dumps(d), flush=True)
