"""The one test harness of the process tests, over the public orchestration API
(``rths.orchestrate``: ``node_command``, ``NodeProcs``, ``Observer``, ``run_distributed``):

* ``Nodes``: the recorder, the slaves and the master of one config as real OS processes over
  real Zenoh (explicit endpoints, multicast scouting off), optionally each in a network
  namespace, optionally with the test's own observer session (``Observer``) that every node
  connects to at its start;
* ``BackgroundRun``: a whole ``run_distributed`` in a thread, awaited on a line of a node's log;
* ``NetnsHosts``: hosts as Linux network namespaces on one bridge (the ``netns_hosts`` fixture
  of ``tests/conftest.py``);
* what the tests read back: ``states`` of a recording, ``direct_states`` (the same code
  stepped by hand), ``wait_for_file``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from protocol.codec import decode, to_dict
from recordings.mcap_reader import read_messages
from rths.orchestrate import (
    RTHS_CLI,
    NodeProcs,
    Observer,
    free_ports,
    new_run_id,
    run_distributed,
)
from rths.verdict import EXIT_INVALID
from rths_core.config import Config, validate_config

RTHS = RTHS_CLI
# realtime runs: the watchdog's bound is what the fault tests measure, explicit at 25 steps
REALTIME_SETS = ("run.pace='realtime'", "safety.watchdog_steps=25")

needs_netns = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                                 reason="network namespaces need root and iproute2 (ip)")

__all__ = ["RTHS", "REALTIME_SETS", "BackgroundRun", "NetnsHosts", "NodeProcs", "Nodes",
           "direct_states", "needs_netns", "states", "wait_for_file"]


def with_observer(cfg: Config) -> Config:
    """``cfg`` with a free loopback endpoint named ``observer``: every node connects to it
    at its start, so the test's session sees every message from step 1 (connecting to the
    nodes from the test raced with their start: Zenoh retries a refused connect only after a
    back-off)."""
    data = cfg.model_dump(mode="json")
    data["network"]["endpoints"]["observer"] = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    return validate_config(data, "<test>")


class Nodes:
    """Recorder, slaves and master of ``cfg`` (in that order), plain TCP (faults, not
    security: tests/test_security.py), the master with ``--pace pace`` and its progress on a
    pipe. ``netns``: role -> network namespace; ``controllers``: sites whose ``rths
    controller-emulator`` starts first (their plant is a UDP one); ``observer``: the test's own
    session (``self.obs``), listening on an endpoint of the config. ``self.p``: the processes
    (``NodeProcs``); logs ``<tmp>/<role>.log``, recording ``<tmp>/r.mcap``, summary
    ``<tmp>/s.json``, recorder statistics ``<tmp>/st.json``."""

    def __init__(self, tmp: Path, cfg: Config, name: str, *, pace: str,
                 netns: dict[str, str] | None = None, controllers: tuple[str, ...] = (),
                 observer: bool = False) -> None:
        self.tmp = tmp
        self.cfg = with_observer(cfg) if observer else cfg
        self.cfg_path = tmp / "config.json"
        self.cfg_path.write_text(self.cfg.model_dump_json())
        self.run = new_run_id(name)
        self.mcap = tmp / "r.mcap"
        self.summary_path = tmp / "s.json"
        self.stats_path = tmp / "st.json"
        self.obs: Observer | None = None
        self.p = NodeProcs(tmp)
        eps = self.cfg.network.endpoints
        extra = {"recorder": ("--out", str(self.mcap), "--stats", str(self.stats_path)),
                 "master": ("--summary", str(self.summary_path), "--progress", "jsonl",
                            "--pace", pace)}
        try:
            if observer:
                self.obs = Observer([e for n, e in eps.items() if n != "observer"], self.run,
                                    listen=eps["observer"])
            for site in controllers:
                self.p.start(f"controller-{site}",
                             [*RTHS, "controller-emulator", site, str(self.cfg_path)])
            for r in ("recorder", *self.cfg.site_names(), "master"):
                self.p.start_node(r, self.cfg_path, self.run, *extra.get(r, ()), "--insecure",
                                  netns=(netns or {}).get(r), progress=r == "master")
        except BaseException:
            self.close()
            raise

    @property
    def watch(self):
        """The observer's ``StatusWatch`` (``observer=True``)."""
        assert self.obs is not None, "Nodes(..., observer=True) watches the Status"
        return self.obs.watch

    def wait_step(self, step: int) -> dict:
        """Block until the master's progress reaches ``step`` (fails the test if it ends)."""
        try:
            return self.p.wait_step(step)
        except RuntimeError as exc:
            pytest.fail(f"the run did not get there: {exc}")

    def wait_master(self, timeout_s: float = 60) -> int:
        """The master's exit code (its progress drained until it exits)."""
        return self.p.wait_end("master", timeout_s)

    def summary(self) -> dict:
        return json.loads(self.summary_path.read_text())

    def log(self, role: str) -> str:
        return self.p.log(role)

    def close(self) -> None:
        try:
            if self.obs is not None:
                self.obs.close()
        finally:
            self.p.close()


