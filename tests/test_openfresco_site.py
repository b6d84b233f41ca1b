"""``rths openfresco-site``: an unmodified OpenSeesPy model with a ``genericClient`` element
(examples/opensees/frame3_generic_client.py) uses an rths actuator site as its experimental
site over TCP: the ideal site's dry run against the same model with the specimen as an
OpenSees element, garbage on the socket, the slave over real Zenoh (loopback, explicit
endpoints) with the recorder, and a client killed mid-test."""

from __future__ import annotations

import json
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("openseespy.opensees", reason="needs rths[opensees] and libblas3/liblapack3")

from protocol import openfresco_frame as off  # noqa: E402
from rths.orchestrate import RTHS_CLI, NodeProcs, free_ports, new_run_id  # noqa: E402
from rths_core.config import load_config  # noqa: E402
from rths_core.ground.named import elcentro  # noqa: E402
from rths_master.summary_model import parse  # noqa: E402

EX = Path(__file__).resolve().parents[1] / "examples" / "opensees"
SITE_CFG = EX / "frame3_site.toml"
CLIENT = EX / "frame3_generic_client.py"
K = 16793002.915452  # the site's specimen [N/m]
DT = 0.002


def ground_file(tmp: Path, seconds: float = 2.0) -> Path:
    gm = elcentro()
    t = np.arange(0.0, seconds, DT)
    a = np.concatenate([np.zeros(50), 0.5 * np.interp(
        t, np.arange(len(gm.accel_mps2)) * gm.dt_s, gm.accel_mps2)])
    path = tmp / "ground.txt"
    np.savetxt(path, a)
    return path


