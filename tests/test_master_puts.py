"""The master's per-step cost on the wire: at most two puts per step (the targets of every
site in one Targets, and the recorder's Bundle carrying the steps' targets, feedbacks and
states, one per ``recording.bundle_period_s``), whatever the number of sites; every site's
Target/Feedback and the State of every step still reach the recording, in step order."""

from __future__ import annotations

import threading
from collections import Counter

import pytest

from protocol.codec import decode
from protocol.messages import Bundle, Quality, State, Targets
from protocol.transport import MemoryBus, MemoryTransport
from rths_core.config import config_hash, load_config
from rths_master.core import StepCore
from rths_master.ground import prepare_ground
from rths_master.loop import MasterLoop
from rths_slave.runtime import SlaveRuntime
from rths_slave.site_loops import make_loop

STEPS = 305  # not a multiple of 10: the last bundle is a partial one


class CountingTransport(MemoryTransport):
    """The in-memory transport, counting every put per key (the master's only)."""

    def __init__(self, bus: MemoryBus) -> None:
        super().__init__(bus)
        self.puts: Counter[str] = Counter()
        self.payloads: list[tuple[str, bytes]] = []

    def publisher(self, key, *, realtime=True, block=False):
        inner = super().publisher(key, realtime=realtime, block=block)
        outer = self

        class _Counting:
            def put(self, payload: bytes) -> None:
                outer.puts[key] += 1
                outer.payloads.append((key, payload))
                inner.put(payload)

        return _Counting()


def _run(sets: list[str]):
    cfg = load_config(None, [f"run.duration_s={STEPS * 0.002}", "run.tail_s=0", *sets])
    h = config_hash(cfg)
    bus = MemoryBus()
    slaves = [SlaveRuntime(n, "p", make_loop(cfg, n), MemoryTransport(bus), h,
                           log=lambda m: None, site_index=i, pace="afap")
              for i, n in enumerate(cfg.site_names())]
    threads = [threading.Thread(target=s.serve_forever) for s in slaves]
    for t in threads:
        t.start()
    ag, zg = prepare_ground(cfg)
    mt = CountingTransport(bus)
    loop = MasterLoop(cfg, StepCore(cfg, ag, zg), mt, "p", h, pace="afap")
    try:
        loop.handshake(tuple(cfg.site_names()), timeout_s=5)
        res = loop.run()
    finally:
        for t in threads:
            t.join(20)
        loop.close()
    return cfg, res, mt


@pytest.mark.parametrize("bundle", [
    ("recording.bundle_period_s=0", 1),  # one bundle per step
    ("recording.bundle_period_s=0.02", 10),  # one per 10 steps of 2 ms
    ("run.name=\"unset\"", 10),  # unset, afap: one per AFAP_BUNDLE_PERIOD_S (10 steps)
], ids=["per step", "per 20 ms", "unset afap"])
@pytest.mark.parametrize("sites", [
    [],  # the paper's actuator + table
    ['model.kind="shear_building"', "model.masses_kg=[1e5, 1e5, 1e5]",
     "model.story_stiffness_n_per_m=[25e6, 25e6, 25e6]", 'model.damping.kind="modal"',
     "model.damping.ratios=[0.05]", 'sites.actuator.kind="actuator"', "sites.actuator.story=1",
     'sites.a2.kind="actuator"', "sites.a2.story=2", 'sites.a3.kind="actuator"',
     "sites.a3.story=3", "sites.table.floor=3"],
], ids=["2 sites", "4 sites"])
def test_two_master_puts_per_step(sites, bundle):
    cfg, res, mt = _run([*sites, bundle[0]])
    per_bundle = bundle[1]
    assert res.status == "completed" and res.steps == STEPS
    n_sites = len(cfg.sites)
    per_step = Counter()
    for _key, payload in mt.payloads:
        tid = decode(payload)[0]
        if tid in (Targets.TYPE_ID, Bundle.TYPE_ID, State.TYPE_ID):
            per_step[tid] += 1
    # every step: one Targets; one Bundle per ``per_bundle`` steps (the last a partial one);
    # no State put of its own (it is in the bundle)
    n_bundles = -(-STEPS // per_bundle)
    assert per_step[Targets.TYPE_ID] == STEPS
    assert per_step[Bundle.TYPE_ID] == n_bundles
    assert per_step[State.TYPE_ID] == 0
    # the integrity monitors: one Quality per site at acceptance.sample_rate_hz, a last one
    quality = sum(1 for _key, payload in mt.payloads if decode(payload)[0] == Quality.TYPE_ID)
    due = int(STEPS * cfg.run.dt_s * cfg.acceptance.sample_rate_hz) + 2
    assert n_sites <= quality <= n_sites * due
    controls = sum(mt.puts.values()) - STEPS - n_bundles - quality
    assert controls <= 2 * (n_sites + 1)  # arm, start, end: not per step
    # the bundles carry, step after step from 1, every site's target and feedback, then the
    # state: a bundle's seq is its first step's
    seq = 1
    for _key, payload in mt.payloads:
        d = decode(payload)
        if d[0] != Bundle.TYPE_ID:
            continue
        assert d[2] == seq
        step: list[str] = []
        n = 0
        for stream, _t, data in d[4]:
            step.append(stream)
            if stream != "master/state":
                continue
            assert decode(data)[2] == seq  # the state's own seq
            for s in cfg.site_names():
                assert f"{s}/target" in step and f"{s}/feedback" in step
            step = []
            seq += 1
            n += 1
        assert step == [] and n == min(per_bundle, STEPS + 1 - d[2])
    assert seq == STEPS + 1


def test_the_bundle_period_unset_is_per_step_in_realtime_and_afap_s_otherwise():
    """``recording.bundle_period_s`` unset: one Bundle per step in realtime (latency), one
    per ``AFAP_BUNDLE_PERIOD_S`` in afap (throughput); a set value is kept for both."""
    from rths_master.exchange import AFAP_BUNDLE_PERIOD_S, bundle_period_s, bundle_steps
    assert load_config(None, []).recording.bundle_period_s is None
    assert bundle_period_s(None, "realtime") == 0.0
    assert bundle_period_s(None, "afap") == AFAP_BUNDLE_PERIOD_S
    assert bundle_steps(bundle_period_s(None, "afap"), 0.002) == 10
    assert bundle_steps(bundle_period_s(None, "realtime"), 0.002) == 1
    for pace in ("realtime", "afap"):
        assert bundle_period_s(0.0, pace) == 0.0
        assert bundle_period_s(0.05, pace) == 0.05