class BackgroundRun(threading.Thread):
    """``run_distributed(cfg, **kw)`` in a thread (``result()``: its (code, summary)), for a
    test that acts on the run's processes while it runs."""

    def __init__(self, cfg: Config, **kw) -> None:
        super().__init__(daemon=True)
        self.cfg, self.kw = cfg, kw
        self.out: tuple[int, dict] | None = None
        self.error: BaseException | None = None
        self.start()

    def run(self) -> None:
        try:
            self.out = run_distributed(self.cfg, **self.kw)
        except BaseException as exc:  # handed to result()
            self.error = exc

    def wait_log(self, text: str, role: str = "master", timeout_s: float = 60.0) -> Path:
        """The run's folder once ``<run>/logs/<role>.log`` holds ``text`` (e.g. "handshake
        ok"); fails the test if the run ends or ``timeout_s`` passes first."""
        t_end = time.monotonic() + timeout_s
        out_dir = Path(self.cfg.run.out_dir)
        while time.monotonic() < t_end and self.is_alive():
            for log in out_dir.glob(f"*/logs/{role}.log"):
                if text in log.read_text():
                    return log.parent.parent
            time.sleep(0.02)
        pytest.fail(f"no {text!r} in the {role}'s log within {timeout_s} s "
                    f"(run ended: {not self.is_alive()}, error: {self.error!r})")

    def result(self, timeout_s: float = 120.0) -> tuple[int, dict]:
        self.join(timeout_s)
        if self.is_alive():
            pytest.fail(f"run_distributed still running after {timeout_s} s")
        if self.error is not None:
            raise self.error
        assert self.out is not None
        return self.out


class NetnsHosts:
    """Hosts as Linux network namespaces on one bridge: the bridge lives in the first host's
    namespace (the hub, address ``10.<net>.<n>.1``); every other host reaches it through a
    veth pair (``10.<net>.<n>.<i + 1>``, in order). ``ns[host]``: its namespace,
    ``ip[host]``: its address, ``dev[host]``: its end of its link (``ip -n NS link set DEV
    down`` cuts it). Skips the test where namespaces cannot be made; ``close()`` deletes
    them."""

    def __init__(self, tag: str, hosts: tuple[str, ...], net: int) -> None:
        if len(hosts) < 2:
            raise ValueError("NetnsHosts needs a hub and at least one more host")
        n = os.getpid() % 200 + 20
        self.ns = {h: f"rths_{tag}{i}_{n}" for i, h in enumerate(hosts)}
        self.ip = {h: f"10.{net}.{n}.{i + 1}" for i, h in enumerate(hosts)}
        self.dev: dict[str, str] = {}
        hub, br = self.ns[hosts[0]], f"{tag}br{n}"
        try:
            for name in self.ns.values():
                _sh("ip", "netns", "add", name)
                _sh("ip", "-n", name, "link", "set", "lo", "up")
            _sh("ip", "-n", hub, "link", "add", br, "type", "bridge")
            _sh("ip", "-n", hub, "addr", "add", f"{self.ip[hosts[0]]}/24", "dev", br)
            _sh("ip", "-n", hub, "link", "set", br, "up")
            self.dev[hosts[0]] = br
            for i, h in enumerate(hosts[1:], 1):
                a, b = f"{tag}{i}h{n}", f"{tag}{i}b{n}"  # the host's end, the bridge's end
                _sh("ip", "link", "add", a, "type", "veth", "peer", "name", b)
                _sh("ip", "link", "set", a, "netns", self.ns[h])
                _sh("ip", "link", "set", b, "netns", hub)
                _sh("ip", "-n", hub, "link", "set", b, "master", br)
                _sh("ip", "-n", hub, "link", "set", b, "up")
                _sh("ip", "-n", self.ns[h], "addr", "add", f"{self.ip[h]}/24", "dev", a)
                _sh("ip", "-n", self.ns[h], "link", "set", a, "up")
                self.dev[h] = a
        except subprocess.CalledProcessError as exc:
            self.close()
            pytest.skip(f"cannot create network namespaces here: {exc.stderr.strip()}")

    def close(self) -> None:
        for name in self.ns.values():
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


