"""The console's web server: the page, its static files and a small JSON API (stdlib only).

Routes (GET unless said): ``/`` the page; ``/static/<file>`` its JS/CSS (uPlot ships in
``static/vendor``); ``/api/snapshot`` nodes, phase, time left, flags, summary (small, polled);
``/api/rows?since=N`` decimated chart rows after row N; ``/api/events?since=N``;
``/api/ground`` the processed ground motion; ``/recording`` the recording file and
``/figures/<name>`` the report's figures (after the test, when the file is readable here);
POST ``/api/operator/arm|start|stop`` (JSON ``{"who": ..., "reason": ...}``).

Security: the server binds to loopback by default. Binding any other address needs a token
(``token``: every request carries ``Authorization: Bearer <token>`` or the cookie set by
opening ``/?token=<token>`` once) or TLS (``tls``: an ``ssl.SSLContext``; ``rths console``
makes one that also requires a client certificate of the lab CA). Every POST must carry the
header ``X-Rths-Console: 1``, which a page of another origin cannot send without the server's
consent (no CORS is offered): a malicious page in the operator's browser cannot press STOP.
"""

from __future__ import annotations

import hmac
import ipaddress
import json
import math
import mimetypes
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.cookies import SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from rths.console.model import ConsoleModel

STATIC = Path(__file__).with_name("static")
COOKIE = "rths_console_token"
CSRF_HEADER = "X-Rths-Console"


class ConsoleSecurityError(ValueError):
    """A bind address that needs a token or TLS, or a bad token."""


def is_loopback(host: str) -> bool:
    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bind(host: str, token: str, tls: bool) -> None:
    """Loopback is fine alone; any other address needs a token or TLS."""
    if token and len(token) < 16:
        raise ConsoleSecurityError("the console token must have at least 16 characters")
    if not is_loopback(host) and not token and not tls:
        raise ConsoleSecurityError(
            f"binding the console to {host or 'every address'} needs --token (or "
            f"$RTHS_CONSOLE_TOKEN) or --tls-cert/--tls-key/--tls-ca; the default is loopback")


def _json_default(o: Any) -> Any:
    return None


