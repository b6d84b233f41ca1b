"""A slave's keys on the transport, declared once per node (``declare_slave``): its target
stream (targets and controls of every slave of the run, ``rths/<run>/*/target``, in order on
one channel), its feedback and status publishers, its hello and liveliness token. (The
supervisor then watches the master's liveliness itself, once its channel is in place.)"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from protocol import keys
from protocol.transport import Channel, Publisher, Transport

__all__ = ["SlaveKeys", "declare_slave"]


@dataclass(frozen=True)
class SlaveKeys:
    """What ``declare_slave`` declared: the keys of the slave's own and the combined target
    streams, the target channel, the feedback (blocking) and status (not realtime)
    publishers."""

    own_key: str
    shared_key: str
    chan: Channel
    pub: Publisher
    pub_status: Publisher


def declare_slave(transport: Transport, run: str, node: str, *,
                  hello: Callable[[], bytes] | None) -> SlaveKeys:
    """Declare the slave ``node`` of ``run``: its target stream, feedback and status
    publishers, ``hello`` served on its hello key (None: a daemon's hello is served by its
    ``rths.daemon.RunLobby`` instead) and its liveliness token."""
    declared = SlaveKeys(
        own_key=keys.target(run, node),
        shared_key=keys.targets(run),
        chan=transport.subscribe(f"{keys.ROOT}/{run}/*/target", capacity=4096),
        pub=transport.publisher(keys.feedback(run, node), block=True),
        pub_status=transport.publisher(keys.status(run, node), realtime=False),
    )
    if hello is not None:
        transport.serve(keys.hello(run, node), hello)
    transport.liveliness(keys.alive(run, node))
    return declared
