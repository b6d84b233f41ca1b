"""What a slave tells the others about itself: its ``Hello`` (the handshake's answer: protocol
version, config hash, state and limits), the delay-tolerant link's figures in its ``Status``,
and the publisher of that Status (``rths/<run>/<node>/status``), which a closing session
cannot take down."""

from __future__ import annotations

import json
import logging
import os
import socket

from protocol import PROTOCOL_VERSION
from protocol.codec import encode_model
from protocol.messages import Hello, Status
from protocol.transport import Publisher

__all__ = ["StatusPublisher", "hello_payload", "link_status"]

_log = logging.getLogger(__name__)


def hello_payload(node: str, config_hash: str, state: str, limits: dict, insecure: bool) -> bytes:
    """The encoded ``Hello`` of the slave ``node`` now (its pid and host, ``state`` and
    ``limits`` as JSON in ``info``)."""
    return encode_model(Hello(
        node=node, protocol_version=PROTOCOL_VERSION, config_hash=config_hash,
        pid=os.getpid(), host=socket.gethostname(),
        info=json.dumps({"state": state, "limits": limits}),
        insecure=insecure,
    ))


def link_status(link) -> dict:  # noqa: ANN001 (rths_slave.distant.SlaveLink, or None)
    """The forward path's figures of a delay-tolerant link for the Status (none in
    lockstep: ``link`` None)."""
    if link is None:
        return {}
    e, b = link.est, link.buf
    return {"link_lag_p50_ns": int(e.lag_quantile_ns(0.5)),
            "link_lag_p999_ns": int(e.lag_quantile_ns(0.999)),
            "link_jitter_ns": int(e.jitter_ns), "link_loss": float(e.loss),
            "link_bridged": b.extrapolated, "link_held": b.missing,
            "link_skipped": link.skipped}


class StatusPublisher:
    """Puts a slave's ``Status`` on its status key; a failed put (a closing session) is logged
    once (it is published at ``safety.status_rate_hz``) and never raised."""

    def __init__(self, node: str, pub: Publisher) -> None:
        self.node = node
        self.pub = pub
        self.failed = False

    def put(self, status: Status) -> None:
        try:
            self.pub.put(encode_model(status))
        except Exception as exc:  # a closing session must not take the supervisor down
            if not self.failed:  # once: it is published at 10 Hz
                self.failed = True
                _log.warning("%s: a Status was not published: %s", self.node, exc)
