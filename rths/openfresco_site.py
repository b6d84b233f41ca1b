"""``rths openfresco-site SITE CONFIG --listen tcp/HOST:PORT``: an rths site as OpenFresco's
remote experimental site, for an unmodified OpenSees model with a ``genericClient`` element.

Each trial response the client sends (``setTrialResponse``) is one step of an rths test: a
Target to the site's slave over Zenoh, through the master's own loop (``MasterLoop``: the
handshake, the arm, the recorder's bundle and receipt, the slave's supervisor and the one
safety policy), and the slave's measured force answers the client's ``getForce``. The
kinematics are the site's setup: the element's basic displacement d is the model-side drift,
the specimen is deformed to disp_scale d and the client gets force_scale f_m (and the tangent
force_scale disp_scale k0). The byte layout is ``protocol.openfresco_frame``.

Bad input: a set-up the site cannot serve is refused with its reason before anything moves;
a message with an unknown action code or a non-finite trial is counted and changes nothing
(``MAX_REJECTED_IN_A_ROW`` in a row: the stream is garbage, the test aborts); a client that
vanishes (EOF, reset) or stays silent for ``client_timeout_s`` aborts the test: the slave goes
safe (and on its own after its watchdog, whatever happens to this node). ``DIE`` ends it.
"""

from __future__ import annotations

import queue
import socket
import threading
import time
from pathlib import Path

import numpy as np

from protocol import openfresco_frame as off
from protocol.codec import RejectCounter
from rths_core.config import Config, config_hash
from rths_core.events import EventLog
from rths_core.site_kinds import spec
from rths_master.core import StepCore
from rths_master.driver import Driver
from rths_master.loop import MasterLoop
from rths_master.site import LocalSites

MAX_REJECTED_IN_A_ROW = 100
QUICKACK = getattr(socket, "TCP_QUICKACK", None)  # Linux
END = "end"


class ClientError(RuntimeError):
    """The client or its stream cannot be served (the message says why)."""


def parse_listen(text: str) -> tuple[str, int]:
    """``tcp/HOST:PORT`` -> (host, port)."""
    if not text.startswith("tcp/") or ":" not in text[4:]:
        raise ValueError(f"--listen {text!r}: give tcp/HOST:PORT (e.g. tcp/127.0.0.1:8090)")
    host, _, port = text[4:].rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--listen {text!r}: port must be 1..65535")
    return host, int(port)