def _sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True, text=True)


def states(path: Path) -> list[tuple]:
    """The physics of every State in a recording (times and round trips left out)."""
    out = []
    for m in read_messages(path):
        if m.msg_type == "State":
            d = to_dict(decode(m.payload))
            out.append((d["seq"], d["disp_m"], d["vel_mps"], d["accel_mps2"], d["force_meas_n"],
                        d["force_corr_n"], d["control_n"]))
    return out


def direct_states(cfg: Config) -> list[tuple]:
    """Step the same code directly, no transport: the step core + both slave loops, by hand
    (not through rths_master.local, so the driver itself is under test too); as ``states``."""
    from rths_master.core import StepCore
    from rths_master.ground import prepare_ground
    from rths_slave.servo import ServoLoop

    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    act = ServoLoop(cfg.sites["actuator"], cfg.run.dt_s, seed=cfg.run.seed)
    tab = ServoLoop(cfg.sites["table"], cfg.run.dt_s, seed=cfg.run.seed + 100)
    out = []
    for _ in range(core.n_steps):
        seq = core.predict()
        a, t = core.targets
        act.step(a[0], a[1], a[2], a[3])
        tab.step(t[0], t[1], t[2], t[3])
        core.correct([act.out, tab.out])
        i = core.integ
        out.append((seq, i.x.tolist(), i.v.tolist(), i.a.tolist(), list(core.force_meas),
                    list(core.force_corr), core.control.tolist()))
    return out


# what this shared VM's stalls can make a realtime run fail: its deadlines, the due steps a
# delay-tolerant slave skipped behind them, and a site's limits when its slave, behind a
# stall, skipped to the newest due seq (the target jumps)
STALL_CRITERIA = {"misses", "held", "stall", "period_deviation", "skipped"}


def stall_failures(code: int, s: dict) -> list[tuple[str, str | None]]:
    """A completed run's failed criteria, ``[]`` if valid (exit 0); judged invalid (exit 4)
    it must be by the machine's stalls only (every failed criterion a timing one, or a
    site's saturation where its slave skipped seqs), else this asserts."""
    assert s["status"] == "completed", s.get("abort_reason")
    if code == 0:
        return []
    assert code == EXIT_INVALID, code
    failed = [(r["criterion"], r.get("site")) for r in s["verdict"]["criteria"]
              if r["status"] == "fail"]
    skipped = {site: f["skipped"] for site, f in s["link"]["sites"].items()}
    assert failed and all(c in STALL_CRITERIA or (c == "saturation" and skipped.get(site, 0) > 0)
                          for c, site in failed), (failed, skipped)
    print(f"judged invalid by the machine's stalls: {failed}; skipped {skipped}")
    return failed


ATTEMPTS = 4  # a realtime run behind this VM's stalls is rerun until one is not, at most
# (CI's serial phase once had three attempts in a row at 655, 1709 and 1727 of 7500 due steps
# skipped, back to back, where a quiet phase skips 6-60: a rerun first waits for the quiet)


def lateness(n: int = 250, dt_s: float = 0.002, late_s: float = 0.001) -> tuple[float, float]:
    """This machine's timing now: ``n`` sleeps of ``dt_s`` (a realtime node's tick); the
    fraction of them that woke ``late_s`` or more past their time, and the latest (s)."""
    dt_ns, late_ns = int(dt_s * 1e9), int(late_s * 1e9)
    worst, n_late = 0, 0
    for _ in range(n):
        t = time.monotonic_ns()
        time.sleep(dt_s)
        over = time.monotonic_ns() - t - dt_ns
        n_late += over >= late_ns
        worst = max(worst, over)
    return n_late / n, worst * 1e-9


