"""``rths run --console``: the operator's way into a default (secure) ``rths run``, whose
certificates are made per run in a private folder: the run starts ``rths console`` with its
own ``console`` certificate, prints the URL, and the console's HTTP API shows the run live
(its run id, the nodes over TLS, the steps as they come). Real processes, real Zenoh."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

from rths.orchestrate import free_ports
from rths.verdict import EXIT_INVALID


def _snapshot(url: str) -> dict | None:
    try:
        with urllib.request.urlopen(url + "api/snapshot", timeout=2) as r:
            return json.loads(r.read())
    except (urllib.error.URLError, OSError, ValueError):
        return None


def test_rths_run_console_attaches_to_the_secure_run(tmp_path):
    (port,) = free_ports(1)
    summary = tmp_path / "s.json"
    err_path = tmp_path / "err.txt"
    with open(err_path, "w") as err:
        p = subprocess.Popen([sys.executable, "-m", "rths.cli", "run", "--no-report",
                              "--set", f"run.out_dir='{tmp_path}'", "--set",
                              "run.duration_s=12", "--pace", "realtime", "--summary",
                              str(summary), "--console", "--console-port", str(port)],
                             stdout=subprocess.DEVNULL, stderr=err, text=True)
        try:
            url = None
            t_end = time.monotonic() + 90
            while url is None and time.monotonic() < t_end:
                m = re.search(r"console: (http://\S+) \(run (\S+);", err_path.read_text())
                if m:
                    url, run_id = m.group(1), m.group(2)
                time.sleep(0.1)
            assert url == f"http://127.0.0.1:{port}/", err_path.read_text()
            seen = None
            while time.monotonic() < t_end and p.poll() is None:
                snap = _snapshot(url)
                # running, and the actuator's Status (10 Hz) in: a console that attaches
                # mid-run sees the master's steps before a slave's next Status
                if (snap and snap["phase"] == "running" and snap["steps_seen"] > 100
                        and any(v["name"] == "actuator" and v["state"]
                                for v in snap["nodes"])):
                    seen = snap
                    break
                time.sleep(0.2)
            assert seen is not None, (err_path.read_text(), _snapshot(url))
            assert seen["layout"]["run_id"] == run_id
            nodes = {v["name"]: v for v in seen["nodes"]}
            assert nodes["master"]["alive"] is True
            # the slaves' Status says TLS: the console got in with the run's certificate
            assert nodes["actuator"]["insecure"] is False, nodes["actuator"]
            assert seen["rows"] > 0 and seen["operator_enabled"] is True
            p.wait(120)
        finally:
            if p.poll() is None:
                p.kill()
    # completed: valid (0) or, realtime on a shared VM, judged invalid (4: the verdict)
    assert p.returncode in (0, EXIT_INVALID), err_path.read_text()
    s = json.loads(summary.read_text())
    assert s["status"] == "completed" and s["security"] == "tls (certificates of this run)"
    assert s["console"]["url"] == url
    log = Path(s["run_dir"]) / "logs" / "console.log"
    assert f"rths console: run {run_id} at {url}" in log.read_text()
    assert _snapshot(url) is None  # it ended with the run
