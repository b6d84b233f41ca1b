"""Run one process as a child and write the CPU it used: the wrapper of ``bench.cpu_bench``.

    python -m bench.node_cpu DIR [--profile [--gil]] -- CMD ...

Writes ``DIR/<child pid>.json``: the command, its label (``label``: the node's role for
``rths node ROLE``, ``ping`` / ``pong-<name>`` for ``bench.pingpong``), its exit code, its
user and sys CPU [s] from ``os.wait4`` (exact: every thread of it, and any child it waited
for), and a split by thread (``threads``: main, unnamed ones, Zenoh's runtime threads by
name, ``by_kind``) from ``/proc/<pid>/task/*/stat`` sampled every ``SAMPLE_S`` (the last sample: the
CPU of the last fraction of a second is missing there, not in the totals). ``--profile``:
``py-spy record`` attached to the child once its Zenoh session runs (its first ``rx-`` thread:
the imports of the start-up, slowed down several-fold under py-spy, are not sampled; a node
importing later has those samples counted apart by ``bench.cpu_bench``), ``--format raw``,
idle threads left out (``--gil``: only samples of the thread holding the GIL), into
``DIR/<label>.raw``. The child's ``RTHS_PARENT_PID`` is this process
(``rths_core.process.die_with_parent``), SIGTERM / SIGINT are passed on, and this process
exits with the child's code.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

from rths_core.process import PARENT_ENV, die_with_parent

SAMPLE_S = 0.25  # period of the per-thread samples [s]
PYSPY_RATE_HZ = 200  # py-spy's samples per second (at 500 Hz four of them fell 12 s behind)
ATTACH_POLL_S = 0.05  # --profile: how often to look for the child's first Zenoh thread [s]
ZENOH_UP = "rx-"  # a Zenoh session's receive thread: the node's imports are done


def label(cmd: list[str]) -> str:
    """A short name of the command: the node's role, ``ping``, ``pong-<name>`` or the program."""
    if "node" in cmd and cmd.index("node") + 1 < len(cmd):
        return cmd[cmd.index("node") + 1]
    if "bench.pingpong" in cmd:
        role = cmd[cmd.index("--role") + 1] if "--role" in cmd else "?"
        name = cmd[cmd.index("--name") + 1] if "--name" in cmd else "actuator"
        return role if role == "ping" else f"{role}-{name}"
    return Path(cmd[0]).name


def thread_ticks(pid: int) -> dict[int, tuple[str, int]]:
    """tid -> (thread name, user + sys clock ticks) of every thread of ``pid`` now."""
    out = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            s = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:
            continue
        name = s[s.index("(") + 1:s.rindex(")")]
        f = s[s.rindex(")") + 2:].split()
        out[int(tid)] = (name, int(f[11]) + int(f[12]))  # fields 14, 15: utime, stime
    return out


def by_kind(pid: int, ticks: dict[int, tuple[str, int]]) -> dict[str, float]:
    """CPU [s] by kind of thread: ``main``, ``unnamed`` (named as the main one: Python's
    threads, e.g. a node's ``node-main``, and unnamed native ones), and the rest by name
    without its number (Zenoh's runtimes ``rx-0``, ``tx-1``, ``acc-0``, ``net-0``: ``rx``, ...)."""
    hz = os.sysconf("SC_CLK_TCK")
    main_name = ticks.get(pid, ("", 0))[0]
    out: dict[str, float] = {}
    for tid, (name, t) in ticks.items():
        kind = ("main" if tid == pid else "unnamed" if name == main_name
                else re.sub(r"[-_ ]?\d+$", "", name) or name)
        out[kind] = out.get(kind, 0.0) + t / hz
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--" not in argv or argv.index("--") < 1:
        raise SystemExit("usage: python -m bench.node_cpu DIR [--profile [--gil]] -- CMD ...")
    opts, cmd = argv[:argv.index("--")], argv[argv.index("--") + 1:]
    out_dir, profile, gil = Path(opts[0]), "--profile" in opts[1:], "--gil" in opts[1:]
    die_with_parent()  # as the node would: this process stands between it and rths run
    name = label(cmd)
    child = subprocess.Popen(cmd, env=dict(os.environ, **{PARENT_ENV: str(os.getpid())}))
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda s, _f: child.send_signal(s))
    spy: list[subprocess.Popen] = []
    log = open(out_dir / f"{name}.pyspy.log", "w") if profile else None  # noqa: SIM115

    def attach() -> None:
        exe = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
        spy.append(subprocess.Popen(
            [exe, "record", "--pid", str(child.pid), "--format", "raw", "--nolineno",
             "--rate", str(PYSPY_RATE_HZ), *(["--gil"] if gil else []),
             "-o", str(out_dir / f"{name}.raw")],
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))

    last: dict[int, tuple[str, int]] = {}
    done = threading.Event()

    def sample() -> None:
        while not done.wait(ATTACH_POLL_S if profile and not spy else SAMPLE_S):
            last.update(thread_ticks(child.pid))
            if profile and not spy and any(n.startswith(ZENOH_UP) for n, _ in last.values()):
                attach()

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, status, ru = os.wait4(child.pid, 0)  # retried after a passed-on signal (PEP 475)
    done.set()
    sampler.join()
    child.returncode = os.waitstatus_to_exitcode(status)  # reaped here, not by Popen
    for p in spy:
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
    if log is not None:
        log.close()
    (out_dir / f"{child.pid}.json").write_text(json.dumps({
        "label": name, "cmd": cmd, "pid": child.pid, "exit_code": child.returncode,
        "user_s": ru.ru_utime, "sys_s": ru.ru_stime, "cpu_s": ru.ru_utime + ru.ru_stime,
        "threads": by_kind(child.pid, last)}))
    rc = child.returncode
    if rc < 0:  # killed by a signal: end the same way, so rths run sees it as the node's
        signal.signal(-rc, signal.SIG_DFL)
        os.kill(os.getpid(), -rc)
    return rc


if __name__ == "__main__":
    sys.exit(main())
