"""``rths run``: every node as a separate OS process on this machine, over Zenoh.

Checks everything first (output paths writable, record readable, arrays within memory:
``rths.preflight``), writes the resolved config (with free loopback ports unless
``ports="config"``) to the run folder, starts the recorder, one slave per site and the master
(plus a controller emulator per UDP site on request; ``spawn``-style: fresh interpreters, one
process group, each dying with this process by ``PR_SET_PDEATHSIG``), shows the master's
progress, waits, and merges the recorder's statistics into the summary. Whatever fails, no
child is left behind.

Secure by default: unless the config names a ``network.security.tls_dir`` or ``insecure`` is
given, the run gets its own lab (a fresh CA and one certificate per node, EC P-256, made with
``rths.certs``) in a private temporary folder (mode 0700) that is deleted after the run, and
every link is mutual TLS with the access control by certificate name. ``insecure`` starts
every node with ``--insecure`` (plain TCP; the nodes and the summary say so).

The pieces are public for scripts and tests that drive the nodes themselves: ``node_command``
(one node's command line), ``NodeProcs`` (named child processes: logs, the master's progress,
signals, exit codes, stopped on close) and ``Observer`` (an own Zenoh session watching the
nodes' Status).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from rths.preflight import preflight
from rths_core.config import Config, validate_config
from rths_core.process import PARENT_ENV, stop_children
from rths_master.summary import with_sections


def free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def new_run_id(name: str) -> str:
    return f"{name}-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid() % 10000:04d}"


@dataclass
class RunPaths:
    run_dir: Path
    config: Path
    mcap: Path
    summary: Path
    recorder_stats: Path
    logs: Path


def plan_paths(cfg: Config, run_id: str, out: Path | None, summary: Path | None) -> RunPaths:
    run_dir = Path(cfg.run.out_dir) / run_id
    return RunPaths(
        run_dir=run_dir, config=run_dir / "config.json",
        mcap=Path(out) if out else run_dir / "recording.mcap",
        summary=Path(summary) if summary else run_dir / "summary.json",
        recorder_stats=run_dir / "recorder_stats.json", logs=run_dir / "logs",
    )


def with_loopback_ports(cfg: Config) -> Config:
    nodes = ["master", *cfg.site_names(), "recorder"]
    ports = free_ports(len(nodes))
    data = cfg.model_dump(mode="json")
    data["network"]["endpoints"] = {
        n: f"tcp/127.0.0.1:{p}" for n, p in zip(nodes, ports, strict=True)}
    return validate_config(data, "<resolved>")


def udp_sites(cfg: Config) -> list[str]:
    """Sites whose plant is a lab controller over UDP (``plant.kind = "udp"``)."""
    return [name for name, site in cfg.sites.items() if site.plant.kind == "udp"]


def with_udp_loopback(cfg: Config, sites: list[str]) -> Config:
    """Point the given sites' plants at free loopback UDP ports (for controller emulators)."""
    data = cfg.model_dump(mode="json")
    for site in sites:
        data["sites"][site]["plant"]["kind"] = "udp"
        data["sites"][site]["plant"]["address"] = f"udp/127.0.0.1:{free_udp_port()}"
    return validate_config(data, "<resolved>")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _endpoint_host(ep: str) -> str:
    """``tcp/10.0.0.2:7448`` -> ``10.0.0.2`` (brackets of IPv6 dropped)."""
    return ep.partition("/")[2].split("#")[0].rsplit(":", 1)[0].strip("[]")


def with_run_certs(cfg: Config) -> tuple[Config, Path]:
    """``cfg`` with ``network.security.tls_dir`` set to a new private folder (0700) holding a
    fresh CA and a certificate per node of ``network.endpoints`` (each valid for its endpoint's
    host); returns (config, folder). The caller deletes the folder after the run."""
    import tempfile

    from rths.certs import init_lab
    d = Path(tempfile.mkdtemp(prefix="rths-certs-"))  # mkdtemp: mode 0700, owner only
    try:
        eps = cfg.network.endpoints
        hosts = {n: [h] for n, ep in eps.items() if (h := _endpoint_host(ep))}
        # and the operator console's (``rths run --console``; the nodes' access control
        # allows it arm / start / stop only)
        init_lab(d, hosts, nodes=(*eps, "console"))
        data = cfg.model_dump(mode="json")
        data["network"]["security"]["tls_dir"] = str(d)
        return validate_config(data, "<resolved>"), d
    except BaseException:
        shutil.rmtree(d, ignore_errors=True)
        raise