class ClientLink:
    """The TCP end: one genericClient, its set-up, its messages; trials out to the loop
    (``trials``), the step's answer in (``answer``). The reader runs on its own thread."""

    def __init__(self, host: str, port: int, n_dofs: int, stiffness: float,
                 client_timeout_s: float) -> None:
        self.srv = socket.create_server((host, port))
        self.address = self.srv.getsockname()
        self.n = n_dofs
        self.k = stiffness
        self.timeout_s = client_timeout_s
        self.conn: socket.socket | None = None
        self.setup: off.Setup | None = None
        self.msg: off.Message | None = None
        self.trials: queue.Queue = queue.Queue()
        self.rejects = RejectCounter()
        self.in_a_row = 0
        self.counts = {name: 0 for name, _ in off.ACTIONS.values()}
        # trials sent to the loop and answered by it: a measurement answers the latest trial
        self._cv = threading.Condition()
        self._sent = 0
        self._answered = 0
        self._force = [0.0] * n_dofs
        self._daq = {"disp": [0.0] * n_dofs, "vel": [0.0] * n_dofs, "accel": [0.0] * n_dofs,
                     "force": [0.0] * n_dofs, "time": [0.0]}
        self._closed = False

    # -- the connection ----------------------------------------------------------------------
    def accept(self, timeout_s: float) -> off.Setup:
        """Wait for the client and its set-up; a set-up this site cannot serve is refused."""
        self.srv.settimeout(timeout_s)
        try:
            conn, _ = self.srv.accept()
        except TimeoutError:
            raise ClientError(f"no OpenSees client connected to tcp/{self.address[0]}:"
                              f"{self.address[1]} within {timeout_s:g} s") from None
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(self.timeout_s)
        self.conn = conn
        data = self._recv(off.SETUP_BYTES)
        if data is None:
            raise ClientError("the client closed before its set-up")
        setup, why = off.decode_setup(data, self.n)
        if setup is None:
            raise ClientError(f"the client's set-up is refused: {why}")
        self.setup = setup
        self.msg = off.Message(setup)
        self._out = off.Message(setup)
        return setup

    def _recv(self, nbytes: int) -> bytes | None:
        """Exactly ``nbytes``, or None at EOF; a silence beyond the timeout is a ClientError."""
        buf = bytearray()
        conn = self.conn
        assert conn is not None
        while len(buf) < nbytes:
            try:
                # ack at once: the client's TCP_Socket leaves Nagle on, so its getForce waits
                # for the ack of the setTrialResponse before it; a delayed ack (40 ms) was
                # 0.15 s per step (measured)
                if QUICKACK is not None:
                    conn.setsockopt(socket.IPPROTO_TCP, QUICKACK, 1)
                chunk = conn.recv(nbytes - len(buf))
            except TimeoutError:
                raise ClientError(f"the client was silent for {self.timeout_s:g} s") from None
            except OSError as exc:
                raise ClientError(f"the client's connection failed: {exc}") from None
            if not chunk:
                return None
            buf += chunk
        return bytes(buf)

    def start(self) -> None:
        threading.Thread(target=self._serve, name="openfresco-client", daemon=True).start()

    def _serve(self) -> None:
        """Read messages until DIE, EOF or an error; each ends in ``trials`` (the loop's)."""
        try:
            self.trials.put((END, self._read_all()))
        except ClientError as exc:
            self.trials.put((END, str(exc)))

    def _read_all(self) -> str | None:
        msg = self.msg
        assert msg is not None and self.setup is not None
        sl = self.setup.slices("ctrl")
        while True:
            data = self._recv(msg.nbytes)
            if data is None:
                return None if self._closed else "the OpenSees client vanished (connection " \
                    "closed without DIE)"
            code, why = msg.decode(data)
            if code < 0:
                self.rejects.add(why)
                self.in_a_row += 1
                if self.in_a_row >= MAX_REJECTED_IN_A_ROW:
                    return (f"{self.in_a_row} refused messages in a row from the client "
                            f"(first: {self.rejects.first[0]}): its stream is garbage")
                continue
            self.in_a_row = 0
            name = off.ACTIONS[code][0]
            self.counts[name] += 1
            if name == "DIE":
                self._closed = True
                return None
            if name == "setTrialResponse":
                v = msg.values
                with self._cv:
                    self._sent += 1
                self.trials.put(("trial", v[sl["disp"]], v[sl["vel"]], v[sl["accel"]],
                                 v[sl["time"]]))
            elif code in off.ANSWERED:
                self._answer(name)

    def _answer(self, name: str) -> None:
        n = self.n
        if name in ("getInitialStiff", "getTangentStiff"):
            vals = list((np.eye(n) * self.k).flatten(order="F"))
        elif name in ("getDamp", "getMass"):
            vals = [0.0] * (n * n)
        else:  # a measurement: the step of the latest trial must be done
            with self._cv:
                if not self._cv.wait_for(lambda: self._answered >= self._sent, self.timeout_s):
                    raise ClientError(f"no measurement for the client within "
                                      f"{self.timeout_s:g} s")
            if self._force is None:
                raise ClientError("the test stopped: no measurement to answer")
            d = self._daq
            if name == "getForce":
                vals = self._force
            elif name == "getDaqResponse":
                vals = []
                for what in off.TRIAL_ORDER:
                    k = self.setup.size(f"daq_{what}")
                    vals += (d[what] + [0.0] * k)[:k]
            else:
                vals = d[{"getDisp": "disp", "getVel": "vel", "getAccel": "accel",
                          "getTime": "time"}[name]]
        assert self.conn is not None
        self.conn.sendall(self._out.encode(vals))

    def answer(self, force: list[float], daq: dict[str, list[float]] | None) -> None:
        """The step of the latest trial is done (``force`` None: the test stopped)."""
        with self._cv:
            self._force = force
            if daq is not None:
                self._daq = daq
            self._answered = self._sent if force is None else self._answered + 1
            self._cv.notify_all()

    def close(self) -> None:
        self._closed = True
        self.answer(None, None)  # type: ignore[arg-type]
        for s in (self.conn, self.srv):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass


