"""A TCP front for the Foxglove WebSocket server that accepts both subprotocol names.

The foxglove-sdk server answers only ``foxglove.sdk.v1``; older Foxglove versions and other
viewers of the same protocol offer ``foxglove.websocket.v1`` (the protocol's first name) and
are refused with HTTP 400 at the handshake. This front listens on the bridge's public port,
renames the client's offer in the handshake request (``foxglove.websocket.v1`` ->
``foxglove.sdk.v1``) and the server's choice back in its response, then passes the bytes
through verbatim: the WebSocket frames do not depend on the name, and the handshake's
``Sec-WebSocket-Accept`` depends only on the client's key.
"""

from __future__ import annotations

import socket
import threading

SDK = "foxglove.sdk.v1"
LEGACY = "foxglove.websocket.v1"
_HEAD_MAX = 64 * 1024  # bytes: a handshake longer than this is refused
_HEADER = b"sec-websocket-protocol:"


def _read_head(sock: socket.socket) -> tuple[bytes, bytes]:
    """The HTTP head up to its blank line, and what came after it."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(4096)
        if not chunk or len(buf) > _HEAD_MAX:
            raise ConnectionError("no complete WebSocket handshake")
        buf += chunk
    head, rest = buf.split(b"\r\n\r\n", 1)
    return head + b"\r\n\r\n", rest


def rename_offer(head: bytes) -> tuple[bytes, bool]:
    """The request head with ``foxglove.websocket.v1`` offered as ``foxglove.sdk.v1`` (when
    the client does not offer the latter), and whether it was renamed."""
    lines = head.split(b"\r\n")
    for i, line in enumerate(lines):
        if line.lower().startswith(_HEADER):
            offers = [o.strip() for o in line[len(_HEADER):].decode("latin-1").split(",")]
            if LEGACY in offers and SDK not in offers:
                offers = [SDK if o == LEGACY else o for o in offers]
                lines[i] = b"Sec-WebSocket-Protocol: " + ", ".join(offers).encode("latin-1")
                return b"\r\n".join(lines), True
    return head, False


def rename_choice(head: bytes) -> bytes:
    """The response head with the server's ``foxglove.sdk.v1`` named ``foxglove.websocket.v1``."""
    lines = head.split(b"\r\n")
    for i, line in enumerate(lines):
        if line.lower().startswith(_HEADER) and line[len(_HEADER):].strip() == SDK.encode():
            lines[i] = b"Sec-WebSocket-Protocol: " + LEGACY.encode()
    return b"\r\n".join(lines)


def _pump(src: socket.socket, dst: socket.socket) -> None:
    try:
        while chunk := src.recv(65536):
            dst.sendall(chunk)
    except OSError:
        pass
    finally:
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


class SubprotocolFront:
    """Listens on ``host:port`` (0: a free port, ``.port``) and forwards every connection to
    the server on ``127.0.0.1:upstream_port``, renaming the legacy subprotocol."""

    def __init__(self, upstream_port: int, host: str = "127.0.0.1", port: int = 0) -> None:
        self.upstream_port = upstream_port
        self._sock = socket.create_server((host, port))
        self.port = self._sock.getsockname()[1]
        self.legacy_clients = 0  # connections that offered only foxglove.websocket.v1
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._accept, daemon=True,
                                        name="foxglove-subprotocol-front")
        self._thread.start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._sock.accept()
            except OSError:
                return  # closed
            threading.Thread(target=self._serve, args=(client,), daemon=True,
                             name="foxglove-front-conn").start()

    def _serve(self, client: socket.socket) -> None:
        try:
            head, rest = _read_head(client)
            head, legacy = rename_offer(head)
            upstream = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=10)
            upstream.settimeout(None)
            upstream.sendall(head + rest)
            reply, more = _read_head(upstream)
            if legacy:
                reply = rename_choice(reply)
                with self._lock:
                    self.legacy_clients += 1
            client.sendall(reply + more)
        except OSError:
            client.close()
            return
        with self._lock:
            self._conns += [client, upstream]
        threading.Thread(target=_pump, args=(upstream, client), daemon=True,
                         name="foxglove-front-down").start()
        _pump(client, upstream)

    def close(self) -> None:
        self._sock.close()
        with self._lock:
            for s in self._conns:
                try:
                    s.close()
                except OSError:
                    pass
            self._conns.clear()
