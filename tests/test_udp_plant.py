"""The slave loops through the UDP link against a real `rths controller-emulator` process on
loopback: the same numbers as the direct emulator, counted faults, the miss policy."""

import json
import math
import subprocess
import sys
import time

import pytest

from protocol import udp_frame as uf
from protocol.messages import FLAG_FORCE, FLAG_HELD
from protocol.slave_out import CMD, DISP, FLAGS
from protocol.udp_plant import PlantLinkError
from rths.orchestrate import free_udp_port
from rths_core.config import load_config
from rths_slave.servo import ServoLoop

DT = 0.002


def start_controller(site, cfg_sets, tmp_path, *extra):
    """`rths controller-emulator` as its own process; returns (process, address, stats path)."""
    addr = f"udp/127.0.0.1:{free_udp_port()}"
    stats = tmp_path / f"controller-{site}.json"
    cmd = [sys.executable, "-m", "rths.cli", "controller-emulator", site, "--listen", addr,
           "--stats", str(stats), *[a for s in cfg_sets for a in ("--set", s)], *extra]
    log = open(tmp_path / f"controller-{site}.log", "w")  # noqa: SIM115
    return subprocess.Popen(cmd, stdout=log, stderr=log), addr, stats


def stop_controller(proc, stats):
    proc.terminate()
    assert proc.wait(10) == 0
    return json.loads(stats.read_text())


def targets(n):
    for k in range(1, n + 1):
        t = k * DT
        yield 0.004 * math.sin(2 * math.pi * 2 * t), 300.0 * math.sin(2 * math.pi * 1.5 * t)


@pytest.mark.parametrize("site, sets", [
    ("actuator", []),
    ("actuator", ["actuator.specimen.force_noise_std_n=50.0"]),
    # a force capacity the 4 mm sine exceeds (50 kN): the limit flag comes through UDP too
    ("actuator", ["actuator.plant.max_force_n=20000"]),
    ("table", ["table.plant.noise_std_mps2=0.01", "table.plant.quantization_m=1e-5"]),
])
def test_udp_loop_equals_the_direct_emulator(tmp_path, site, sets):
    """Every feedback field, bit for bit, over 1500 steps (no fault injected)."""
    proc, addr, stats = start_controller(site, sets, tmp_path)
    try:
        direct_cfg = load_config(None, sets)
        udp_cfg = load_config(None, [*sets, f'{site}.plant.kind="udp"',
                                     f'{site}.plant.address="{addr}"',
                                     f"{site}.plant.timeout_s=0.5"])
        seed = 0 if site == "actuator" else 100  # as rths.nodes.run_slave seeds them
        direct = ServoLoop(direct_cfg.sites[site], DT, seed=seed)
        udp = ServoLoop(udp_cfg.sites[site], DT, seed=seed)
        udp.io.probe(20.0)
        peak = 0.0
        seen = 0
        for r, q in targets(1500):
            direct.step(r, 0.0, 0.0, q)
            udp.step(r, 0.0, 0.0, q)
            assert udp.out == direct.out
            peak = max(peak, abs(direct.out[0]))
            seen |= direct.out[11]
        assert peak > 3e-3  # it really moved
        if any("max_force_n" in x for x in sets):
            assert seen & FLAG_FORCE
        s = udp.io.stats()
        assert s["exchanges"] == 1500 and s["misses"] == 0 and s["bad_frames"] == 0
        assert not udp.fault
        udp.io.close()
    finally:
        st = stop_controller(proc, stats)
    assert st["commands"] == 1500 and st["answers"] == 1500 and st["probes"] >= 1


def test_dropped_and_corrupted_answers_are_counted_and_held(tmp_path):
    proc, addr, stats = start_controller("actuator", [], tmp_path, "--drop", "0.05",
                                         "--corrupt", "0.05", "--seed", "3")
    try:
        cfg = load_config(None, ['actuator.plant.kind="udp"', f'actuator.plant.address="{addr}"',
                                 "actuator.plant.timeout_s=0.05",
                                 "actuator.plant.max_consecutive_misses=50"])
        loop = ServoLoop(cfg.sites["actuator"], DT)
        loop.io.probe(20.0)
        held = 0
        for r, _ in targets(600):
            y_before = loop.io.disp_m
            loop.step(r, 0.0, 0.0, 0.0)
            if loop.out[FLAGS] & FLAG_HELD:  # the measurement of the last step is kept
                held += 1
                assert loop.out[DISP] == y_before
        s = loop.io.stats()
        loop.io.close()
    finally:
        st = stop_controller(proc, stats)
    assert st["dropped"] > 10 and st["corrupted"] > 10
    assert s["bad_frames"] == st["corrupted"]  # every flipped bit caught (CRC, magic, ...)
    # each lost answer is one miss (plus any answer that came after its timeout: late)
    assert s["misses"] == st["dropped"] + st["corrupted"] + s["late_frames"]
    assert held == s["misses"]
    assert not loop.fault  # the test went on: never 50 in a row