class ClientCore(StepCore):
    """The step core with the client's trial as the model's state: x, v, a of the one model
    DOF are the element's basic displacement, velocity, acceleration (no integration); the
    site's setup deforms the specimen and returns force_scale f_m as the restoring force."""

    def __init__(self, cfg: Config, link: ClientLink, max_steps: int) -> None:
        z = np.zeros(max_steps + 1)
        super().__init__(cfg, z, z, force_correction=False)
        self.link = link
        self._trial = [0.0, 0.0, 0.0, 0.0]
        self._x, self._v, self._a = [0.0], [0.0], [0.0]

    def next_trial(self, stop) -> str | None:
        """Wait for the client's next trial: None (got one), ``END`` (DIE) or why not."""
        while True:
            why = stop()
            if why is not None:
                return why
            try:
                item = self.link.trials.get(timeout=0.05)
            except queue.Empty:
                continue
            if item[0] == END:
                return END if item[1] is None else item[1]
            _, d, v, a, t = item
            self._trial = [float(d[0]), float(v[0]) if v else 0.0, float(a[0]) if a else 0.0,
                           float(t[0]) if t else 0.0]
            return None

    def predict(self) -> int:
        k1 = self.k + 1
        self.k = k1
        d, v, a, _ = self._trial
        self.integ.x[0], self.integ.v[0] = d, v
        self._x[0], self._v[0], self._a[0] = d, v, a
        j = 0
        for setup, out in zip(self.setups, self.targets, strict=True):
            setup.targets(self._x, self._v, self._a, 0.0, 0.0, out)
            self.flat[j:j + len(out)] = out
            j += len(out)
        return k1

    def _record(self, k: int) -> None:
        self.integ.a[0] = self._trial[2]  # the client's acceleration, not an integrator's
        super()._record(k)

    def measured(self) -> tuple[list[float], dict[str, list[float]]]:
        """What the client gets for this step: the force on its element, the DAQ response."""
        k = self.k
        f = float(self.rec.restoring[k, 0])
        s_d = self.cfg.sites[self.names[0]].disp_scale
        fb = self.last[0]
        return [f], {"disp": [fb[0] / s_d], "vel": [fb[1] / s_d], "accel": [fb[2] / s_d],
                     "force": [f], "time": [k * self.dt]}


class OpenFrescoLoop(MasterLoop):
    """The master's loop, one step per client trial until the client's DIE: the one driver
    over the Zenoh sites, paced by the client (``ClientPacer``)."""

    def _make_pacer(self):
        core: ClientCore = self.core  # type: ignore[assignment]
        return ClientPacer(core, self.driver, super()._make_pacer(),
                           stop=lambda: self.stop_reason, on_trial=self._on_trial)

    def _on_trial(self) -> None:
        self.progress_ns = time.monotonic_ns()  # afap: the client's pace, not a silence


