"""Full runs with the slaves' plants behind the UDP frame: `rths controller-emulator`
processes, the four nodes, real Zenoh sessions on loopback (peer mode, explicit endpoints,
multicast scouting off)."""

import re
import signal
import time

import pytest
from harness import Nodes

from rths.orchestrate import run_distributed, with_loopback_ports, with_udp_loopback
from rths_core.config import load_config

# 1 s lead-in at rest + 3 s of El Centro x 0.2: the structure moves (drift of a few mm)
SHORT = ["run.duration_s=4", "ground_motion.pad_s=1.0"]
# afap: the master waits for the slaves as long as it takes, so the slaves may wait long too
# (a miss would only perturb the run; a shared VM stalls for 10-100 ms at times)
AFAP_UDP = ["actuator.plant.timeout_s=0.2", "table.plant.timeout_s=0.2"]


def cfg(tmp_path, *sets):
    return load_config(None, [*SHORT, f"run.out_dir='{tmp_path}'", "run.name='udp'", *sets])


@pytest.fixture(scope="module")
def direct_and_udp(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("udp")
    _, direct = run_distributed(cfg(tmp), pace="afap", quiet=True, summary=tmp / "direct.json")
    _, udp = run_distributed(cfg(tmp, *AFAP_UDP), pace="afap", quiet=True,
                             summary=tmp / "udp.json",
                             controller_emulators={"actuator": [], "table": []})
    return direct, udp


def test_run_through_udp_matches_the_direct_emulator(direct_and_udp):
    direct, udp = direct_and_udp
    assert direct["status"] == udp["status"] == "completed", udp
    assert udp["steps"] == direct["steps"] == 2000
    assert direct["peak_drift_m"] > 1e-3
    assert udp["peak_drift_m"] == pytest.approx(direct["peak_drift_m"], rel=0.02)
    for site in ("actuator", "table"):
        for j in ("J1_mm", "J2", "J3"):
            assert udp["tracking"][site][j] == pytest.approx(direct["tracking"][site][j],
                                                             rel=0.02), (site, j)
        link = udp["udp_plants"][site]
        assert link["slave"]["exchanges"] >= 2000
        assert link["controller"]["commands"] == link["slave"]["exchanges"]
        assert link["slave"]["bad_frames"] == 0 and not link["slave"]["failed"]
    assert udp["exit_codes"] == {"controller-actuator": 0, "controller-table": 0,
                                 "recorder": 0, "actuator": 0, "table": 0, "master": 0}


@pytest.mark.fault
def test_dropped_and_corrupted_frames_are_counted_and_the_test_goes_on(tmp_path):
    code, s = run_distributed(
        cfg(tmp_path, "actuator.plant.timeout_s=0.05"), pace="afap", quiet=True,
        summary=tmp_path / "faults.json",
        controller_emulators={"actuator": ["--drop", "0.01", "--corrupt", "0.01", "--seed", "7"]})
    assert code == 0 and s["status"] == "completed", s
    sl, ct = s["udp_plants"]["actuator"]["slave"], s["udp_plants"]["actuator"]["controller"]
    assert ct["dropped"] > 5 and ct["corrupted"] > 5
    assert sl["bad_frames"] == ct["corrupted"]
    assert sl["misses"] == ct["dropped"] + ct["corrupted"] + sl["late_frames"]
    assert sl["max_consecutive_misses"] < 10


@pytest.mark.fault
def test_too_many_misses_abort_the_test_by_policy(tmp_path):
    code, s = run_distributed(
        cfg(tmp_path, "actuator.plant.timeout_s=0.02", "actuator.plant.max_consecutive_misses=3",
            "timing.afap_timeout_s=1.0"), pace="afap", quiet=True,
        summary=tmp_path / "policy.json",
        controller_emulators={"actuator": ["--drop", "0.6", "--seed", "1"]})
    assert code == 2 and s["status"] == "aborted"
    assert "actuator" in s["abort_reason"]
    assert s["udp_plants"]["actuator"]["slave"]["failed"]
    assert s["exit_codes"]["actuator"] == 2 and s["exit_codes"]["table"] == 2
    log = (tmp_path / s["run_id"] / "logs" / "actuator.log").read_text()
    assert "plant fault: lab controller at udp/127.0.0.1" in log


@pytest.mark.timing
@pytest.mark.fault
def test_killed_controller_makes_the_slave_go_safe_and_the_master_abort(tmp_path, figure):
    # realtime, the lab's case: the UDP wait is the default half inner step (1 ms); the
    # default safety settings (as `make demo-realtime`)
    c = with_udp_loopback(with_loopback_ports(cfg(tmp_path, "run.duration_s=60")),
                          ["actuator"])
    n = Nodes(tmp_path, c, "udpkill", pace="realtime", controllers=("actuator",))
    try:
        n.wait_step(500)
        t_kill = time.monotonic()
        n.p["controller-actuator"].send_signal(signal.SIGKILL)
        assert n.p.wait("actuator", 30) == 2  # it went safe and left
        t_slave = time.monotonic() - t_kill
        assert n.wait_master(30) == 2
        t_master = time.monotonic() - t_kill
        n.p.wait("recorder", 30)
        n.p.wait("table", 30)
    finally:
        n.close()
    s = n.summary()
    assert s["status"] == "aborted" and "actuator" in s["abort_reason"], s["abort_reason"]
    assert s["steps"] < 15000
    alog = n.log("actuator")
    # the fault after at least the bound's 10 inner steps (the step that notices may be later)
    m = re.search(r"plant fault: lab controller at \S+ (\d+) inner steps in a row", alog)
    assert m and int(m.group(1)) >= 10, alog
    # wall times include the processes' exits (Zenoh session close, summary) on a loaded
    # machine; the exact bound is checked in steps below
    figure("lab controller (UDP) killed", "slave safe after", t_slave * 1e3)
    assert t_slave < 5.0, t_slave
    assert t_master < 10.0, (t_slave, t_master)
    # in steps (2 ms each on the realtime clock): 10 held inner steps, then the slave stops
    # answering and reports safing; the master stops on that Status within a few steps (not
    # after its 50 misses), and says why
    # the steps the slave passed: executed, plus late targets it dropped and held
    slave_steps = (int(re.search(r"; (\d+) steps, ", alog).group(1))
                   + int(re.search(r"; (\d+) late held\)", alog).group(1)))
    assert slave_steps <= s["steps"] <= slave_steps + 10  # (it may stop in that very step)
    assert "actuator went safe: plant fault" in s["abort_reason"], s["abort_reason"]
    print(f"\nkilled controller: slave safe after {t_slave * 1e3:.0f} ms, master aborted after "
          f"{t_master * 1e3:.0f} ms (process exits included); last measurement at step "
          f"{slave_steps - 10}, slave safe at {slave_steps}, master abort at {s['steps']}")


@pytest.mark.fault
def test_a_reading_beyond_the_stroke_aborts_with_the_measured_value(tmp_path):
    """A displacement sensor reading 0.2 m (mis-zeroed): the controller reports its stroke,
    the master aborts, and the reason names what was measured (it named the target, +0.7 mm);
    the slave's safe ramp then ends although the reading never comes near 0."""
    code, s = run_distributed(
        cfg(tmp_path, *AFAP_UDP, "actuator.plant.safe_settle_s=0.2"), pace="afap", quiet=True,
        summary=tmp_path / "offset.json",
        controller_emulators={"actuator": ["--disp-offset-m", "0.2"]})
    assert code == 2 and s["status"] == "aborted", s
    assert re.search(r"actuator: measured deformation \+20\d\.\d mm at the actuator stroke "
                     r"\(50 mm; target [+-]\d+\.\d mm\) at step \d+", s["abort_reason"]), \
        s["abort_reason"]
    log = (tmp_path / s["run_id"] / "logs" / "actuator.log")
    text = log.read_text() if log.exists() else ""
    assert s["exit_codes"]["actuator"] == 2, text  # a one-test node that was aborted
    assert "safe ramp ended: command 0 for 0.2 s, measured +20" in text, text