def test_consecutive_misses_set_the_fault_by_policy(tmp_path):
    proc, addr, stats = start_controller("actuator", [], tmp_path, "--drop", "0.7",
                                         "--seed", "1")
    try:
        cfg = load_config(None, ['actuator.plant.kind="udp"', f'actuator.plant.address="{addr}"',
                                 "actuator.plant.timeout_s=0.02",
                                 "actuator.plant.max_consecutive_misses=3"])
        loop = ServoLoop(cfg.sites["actuator"], DT)
        loop.io.probe(20.0)
        steps = 0
        for r, _ in targets(2000):
            loop.step(r, 0.0, 0.0, 0.0)
            steps += 1
            if loop.fault:
                break
        assert loop.fault and "3 inner steps in a row" in loop.fault
        assert loop.io.stats()["max_consecutive_misses"] == 3
        assert steps < 2000
        assert loop.safe_step() is True  # the link failed: one ABORT frame, no ramp to wait for
        loop.io.close()
    finally:
        st = stop_controller(proc, stats)
    assert st["aborts"] == 1


def test_no_controller_is_a_clear_error():
    cfg = load_config(None, ['actuator.plant.kind="udp"',
                             f'actuator.plant.address="udp/127.0.0.1:{free_udp_port()}"'])
    loop = ServoLoop(cfg.sites["actuator"], DT)
    t0 = time.monotonic()
    with pytest.raises(PlantLinkError, match="no lab controller answering at udp/127.0.0.1"):
        loop.io.probe(0.5)
    assert time.monotonic() - t0 < 2.0
    # a dead port during a test: refused sends end the wait at once (no timeout to sit out)
    for _ in range(10):
        loop.step(0.001, 0.0, 0.0, 0.0)
    assert loop.fault and loop.io.refused > 0
    loop.io.close()


@pytest.mark.fault
def test_interlock_status_makes_the_loop_go_safe():
    """A controller (here a bare socket speaking the frame) that reports INTERLOCK."""
    import socket
    import threading

    srv = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    srv.bind(("127.0.0.1", 0))
    srv.settimeout(5)
    port = srv.getsockname()[1]

    decoded: list[int] = []  # what the server thread saw: asserted here, not in the thread
    errors: list[BaseException] = []

    def serve():
        try:
            cmd, meas = uf.CommandFrame(uf.KIND_TABLE), uf.MeasurementFrame(uf.KIND_TABLE)
            for k in range(3):
                data, peer = srv.recvfrom(128)
                decoded.append(cmd.decode(data))
                status = uf.ST_INTERLOCK if k == 2 else 0
                srv.sendto(meas.pack(cmd.values[uf.C["seq"]], 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                     status), peer)
        except BaseException as exc:  # a failure in the thread fails the test below
            errors.append(exc)

    th = threading.Thread(target=serve)
    th.start()
    cfg = load_config(None, ['table.plant.kind="udp"', "table.plant.timeout_s=1.0",
                             f'table.plant.address="udp/127.0.0.1:{port}"'])
    loop = ServoLoop(cfg.sites["table"], DT)
    loop.step(0.0, 0.0, 0.0, 0.0)
    assert not loop.fault
    loop.step(0.0, 0.0, 0.0, 0.0)
    loop.step(0.0, 0.0, 0.0, 0.0)
    assert "interlock" in loop.fault
    th.join(5)
    assert not th.is_alive() and errors == []
    assert decoded == [uf.OK] * 3  # every command frame the loop sent decoded cleanly
    srv.close()
    loop.io.close()


def test_udp_step_keeps_no_memory(tmp_path):
    """Allocation-light: thousands of UDP steps keep nothing (frames and buffers preallocated)."""
    from test_allocation import growth

    proc, addr, stats = start_controller("table", [], tmp_path)
    try:
        cfg = load_config(None, ['table.plant.kind="udp"', f'table.plant.address="{addr}"',
                                 "table.plant.timeout_s=0.5"])
        loop = ServoLoop(cfg.sites["table"], DT)
        loop.io.probe(20.0)

        def step(k):
            loop.step(0.004 * math.sin(2 * math.pi * 2 * k * DT), 0.0, 0.0, 100.0)

        assert growth(step, n=3000) < 2048
        assert loop.io.stats()["misses"] == 0
        loop.io.close()
    finally:
        stop_controller(proc, stats)