RTHS_CLI = [sys.executable, "-m", "rths.cli"]  # the ``rths`` command of this interpreter


def node_command(role: str, cfg_path: Path, run_id: str, *extra: str) -> list[str]:
    """The command line of one node (``role``: master, recorder or a site) of one test
    ``run_id`` with the config file ``cfg_path``; ``--once``: it ends with the test, as
    ``rths run`` expects. ``extra``: more ``rths node`` options."""
    return [*RTHS_CLI, "node", role, str(cfg_path), "--run-id", run_id, "--once", *extra]


class NodeProcs:
    """Named child processes of one test (nodes, controller emulators, a router, ...), each
    writing its stdout and stderr to ``<log_dir>/<name>.log``, except the stdout of one started
    with ``progress=True``: a pipe of the master's ``--progress jsonl`` lines, read by
    ``progress``/``wait_step``/``wait_end``. ``group``: all in one process group (led by the
    first), signalled together, as ``rths run`` does. ``env``: their environment (default this
    process's, unbuffered). ``close()`` (or leaving a ``with``) stops whatever is left: SIGTERM,
    SIGKILL after ``grace_s``, and closes the logs: a test that failed half-way leaves no
    process behind."""

    def __init__(self, log_dir: Path, *, env: dict[str, str] | None = None,
                 group: bool = False, grace_s: float = 10.0) -> None:
        self.log_dir = Path(log_dir)
        self.env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        self.group = group
        self.grace_s = grace_s
        self.procs: dict[str, subprocess.Popen] = {}
        self._files: list = []

    def start(self, name: str, cmd: list[str], *, netns: str | None = None,
              progress: bool = False, cwd: Path | None = None) -> subprocess.Popen:
        """Start ``cmd`` as ``name`` (``netns``: inside that network namespace, ``ip netns
        exec``; ``cwd``: its working folder). A name may be used again once its process
        has ended (its log starts anew)."""
        if name in self.procs and self.procs[name].poll() is None:
            raise ValueError(f"a process named {name!r} is still running")
        log = open(self.log_dir / f"{name}.log", "w")  # noqa: SIM115
        self._files.append(log)
        if netns:
            cmd = ["ip", "netns", "exec", netns, *cmd]
        # one process group for the test's processes (led by the first): signalled together
        group = (next(iter(self.procs.values())).pid if self.procs else 0) if self.group \
            else None
        p = subprocess.Popen(cmd, env=self.env, cwd=cwd, text=True,
                             stdout=subprocess.PIPE if progress else log, stderr=log,
                             process_group=group)
        self.procs[name] = p
        return p

    def start_node(self, role: str, cfg_path: Path, run_id: str, *extra: str,
                   netns: str | None = None, progress: bool = False) -> subprocess.Popen:
        """Start the node ``role`` of the test ``run_id`` (``node_command``)."""
        return self.start(role, node_command(role, cfg_path, run_id, *extra), netns=netns,
                          progress=progress)

    def __getitem__(self, name: str) -> subprocess.Popen:
        return self.procs[name]

    def log(self, name: str) -> str:
        """What ``name`` wrote so far (its log file)."""
        try:
            return (self.log_dir / f"{name}.log").read_text()
        except OSError:
            return "(no log)"

    def progress(self, name: str = "master"):
        """The progress lines (dicts) of ``name`` as they come, until it closes its stdout."""
        out = self.procs[name].stdout
        if out is None:
            raise ValueError(f"{name} was not started with progress=True")
        for line in out:
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue

    def wait_step(self, step: int, name: str = "master") -> dict:
        """Block until the progress of ``name`` reaches ``step``; returns that line. Raises
        ``RuntimeError`` (with the end of its log) if it ends before."""
        for d in self.progress(name):
            if d.get("step", 0) >= step:
                return d
        raise RuntimeError(f"{name} ended before step {step}: {self.log(name)[-3000:]}")

    def wait_end(self, name: str = "master", timeout_s: float = 60.0) -> int:
        """Its exit code, reading (and dropping) its progress lines until it exits."""
        if self.procs[name].stdout is not None:
            for _ in self.procs[name].stdout:  # keep the pipe drained until it exits
                pass
        return self.wait(name, timeout_s)

    def wait(self, name: str, timeout_s: float) -> int:
        """The exit code of ``name``; ``TimeoutError`` (with its log) if it runs longer."""
        try:
            return self.procs[name].wait(timeout_s)
        except subprocess.TimeoutExpired:
            raise TimeoutError(f"{name} still running after {timeout_s} s: "
                               f"{self.log(name)[-3000:]}") from None

    def terminate(self, name: str, timeout_s: float = 10.0, sig: int = signal.SIGTERM) -> int:
        """Send ``sig`` to ``name``; its exit code."""
        self.procs[name].send_signal(sig)
        return self.wait(name, timeout_s)

    def exit_codes(self) -> dict[str, int | None]:
        """name -> exit code (None: still running)."""
        return {n: p.poll() for n, p in self.procs.items()}

    def stop(self) -> None:
        """SIGTERM what still runs, SIGKILL what is left after ``grace_s``; reaps them all."""
        stop_children(list(self.procs.values()), self.grace_s)

    def close(self) -> None:
        """``stop``, then close the log files and pipes."""
        try:
            self.stop()
        finally:
            for p in self.procs.values():
                if p.stdout is not None:
                    p.stdout.close()
            for f in self._files:
                f.close()

    def __enter__(self) -> NodeProcs:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Observer:
    """This process's own Zenoh session in a test: it listens on ``listen`` (default a free
    loopback port), connects to every endpoint of ``connect`` (multicast scouting off) and
    watches the nodes' Status of ``run_id`` (``watch``: a ``StatusWatch``). To see every
    message from a node's start, name ``listen`` in the config's endpoints (every node then
    connects to it)."""

    def __init__(self, connect: list[str], run_id: str, listen: str | None = None) -> None:
        from protocol.zenoh_transport import ZenohTransport
        from rths_master.status_watch import StatusWatch
        self.z = ZenohTransport([listen or f"tcp/127.0.0.1:{free_ports(1)[0]}"], list(connect))
        try:
            self.watch = StatusWatch(self.z, run_id)
        except BaseException:
            self.z.close()
            raise

    def wait_peers(self, n: int, timeout_s: float = 10.0) -> int:
        """Wait until connected to ``n`` peers (or ``timeout_s``); how many it is."""
        t_end = time.monotonic() + timeout_s
        while (k := len(self.z.session.info.peers_zid())) < n and time.monotonic() < t_end:
            time.sleep(0.01)
        return k

    def close(self) -> None:
        try:
            self.watch.close()
        finally:
            self.z.close()

    def __enter__(self) -> Observer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Progress:
    """Progress display: a rich bar on a terminal, a line every few seconds otherwise."""

    def __init__(self, total: int, quiet: bool = False) -> None:
        from rich.console import Console
        self.console = Console(stderr=True)
        self.quiet = quiet
        self.total = total
        self.live = self.console.is_terminal and not quiet
        self._last_line = 0.0
        if self.live:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
            self.p = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                              TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                              console=self.console, transient=False)
            self.task = self.p.add_task("steps", total=total, info="waiting for nodes")
            self.p.start()

    def update(self, d: dict) -> None:
        if d.get("waiting"):  # the master's end: waiting for the recorder's receipt
            info = f"waiting for the {d['waiting']} to confirm the recording"
            if self.live:
                self.p.update(self.task, info=info)
            elif not self.quiet:
                print(info, file=sys.stderr, flush=True)
            return
        info = (f"step {d['step']}/{d['steps']}  t {d['t_s']:6.2f} s  drift "
                f"{d['drift_mm']:+7.2f} mm  rtt {d['rtt_ms']:.3f} ms  misses {d['misses']}")
        if self.live:
            self.p.update(self.task, completed=d["step"], info=info)
        elif not self.quiet and (time.monotonic() - self._last_line > 5 or d.get("done")):
            self._last_line = time.monotonic()
            print(info, file=sys.stderr, flush=True)

    def stop(self) -> None:
        if self.live:
            self.p.stop()