class ClientPacer:
    """A run's pacer with the client's trials between its steps: before the first step and
    after each one (its answer sent to the client) the next trial is awaited; the client's DIE
    completes the run (``Driver.finish``), a lost client or ``stop()`` stops it
    (``Driver.request_stop``). ``base``: the pace's own pacer (None: no clock, in-process)."""

    def __init__(self, core: ClientCore, driver: Driver, base=None, *,
                 stop=lambda: None, on_trial=None) -> None:
        self.core, self.driver, self.base = core, driver, base
        self.stop_reason, self.on_trial = stop, on_trial

    def start(self) -> None:
        if self.base is not None:
            self.base.start()

    def stop(self) -> None:
        """The run's end (``MasterLoop.run``): the base pacer's stop."""
        if self.base is not None:
            self.base.stop()

    def _next(self) -> None:
        why = self.core.next_trial(self.stop_reason)
        if why == END:
            self.driver.finish()
        elif why is not None:
            self.driver.request_stop(why)
        if self.on_trial is not None:
            self.on_trial()

    def begin(self, t_start_ns: int) -> None:
        if self.base is not None:
            self.base.begin(t_start_ns)
        self._next()

    def wait(self, t_sent_mono_ns: int) -> bool:
        return True if self.base is None else self.base.wait(t_sent_mono_ns)

    def silent(self, got, seq: int):
        return None if self.base is None else self.base.silent(got, seq)

    def tick(self, seq: int, t_m_ns: int) -> bool:
        self.core.link.answer(*self.core.measured())
        over = False if self.base is None else self.base.tick(seq, t_m_ns)
        if seq < self.core.n_steps:
            self._next()
        elif self.core.link.trials.qsize():
            self.driver.request_stop(f"the client went on beyond {self.core.n_steps} steps")
        return over


def bridge_config(cfg: Config, site: str) -> Config:
    """The config the bridge's core runs: the one site on a one-DOF model whose DOF is the
    element's basic displacement (stiffness: the specimen's, scaled), no force correction,
    one Target per site."""
    from rths_core.config import validate_config

    if site not in cfg.sites:
        raise ValueError(f"site {site!r} is not in the config (sites: {cfg.site_names()})")
    s = cfg.sites[site]
    if spec(s.kind).location != "story":
        raise ValueError(f"site {site!r} is a {s.kind}: an OpenFresco element drives a "
                         "specimen's site (an actuator)")
    d = cfg.model_dump(mode="json")
    k = s.force_scale * s.disp_scale * s.specimen.k0_n_per_m
    d["model"] = {"kind": "sdof", "mass_kg": 1.0, "stiffness_n_per_m": k,
                  "damping_n_s_per_m": 0.0, "integrator": "chen-ricles"}
    site_d = d["sites"][site]
    site_d["story"] = 1
    d["sites"] = {site: site_d}
    d["force_correction"] = {"kind": "none"}
    d["amd_control"]["enabled"] = False
    d["timing"]["combined_targets"] = False
    return validate_config(d, f"openfresco-site {site}")


def run_ideal(core: ClientCore) -> tuple[str, str | None, int]:
    """The dry run: every trial through the site's ideal loop in this process (the specimen
    deformed exactly, as in ``rths simulate``), the one driver over ``LocalSites`` paced by
    the client; (status, abort reason, steps)."""
    from rths_slave.kinds import ideal_loop

    loops = [ideal_loop(core.cfg.sites[n], core.dt) for n in core.names]
    driver = Driver(core)
    why = driver.run(LocalSites(loops), ClientPacer(core, driver))
    return ("completed" if why is None else "aborted"), why, driver.steps


def _connect(link: ClientLink, timeout_s: float, events: EventLog,
             note: str = "") -> off.Setup | None:
    """Accept the client and start reading it; None (logged why) if it never came or its
    set-up is refused."""
    try:
        setup = link.accept(timeout_s)
    except ClientError as exc:
        events.event("client_refused", str(exc))
        return None
    events.event("client", f"OpenSees client connected: {setup.n} basic DOF, data_size "
                 f"{setup.data_size}{note}", sizes=list(setup.sizes))
    link.start()
    return setup