@pytest.mark.timing
@pytest.mark.fault
@pytest.mark.parametrize("site", ["actuator", "table"])
def test_safe_ramp_with_sensor_noise_ends_within_its_bound(tmp_path, site, figure):
    """+-5 um of sensor noise on every reading (it used to keep a slave "safing" for minutes:
    the ramp waited for |reading| < 1 um): the ramp ends once its command is 0 and the reading
    is within plant.safe_tolerance_m, well inside the ramp's time + plant.safe_settle_s."""
    proc, addr, stats = start_controller(site, [], tmp_path, "--disp-noise-m", "5e-6",
                                         "--seed", "2")
    try:
        cfg = load_config(None, [f'{site}.plant.kind="udp"', f'{site}.plant.address="{addr}"',
                                 f"{site}.plant.timeout_s=0.5"])
        pc = cfg.sites[site].plant
        loop = ServoLoop(cfg.sites[site], DT)
        loop.io.probe(20.0)
        for r, _ in targets(300):  # to a few mm, then ramp from there
            loop.step(r, 0.0, 0.0, 0.0)
        u0 = abs(loop.out[CMD])
        rate = 0.01 if site == "actuator" else 0.02  # the ramps' speeds [m/s]
        bound = int((u0 / rate + pc.safe_settle_s) / DT) + 1
        n = 0
        while not loop.safe_step():
            n += 1
            assert n <= bound, (n, bound, loop.io.disp_m)
        print(f"{site}: ramp from {u0 * 1e3:.2f} mm ended after {n} steps ({n * DT:.3f} s; "
              f"bound {bound} steps): {loop.safe_note}")
        figure("UDP safe ramp with 5 um sensor noise", f"{site} ramp", n * DT * 1e3)
        assert loop.out[CMD] == 0.0
        assert "within" in loop.safe_note and "measured" in loop.safe_note
        assert n * DT < u0 / rate + pc.safe_settle_s / 2  # on the command + tolerance, not luck
        loop.io.close()
    finally:
        st = stop_controller(proc, stats)
    assert st["commands"] > 300


@pytest.mark.fault
def test_safe_ramp_names_a_reading_that_never_settles(tmp_path):
    """A mis-zeroed sensor (1 mm offset): the ramp still ends, safe_settle_s after its command
    reached 0, and says what the reading was."""
    proc, addr, stats = start_controller("actuator", [], tmp_path, "--disp-offset-m", "1e-3")
    try:
        cfg = load_config(None, ['actuator.plant.kind="udp"', f'actuator.plant.address="{addr}"',
                                 "actuator.plant.timeout_s=0.5",
                                 "actuator.plant.safe_settle_s=0.2"])
        loop = ServoLoop(cfg.sites["actuator"], DT)
        loop.io.probe(20.0)
        loop.step(0.0, 0.0, 0.0, 0.0)
        n = 0
        while not loop.safe_step():
            n += 1
            assert n < 10_000
        assert "still beyond" in loop.safe_note and "+1.0" in loop.safe_note, loop.safe_note
        loop.io.close()
    finally:
        stop_controller(proc, stats)


@pytest.mark.parametrize("site", ["actuator", "table"])
def test_a_udp_loop_re_armed_after_safe_runs_again(tmp_path, site):
    """A slave over UDP that went safe is re-armed (``reset``, as the supervisor does on a new
    arm after ``safe``) and runs a second test against the same lab controller: the jump check
    starts from where the plant is and the loop tracks again (``ServoLoop.reset`` read the
    emulator's table, which a UDP loop does not have: AttributeError)."""
    proc, addr, stats = start_controller(site, [], tmp_path)
    try:
        cfg = load_config(None, [f'{site}.plant.kind="udp"', f'{site}.plant.address="{addr}"',
                                 f"{site}.plant.timeout_s=0.5"])
        loop = ServoLoop(cfg.sites[site], DT)
        loop.io.probe(20.0)
        for r, _ in targets(300):
            loop.step(r, 0.0, 0.0, 0.0)
        n = 0
        while not loop.safe_step():
            n += 1
            assert n < 5000
        loop.reset()  # re-armed after the safe state
        assert loop.y_m == loop.io.disp_m  # the jump reference is the measured position
        peak = 0.0
        for r, _ in targets(300):  # the second test: the same sine again
            assert loop.refuse(r, 0.0, 0.0, 0.0) == 0  # no jump from a stale reference
            loop.step(r, 0.0, 0.0, 0.0)
            peak = max(peak, abs(loop.out[DISP]))
        assert 0.002 < peak < 0.006  # it tracks the 4 mm sine again (measured displacement)
        assert loop.io.stats()["misses"] == 0
        loop.io.close()
    finally:
        st = stop_controller(proc, stats)
    assert st["commands"] > 600  # both tests' commands reached the controller
