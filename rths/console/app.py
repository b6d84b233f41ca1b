"""``rths console``: the pieces put together (a config or a recording, the Zenoh session, the
model, the web server, the figures after the test).

``SOURCE`` is a config (a live test: operator actions enabled) or a native recording (watching
its playback by ``rths play``: read-only, the same page and code; the config, the ground input
and, at the end, the summary and figures come from the file).
"""

from __future__ import annotations

import json
import shutil
import socket
import ssl
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol import keys
from rths.console.attach import Attachment
from rths.console.model import ConsoleModel, RunLayout, layout_of
from rths.console.server import ConsoleServer


@dataclass(frozen=True)
class Source:
    cfg: Any  # rths_core.config.Config
    run_id: str
    recording: Path | None  # a recording being played back
    ground_t_s: list[float]
    ground_accel_mps2: list[float]
    stored_summary: dict | None = None


def load_source(path: Path | str, run_id: str | None = None,
                overrides: list[str] | None = None) -> Source:
    """A config file (TOML/JSON) or a native recording (``.mcap``)."""
    from rths_core.config import load_config, validate_config

    path = Path(path)
    if path.suffix.lower() == ".mcap":
        import numpy as np

        from recordings.mcap_reader import read_metadata
        from recordings.meta import attached_ground
        from recordings.native import require_native

        require_native(path, "watching its playback")
        meta = read_metadata(path)
        cfg = validate_config(json.loads(meta["config"]["json"]), str(path))
        rid = run_id or meta.get("run", {}).get("run_id", "") or cfg.run.name
        g = attached_ground(path)
        ag = np.asarray(g[0]) if g is not None else np.zeros(1)
        t = (np.arange(ag.size) * cfg.run.dt_s).tolist()
        return Source(cfg, rid, path, t, ag.tolist(), stored_summary(path))
    from rths_master.ground import prepare_ground

    cfg = load_config(path, overrides)
    ag, _ = prepare_ground(cfg)
    t = [k * cfg.run.dt_s for k in range(len(ag))]
    return Source(cfg, run_id or "", None, t, list(map(float, ag)))


def stored_summary(path: Path) -> dict | None:
    """The test's summary the recorder stored at the receipt (``summary`` metadata), or None
    (no such record yet: the recorder has not closed the file)."""
    from recordings.mcap_reader import read_metadata

    try:
        d = json.loads(read_metadata(path).get("summary", {}).get("json", "null"))
    except ValueError:
        return None
    return d if isinstance(d, dict) else None


def layout_for(src: Source, run_id: str) -> RunLayout:
    from rths_core.config import config_hash
    return layout_of(src.cfg, run_id, len(src.ground_t_s) - 1, config_hash(src.cfg))


def console_endpoints(cfg: Any, connect: list[str]) -> list[str]:
    """Where the console connects: the given endpoints, else every node's (0.0.0.0 read as
    this host's loopback), else the config's routers."""
    if connect:
        return list(connect)
    if cfg.network.mode == "client":
        return list(cfg.network.connect)
    return [ep.replace("0.0.0.0", "127.0.0.1") for ep in cfg.network.endpoints.values()]


def open_session(cfg: Any, connect: list[str], insecure: bool = False) -> Any:
    """The console's Zenoh session: a peer that listens on nothing and connects to every node
    (so STOP reaches each supervisor directly); mutual TLS with the ``console`` certificate
    when ``network.security.tls_dir`` is set."""
    from protocol.zenoh_transport import ZenohTransport, secure_config

    eps = console_endpoints(cfg, connect)
    sec = cfg.network.security
    mode = "client" if cfg.network.mode == "client" else "peer"
    if sec.tls_dir and not insecure:
        nodes = [*cfg.network.endpoints, keys.CONSOLE]
        conf = secure_config(keys.CONSOLE, nodes, [], eps, sec.tls_dir, sec.auth_file,
                             mode=mode, acl=mode == "peer")
        return ZenohTransport([], eps, conf, mode=mode, secure=True)
    return ZenohTransport([], eps, mode=mode)


