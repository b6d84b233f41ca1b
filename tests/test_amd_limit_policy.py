"""The AMD limit sensor during a test (El Centro 80 % with the AMD, s_amd = 20): the device cuts
its motor; the master goes on and reports the step, or aborts if configured to. Real master
loop and slave runtimes on the in-memory transport (same code as over Zenoh)."""

from __future__ import annotations

import threading

import pytest

from protocol.transport import MemoryBus, MemoryTransport
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.loop import MasterLoop
from rths_slave.runtime import SlaveRuntime
from rths_slave.servo import ServoLoop


def run(abort: bool):
    cfg = load_config(None, ["ground_motion.scale=0.8", "run.duration_s=10",
                             f"amd_control.abort_on_limit_sensor={str(abort).lower()}"])
    h = config_hash(cfg)
    bus = MemoryBus()
    slaves = [
        SlaveRuntime("actuator", "m", ServoLoop(cfg.sites["actuator"], cfg.run.dt_s),
                     MemoryTransport(bus), h, log=lambda m: None, site_index=0),
        SlaveRuntime("table", "m", ServoLoop(cfg.sites["table"], cfg.run.dt_s),
                     MemoryTransport(bus), h, log=lambda m: None, site_index=1),
    ]
    threads = [threading.Thread(target=s.serve_forever) for s in slaves]
    for t in threads:
        t.start()
    ag, zg = prepare_ground(cfg)
    loop = MasterLoop(cfg, StepCore(cfg, ag, zg), MemoryTransport(bus), "m", h, pace="afap")
    try:
        loop.handshake(("actuator", "table"), timeout_s=5)
        res = loop.run()
    finally:
        for t in threads:
            t.join(20)
        loop.close()
    return res, slaves[1].loop


@pytest.mark.parametrize("abort", [False, True])
def test_limit_sensor_trip(abort):
    res, table = run(abort)
    assert table.plant.amd.limit_tripped  # the emulated device did cut its motor
    step = res.amd_limit_tripped_step
    assert step is not None and 2500 < step < 5000
    if abort:
        assert res.status == "aborted"
        assert "AMD limit sensor" in res.abort_reason
        assert res.steps == step
    else:
        assert res.status == "completed"
        assert res.steps == 5000