def run_distributed(cfg: Config, *, pace: str | None = None, out: Path | None = None,
                    summary: Path | None = None, ports: str = "auto", quiet: bool = False,
                    node_timeout_s: float = 30.0,
                    controller_emulators: dict[str, list[str]] | None = None,
                    run_id: str | None = None, insecure: bool = False,
                    console_port: int | None = None) -> tuple[int, dict]:
    """Run a test with one process per node; returns (exit code, summary dict).

    ``controller_emulators``: site -> extra arguments (faults) of an ``rths controller-
    emulator`` process started for that site (its plant then goes over UDP; with ``ports =
    "auto"`` on a free loopback port). Their statistics and the slaves' link statistics are
    merged into the summary under ``udp_plants``.

    ``insecure``: plain TCP (every node with ``--insecure``); default: mutual TLS with the
    config's ``network.security.tls_dir``, or with certificates made for this run
    (``with_run_certs``, deleted afterwards; ``summary["security"]`` says which).

    ``console_port``: also start ``rths console`` of this run on ``127.0.0.1:<port>`` (0: a
    free port) with the run's ``console`` certificate (a secure run's certificates are in a
    private folder: this is the operator's way in), for as long as the run lasts; its URL is
    printed and in ``summary["console"]``.
    """
    emus = dict(controller_emulators or {})
    if ports == "auto":
        cfg = with_loopback_ports(cfg)
        if emus:
            cfg = with_udp_loopback(cfg, list(emus))
    run_id = run_id or new_run_id(cfg.run.name)
    run_certs: Path | None = None
    if insecure:
        security = "insecure"
    elif cfg.network.security.tls_dir:
        security = "tls"
    elif cfg.network.mode == "client":
        from rths_core.config import ConfigError
        raise ConfigError("rths run in client mode needs [network.security] tls_dir (the "
                          "router's lab certificates) or --insecure")
    else:
        security = "tls (certificates of this run)"
    paths = plan_paths(cfg, run_id, out, summary)
    preflight(cfg, [paths.config, paths.mcap, paths.summary, paths.recorder_stats,
                    paths.logs / "master.log"])
    from rths_master.ground import prepare_ground
    n_steps = len(prepare_ground(cfg)[0]) - 1
    if security.startswith("tls ("):
        t_certs = time.perf_counter()
        cfg, run_certs = with_run_certs(cfg)
        certs_s = time.perf_counter() - t_certs
    try:
        from recordings.recorder import claim_path
        claim_path(paths.mcap)  # exclusively: a second run with the same --out fails here, at once
        paths.logs.mkdir(parents=True, exist_ok=True)
        paths.config.write_text(cfg.model_dump_json(indent=2))
    except BaseException:
        if run_certs is not None:
            shutil.rmtree(run_certs, ignore_errors=True)
        raise
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    env[PARENT_ENV] = str(os.getpid())
    nodes = NodeProcs(paths.logs, env=env, group=True)

    def start(role: str, *extra: str, progress: bool = False) -> None:
        nodes.start_node(role, paths.config, run_id, *extra,
                         *(["--insecure"] if insecure else []), progress=progress)

    try:
        for site, extra in emus.items():
            role = f"controller-{site}"
            nodes.start(role, [*RTHS_CLI, "controller-emulator", site, str(paths.config),
                               "--stats", str(paths.run_dir / f"{role}.json"), *extra])
        slave_pace = ["--pace", pace] if pace else []
        # the recording's metadata names the pace
        start("recorder", "--out", str(paths.mcap), "--stats", str(paths.recorder_stats),
              "--claimed", *slave_pace)
        for site in cfg.site_names():
            start(site, *slave_pace,
                  *(["--plant-stats", str(paths.run_dir / f"plant-{site}.json")]
                    if site in udp_sites(cfg) else []))
        start("master", "--summary", str(paths.summary), "--progress", "jsonl",
              *slave_pace, progress=True)
        if console_port is not None:
            console_url = start_console(nodes, paths.config, run_id, console_port, insecure)
            print(f"console: {console_url} (run {run_id}; open it in a browser on this "
                  "machine)", file=sys.stderr, flush=True)
        _follow(nodes.procs, ["recorder", *cfg.site_names()], n_steps, quiet, node_timeout_s)
    except BaseException:
        _drop_unstarted(paths.mcap)
        raise
    finally:
        nodes.close()  # stops the controllers; no-op for the rest
        if run_certs is not None:
            shutil.rmtree(run_certs, ignore_errors=True)
    result = _merge(paths, nodes.procs, run_id, cfg.recording.required)
    result["security"] = security
    if console_port is not None:
        result["console"] = {"url": console_url, "exit_code": nodes.procs["console"].returncode}
    if run_certs is not None:
        result["security_certs_s"] = certs_s  # time to make this run's CA and certificates
    if result.get("steps", 0) == 0 and result.get("status") != "completed":
        # the test never started (handshake failed, a node did not come up): no recording
        # of it stays to block a retry with the same --out
        if _drop_unstarted(paths.mcap):
            result["recording"]["path"] = None
            result["recording"]["removed"] = "the test never started"
    paths.summary.write_text(json.dumps(result, indent=2))
    if udp_sites(cfg):
        result["udp_plants"] = {site: {
            "slave": _read_json(paths.run_dir / f"plant-{site}.json"),
            "controller": _read_json(paths.run_dir / f"controller-{site}.json")}
            for site in udp_sites(cfg)}
        paths.summary.write_text(json.dumps(result, indent=2))
    from rths.verdict import exit_code
    return exit_code(result), result  # 4: completed but invalid (issue 21)