def discover_run(transport: Any, timeout_s: float) -> str | None:
    """The run id of the first master that answers a hello (``rths/*/master/hello``)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        for key, _ in transport.query(f"{keys.ROOT}/*/master/hello", timeout_s=0.5):
            run = keys.split(key)[0]
            if run not in ("-", "*"):
                return run
        time.sleep(0.2)
    return None


def tls_context(cert: str, key: str, ca: str) -> ssl.SSLContext:
    """HTTPS for the page, requiring a client certificate signed by ``ca`` (the lab CA)."""
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    ctx.load_cert_chain(cert, key)
    if ca:
        ctx.load_verify_locations(ca)
        ctx.verify_mode = ssl.CERT_REQUIRED
    return ctx


def free_disk(path: str | Path) -> dict[str, Any] | None:
    """Free space of the filesystem holding ``path`` (its nearest existing parent)."""
    p = Path(path).expanduser().resolve()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        u = shutil.disk_usage(p)
    except OSError:
        return None
    return {"path": str(p), "free_bytes": u.free, "total_bytes": u.total}


class Console:
    """A running console: session, attachment, model, server; ``close()`` ends it."""

    def __init__(self, src: Source, transport: Any, run_id: str, *, host: str = "127.0.0.1",
                 port: int = 0, token: str = "", tls: ssl.SSLContext | None = None,
                 chart_hz: float = 50.0, preflight: dict | None = None,
                 figures: bool = True) -> None:
        self.src = src
        self.t = transport
        self.run_id = run_id
        self.layout = layout_for(src, run_id)
        self.model = ConsoleModel(self.layout, chart_hz=chart_hz)
        self.model.set_ground(src.ground_t_s, src.ground_accel_mps2)
        live = src.recording is None
        self.attach = Attachment(transport, self.model, run_id, hot_streams=not live)
        self._figdir = Path(tempfile.mkdtemp(prefix="rths-console-"))
        self._figures: dict[str, Path] = {}
        self._want_figures = figures
        self._stop = threading.Event()
        info: dict[str, Any] = {"source": "playback" if not live else "live",
                                "console_host": socket.gethostname()}
        if preflight:
            info["latency"] = preflight
        disk = free_disk(src.cfg.run.out_dir) if live else None
        if disk:
            info["disk"] = disk
        self.model.set_info(preflight=info)
        if src.recording is not None:
            self.model.set_info(recording={"path": str(src.recording)})
        self.server = ConsoleServer(self.model, host, port,
                                    operate=self._operate if live else None, token=token,
                                    tls=tls, files=self._files)
        self._after = threading.Thread(target=self._after_test, daemon=True,
                                       name="console-after")

    @property
    def url(self) -> str:
        return self.server.url

    def start(self) -> Console:
        self.attach.start()
        self.server.start()
        self._after.start()
        return self

    def _operate(self, action: str, who: str, where: str, reason: str) -> dict[str, Any]:
        where = f"{socket.gethostname()} (browser {where})"
        if action == "stop":
            return self.attach.stop(who, where, reason or "operator stop")
        return {"message": self.attach.operator(action, who, where, reason)}

    def _recording_path(self) -> Path | None:
        p = self.model.recording.get("path")
        return Path(p) if p else None

    def _files(self) -> dict[str, Any]:
        p = self._recording_path()
        done = self.model.phase in ("completed", "aborted")
        return {"recording": p if (p is not None and done and p.is_file()) else None,
                "figures": dict(self._figures)}

    def _after_test(self) -> None:
        """Once the test ended and its recording is complete and readable here: the stored
        summary and the report's figures (``rths report``, without the numerical twin)."""
        while not self._stop.wait(0.5):
            if self.model.phase not in ("completed", "aborted"):
                continue
            p = self._recording_path()
            if p is None or not p.is_file():
                continue
            try:
                from rths.report import make_report

                stored = stored_summary(p) if self.src.recording is None else \
                    self.src.stored_summary
                if stored is None and self.src.recording is None:
                    continue  # the recorder has not closed the file yet
                files = make_report(p, self._figdir, numerical=False) if \
                    self._want_figures else []
            except Exception as exc:  # incomplete file: try again
                self.model.set_info(recording={"error": f"{type(exc).__name__}: {exc}"})
                if self._stop.wait(1.0):
                    return
                continue
            self._figures = {f.name: f for f in files if f.suffix in (".png", ".svg")}
            self.model.set_info(recording={"figures": sorted(self._figures),
                                           "error": ""},
                                summary={"master": stored} if stored else None)
            return

    def close(self) -> None:
        self._stop.set()
        self.server.close()
        self.attach.close()
        shutil.rmtree(self._figdir, ignore_errors=True)
