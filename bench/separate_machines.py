"""The README's separate-machines commands, N tests in a row, at the default settings.

    .venv/bin/python -m bench.separate_machines [--runs 10] [--duration-s S]

Exactly the README's peer-to-peer recipe, with every "machine" on this host's loopback: the
lab's certificates (``rths certs init`` with ``--host NODE=127.0.0.1``), the daemons ``rths
node actuator|table CONFIG`` and ``rths node recorder CONFIG --out-dir``, then ``rths master
CONFIG --pace realtime`` once per test (the daemons serve one test after another). Config: the
paper's El Centro 20 % + AMD example with only the network set (endpoints, ``tls_dir``); the
timing and safety settings are the defaults. Prints one line per test (status, misses, late
targets held, recording confirmed) and how many completed; exit 1 if fewer than 9 in 10 did.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rths.orchestrate import free_ports

ROOT = Path(__file__).resolve().parent.parent
RTHS = [sys.executable, "-m", "rths.cli"]
CONFIG = ROOT / "examples" / "paper" / "elcentro20_amd.toml"
NODES = ("master", "actuator", "table", "recorder")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--duration-s", type=float, default=None,
                    help="run.duration_s (default: the example's whole record)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rths-sep-") as tmp:
        tmp = Path(tmp)
        certs = tmp / "lab-certs"
        subprocess.run([*RTHS, "certs", "init", str(certs),
                        *[x for n in NODES for x in ("--host", f"{n}=127.0.0.1")]],
                       check=True, capture_output=True, text=True)
        sets = [f"network.security.tls_dir='{certs}'",
                *(f'network.endpoints.{n}="tcp/127.0.0.1:{p}"'
                  for n, p in zip(NODES, free_ports(len(NODES)), strict=True))]
        if a.duration_s:
            sets.append(f"run.duration_s={a.duration_s}")
        common = [str(CONFIG), *[x for s in sets for x in ("--set", s)]]
        logs = {}
        daemons = {}
        for node in ("actuator", "table", "recorder"):
            logs[node] = open(tmp / f"{node}.log", "w")  # noqa: SIM115
            extra = ["--out-dir", str(tmp / "lab")] if node == "recorder" else []
            daemons[node] = subprocess.Popen([*RTHS, "node", node, *common, *extra],
                                             stdout=logs[node], stderr=subprocess.STDOUT)
        results = []
        try:
            for i in range(a.runs):
                summary = tmp / f"test{i}.json"
                t0 = time.monotonic()
                p = subprocess.run([*RTHS, "master", *common, "--pace", "realtime",
                                    "--summary", str(summary), "--run-id", f"test{i}",
                                    "--no-report"],
                                   capture_output=True, text=True, timeout=600)
                wall = time.monotonic() - t0
                if not summary.exists():
                    results.append({"status": "error", "code": p.returncode})
                    print(f"[sep] test {i + 1}/{a.runs}: no summary (exit {p.returncode}): "
                          f"{p.stderr.strip().splitlines()[-1:]}", flush=True)
                    continue
                s = json.loads(summary.read_text())
                lat = s.get("latency", {})
                late = s.get("late_targets", {})
                rec = s.get("recording", {})
                results.append({"status": s["status"], "code": p.returncode,
                                "misses": lat.get("deadline_misses"), "late_targets": late,
                                "confirmed": rec.get("confirmed"), "lost": rec.get("lost"),
                                "abort_reason": s.get("abort_reason")})
                print(f"[sep] test {i + 1}/{a.runs}: {s['status']} (exit {p.returncode}, "
                      f"{wall:.0f} s), {s.get('steps')} steps, deadline misses "
                      f"{lat.get('deadline_misses')}, late targets held {late}, recording "
                      f"confirmed {rec.get('confirmed')}, lost {rec.get('lost')}"
                      + (f"; {s['abort_reason']}" if s.get("abort_reason") else ""),
                      flush=True)
        finally:
            for d in daemons.values():
                d.terminate()
            for d in daemons.values():
                try:
                    d.wait(30)
                except subprocess.TimeoutExpired:
                    d.kill()
            for f in logs.values():
                f.close()
    ok = sum(r["status"] == "completed" and r["code"] == 0 for r in results)
    print(f"[sep] completed {ok} of {a.runs} at the default settings")
    return 0 if ok * 10 >= 9 * a.runs else 1


if __name__ == "__main__":
    sys.exit(main())