def start_console(nodes: NodeProcs, cfg_path: Path, run_id: str, port: int,
                  insecure: bool = False) -> str:
    """Start ``rths console`` of run ``run_id`` (config ``cfg_path``: its ``tls_dir`` holds the
    run's ``console`` certificate) as the child ``console`` of ``nodes``, on loopback port
    ``port`` (0: a free one); returns its URL."""
    port = port or free_ports(1)[0]
    nodes.start("console", [*RTHS_CLI, "console", str(cfg_path), "--run-id", run_id,
                            "--bind", f"127.0.0.1:{port}",
                            *(["--insecure"] if insecure else [])])
    return f"http://127.0.0.1:{port}/"


def _drop_unstarted(mcap: Path) -> bool:
    """Remove a recording of a test that never started (empty, or no step in it)."""
    try:
        if mcap.stat().st_size:
            from recordings.mcap_format import RecordingError
            from recordings.mcap_reader import read_messages
            try:
                if any(m.msg_type == "State" for m in read_messages(mcap)):
                    return False
            except RecordingError:
                return False  # unreadable: kept for rths recover
        mcap.unlink()
        return True
    except OSError:
        return False


MASTER_GONE_WAIT_S = 5.0  # rths run: the other nodes' time to end after the master died
INTERRUPTED_WAIT_S = 2.0  # ... after the user's Ctrl-C ended the master