def _clean(o: Any) -> Any:
    """JSON has no NaN/inf: None instead."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    return o


Operate = Callable[[str, str, str, str], dict[str, Any]]


class ConsoleServer:
    """Serves ``model`` on ``host:port`` (port 0: any free port) in a thread of its own.

    ``operate(action, who, where, reason)`` performs an operator action (``Attachment``);
    None: the console is read-only (a played-back recording) and POSTs are refused.
    ``files()`` returns ``{"recording": Path | None, "figures": {name: Path}}``.
    """

    def __init__(self, model: ConsoleModel, host: str = "127.0.0.1", port: int = 0, *,
                 operate: Operate | None = None, token: str = "", tls: Any = None,
                 files: Callable[[], dict[str, Any]] | None = None) -> None:
        check_bind(host, token, tls is not None)
        self.model = model
        self.operate = operate
        self.token = token
        self.files = files or (lambda: {"recording": None, "figures": {}})
        handler = type("Handler", (_Handler,), {"console": self})
        self.httpd = ThreadingHTTPServer((host, port), handler)
        self.httpd.daemon_threads = True
        if tls is not None:
            self.httpd.socket = tls.wrap_socket(self.httpd.socket, server_side=True)
        self.scheme = "https" if tls is not None else "http"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True,
                                       name="console-http")

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        host = f"[{host}]" if ":" in str(host) else host
        return f"{self.scheme}://{host}:{port}/"

    def start(self) -> ConsoleServer:
        self.thread.start()
        return self

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


class _Handler(BaseHTTPRequestHandler):
    console: ConsoleServer
    server_version = "rths-console"

    def log_message(self, format: str, *args: Any) -> None:  # quiet
        pass

    # -- helpers ------------------------------------------------------------------------------
    def _send(self, code: int, body: bytes, ctype: str, extra: dict[str, str] | None = None):
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", "default-src 'self'; img-src 'self' data:; "
                         "style-src 'self' 'unsafe-inline'")
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def _json(self, obj: Any, code: int = 200) -> None:
        body = json.dumps(_clean(obj), default=_json_default, allow_nan=False).encode()
        self._send(code, body, "application/json")

    def _error(self, code: int, text: str) -> None:
        self._json({"error": text}, code)

    def _authorized(self, query: dict[str, list[str]]) -> bool | None:
        """True: go on; False: refused (answered); None: answered with a redirect."""
        token = self.console.token
        if not token:
            return True
        given = ""
        auth = self.headers.get("Authorization", "")
        if auth.startswith("Bearer "):
            given = auth[7:].strip()
        if not given:
            c = SimpleCookie(self.headers.get("Cookie", ""))
            if COOKIE in c:
                given = c[COOKIE].value
        if given and hmac.compare_digest(given.encode(), token.encode()):
            return True
        q = query.get("token", [""])[0]
        if self.command == "GET" and q and hmac.compare_digest(q.encode(), token.encode()):
            self._send(HTTPStatus.SEE_OTHER, b"", "text/plain", {
                "Location": urlsplit(self.path).path,
                "Set-Cookie": f"{COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/"})
            return None
        self._error(HTTPStatus.UNAUTHORIZED, "this console needs its token "
                    "(open it once as /?token=...)")
        return False

    def _static(self, name: str) -> None:
        p = (STATIC / name).resolve()
        if STATIC.resolve() not in p.parents or not p.is_file():
            self._error(HTTPStatus.NOT_FOUND, "no such file")
            return
        ctype = mimetypes.guess_type(p.name)[0] or "application/octet-stream"
        if p.suffix == ".js":
            ctype = "text/javascript"
        self._send(200, p.read_bytes(), ctype)

    def _file(self, path: Path | None, download: bool) -> None:
        if path is None or not Path(path).is_file():
            self._error(HTTPStatus.NOT_FOUND, "not available here (the recording is written "
                        "by the recorder; it is served once it is readable on this machine)")
            return
        p = Path(path)
        ctype = mimetypes.guess_type(p.name)[0] or "application/octet-stream"
        extra = {"Content-Disposition": f'attachment; filename="{p.name}"'} if download else {}
        self._send(200, p.read_bytes(), ctype, extra)

    # -- routes -------------------------------------------------------------------------------
    def do_GET(self) -> None:  # noqa: N802
        u = urlsplit(self.path)
        q = parse_qs(u.query)
        ok = self._authorized(q)
        if not ok:
            return
        m = self.console.model
        path = u.path
        try:
            since = max(0, int(q.get("since", ["0"])[0]))
        except ValueError:
            self._error(HTTPStatus.BAD_REQUEST, "since must be an integer")
            return
        if path in ("/", "/index.html"):
            self._static("index.html")
        elif path.startswith("/static/"):
            self._static(path[len("/static/"):])
        elif path == "/api/snapshot":
            snap = m.snapshot()
            snap["operator_enabled"] = self.console.operate is not None
            self._json(snap)
        elif path == "/api/rows":
            n, rows = m.rows_since(since)
            self._json({"cursor": n, "columns": m.columns, "rows": rows})
        elif path == "/api/events":
            n, ev = m.events_since(since)
            self._json({"cursor": n, "events": ev})
        elif path == "/api/ground":
            with m.lock:
                self._json(dict(m.ground))
        elif path == "/recording":
            self._file(self.console.files().get("recording"), download=True)
        elif path.startswith("/figures/"):
            figs = self.console.files().get("figures", {})
            self._file(figs.get(path[len("/figures/"):]), download=False)
        else:
            self._error(HTTPStatus.NOT_FOUND, "no such page")

    def do_POST(self) -> None:  # noqa: N802
        u = urlsplit(self.path)
        if not self._authorized({}):
            return
        if self.headers.get(CSRF_HEADER) != "1":
            self._error(HTTPStatus.FORBIDDEN, f"operator actions need the {CSRF_HEADER} header")
            return
        action = u.path.removeprefix("/api/operator/")
        if not u.path.startswith("/api/operator/") or action not in ("arm", "start", "stop"):
            self._error(HTTPStatus.NOT_FOUND, "no such action (arm, start, stop)")
            return
        if self.console.operate is None:
            self._error(HTTPStatus.CONFLICT, "this console is read-only (a played-back run)")
            return
        try:
            n = int(self.headers.get("Content-Length", "0"))
            body = json.loads(self.rfile.read(min(n, 65536)) or b"{}")
            if not isinstance(body, dict):
                raise ValueError("not an object")
        except ValueError as exc:
            self._error(HTTPStatus.BAD_REQUEST, f"the body must be a JSON object ({exc})")
            return
        who = str(body.get("who", ""))[:80].strip()
        reason = str(body.get("reason", ""))[:200].strip()
        if not who:
            self._error(HTTPStatus.BAD_REQUEST, "say who you are (operator name)")
            return
        where = f"{self.client_address[0]}"
        try:
            result = self.console.operate(action, who, where, reason)
        except Exception as exc:
            self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(exc).__name__}: {exc}")
            return
        self._json({"ok": True, "action": action, **result})