def wait_for_quiet(max_wait_s: float = 60.0, late_frac: float = 0.02,
                   probe: Callable[[], tuple[float, float]] = lateness,
                   poll_s: float = 2.0) -> str:
    """Before a rerun: wait (at most ``max_wait_s``) until ``probe`` finds this machine's
    late wake-ups under ``late_frac``, as a lab lets its hydraulics settle before it reruns.
    ``probe`` again every ``poll_s``. Returns what it found (for the log); never fails (the
    rerun's own asserts judge it)."""
    t0 = time.monotonic()
    probes = 0
    while True:
        frac, worst = probe()
        probes += 1
        waited = time.monotonic() - t0
        if frac < late_frac or waited >= max_wait_s:
            return (f"{'quiet' if frac < late_frac else 'still not quiet'} after {waited:.1f} s "
                    f"({probes} probes; last: {frac:.1%} of 2 ms sleeps >= 1 ms late, "
                    f"latest {worst * 1e3:.1f} ms)")
        time.sleep(poll_s)


def stalled(code: int, s: dict) -> str | None:
    """Why this machine's stalls, not the code, made a run fail its test, or None (a valid
    run, or a failure the test's own asserts judge): judged invalid by the stalls alone
    (``stall_failures``), or stopped by them: a streak of deadline misses, a site at its
    limits whose slave skipped seqs behind them (its target jumped), or a slave's watchdog
    on stale targets while the master's own timing failed."""
    if s.get("status") == "completed":
        if code == 0:
            return None
        failed = stall_failures(code, s)
        return f"invalid by the stalls: {failed}"
    why = s.get("abort_reason") or ""
    if "consecutive deadline misses" in why:
        return why
    skipped = {site: f.get("skipped", 0) for site, f in
               ((s.get("link") or {}).get("sites") or {}).items()}
    if any(f"{site} at its limits" in why and n > 0 for site, n in skipped.items()):
        return f"{why}; skipped {skipped}"
    # a slave's watchdog on targets that came, but past their time (stale), while the master's
    # own timing failed: the master stalled. Not with the master's timing valid: a clean
    # clone's 271 stale targets of a 500 ms watchdog on loopback, the master valid, were the
    # code's (its Schedule stamped the first target a step early), and a cut link or a lost
    # master sends no target at all: those aborts are the test's
    stale = re.search(r"went safe: watchdog: no valid target .*?(\d+) stale", why)
    timing = [r["criterion"] for r in (s.get("verdict") or {}).get("criteria", ())
              if r["status"] == "fail" and r["criterion"] in STALL_CRITERIA]
    if stale and int(stale.group(1)) > 0 and timing:
        return f"{why}; the master's timing failed: {timing}"
    return None


def rerun_while_stalled(attempt: Callable[[int], tuple], attempts: int = ATTEMPTS,
                        judge: Callable[[int, dict], str | None] = stalled,
                        settle: Callable[[], str] = wait_for_quiet) -> tuple:
    """``attempt(i)`` (i = 1, 2, ...) returns ``(code, summary, ...)``; rerun while ``judge``
    (``stalled``: this machine's stalls stopped it or made it invalid) names why, at most
    ``attempts`` runs, as a lab reruns an invalid test, each rerun after ``settle`` (waits
    for the machine's quiet; returns what it found). Returns the last attempt's tuple: the
    test judges that one."""
    for i in range(1, attempts + 1):
        result = attempt(i)
        why = judge(result[0], result[1])
        if why is None:
            break
        print(f"attempt {i} of {attempts}: this machine's stalls ({why})"
              + (f"; rerun, {settle()}" if i < attempts else ""))
    return result


def wait_for_file(path: Path, timeout_s: float = 10.0) -> Path:
    """``path`` once it exists (a recorder writes its statistics after closing the MCAP)."""
    t_end = time.monotonic() + timeout_s
    while not Path(path).exists():
        if time.monotonic() > t_end:
            raise AssertionError(f"{path} not written within {timeout_s} s")
        time.sleep(0.1)
    time.sleep(0.1)  # written in one go, but let the writer finish
    return Path(path)


class WrappedLoop:
    """A real slave loop (``rths_slave.slave_loop.SlaveLoop``) wrapped, every member its own:
    a test overrides ``step`` (to stall it) and keeps the rest."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.out, self.dt, self.refuse, self.hold = inner.out, inner.dt, inner.refuse, inner.hold

    def step(self, *args: float) -> None:
        self.inner.step(*args)

    def safe_step(self) -> bool:
        return self.inner.safe_step()

    def reset(self) -> None:
        self.inner.reset()

    @property
    def fault(self) -> str:
        return self.inner.fault

    @property
    def safe_note(self) -> str:
        return self.inner.safe_note

    def limits(self) -> dict:
        return self.inner.limits()