def _serve_ideal(site: str, bcfg: Config, link: ClientLink, max_steps: int,
                 accept_timeout_s: float, summary_path: Path | None, events: EventLog) -> int:
    import json

    core = ClientCore(bcfg, link, max_steps)
    if _connect(link, accept_timeout_s, events, " (ideal site, no slave)") is None:
        return 2
    try:
        status, why, steps = run_ideal(core)
    finally:
        link.close()
    if summary_path is not None:
        x = core.rec.x[:steps + 1, 0]
        Path(summary_path).write_text(json.dumps({
            "status": status, "abort_reason": why, "steps": steps, "site": site,
            "openfresco": {"messages": dict(link.counts), "rejected": link.rejects.count,
                           "rejected_first": list(link.rejects.first)},
            "trial_disp_m": x.tolist(),
            "force_n": core.rec.restoring[:steps + 1, 0].tolist()}))
    events.event("done", f"{status}: {steps} steps" + (f" ({why})" if why else ""))
    return 0 if status == "completed" else 1


def run_openfresco_site(site: str, cfg: Config, listen: str, run_id: str,
                        summary_path: Path | None = None, *, max_steps: int = 1_000_000,
                        accept_timeout_s: float = 600.0, client_timeout_s: float = 60.0,
                        events: EventLog | None = None, ideal: bool = False) -> int:
    """One test: the site's slave and the recorder over Zenoh, the OpenSees client over TCP
    (``ideal``: no Zenoh, the site's ideal loop here). Exit code 0 (the client's DIE),
    1 (aborted), 2 (no handshake / no client)."""
    from protocol.zenoh_transport import open_network
    from rths_core.process import run_with_signals
    from rths_master.handshake import HandshakeError
    from rths_master.summary import build_summary

    events = events or EventLog("openfresco-site")
    bcfg = bridge_config(cfg, site)
    s = bcfg.sites[site]
    host, port = parse_listen(listen)
    link = ClientLink(host, port, 1, s.force_scale * s.disp_scale * s.specimen.k0_n_per_m,
                      client_timeout_s)
    events.event("listening", f"openfresco-site {site}: listening on tcp/{host}:"
                 f"{link.address[1]} for an OpenSees genericClient", port=link.address[1])
    if ideal:
        return _serve_ideal(site, bcfg, link, max_steps, accept_timeout_s, summary_path,
                            events)
    core = ClientCore(bcfg, link, max_steps)
    pace = "afap"  # the client sets the pace: each trial as soon as it comes
    code = 1
    with open_network("master", cfg.network) as t:
        loop = OpenFrescoLoop(bcfg, core, t, run_id, config_hash(cfg), pace=pace)
        try:
            try:
                hellos = loop.handshake((site, "recorder"))
            except HandshakeError as exc:
                events.event("handshake_failed", f"handshake failed: {exc}")
                return 2
            events.event("handshake_ok", f"handshake ok with {', '.join(sorted(hellos))}")
            setup = _connect(link, accept_timeout_s, events)
            if setup is None:
                return 2

            def stop(sig: str) -> None:
                loop.stop_reason = f"stopped by {sig}"

            res = run_with_signals(loop.run, stop)
            summary = build_summary(bcfg, core.rec, pace=pace, status=res.status,
                                    abort_reason=res.abort_reason, steps=res.steps,
                                    rtt_ns=loop.rtt, misses=sum(res.misses),
                                    wall_s=res.wall_s, stories=core.stories,
                                    **loop.summary_sections(res, run_id))
            summary["openfresco"] = {  # this node's own section
                "messages": dict(link.counts), "rejected": link.rejects.count,
                "rejected_first": list(link.rejects.first), "client_sizes": list(setup.sizes)}
            rec = loop.confirm_recording(res.sent, summary, cfg.recording.confirm_timeout_s)
            from rths_master.summary import apply_recording
            apply_recording(summary, rec, cfg.recording.required)
            if summary_path is not None:
                import json
                Path(summary_path).write_text(json.dumps(summary, indent=2))
            events.event("done", f"{res.status}: {res.steps} steps"
                         + (f" ({res.abort_reason})" if res.abort_reason else "")
                         + f"; {link.rejects.count} refused message(s)",
                         status=res.status, steps=res.steps, rejected=link.rejects.count)
            code = 0 if res.status == "completed" else 1
        finally:
            link.close()
            loop.close()
    return code
