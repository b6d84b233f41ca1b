"""CPU per step of every node process against the bare zenoh-python fan-out (issue 22).

    .venv/bin/python -m bench.cpu_bench [--quick] [--out FILE] [--no-profile]

1. The paper's test (master, both emulated slaves and the recorder as four processes,
   ``rths.orchestrate.run_distributed``, afap, Zenoh on loopback with the run's TLS as
   ``rths run`` and ``bench.run_bench``'s afap section) for two lengths of record
   (``run.duration_s`` = ``SHORT_S`` and ``LONG_S``: 3,000 and 8,000 steps), and the same
   ``--insecure`` (plain TCP, as the bare fan-out: the cost of TLS). Each node runs
   under ``bench.node_cpu``, which reads its user + sys CPU with ``os.wait4``. Marginal CPU
   per step, per process and in total (start-up and shut-down cancel)::

       c = (cpu_long - cpu_short) / (steps_long - steps_short)   [us / step]

2. The bare fan-out (``bench.pingpong``: one pinger, two pongers, back to back) for two
   lengths, the same way: its three processes' CPU per round trip, over plain TCP (the
   issue's floor, Zenoh's default transport) and over mutual TLS with the project's access
   control and the nodes' Zenoh transport (``--tls-dir``, ``--lowlatency`` as the nodes'
   ``network.lowlatency``: the like-for-like floor of the TLS run). 1 and 2 in turn,
   ``--reps`` times (the figures move with the VM's load: 959 to 1,893 us per step of the
   nodes within 10 minutes at a load average of 8 to 15): the measurement of the median
   ratio is shown.
3. The target: the nodes' total <= ``TARGET`` x the fan-out's total (the TLS nodes against
   the TCP fan-out, the issue's; and like for like: TLS against TLS, ``--insecure`` against
   TCP).
4. Profiles (``--no-profile``: none): one more afap run of ``PROFILE_S`` of record with
   ``py-spy record --gil`` attached to every node (it can attach here: root, ptrace
   allowed): the thread holding the GIL, the Python interpreter's time; ``--active-profile``:
   another run sampling every thread py-spy deems not idle, waits left out, which shows the
   native calls made from Python (Zenoh puts) too (``PROFILE_KINDS``, ``WAITS``); the top
   ``TOP_N`` functions by self-time of each node (the start-up's imports left out) written to
   ``bench/profile_<node>.txt``. py-spy sees Python frames only: the CPU of Zenoh's own
   (Rust) threads is in the per-thread split of each process instead. py-spy is not a
   dependency of the package: ``.venv/bin/pip install py-spy`` (``make bench`` does);
   without it the profiles are skipped, said so.

The machine is shared: the load average before and after is in the results.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from collections import Counter
from contextlib import contextmanager
from pathlib import Path

from bench.node_cpu import PYSPY_RATE_HZ

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
SHORT_S, LONG_S = 6.0, 16.0  # run.duration_s of the two node runs [s] (3,000 / 8,000 steps)
BARE_S = (2.0, 5.0)  # the two bare fan-out runs [s]
# run.duration_s of the profiled run [s]: 60 s of record, ~20-30 s afap here. 10 s gave each
# slave 70-140 samples of its GIL (it holds it ~15 % of an afap run), too few to rank functions
PROFILE_S = 60.0
TARGET = 1.5  # nodes' CPU per step <= TARGET x the fan-out's CPU per round trip
# the kinds of thread (``bench.node_cpu.by_kind``) that run Python: the rest are Zenoh's own
# runtime threads (rx, tx, net, acc, app), whose CPU no change to rths's Python can remove
PYTHON_THREADS = ("main", "unnamed")
TOP_N = 15


def _wrap(d: Path, profile: str = "") -> list[str]:
    """The ``bench.node_cpu`` prefix into ``d``; ``profile``: "active" or "gil" (py-spy)."""
    spy = ["--profile", *(["--gil"] if profile == "gil" else [])] if profile else []
    return [PY, "-m", "bench.node_cpu", str(d), *spy, "--"]


@contextmanager
def nodes_wrapped(prefix: list[str]):
    """``rths.orchestrate.run_distributed`` starts every node as ``prefix + rths node ...``
    (it builds the command from ``RTHS_CLI``, swapped here for the block)."""
    import rths.orchestrate as orch
    saved = orch.RTHS_CLI
    orch.RTHS_CLI = [*prefix, *saved]
    try:
        yield
    finally:
        orch.RTHS_CLI = saved


ORDER = ("master", "actuator", "table", "recorder", "ping", "pong-actuator", "pong-table")


def read_cpu(d: Path) -> dict[str, dict]:
    """label -> the record of ``bench.node_cpu`` of each process that ran in ``d`` (in
    ``ORDER``, then by name)."""
    out = {}
    for f in d.glob("*.json"):
        rec = json.loads(f.read_text())
        if rec["label"] in out:
            raise RuntimeError(f"two processes named {rec['label']} in {d}")
        out[rec["label"]] = rec
    rank = {n: i for i, n in enumerate(ORDER)}
    return dict(sorted(out.items(), key=lambda kv: (rank.get(kv[0], len(ORDER)), kv[0])))


def node_run(duration_s: float, out_dir: Path, profile: str = "",
             keep: Path | None = None, insecure: bool = False) -> dict:
    """One afap run of the paper's test with ``duration_s`` of record, every node wrapped
    (``profile``: py-spy on each, see ``_wrap``; its raw files and logs are left in ``keep``;
    ``insecure``: plain TCP instead of the run's TLS)."""
    from bench.run_bench import _cfg
    from rths.orchestrate import run_distributed
    cfg = _cfg([f"run.out_dir={json.dumps(str(out_dir))}", "run.name=benchcpu",
                f"run.duration_s={duration_s}"])
    with tempfile.TemporaryDirectory() as tmp:
        d = keep or Path(tmp)
        with nodes_wrapped(_wrap(d, profile)):
            _, s = run_distributed(cfg, pace="afap", quiet=True, insecure=insecure)
        if s.get("status") != "completed":
            raise RuntimeError(f"cpu bench run of {duration_s} s: {s.get('status')} "
                               f"({s.get('abort_reason')})")
        return {"steps": int(s["steps"]), "wall_s": s.get("wall_s", 0.0), "procs": read_cpu(d)}


def bare_run(duration_s: float, tls_dir: str = "") -> dict:
    """The bare fan-out (one pinger, two pongers) back to back for ``duration_s``; over mutual
    TLS with the certificates in ``tls_dir`` if given."""
    from bench.run_bench import NODES_LOWLATENCY, bare
    with tempfile.TemporaryDirectory() as tmp:
        res = bare(0, duration_s, f"cpu{'t' if tls_dir else ''}{int(duration_s * 10)}",
                   prefix=_wrap(Path(tmp)), responders=2, tls_dir=tls_dir,
                   lowlatency=bool(tls_dir) and NODES_LOWLATENCY)
        return {"steps": int(res["rounds"]), "wall_s": res["wall_s"], "procs": read_cpu(Path(tmp))}


def marginal(short: dict, long: dict) -> dict:
    """CPU per step [us] of each process and in total between two runs, and per kind of
    thread (the last is from 0.25 s samples: indicative)."""
    n = long["steps"] - short["steps"]
    if n <= 0:
        raise RuntimeError(f"the long run has no more steps than the short: {long['steps']} "
                           f"vs {short['steps']}")
    if set(long["procs"]) != set(short["procs"]):
        raise RuntimeError(f"not the same processes in both runs: {sorted(short['procs'])} vs "
                           f"{sorted(long['procs'])}")
    per = {}
    for name, lp in long["procs"].items():
        sp = short["procs"][name]
        kinds = set(lp["threads"]) | set(sp["threads"])
        threads = dict(sorted(
            ((k, 1e6 * (lp["threads"].get(k, 0.0) - sp["threads"].get(k, 0.0)) / n)
             for k in kinds), key=lambda kv: -kv[1]))
        per[name] = {
            "us_per_step": 1e6 * (lp["cpu_s"] - sp["cpu_s"]) / n,
            "user_us_per_step": 1e6 * (lp["user_s"] - sp["user_s"]) / n,
            "sys_us_per_step": 1e6 * (lp["sys_s"] - sp["sys_s"]) / n,
            "threads_us_per_step": threads,
            "zenoh_us_per_step": sum(v for k, v in threads.items() if k not in PYTHON_THREADS),
            "cpu_s": [sp["cpu_s"], lp["cpu_s"]]}
    return {"steps": [short["steps"], long["steps"]], "wall_s": [short["wall_s"], long["wall_s"]],
            "per_process": per, "total_us_per_step": sum(p["us_per_step"] for p in per.values()),
            "zenoh_us_per_step": sum(p["zenoh_us_per_step"] for p in per.values())}


STARTUP_FRAME = "importlib._bootstrap"  # a sample under an import: the node's start-up
# leaves of an "active" sample that are waits (a blocked recv, a condition, a thread's join,
# a native thread target): py-spy counts them busy when the thread is runnable (this VM)
WAITS = ("_ZChannel.recv ", "Condition.wait ", "Thread.run ", "Thread._wait_for_tstate_lock ")


def top_self(raw: Path, n: int = TOP_N, waits: tuple[str, ...] = ()) -> dict:
    """The ``n`` functions with the most self-time (leaf samples) in a py-spy raw file (lines
    ``frame;frame;...;leaf count``), with their inclusive share; samples under an import (the
    start-up) and those whose leaf starts with one of ``waits`` left out, counted apart."""
    own: Counter[str] = Counter()
    incl: Counter[str] = Counter()
    total = startup = waiting = 0
    for line in raw.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack or not count.isdigit():
            continue
        c = int(count)
        frames = stack.split(";")
        if STARTUP_FRAME in stack:
            startup += c
            continue
        if frames[-1].startswith(waits):
            waiting += c
            continue
        own[frames[-1]] += c
        for f in set(frames):
            incl[f] += c
        total += c
    top = [{"function": f, "self_pct": 100 * c / total, "inclusive_pct": 100 * incl[f] / total}
           for f, c in own.most_common(n)] if total else []
    return {"samples": total, "startup_samples": startup, "wait_samples": waiting, "top": top}


PROFILE_KINDS = {"gil": "only the thread holding the GIL: where the Python interpreter's time "
                        "goes (a native call that releases the GIL, e.g. a Zenoh put, is not "
                        "in it)",
                 "active": "every thread py-spy deems not idle, waits left out (leaves "
                           f"{', '.join(w.strip() for w in WAITS)}): with the native calls "
                           "made from Python (Zenoh puts) but also threads waiting for a core"}


def profile_nodes(out_dir: Path, duration_s: float, dest: Path,
                  kinds: tuple[str, ...] = ("gil",)) -> dict:
    """py-spy on every node, one afap run per kind (of ``PROFILE_KINDS``); the top functions
    of each node into ``dest/profile_<node>.txt`` (its raw files in ``out_dir``). On a loaded
    VM py-spy falls behind (said in the file and the table: fewer samples). In the
    "active" ones of this VM 90 % and more of a node's samples were waits
    (``_ZChannel.recv`` 60-68 %, ``Condition.wait``, ``Thread.run``): left out."""
    if not (shutil.which("py-spy") or Path(PY).with_name("py-spy").exists()):
        return {"skipped": "py-spy is not installed (.venv/bin/pip install py-spy)"}
    out: dict = {"rate_hz": PYSPY_RATE_HZ, "duration_s": duration_s, "nodes": {}}
    for kind in kinds:
        keep = out_dir / f"profile-{kind}"
        keep.mkdir(parents=True, exist_ok=True)
        run = node_run(duration_s, out_dir, profile=kind, keep=keep)
        out[f"steps_{kind}"] = run["steps"]
        for name in run["procs"]:
            raw = keep / f"{name}.raw"
            node = out["nodes"].setdefault(name, {})
            if not raw.exists():
                log = keep / f"{name}.pyspy.log"
                node[kind] = {"error": log.read_text()[-500:] if log.exists() else
                              "py-spy wrote nothing"}
            else:
                node[kind] = top_self(raw, waits=WAITS if kind == "active" else ()) | {
                    "raw": str(raw)}
                log = keep / f"{name}.pyspy.log"
                behind = [ln.strip() for ln in log.read_text().splitlines()
                          if "behind in sampling" in ln] if log.exists() else []
                if behind:  # the samples are fewer than the rate says: said with them
                    node[kind]["warning"] = behind[-1]
    for name, node in out["nodes"].items():
        f = dest / f"profile_{name}.txt"
        lines = [f"py-spy record, attached, {PYSPY_RATE_HZ} Hz, to node {name} of afap runs of "
                 f"{duration_s:g} s of record; top {TOP_N} functions by self-time, samples "
                 "under an import (start-up) left out"]
        for kind, p in node.items():
            lines += ["", f"[{kind}] {PROFILE_KINDS[kind]}"]
            if "error" in p:
                lines.append(f"py-spy failed: {p['error']}")
                continue
            lines += [f"{p['samples']} samples (+{p['startup_samples']} in start-up, "
                      f"+{p['wait_samples']} waits); raw: {p['raw']}",
                      *([p["warning"]] if "warning" in p else []),
                      f"{'self %':>7} {'incl %':>7}  function"]
            lines += [f"{t['self_pct']:7.1f} {t['inclusive_pct']:7.1f}  {t['function']}"
                      for t in p["top"]]
        f.write_text("\n".join(lines) + "\n")
        node["file"] = str(f)
    return out


def one_rep(short_s: float, long_s: float, bare_s: tuple[float, float], out_dir: Path,
            tls_dir: str) -> dict:
    """One measurement: the fan-out, the nodes with TLS, the fan-out over TLS (certificates in
    ``tls_dir``), the nodes --insecure (each a pair of runs, in turn, so a drift of the VM's
    load hits them alike); totals and ratios."""
    bare = marginal(*(bare_run(s) for s in bare_s))
    nodes = marginal(node_run(short_s, out_dir), node_run(long_s, out_dir))
    bare_tls = marginal(*(bare_run(s, tls_dir) for s in bare_s))
    plain = marginal(*(node_run(d, out_dir, insecure=True) for d in (short_s, long_s)))
    b = bare["total_us_per_step"]
    return {"nodes": nodes, "nodes_insecure": plain, "fanout": bare, "fanout_tls": bare_tls,
            "ratio": nodes["total_us_per_step"] / b,
            "ratio_tls": nodes["total_us_per_step"] / bare_tls["total_us_per_step"],
            "ratio_insecure": plain["total_us_per_step"] / b,
            "load_avg_1m": round(os.getloadavg()[0], 2)}


def cpu_cost(quick: bool = False, out_dir: Path | None = None,
             profile: tuple[str, ...] = ("gil",), reps: int = 1) -> dict:
    """Sections 1-4 of the module's docstring; ``quick``: shorter runs (indicative);
    ``profile``: the kinds of py-spy profile (none: no profile); ``reps``: measurements, the
    one of the median ratio shown (every one's totals in ``reps``)."""
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    out_dir = out_dir or Path("/tmp") / f"rths-cpu-bench-{os.getpid()}"
    short_s, long_s = (3.0, 8.0) if quick else (SHORT_S, LONG_S)
    bare_s = tuple(s / 2 for s in BARE_S) if quick else BARE_S
    load0 = round(os.getloadavg()[0], 2)
    from rths.certs import init_lab
    with tempfile.TemporaryDirectory() as tls_dir:  # the fan-out's certificates
        init_lab(Path(tls_dir))
        runs = [one_rep(short_s, long_s, bare_s, out_dir, tls_dir) for _ in range(reps)]
    mid = sorted(runs, key=lambda x: x["ratio"])[(reps - 1) // 2]
    r = {**mid, "target": TARGET, "duration_s": [short_s, long_s],
         "security": "tls (certificates of the run)",
         "reps": [{"nodes_us": x["nodes"]["total_us_per_step"],
                   "insecure_us": x["nodes_insecure"]["total_us_per_step"],
                   "fanout_us": x["fanout"]["total_us_per_step"],
                   "fanout_tls_us": x["fanout_tls"]["total_us_per_step"], "ratio": x["ratio"],
                   "ratio_tls": x["ratio_tls"], "ratio_insecure": x["ratio_insecure"],
                   "load_avg_1m": x["load_avg_1m"]}
                  for x in runs],
         "load_avg_1m": [load0]}
    if profile:
        r["profile"] = profile_nodes(out_dir, 4.0 if quick else PROFILE_S, ROOT / "bench",
                                     profile)
    r["load_avg_1m"].append(round(os.getloadavg()[0], 2))
    return r


def evaluate(r: dict) -> list[dict]:
    """The issue's check (the TLS nodes against the TCP fan-out), and like for like (against
    the fan-out over TLS; ``--insecure`` against TCP), in ``bench.run_bench``'s form."""
    lim = r["target"]

    def check(nodes: str, fanout: str, ratio: str, who: str = "", over: str = "") -> dict:
        """``r[nodes]``'s CPU per step against ``r[fanout]``'s, ``r[ratio]`` their ratio."""
        return {"target": f"{who}node CPU per step <= {lim:g}x fan-out {over}CPU per round trip",
                "value": r[nodes]["total_us_per_step"], "bare": r[fanout]["total_us_per_step"],
                "ratio": r[ratio], "limit": lim, "pass": bool(r[ratio] <= lim)}

    return [check("nodes", "fanout", "ratio"),
            *([check("nodes", "fanout_tls", "ratio_tls", over="over TLS ")]
              if "fanout_tls" in r else []),
            check("nodes_insecure", "fanout", "ratio_insecure", who="--insecure ")]


def print_table(r: dict, console=None) -> None:
    from rich.console import Console
    from rich.table import Table
    c = console or Console(width=150)
    nd, fo = r["nodes"], r["fanout"]
    t = Table(title=f"CPU per step, marginal (afap runs of {nd['steps'][0]} and {nd['steps'][1]} "
                    f"steps; fan-out {fo['steps'][0]} and {fo['steps'][1]} round trips; "
                    f"load {r['load_avg_1m'][0]} -> {r['load_avg_1m'][-1]})")
    for col in ("process", "us/step", "user", "sys", "by thread [us/step] (sampled: +-)"):
        t.add_column(col, justify="left" if col.startswith(("process", "by")) else "right")
    secs = [("", nd), ("--insecure ", r["nodes_insecure"]), ("fan-out ", fo)]
    if "fanout_tls" in r:
        secs.append(("fan-out TLS ", r["fanout_tls"]))
    for label, sec in secs:
        for name, p in sec["per_process"].items():
            th = ", ".join(f"{k} {v:.0f}" for k, v in p["threads_us_per_step"].items()
                           if abs(v) >= 0.5)
            t.add_row(f"{label}{name}", f"{p['us_per_step']:.1f}",
                      f"{p['user_us_per_step']:.1f}", f"{p['sys_us_per_step']:.1f}", th)
        t.add_row(f"{label}total", f"{sec['total_us_per_step']:.1f}", "", "", "")
    c.print(t)
    ok = "PASS" if r["ratio"] <= r["target"] else "FAIL"
    c.print(f"nodes {nd['total_us_per_step']:.0f} us/step vs bare fan-out "
            f"{fo['total_us_per_step']:.0f} us/round trip: {r['ratio']:.2f}x (target <= "
            f"{r['target']:g}x: {ok}); --insecure (plain TCP, as the fan-out) "
            f"{r['nodes_insecure']['total_us_per_step']:.0f} us/step: "
            f"{r['ratio_insecure']:.2f}x")
    if "fanout_tls" in r:
        ok = "PASS" if r["ratio_tls"] <= r["target"] else "FAIL"
        c.print(f"like for like: nodes (TLS) vs the fan-out over TLS (the nodes' transport) "
                f"{r['fanout_tls']['total_us_per_step']:.0f} us/round trip: "
                f"{r['ratio_tls']:.2f}x ({ok}); --insecure vs the TCP fan-out "
                f"{r['ratio_insecure']:.2f}x")
    b = fo["total_us_per_step"]
    if b > 0:
        zi = r["nodes_insecure"]["zenoh_us_per_step"]
        c.print(f"Zenoh's own threads (rx, tx, net, acc, app; sampled) in the nodes: "
                f"{nd['zenoh_us_per_step']:.0f} us/step = {nd['zenoh_us_per_step'] / b:.2f}x "
                f"the fan-out's whole CPU, the ratio with no Python at all (--insecure "
                f"{zi:.0f} us, {zi / b:.2f}x); in the fan-out {fo['zenoh_us_per_step']:.0f} us")
    if len(r["reps"]) > 1:
        c.print("every measurement (nodes / --insecure / fan-out / fan-out TLS us, ratio, "
                "ratio TLS, load): " + "; ".join(
                    f"{x['nodes_us']:.0f} / {x['insecure_us']:.0f} / {x['fanout_us']:.0f} / "
                    f"{x.get('fanout_tls_us', 0):.0f}, {x['ratio']:.2f}x, "
                    f"{x.get('ratio_tls', 0):.2f}x, {x['load_avg_1m']}" for x in r["reps"]))
    prof = r.get("profile", {})
    if "skipped" in prof:
        c.print(f"profiles: skipped, {prof['skipped']}")
    for name, node in prof.get("nodes", {}).items():
        for kind, p in node.items():
            if not isinstance(p, dict):
                continue
            if "error" in p:
                c.print(f"profile {name} [{kind}]: py-spy failed: {p['error']}", markup=False)
                continue
            hot = "; ".join(f"{t['function']} {t['self_pct']:.0f}%" for t in p["top"][:5])
            warn = f" ({p['warning']})" if "warning" in p else ""
            c.print(f"profile {name} [{kind}] ({p['samples']} samples{warn}): {hot}",
                    markup=False)
        c.print(f"  -> {node['file']}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="bench.cpu_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (indicative figures)")
    ap.add_argument("--no-profile", action="store_true", help="skip the py-spy profiles")
    ap.add_argument("--active-profile", action="store_true",
                    help="also the profile of every thread not idle (one more run, ~1 min)")
    ap.add_argument("--reps", type=int, default=1,
                    help="measurements (each: fan-out, nodes, nodes --insecure); the median's "
                         "table is shown")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    os.chdir(ROOT)
    kinds = () if args.no_profile else ("gil", "active") if args.active_profile else ("gil",)
    r = cpu_cost(args.quick, profile=kinds, reps=args.reps)
    print_table(r)
    if args.out:
        args.out.write_text(json.dumps(r, indent=2) + "\n")


if __name__ == "__main__":
    main()
