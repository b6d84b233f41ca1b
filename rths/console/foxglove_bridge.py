"""``rths foxglove-bridge``: a run's streams on a Foxglove WebSocket server (``foxglove-sdk``).

Channels and schemas are those of the Foxglove export (``rths export IN OUT.mcap``,
``recordings.export``): one channel per stream on its key ``rths/<run>/<stream>`` (the master's
Bundle unpacked onto the keys of its items, as the recorder stores them), JSON messages with a
``t_s`` field (simulated time seq·Δt) and the message's JSON schema (the protocol's pydantic
model, ``protocol.messages.json_schema``, plus ``t_s``), schema name = the message type. A lab's
Foxglove layout therefore works on live data, on ``rths play`` and on exported files alike
(``rths/console/foxglove_layout_paper.json`` for the paper's test). Log time on the bridge is
the receive time (wall clock, ns; a Bundle's items, several steps each: the master's send or
receive time of each, as the recorder logs them); in the export it is the simulated time. A
Foxglove topic has one schema, so the lifecycle ``Control`` messages that share a key with a
step stream (``master/state``, ``<site>/target``) go to ``<key>/control``.

It subscribes like the console (``rths.console.attach``): the master's ``master/**`` and the
statuses, ring channels, never a live slave's hot streams; every message is forwarded (no
decimation: Foxglove draws 500 Hz fine, and the bridge is a process of its own). The master's
integrity monitors (``Quality`` on ``master/quality``, one per site at ~10 Hz: tracking
indicator, energy error, delay, J1-J3, the state 0/1/2 and the verdict so far) are one channel,
advertised from the start like the step streams; a Foxglove plot filters it by ``site``.
"""

from __future__ import annotations

import json
import threading
from typing import Any

from protocol import keys
from protocol.codec import DecodeError, decode, to_dict, type_name
from protocol.messages import Bundle, Control
from recordings.export import _jsonable, foxglove_schema
from rths.console.attach import drain
from rths.console.subprotocol_front import SubprotocolFront


class FoxgloveBridge:
    """Forwards run ``run_id``'s messages from ``transport`` to a Foxglove WebSocket server."""

    def __init__(self, transport: Any, run_id: str, dt_s: float, *, host: str = "127.0.0.1",
                 port: int = 0, hot_streams: bool = False, sites: tuple[str, ...] = ()) -> None:
        """``sites``: their channels (and the master's) are made at once, so a client that
        connects before the test sees them all advertised (a channel made while a client
        connects was seen, once in a few runs, refused to its subscribe)."""
        try:
            import foxglove
        except ImportError as e:
            raise RuntimeError("the Foxglove bridge needs the foxglove-sdk package: "
                               "pip install 'rths[console]'") from e

        self._fg = foxglove
        self.run_id = run_id
        self.dt_s = dt_s
        self.ctx = foxglove.Context()
        # the SDK's server on a loopback port; clients connect to the front, which accepts the
        # subprotocol foxglove.websocket.v1 (older viewers) as well as foxglove.sdk.v1
        self.server = foxglove.start_server(name=f"rths {run_id}", host="127.0.0.1", port=0,
                                            context=self.ctx)
        self.front = SubprotocolFront(self.server.port, host=host, port=port)
        self.port = self.front.port
        self.channels: dict[tuple[str, str], Any] = {}
        self.forwarded = 0
        self.unsubscribed = 0  # messages of channels no client subscribed to (not encoded)
        self.skipped = 0
        exprs = [f"rths/{run_id}/master/**", keys.status_all(run_id)]
        if hot_streams:  # a playback: everything, no loop to disturb
            exprs = [keys.all_of_run(run_id)]
        self._chans = [transport.subscribe_latest(e, 8192) for e in exprs]
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._rx, args=(c,), daemon=True,
                                          name=f"foxglove-rx {c.key_expr}") for c in self._chans]
        self._lock = threading.Lock()
        for stream, msg_type in [("master/state", "State"), ("master/state/control", "Control"),
                                 ("master/quality", "Quality"),
                                 *((f"{n}/{k}", t) for n in sites for k, t in (
                                     ("target", "Target"), ("target/control", "Control"),
                                     ("feedback", "Feedback"), ("status", "Status")))]:
            self._channel(f"rths/{run_id}/{stream}", msg_type)

    def start(self) -> FoxgloveBridge:
        for th in self._threads:
            th.start()
        return self

    def _channel(self, topic: str, msg_type: str) -> Any:
        ch = self.channels.get((topic, msg_type))
        if ch is None:
            schema = self._fg.Schema(name=msg_type, encoding="jsonschema",
                                     data=json.dumps(foxglove_schema(msg_type)).encode())
            ch = self._fg.Channel(topic, schema=schema, message_encoding="json",
                                  context=self.ctx)
            self.channels[(topic, msg_type)] = ch
        return ch

    def forward(self, stream: str, payload: bytes, t_ns: int) -> None:
        """One message on ``rths/<run>/<stream>`` (a Bundle: each of its items)."""
        try:
            m = decode(payload)
        except DecodeError:
            self.skipped += 1
            return
        if m[0] == Bundle.TYPE_ID:
            for key, t_item, data in m[4]:
                self.forward(key, data, t_item)
            return
        d = to_dict(m)
        if "seq" not in d:  # Hello: nothing to plot (as in the export)
            self.skipped += 1
            return
        topic = f"rths/{self.run_id}/{stream}"
        if m[0] == Control.TYPE_ID:  # a Foxglove topic has one schema: the step type's
            topic += "/control"
        with self._lock:
            ch = self._channel(topic, type_name(m[0]))
            if not ch.has_sinks():  # no client subscribed to it: nothing to encode
                self.unsubscribed += 1
                return
            obj = {"t_s": d["seq"] * self.dt_s, **_jsonable(d)}
            ch.log(json.dumps(obj, allow_nan=False, separators=(",", ":")).encode(),
                   log_time=t_ns)
            self.forwarded += 1

    def _rx(self, chan: Any) -> None:
        drain(chan, len(f"rths/{self.run_id}/"), self.forward, self._stop)

    def close(self) -> None:
        self._stop.set()
        for c in self._chans:
            c.close()
        for th in self._threads:
            th.join(timeout=2.0)
        self.front.close()
        self.server.stop()
