"""docker-compose.yml cannot rot: every service's exact command (and healthcheck) runs here
natively, in the order of its ``depends_on`` conditions, with the service host names mapped to
loopback (``tcp/<service>:port`` -> ``tcp/127.0.0.1:port``, nothing else changed) and the
compose variables interpolated as compose would (``RTHS_DURATION_S=8`` for a short test)."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from harness import NodeProcs, wait_for_file

from rths.verdict import EXIT_INVALID

yaml = pytest.importorskip("yaml")
ROOT = Path(__file__).resolve().parent.parent
ENV = {"RTHS_DURATION_S": "8"}


def interpolate(text: str) -> str:
    """Compose's ``${VAR:-default}`` / ``${VAR}`` from ENV (then the environment)."""
    def sub(m: re.Match) -> str:
        name, default = m.group(1), m.group(3) or ""
        return ENV.get(name, os.environ.get(name, default))
    return re.sub(r"\$\{(\w+)(:-([^}]*))?\}", sub, text)


def native(args: list[str], services: list[str]) -> list[str]:
    """The container's command line here: ``rths`` / ``python`` from this venv, service names
    in endpoints mapped to loopback."""
    pat = re.compile(r"tcp/(" + "|".join(map(re.escape, services)) + r"):(\d+)")
    args = [pat.sub(r"tcp/127.0.0.1:\2", interpolate(str(a))) for a in args]
    if args[0] == "rths":
        return [sys.executable, "-m", "rths.cli", *args[1:]]
    if args[0] == "python":
        return [sys.executable, *args[1:]]
    return [sys.executable, "-m", "rths.cli", *args]  # the image's ENTRYPOINT is rths


def healthy(svc: dict, services: list[str], cwd: Path, timeout_s: float = 60) -> None:
    test = svc["healthcheck"]["test"]
    assert test[0] == "CMD"
    cmd = native(test[1:], services)
    t_end = time.monotonic() + timeout_s
    while True:
        r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=60)
        if r.returncode == 0:
            return
        assert time.monotonic() < t_end, f"healthcheck {cmd} never passed: {r.stderr}"
        time.sleep(0.5)


def test_compose_file_runs_natively(tmp_path):
    spec = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    svcs = spec["services"]
    names = list(svcs)
    assert set(names) == {"certs", "router", "recorder", "actuator", "table", "master"}
    # what the compose file promises besides the commands
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and "runs" in ignored
    for name in ("recorder", "actuator", "table", "master"):
        assert "./runs:/app/runs" in svcs[name]["volumes"]
        assert any(v.endswith(":/app/records:ro") for v in svcs[name]["volumes"])
    for name in ("router", "recorder", "actuator", "table"):
        assert "healthcheck" in svcs[name], name
        assert "certs:/app/certs:ro" in svcs[name]["volumes"], name  # secure by default
    assert svcs["router"]["depends_on"] == {
        "certs": {"condition": "service_completed_successfully"}}
    assert all(c == {"condition": "service_healthy"}
               for c in svcs["master"]["depends_on"].values())
    # the container's /app is the repository; the runs folder is this test's
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    env_extra = {"PYTHONPATH": str(ROOT), **ENV}
    os.environ.update(env_extra)
    p = NodeProcs(tmp_path)
    try:
        def start(name: str) -> None:
            p.start(name, native(svcs[name]["command"], names), cwd=tmp_path)

        for _ in range(2):  # the lab's certificates; a second `up` keeps them (--exist-ok)
            start("certs")
            assert p.wait("certs", 60) == 0, p.log("certs")
        assert (tmp_path / "certs" / "router.key").is_file()
        start("router")
        healthy(svcs["router"], names, tmp_path)
        for name in ("recorder", "actuator", "table"):
            start(name)
        for name in ("recorder", "actuator", "table"):
            healthy(svcs[name], names, tmp_path)
        start("master")
        # completed: valid (0) or, realtime on a shared VM, judged invalid (4: the verdict)
        assert p.wait("master", 120) in (0, EXIT_INVALID), p.log("master")
        run_id = json.loads((tmp_path / "runs" / "compose" / "summary.json").read_text())["run_id"]
        wait_for_file(tmp_path / "runs" / "compose" / f"{run_id}.stats.json")
        for name in ("recorder", "actuator", "table", "router"):
            assert p.terminate(name, 20) == 0, p.log(name)
    finally:
        p.close()
        for k in env_extra:
            os.environ.pop(k, None)
    s = json.loads((tmp_path / "runs" / "compose" / "summary.json").read_text())
    assert s["status"] == "completed" and s["pace"] == "realtime" and s["steps"] == 4000
    st = json.loads((tmp_path / "runs" / "compose" / f"{s['run_id']}.stats.json").read_text())
    assert st["lost"] == 0 and st["end"] == "end"
    log = p.log("master")
    assert "waiting for actuator, table, recorder" in log and "completed" in log
    assert s["insecure_nodes"] == [] and s["rejected_status"] == 0  # mutual TLS throughout