def client(tmp: Path, ground: Path, port: int, name: str, *flags: str) -> np.ndarray:
    """Run the OpenSees model (its own process: OpenSees holds the GIL while it waits)."""
    out = tmp / f"{name}.npy"
    r = subprocess.run([sys.executable, str(CLIENT), str(ground), str(DT), str(port), str(out),
                        *flags], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return np.load(out)


def start_site(p: NodeProcs, cfg_path: Path, port: int, *args: str) -> None:
    p.start("site", [*RTHS_CLI, "openfresco-site", "column", str(cfg_path), "--listen",
                     f"tcp/127.0.0.1:{port}", *args])
    t_end = time.monotonic() + 120
    while "listening on" not in p.log("site"):
        assert p["site"].poll() is None, p.log("site")
        assert time.monotonic() < t_end, p.log("site")
        time.sleep(0.05)


class RawClient:
    """The genericClient's side of the protocol by hand (for what OpenSees never sends)."""

    def __init__(self, port: int, data_size: int = 8) -> None:
        self.n = data_size
        self.s = socket.create_connection(("127.0.0.1", port), timeout=30)
        self.s.sendall(off.encode_setup({"ctrl_disp": 1, "ctrl_vel": 1, "ctrl_accel": 1,
                                         "ctrl_time": 1, "daq_force": 1,
                                         "data_size": data_size}))

    def send(self, *values: float) -> None:
        self.s.sendall(struct.pack(f"<{self.n}d", *values, *[0.0] * (self.n - len(values))))

    def ask(self, *values: float) -> tuple[float, ...]:
        self.send(*values)
        buf = b""
        while len(buf) < 8 * self.n:
            chunk = self.s.recv(8 * self.n - len(buf))
            assert chunk, "the site closed"
            buf += chunk
        return struct.unpack(f"<{self.n}d", buf)


def test_generic_client_on_the_ideal_site_equals_the_specimen_as_an_element(tmp_path):
    """Done-when (ideal plant): the displacement history equals the same model with the
    specimen as an OpenSees element to 1e-9 (Newmark + Newton: several trials a step)."""
    ground = ground_file(tmp_path)
    port = free_ports(1)[0]
    with NodeProcs(tmp_path) as p:
        start_site(p, SITE_CFG, port, "--ideal", "--summary", str(tmp_path / "s.json"))
        x = client(tmp_path, ground, port, "site")
        assert p.wait("site", 120) == 0, p.log("site")
    ref = client(tmp_path, ground, 0, "element", "--element")
    assert np.max(np.abs(ref[:, 0])) > 0.005
    assert np.max(np.abs(x - ref)) <= 1e-9
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["status"] == "completed" and s["openfresco"]["rejected"] == 0
    msgs = s["openfresco"]["messages"]
    assert msgs["DIE"] == 1 and msgs["commitState"] == len(ref) - 1
    assert msgs["setTrialResponse"] == s["steps"] > len(ref)  # Newton: more trials than steps


def test_garbage_on_the_socket_changes_no_state_and_is_counted(tmp_path):
    port = free_ports(1)[0]
    with NodeProcs(tmp_path) as p:
        start_site(p, SITE_CFG, port, "--ideal", "--summary", str(tmp_path / "s.json"))
        c = RawClient(port)
        assert c.ask(12.0)[0] == pytest.approx(K)  # initial stiffness
        c.send(3.0, 1e-3, 0.0, 0.0, 0.002)
        assert c.ask(10.0)[0] == pytest.approx(K * 1e-3, rel=1e-12)
        c.send(42.0, 5e-3)                       # unknown action code
        c.send(3.0, float("nan"), 0.0, 0.0, 0.004)  # a trial that is no number
        c.send(3.5, 5e-3)                         # not an integer code
        assert c.ask(10.0)[0] == pytest.approx(K * 1e-3, rel=1e-12)  # nothing moved
        c.send(3.0, 2e-3, 0.0, 0.0, 0.004)
        assert c.ask(10.0)[0] == pytest.approx(K * 2e-3, rel=1e-12)  # the canary: this did
        daq = c.ask(6.0)
        assert daq[0] == pytest.approx(K * 2e-3, rel=1e-12)  # daq: the force (daq_force = 1)
        c.send(99.0)
        assert p.wait("site", 60) == 0, p.log("site")
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["steps"] == 2 and s["trial_disp_m"] == [0.0, 1e-3, 2e-3]
    assert s["openfresco"]["rejected"] == 3
    assert "unknown action code 42" in s["openfresco"]["rejected_first"][0]


def test_a_setup_the_site_cannot_serve_is_refused(tmp_path):
    port = free_ports(1)[0]
    with NodeProcs(tmp_path) as p:
        start_site(p, SITE_CFG, port, "--ideal")
        s = socket.create_connection(("127.0.0.1", port), timeout=30)
        s.sendall(off.encode_setup({"ctrl_disp": 2, "ctrl_vel": 2, "ctrl_accel": 2,
                                    "ctrl_time": 1, "daq_force": 2, "data_size": 256}))
        assert p.wait("site", 60) == 2
        assert "the client has 2 basic DOF(s), this site 1" in p.log("site")
        s.close()


def zenoh_config(tmp: Path):
    ports = free_ports(3)
    eps = {"master": ports[0], "recorder": ports[1], "column": ports[2]}
    ep = "{" + ", ".join(f'{k}="tcp/127.0.0.1:{v}"' for k, v in eps.items()) + "}"
    cfg = load_config(SITE_CFG, [f"network.endpoints={ep}", f"run.out_dir='{tmp}'",
                                 "timing.afap_timeout_s=2.0"])
    path = tmp / "config.json"
    path.write_text(cfg.model_dump_json())
    return cfg, path


def start_lab(p: NodeProcs, tmp: Path, cfg_path: Path, run: str) -> None:
    p.start_node("recorder", cfg_path, run, "--out", str(tmp / "r.mcap"), "--stats",
                 str(tmp / "st.json"), "--insecure")
    p.start_node("column", cfg_path, run, "--insecure")


def test_generic_client_drives_the_slave_over_zenoh(tmp_path):
    """Done-when (emulated plant): OpenSees's genericClient drives the actuator slave over
    Zenoh through the site, recorded; the response is the reference's within what the
    emulated actuator's tracking error (J2, NRMS) lets through."""
    ground = ground_file(tmp_path)
    cfg, cfg_path = zenoh_config(tmp_path)
    port = free_ports(1)[0]
    run = new_run_id("openfresco")
    with NodeProcs(tmp_path) as p:
        start_lab(p, tmp_path, cfg_path, run)
        start_site(p, cfg_path, port, "--run-id", run, "--summary", str(tmp_path / "s.json"))
        x = client(tmp_path, ground, port, "site", "--alpha-os")
        assert p.wait("site", 120) == 0, p.log("site")
        assert p.wait("column", 60) == 0, p.log("column")
    ref = client(tmp_path, ground, 0, "element", "--element", "--alpha-os")
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["status"] == "completed"
    assert s["recording"]["confirmed"] and s["recording"]["lost"] == 0
    typed = parse(s)  # a run summary (rths_master.summary_model), every key typed
    assert not typed.model_extra and typed.openfresco.rejected == 0
    assert s["recording"]["written"]["column/target"] == s["steps"] > len(ref)
    j2 = s["tracking"]["column"]["J2"]
    err = float(np.sqrt(np.mean((x[:, 0] - ref[:, 0]) ** 2)) / np.sqrt(np.mean(ref[:, 0] ** 2)))
    assert 0 < j2 < 0.2 and 0 < err <= 3 * j2, (err, j2)
    assert (tmp_path / "r.mcap").stat().st_size > 0


def test_a_killed_client_takes_the_slave_safe(tmp_path):
    """A client killed mid-test (no DIE): the site aborts at once and the slave ramps to safe
    well within its watchdog (afap_timeout_s); the recording is still complete."""
    cfg, cfg_path = zenoh_config(tmp_path)
    port = free_ports(1)[0]
    run = new_run_id("openfresco-kill")
    code = ("import sys, time\nsys.path.insert(0, sys.argv[2])\n"
            "from test_openfresco_site import RawClient\nc = RawClient(int(sys.argv[1]))\n"
            "k = 0\nwhile True:\n    k += 1\n    c.send(3.0, 1e-4 * k, 0.0, 0.0, 0.002 * k)\n"
            "    c.ask(10.0)\n    c.send(5.0)\n    if k == 50: print('running', flush=True)\n"
            "    time.sleep(0.002)\n")
    with NodeProcs(tmp_path) as p:
        start_lab(p, tmp_path, cfg_path, run)
        start_site(p, cfg_path, port, "--run-id", run, "--summary", str(tmp_path / "s.json"))
        cl = p.start("client", [sys.executable, "-c", code, str(port),
                                str(Path(__file__).parent)], progress=True)
        assert cl.stdout.readline().strip() == "running", p.log("client")
        cl.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        while "-> safe" not in p.log("column"):
            assert time.monotonic() - t_kill < cfg.timing.afap_timeout_s, p.log("column")
            time.sleep(0.01)
        assert p.wait("site", 60) == 1
        assert p.wait("column", 60) == 2, p.log("column")  # its test was aborted
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["status"] == "aborted" and "vanished" in s["abort_reason"]
    assert s["steps"] >= 50 and s["recording"]["confirmed"]
    assert "abort: the OpenSees client vanished" in p.log("column")
