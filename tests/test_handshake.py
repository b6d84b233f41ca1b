"""Handshake over real Zenoh on loopback (explicit endpoints, multicast scouting off): a node
with a different config or protocol version is refused with a clear message; a matching one
is accepted."""

from __future__ import annotations

import os
import socket

import pytest

from protocol import PROTOCOL_VERSION, keys
from protocol.codec import encode_model
from protocol.messages import Hello
from protocol.zenoh_transport import ZenohTransport
from rths.orchestrate import free_ports
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.handshake import HandshakeError
from rths_master.loop import MasterLoop
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop

RUN = "hs"


@pytest.fixture()
def sessions():
    pm, ps = free_ports(2)
    with ZenohTransport([f"tcp/127.0.0.1:{pm}"], []) as master_t, \
            ZenohTransport([f"tcp/127.0.0.1:{ps}"], [f"tcp/127.0.0.1:{pm}"]) as slave_t:
        yield master_t, slave_t


def _master(cfg, t):
    ag, zg = prepare_ground(cfg)
    return MasterLoop(cfg, StepCore(cfg, ag, zg), t, RUN, config_hash(cfg))


def _slave(cfg, t):
    return SlaveRuntime("actuator", RUN, ServoLoop(cfg.sites["actuator"], cfg.run.dt_s), t,
                        config_hash(cfg), log=lambda m: None)


def test_different_config_is_refused(sessions):
    master_t, slave_t = sessions
    cfg = load_config(None, ["run.duration_s=1"])
    other = load_config(None, ["run.duration_s=1", "ground_motion.scale=0.5"])
    assert config_hash(cfg) != config_hash(other)
    _slave(other, slave_t)
    loop = _master(cfg, master_t)
    with pytest.raises(HandshakeError) as e:
        loop.handshake(("actuator",), timeout_s=10)
    msg = str(e.value)
    assert "actuator" in msg and "different configs" in msg and "refusing to start" in msg
    assert config_hash(other) in msg and config_hash(cfg) in msg
    loop.close()


def test_other_protocol_version_is_refused(sessions):
    master_t, slave_t = sessions
    cfg = load_config(None, ["run.duration_s=1"])
    hello = encode_model(Hello(node="table", protocol_version=PROTOCOL_VERSION + 1,
                               config_hash=config_hash(cfg), pid=os.getpid(),
                               host=socket.gethostname()))
    slave_t.serve(keys.hello(RUN, "table"), lambda: hello)
    loop = _master(cfg, master_t)
    with pytest.raises(HandshakeError, match=f"protocol v{PROTOCOL_VERSION + 1}.*refusing"):
        loop.handshake(("table",), timeout_s=10)
    loop.close()


def test_matching_config_is_accepted(sessions):
    master_t, slave_t = sessions
    cfg = load_config(None, ["run.duration_s=1"])
    _slave(cfg, slave_t)
    loop = _master(cfg, master_t)
    seen = loop.handshake(("actuator",), timeout_s=10)
    assert seen["actuator"]["config_hash"] == config_hash(cfg)
    loop.close()
