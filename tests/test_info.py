"""rths info: a real recording described from the file alone, as text, as JSON, in a pipe."""

import json
import subprocess
import sys

import pytest
from rths_cli_helpers import env, rths

KEYS = {"file", "size_bytes", "native", "export", "run_id", "name", "pace", "security", "status",
        "abort_reason", "steps", "dt_s", "sim_duration_s", "wall_duration_s", "record", "scale",
        "amd_control", "sites", "messages", "lost", "channels", "config_hash", "versions",
        "host", "attachments", "receipt", "limit_trips", "link", "verdict", "slice", "peaks"}


@pytest.fixture(scope="module")
def rec(tmp_path_factory, recorded):
    return recorded(tmp_path_factory.mktemp("info"), "run")


def test_info_json(rec):
    p = rths("info", rec, "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d) == KEYS
    assert d["verdict"]["verdict"] == "valid" and d["verdict"]["source"] == "summary"
    assert d["status"] == "completed" and d["abort_reason"] == "" and d["native"]
    assert d["steps"] == 3000 and d["dt_s"] == 0.002
    assert d["sim_duration_s"] == pytest.approx(6.0)
    assert 0 < d["wall_duration_s"] < 60
    assert (d["record"], d["scale"], d["pace"]) == ("takatori", 0.1, "afap")
    assert d["security"] == "tls"  # rths run: mutual TLS by default
    assert d["sites"] == {"actuator": "actuator", "table": "table"}
    # the monitors' samples (master/quality, at 10 Hz of the master's wall clock: their
    # number varies) and a final one per site (issue 21)
    q = sum(c["count"] for c in d["channels"] if c["type"] == "Quality")
    assert q >= 2 and q % 2 == 0
    assert d["lost"] == 0 and d["messages"] == 5 * 3000 + 2 + q
    assert d["link"] == {}  # lockstep: no LinkStats, no link row
    state = [c for c in d["channels"] if c["stream"] == "master/state" and c["type"] == "State"]
    assert state[0]["count"] == 3000 and state[0]["first_seq"] == 1 and state[0]["rate_hz"] > 0
    assert {"rths", "numpy", "scipy", "zenoh", "mcap", "python"} <= set(d["versions"])
    names = {a["name"] for a in d["attachments"]}
    assert "ground_motion.npy" in names and "record/kobe_takatori_1995_ns.csv" in names
    assert {"host", "platform", "argv", "cwd"} <= set(d["host"])


def _pipe(cmd):
    return subprocess.run(f"set -o pipefail; {sys.executable} -m rths.cli {cmd}", shell=True,
                          executable="/bin/bash", env=env(), capture_output=True, text=True,
                          timeout=60)


def test_info_text_and_pipe(rec):
    p = rths("info", rec)
    assert p.returncode == 0
    assert "Status:      completed" in p.stdout and "6.000 s simulated" in p.stdout
    assert "Link (" not in p.stdout
    assert "wall rate [Hz]" in p.stdout  # afap: a channel's rate is over the wall time
    q = _pipe(f"info {rec} | head -1")
    assert q.returncode == 0 and q.stderr == "" and q.stdout.startswith("File:")
    big = _pipe(f"info {rec} --json | head -c 10")
    assert big.returncode == 0 and "Traceback" not in big.stderr


def test_info_of_an_export_says_so(rec, tmp_path):
    fox = tmp_path / "fox.mcap"
    assert rths("export", rec, fox).returncode == 0
    d = json.loads(rths("info", fox, "--json").stdout)
    assert not d["native"] and d["export"]["format"] == "foxglove"
    assert d["status"] == "completed" and d["steps"] == 3000


def test_info_bad_file_is_one_line(tmp_path):
    (tmp_path / "x.mcap").write_text("not mcap")
    p = rths("info", tmp_path / "x.mcap")
    assert p.returncode == 1 and "Traceback" not in p.stderr and "not an MCAP" in p.stderr
