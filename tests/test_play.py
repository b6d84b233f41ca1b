"""rths play: a real Zenoh subscriber (loopback, explicit endpoints, multicast scouting off)
receives every recorded message, wire bytes unchanged, in the simulated duration / rate."""

import subprocess
import sys
import threading
import time

import pytest
from rths_cli_helpers import env

from protocol.transport import MemoryBus, MemoryTransport, TransportClosed
from protocol.zenoh_transport import ZenohTransport
from recordings.mcap_reader import read_messages
from recordings.play import Player, PlayOptions, schedule
from rths.orchestrate import free_ports


@pytest.fixture(scope="module")
def rec(tmp_path_factory, recorded):
    return recorded(tmp_path_factory.mktemp("play"), "run")


def _drain(chan, got):
    try:
        while True:
            r = chan.recv()
            got.append((time.monotonic(), r.key, r.payload))
    except TransportClosed:
        pass


def test_play_rate_2_delivers_everything_in_half_the_simulated_time(rec):
    recorded = [(m.topic, m.payload) for m in read_messages(rec)]
    sim_s = max(m.sequence for m in read_messages(rec)) * 0.002
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    got: list = []
    with ZenohTransport([ep], []) as sub:
        chan = sub.subscribe("rths/**", capacity=len(recorded) + 100)
        th = threading.Thread(target=_drain, args=(chan, got), daemon=True)
        th.start()
        p = subprocess.run([sys.executable, "-m", "rths.cli", "play", str(rec), "--rate", "2",
                            "--connect", ep, "--wait-s", "20"], env=env(), capture_output=True,
                           text=True, timeout=120)
        assert p.returncode == 0, p.stderr
        deadline = time.monotonic() + 10
        while len(got) < len(recorded) and time.monotonic() < deadline:
            time.sleep(0.05)
        chan.close()
        th.join(5)
    assert sorted((k, b) for _, k, b in got) == sorted(recorded)  # every message, unchanged
    span = got[-1][0] - got[0][0]
    assert span == pytest.approx(sim_s / 2, rel=0.10), (span, sim_s)


def test_schedule_start_topics_and_run_id(rec):
    full = schedule(rec, PlayOptions())
    assert full[0].t_s == 0.0 and full[-1].t_s == pytest.approx(6.0)
    part = schedule(rec, PlayOptions(start_s=5.0, topics=("master/state",), run_id="again"))
    assert part and all(s.key == "rths/again/master/state" for s in part)
    assert part[0].t_s == 0.0 and part[-1].t_s == pytest.approx(1.0)
    assert len(schedule(rec, PlayOptions(topics=("*/feedback",)))) == 2 * 3000
    with pytest.raises(ValueError, match="rate"):
        PlayOptions(rate=0)


def _fake_time(player, now, stop_at=None):
    """Simulated time: sleep() advances the injected clock; stop once it passes stop_at."""
    def sleep(dt):
        now[0] += dt
        if stop_at is not None and now[0] >= stop_at:
            player.stop()
    player.clock, player.sleep = (lambda: now[0]), sleep


def test_player_keeps_the_timing_on_an_injected_clock(rec):
    items = schedule(rec, PlayOptions(topics=("master/state",)))
    bus = MemoryBus()
    t = MemoryTransport(bus)
    chan = t.subscribe("rths/**", capacity=10 * len(items))
    player = Player(t, items, PlayOptions(rate=4))
    _fake_time(player, [0.0])
    stats = player.run()
    assert stats.messages == len(items) and stats.loops == 1
    assert stats.wall_s == pytest.approx(6.0 / 4) and stats.max_late_s == 0.0
    got = [chan.try_recv() for _ in range(len(items))]
    assert [(r.key, r.payload) for r in got] == [(s.key, s.payload) for s in items]
    assert chan.try_recv() is None


def test_player_loops_until_stopped(rec):
    items = schedule(rec, PlayOptions(topics=("master/state",)))
    t = MemoryTransport(MemoryBus())
    player = Player(t, items, PlayOptions(rate=4, loop=True))
    _fake_time(player, [0.0], stop_at=1.5 + 0.6)  # 0.6 s into the second pass
    stats = player.run()
    second = sum(1 for s in items if s.t_s / 4 < 0.6)
    assert stats.loops == 2
    assert abs(stats.messages - (len(items) + second)) <= 1