def _follow(procs: dict[str, subprocess.Popen], others: list[str], n_steps: int, quiet: bool,
            node_timeout_s: float) -> None:
    """Show the master's progress until it exits, then give the others time to end."""
    prog = Progress(n_steps, quiet=quiet)
    master = procs["master"]
    interrupted = False
    try:
        assert master.stdout is not None
        for line in master.stdout:
            try:
                prog.update(json.loads(line))
            except (json.JSONDecodeError, KeyError):
                pass
        master.wait()
    except KeyboardInterrupt:  # Ctrl-C (the nodes are in their own process group): say so
        interrupted = True
        master.send_signal(signal.SIGINT)
        try:
            master.wait(10)
        except KeyboardInterrupt:  # a second Ctrl-C: no more waiting
            master.kill()
            master.wait()
    finally:
        prog.stop()
    # the slaves and the recorder end on the master's end/abort (or, one-test nodes, on its
    # lost liveliness: the slaves once safe, the recorder once drained); give them time, then
    # stop (SIGTERM: a slave ramps to safe on it, the recorder closes its file). A slave of a
    # master that died gets MASTER_GONE_WAIT_S (the recorder, draining its queue, the full
    # node timeout); after the user's Ctrl-C every node gets INTERRUPTED_WAIT_S
    t0 = time.monotonic()
    died = (master.returncode or 0) < 0
    for role in others:
        wait_s = node_timeout_s
        if interrupted:
            wait_s = min(wait_s, INTERRUPTED_WAIT_S)
        elif died and role != "recorder":
            wait_s = min(wait_s, MASTER_GONE_WAIT_S)
        try:
            procs[role].wait(max(0.1, t0 + wait_s - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass  # stopped by the caller (stop_children)


def _merge(paths: RunPaths, procs: dict[str, subprocess.Popen], run_id: str,
           required: bool = True) -> dict:
    """The master's summary with the recorder's statistics (the ``recording`` section) and
    the ``run`` section; with ``required`` (recording.required) a recording that failed makes
    a completed test ``incomplete``. The caller writes the file (once, with ``security``)."""
    try:
        summary = json.loads(paths.summary.read_text())
    except (OSError, json.JSONDecodeError):
        tail = _tail(paths.logs / "master.log")
        rc = procs["master"].returncode
        how = (f"master killed by {signal.Signals(-rc).name}" if rc is not None and rc < 0
               and -rc in signal.Signals._value2member_map_ else f"master exited with code {rc}")
        summary = {"status": "aborted", "abort_reason": f"{how} without a summary: {tail}",
                   "steps": 0}
    confirmed = summary.get("recording", {})  # the master's, from the recorder's receipt
    try:
        st = json.loads(paths.recorder_stats.read_text())
        rec = {"path": str(paths.mcap), "messages": st["messages"],
               "lost": st["lost"], "invalid": st["invalid"],
               "out_of_window": st.get("out_of_window", 0)}
        if st.get("error"):
            rec["error"] = st["error"]
        stats_known = True
    except (OSError, json.JSONDecodeError, KeyError):
        rec = {"path": str(paths.mcap), "messages": None, "lost": None,
               "error": "recorder wrote no statistics: " + _tail(paths.logs / "recorder.log")}
        stats_known = False
    if "confirmed" in confirmed:  # sent vs written per topic: the receipt's lost wins
        err = rec.get("error")  # the recorder's own statistics say best why it failed
        own = {k: rec[k] for k in ("messages", "lost")}
        rec = {**rec, **{k: v for k, v in confirmed.items() if k != "path"}}
        if confirmed.get("written") is None:  # no receipt: the recorder's own counts, if any
            rec.update(own)
            if stats_known:
                rec["counts_from"] = "the recorder's statistics (it gave no receipt)"
        else:
            rec["lost"] = max(confirmed.get("lost") or 0, own["lost"] or 0)
            rec["seq_gaps"] = rec["lost"] - sum((confirmed.get("missing") or {}).values())
        if err:
            # the recorder's own statistics say best why it failed; with no receipt and no
            # statistics either, both are said
            rec["error"] = (f"{confirmed['error']}; {err}" if not stats_known
                            and confirmed.get("written") is None and confirmed.get("error")
                            else err)
            rec["confirmed"] = False
    summary["recording"] = rec
    err = summary["recording"].get("error")
    reason = summary.get("abort_reason") or ""
    if err and reason.startswith("recorder died") and err not in reason:
        summary["abort_reason"] = f"{reason}: {err}"  # why it died, from its statistics
    if required and summary.get("status") == "completed" and err:
        # the master finished, the recording did not (e.g. its last chunk did not fit)
        summary["status"] = "incomplete"
        summary["abort_reason"] = f"recording incomplete: {err}"
    return with_sections(summary, run={
        "run_id": run_id, "run_dir": str(paths.run_dir),
        "exit_codes": {r: p.returncode for r, p in procs.items()}})


def _tail(path: Path, n: int = 3) -> str:
    try:
        lines = path.read_text().strip().splitlines()
    except OSError:
        return "(no log)"
    return " | ".join(lines[-n:]) if lines else "(empty log)"
