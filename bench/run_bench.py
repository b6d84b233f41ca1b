"""``make bench``: the runtime's timing against the bare Zenoh floor, measured in the same run.

    .venv/bin/python -m bench.run_bench [--quick] [--out bench/results.json] [--rates 500,1000]

1. bare zenoh-python ping-pong (``bench.pingpong``: two processes, Target/Feedback-sized
   payloads, blocking ``recv()``, sleep-then-short-spin pacing) at each rate; half of it runs
   just before and half just after the step loop at that rate, pooled, so slow drifts of this
   noisy VM's load hit both alike; the same with two pongers (the *fan-out*, the floor of the
   master + two slaves topology, issue 22's), over plain TCP and over mutual TLS with access
   control (the loop runs with the run's TLS, ``rths run``'s default: the like-for-like floor);
2. the real step loop (``rths.orchestrate.run_distributed``: master, both emulated slaves and the
   recorder as four processes) in realtime for ``--loop-s`` (30 s) per rate: RTT p50/p99/p99.9/
   max (the step's slower exchange), per-slave RTT / processing / one-way estimates, step-period
   jitter (from the recorded states), deadline misses, overruns, recorder losses;
3. afap throughput: steps per second of the whole El Centro run vs. bare round trips per second
   (each floor half before and half after the run, as the paced ones);
4. the cost of security: the bare ping-pong at 500 Hz over mutual TLS with the project's access
   control against plain TCP, alternating (tcp, tls, tcp, tls; 4 s each);
5. codec encode+decode time per message; pure numerical steps per second (``rths.simulation``);
6. the start-up cost of ``rths run``'s per-run certificates (``--startup-only`` runs just it);
7. the delay-tolerant coupling against lockstep on loopback, realtime and afap, and the
   per-step cost of each end (``bench.distant_bench``, alone: ``python -m bench.distant_bench``);
8. with rths[opensees]: the OpenSees model's part of a step, p50/p99, and the largest frame
   that holds 500 Hz (``bench.opensees_bench``, alone: ``python -m bench.opensees_bench``).
9. the sweep engine: cases/s on 1, 2 and 4 local Dask workers and its overhead per case
   against a bare loop (target <= 5 %; ``bench.sweep_bench``, alone: ``python -m
   bench.sweep_bench``).
10. CPU per step of every node process (user + sys, marginal between two afap runs of
   different length) against the bare fan-out's CPU per round trip measured the same way,
   over TCP and over TLS (target <= 1.5x, issue 22; three measurements, the median's shown),
   and a py-spy profile of each node (``bench.cpu_bench``,
   alone: ``python -m bench.cpu_bench``; ``bench/profile_<node>.txt``).
11. the per-step Python path of each node back to back and after a step's sleep, in process
   (no target: why the realtime round trip stays above the bare fan-out's on a shared VM;
   ``bench.cold_path``, alone: ``python -m bench.cold_path``).

Targets (issue 3), as ratios to the bare run: miss rate <= 2x the bare late rate (same
criterion: RTT > deadline_fraction * dt, per exchange), p99 <= 1.5x, p50 <= 1.5x; afap >= 0.6x
bare round trips per second; issue 22's: p50 <= 1.3x, p99 <= 1.5x the fan-out, misses <= 2x
its late rate, afap >= 0.6x its round trips, each against the TCP and the TLS fan-out;
a check against a floor whose two halves disagree (``floor_moved``: p50 by > 1.5x, p99 by
> 2x, a late rate over 1 % by > 5x) is not passed ("FLOOR MOVED": a slow phase of the VM in
one half; a stalled floor must not make the loop look good); codec < 10 us per message; the
delay-tolerant section's own (``bench.distant_bench.evaluate``). Writes ``bench/results.json``
and prints a table. ``--quick``: a one-minute smoke version (short runs; the figures are
indicative only).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def _cpu_busy() -> tuple[int, int]:
    """(busy, total) jiffies of the whole machine, from /proc/stat."""
    try:
        f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except OSError:
        return 0, 0
    idle = f[3] + f[4]
    return sum(f) - idle, sum(f)


class CpuMeter:
    """Machine CPU use over a phase (all processes, ours included), and steal time."""

    def __enter__(self) -> CpuMeter:
        self.b0, self.t0 = _cpu_busy()
        return self

    def __exit__(self, *exc: object) -> None:
        b1, t1 = _cpu_busy()
        self.busy_frac = (b1 - self.b0) / (t1 - self.t0) if t1 > self.t0 else 0.0


def free_port() -> int:
    from rths.orchestrate import free_ports
    return free_ports(1)[0]


def bare(rate: float, duration: float, tag: str, prefix: list[str] | None = None,
         responders: int = 1, tls_dir: str = "", lowlatency: bool = False) -> dict:
    """One bare ping-pong run: one pinger and ``responders`` ponger processes (2: the fan-out
    floor of the master + two slaves topology); returns the pinger's JSON. ``tls_dir``: over
    mutual TLS with access control (certificates of ``rths certs init``); ``lowlatency``: over
    Zenoh's low-latency transport (as the nodes' ``network.lowlatency``)."""
    from rths.orchestrate import free_ports
    eps = [f"tcp/127.0.0.1:{p}" for p in free_ports(responders)]
    pre = prefix or []
    tls = (["--tls-dir", tls_dir] if tls_dir else []) + (["--lowlatency"] if lowlatency else [])
    names = ("actuator", "table", "s3", "s4")
    pongs = [subprocess.Popen([*pre, PY, "-m", "bench.pingpong", "--role", "pong", "--id", tag,
                               "--name", names[i], "--listen", ep, *tls], cwd=ROOT,
                              stdout=subprocess.PIPE, text=True) for i, ep in enumerate(eps)]
    try:
        for pong in pongs:
            assert pong.stdout is not None
            pong.stdout.readline()  # "ready"
        connect = [a for ep in eps for a in ("--connect", ep)]
        with CpuMeter() as cpu:
            out = subprocess.run([*pre, PY, "-m", "bench.pingpong", "--role", "ping", "--id", tag,
                                  *connect, "--responders", str(responders), "--rate", str(rate),
                                  "--duration", str(duration), *tls], cwd=ROOT,
                                 capture_output=True, text=True, timeout=duration * 3 + 60,
                                 check=True)
        res = json.loads(out.stdout.strip().splitlines()[-1])
        res["cpu_busy_frac"] = cpu.busy_frac
        return res
    finally:
        for pong in pongs:
            try:
                pong.wait(5)
            except subprocess.TimeoutExpired:
                pong.kill()


def pool_bare(a: dict, b: dict) -> dict:
    """Pool two bare runs: counts add, percentiles are averaged (same rate and length)."""
    out = {}
    for k, v in a.items():
        if k in ("rounds", "overruns"):
            out[k] = a[k] + b[k]
        elif k == "rtt_max_ms" or k == "period_max_dev_ms":
            out[k] = max(a[k], b[k])
        elif isinstance(v, float):
            out[k] = (a[k] + b[k]) / 2
        else:
            out[k] = v
    out["halves"] = [a, b]
    return out


def tls_vs_tcp(rate: float, duration: float) -> dict:
    """The cost of security: the bare ping-pong at ``rate`` over plain TCP and over mutual TLS
    with access control, alternating tcp, tls, tcp, tls (``duration`` / 2 each) in one run."""
    import tempfile

    from rths.certs import init_lab
    with tempfile.TemporaryDirectory() as d:
        init_lab(Path(d))
        runs = {"tcp": [], "tls": []}
        for i in range(2):
            for kind in ("tcp", "tls"):
                runs[kind].append(bare(rate, duration / 2, f"{kind}{i}",
                                       tls_dir=d if kind == "tls" else ""))
    out = {k: pool_bare(*v) for k, v in runs.items()}
    out["p50_ratio"] = _ratio(out["tls"]["rtt_p50_ms"], out["tcp"]["rtt_p50_ms"])
    out["p99_ratio"] = _ratio(out["tls"]["rtt_p99_ms"], out["tcp"]["rtt_p99_ms"])
    return out


def startup_cost(out_dir: Path, reps: int = 3) -> dict:
    """The start-up cost of ``rths run``'s default security: the time to make a run's CA and
    certificates (``with_run_certs``: 1 CA + 4 nodes, EC P-256), and the wall time of a whole
    short afap run (0.2 s of record: process start, sessions, handshake, 100 steps, close) with
    certificates of the run (TLS) against ``--insecure``, alternating."""
    import shutil

    from rths.orchestrate import run_distributed, with_loopback_ports, with_run_certs
    cfg = with_loopback_ports(_cfg(["run.duration_s=0.2", "ground_motion.pad_s=0.1",
                                    f"run.out_dir='{out_dir}'", "run.name='startup'"]))
    certs = []
    for _ in range(10):
        t0 = time.perf_counter()
        _, d = with_run_certs(cfg)
        certs.append(time.perf_counter() - t0)
        shutil.rmtree(d)
    walls: dict[str, list[float]] = {"insecure": [], "tls": []}
    for i in range(reps):
        for kind in ("insecure", "tls"):
            t0 = time.perf_counter()
            code, s = run_distributed(cfg, pace="afap", quiet=True, insecure=kind == "insecure",
                                      run_id=f"startup-{kind}-{i}")
            walls[kind].append(time.perf_counter() - t0)
            if code != 0:
                raise RuntimeError(f"startup run {kind} {i}: {s.get('abort_reason')}")
    med = {k: float(np.median(v)) for k, v in walls.items()}
    return {"certs_ms_median": float(np.median(certs)) * 1e3,
            "certs_ms_max": float(np.max(certs)) * 1e3,
            "run_wall_s": walls, "run_wall_s_median": med,
            "tls_minus_insecure_s": med["tls"] - med["insecure"]}


def _cfg(sets: list[str]):
    from rths_core.config import load_config
    return load_config(None, sets)


def step_loop(rate: float, duration: float, out_dir: Path, max_miss: int) -> dict:
    """A realtime run of the four processes; the summary plus jitter from the recording."""
    from rths.orchestrate import run_distributed
    dt = 1.0 / rate
    cfg = _cfg([f"run.dt_s={dt}", f"run.duration_s={duration}", "run.tail_s=0",
                "ground_motion.scale=0.2", f"run.out_dir={json.dumps(str(out_dir))}",
                f"run.name=bench{int(rate)}", f"timing.max_consecutive_misses={max_miss}",
                f"safety.watchdog_steps={max_miss}"])
    with CpuMeter() as cpu:
        code, s = run_distributed(cfg, pace="realtime", quiet=True)
    lat = s.get("latency", {})
    steps = int(s.get("steps", 0))
    res = {"rate_hz": rate, "status": s.get("status"), "abort_reason": s.get("abort_reason"),
           "steps": steps, "cpu_busy_frac": cpu.busy_frac, "run_dir": s.get("run_dir"),
           "recording_lost": s.get("recording", {}).get("lost"),
           "recording_messages": s.get("recording", {}).get("messages")}
    for k in ("rtt_p50_ms", "rtt_p99_ms", "rtt_p999_ms", "rtt_max_ms", "deadline_misses",
              "overruns", "late_feedback", "per_slave"):
        if k in lat:
            res[k] = lat[k]
    misses = int(lat.get("deadline_misses", 0))
    res["miss_rate"] = misses / (2 * steps) if steps else 1.0  # per exchange
    res |= recorded_timing(Path(s["recording"]["path"]), dt) if s.get("recording") else {}
    return res


def recorded_timing(mcap: Path, dt: float) -> dict:
    """From the recording: step-period jitter (State t_ns: std, |period - dt| p50/p99/max),
    miss bursts (State misses_*), and per slave RTT / processing / one-way / clock offset
    (``protocol.clock.exchange_stats`` over Target t_ns, Feedback t_rx_ns / t_tx_ns and the
    State's RTT)."""
    import msgpack

    from protocol.clock import exchange_stats
    from protocol.codec import STATE_I
    from recordings.mcap_reader import read_messages
    _ST_T, _ST_RTT, _ST_MISS = STATE_I["t_ns"], STATE_I["rtt_ns"], STATE_I["misses"]
    slaves = ("actuator", "table")
    t_state: list[int] = []
    t1: dict[str, dict[int, int]] = {n: {} for n in slaves}
    t23: dict[str, dict[int, tuple[int, int]]] = {n: {} for n in slaves}
    rtt: dict[str, dict[int, int]] = {n: {} for n in slaves}
    bursts = {n: 0 for n in slaves}
    longest = {n: 0 for n in slaves}
    try:
        for m in read_messages(mcap):
            o = msgpack.unpackb(m.payload)
            node = m.topic.split("/")[2]
            if o[0] == 3:
                t_state.append(o[_ST_T])
                for j, n in enumerate(slaves):
                    rtt[n][o[2]] = o[_ST_RTT][j]
                    c = o[_ST_MISS][j]
                    longest[n] = max(longest[n], c)
                    bursts[n] += int(c == 10)
            elif o[0] == 1 and node in t1:
                t1[node][o[2]] = o[3]
            elif o[0] == 2 and node in t23:
                t23[node][o[2]] = (o[3], o[4])
    except Exception as exc:  # a damaged recording should not sink the benchmark
        return {"recording_error": str(exc)}
    out: dict = {"longest_miss_burst": longest, "bursts_of_10_misses": bursts}
    # the step's RTT (slower exchange) with a miss counted as infinitely late, so percentiles
    # compare like for like with the bare run (whose late rounds are in its percentiles)
    seqs = sorted(rtt["actuator"])
    if seqs:
        r = np.array([[rtt[n][k] for n in slaves] for k in seqs], dtype=np.float64)
        r[r < 0] = np.inf
        step = r.max(axis=1) * 1e-6
        q = np.percentile(step, [50, 99, 99.9], method="nearest")
        # None: that percentile is a miss (no answer within the deadline)
        out["rtt_with_misses"] = {f"rtt_{n}_ms": float(v) if np.isfinite(v) else None
                                  for n, v in zip(("p50", "p99", "p999"), q, strict=True)}
    if len(t_state) > 2:
        per = np.diff(np.asarray(t_state, dtype=np.int64)) * 1e-6
        out["period_jitter_ms"] = float(np.std(per))
        dev = np.abs(per - dt * 1e3)
        out["period_max_dev_ms"] = float(dev.max())
        q50, q99 = np.percentile(dev, [50, 99])
        out["period_dev_p50_ms"], out["period_dev_p99_ms"] = float(q50), float(q99)
    out["slaves"] = {}
    for n in slaves:
        seqs = [k for k, r in rtt[n].items() if r >= 0 and k in t1[n] and k in t23[n]]
        a1 = np.array([t1[n][k] for k in seqs], dtype=np.int64)
        a2 = np.array([t23[n][k][0] for k in seqs], dtype=np.int64)
        a3 = np.array([t23[n][k][1] for k in seqs], dtype=np.int64)
        a4 = a1 + np.array([rtt[n][k] for k in seqs], dtype=np.int64)
        out["slaves"][n] = exchange_stats(a1, a2, a3, a4)
    return out


def afap(out_dir: Path, duration: float | None) -> dict:
    from rths.orchestrate import run_distributed
    sets = [f"run.out_dir={json.dumps(str(out_dir))}", "run.name=benchafap"]
    if duration:
        sets.append(f"run.duration_s={duration}")
    with CpuMeter() as cpu:
        _, s = run_distributed(_cfg(sets), pace="afap", quiet=True)
    wall = s.get("wall_s", 0.0)
    return {"status": s.get("status"), "steps": s.get("steps", 0), "wall_s": wall,
            "steps_per_s": s.get("steps", 0) / wall if wall else 0.0,
            "recording_lost": s.get("recording", {}).get("lost"), "cpu_busy_frac": cpu.busy_frac}


def per_site_cost(out_dir: Path, duration: float) -> dict:
    """afap steps/s of the same building with 1, 2 and 4 actuator sites (an N-story shear
    building, one specimen per story, no table): the cost of each additional site."""
    from rths.orchestrate import run_distributed
    res = {}
    for n in (1, 2, 4):
        sets = [f"run.out_dir={json.dumps(str(out_dir))}", f"run.name=benchsites{n}",
                f"run.duration_s={duration}", 'model.kind="shear_building"',
                f"model.masses_kg={[160000.0 / n] * n}",
                f"model.story_stiffness_n_per_m={[25e6] * n}",
                'model.damping.kind="rayleigh"', "model.damping.ratios=[0.05, 0.05]",
                f"model.damping.modes={[1, 2] if n > 1 else [1, 1]}",
                "amd_control.enabled=false"]
        if n == 1:
            sets[-4:-1] = ['model.damping.kind="modal"', "model.damping.ratios=[0.05]"]
        data = {"sites": {f"s{i + 1}": {"kind": "actuator", "story": i + 1} for i in range(n)}}
        from rths_core.config import apply_overrides, validate_config
        cfg = validate_config(apply_overrides(data, sets, "<bench>"), "<bench>")
        _, s = run_distributed(cfg, pace="afap", quiet=True)
        wall = s.get("wall_s", 0.0)
        res[str(n)] = {"status": s.get("status"), "steps": s.get("steps", 0),
                       "steps_per_s": s.get("steps", 0) / wall if wall else 0.0}
    return res


def codec_bench(n: int = 50_000) -> dict:
    from protocol.codec import decode, encode_fields, encode_target
    from protocol.messages import Feedback
    fb = [123456, time.time_ns(), time.time_ns()] + [0.123456789] * 11 + [0, 0.01, 100.0]
    fid = Feedback.TYPE_ID

    def tgt() -> None:
        decode(encode_target(123456, 1765600000000000000, 0.01, 0.1, 1.0, 1000.0), 1)

    def feed() -> None:
        decode(encode_fields(fid, fb), fid)

    out = {}
    for name, f in (("target", tgt), ("feedback", feed)):
        best = float("inf")
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                f()
            best = min(best, (time.perf_counter() - t0) / n)
        out[f"{name}_us"] = best * 1e6
    return out


def numerics_bench() -> dict:
    from rths.simulation import simulate
    cfg = _cfg([])
    t0 = time.perf_counter()
    s, _ = simulate(cfg, None)
    wall = time.perf_counter() - t0
    return {"steps": s["steps"], "wall_s": wall, "steps_per_s": s["steps"] / wall}


def _nodes_lowlatency() -> bool:
    """The nodes' transport by default (``network.lowlatency``), for the like-for-like floor."""
    from rths_core.config import NetworkConfig
    return bool(NetworkConfig().lowlatency)


NODES_LOWLATENCY = _nodes_lowlatency()


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("inf") if a > 0 else 0.0


# a floor whose two halves (before and after the loop) differ by more than this moved while
# the loop ran (a slow phase of the VM in one half): a check against it is not judged
FLOOR_MOVED = {"rtt_p50_ms": 1.5, "rtt_p99_ms": 2.0, "deadline_frac": 5.0}
# afap's floors (back to back) are judged by their throughput only: the afap checks compare
# round trips per second, and a back-to-back p99 is a tail those checks do not use
AFAP_FLOOR_MOVED = {"round_trips_per_s": 1.5}
FLOOR_LATE_MIN = 0.01  # a late rate below this in both halves is steady whatever its ratio


def floor_moved(f: dict, rules: dict[str, float] = FLOOR_MOVED) -> str | None:
    """Why a pooled floor (``pool_bare``) is not one floor, or None: its halves' figures
    differ by more than ``rules`` allow (``FLOOR_MOVED``: p50, p99, the late rate only where
    one half is late more than ``FLOOR_LATE_MIN``; ``AFAP_FLOOR_MOVED``: round trips per
    second)."""
    halves = f.get("halves")
    if not halves or len(halves) != 2:
        return None
    for k, lim in rules.items():
        a, b = halves[0][k], halves[1][k]
        lo, hi = min(a, b), max(a, b)
        if k == "deadline_frac":
            if hi <= FLOOR_LATE_MIN:
                continue
            lo = max(lo, 1.0 / max(1, int(halves[0]["rounds"])))
        if lo > 0 and hi / lo > lim:
            return f"{k} {a:.4g} before the loop, {b:.4g} after"
    return None


def _against(checks: list[dict], floor: dict, name: str,
             rules: dict[str, float] = FLOOR_MOVED) -> list[dict]:
    """``checks`` against ``floor`` (``name``: which one, e.g. "500Hz fan-out"), each told
    whether that floor moved (``floor_moved`` by ``rules``: the floor and why, or None)."""
    why = floor_moved(floor, rules)
    for ch in checks:
        ch["floor_moved"] = f"{name}: {why}" if why else None
    return checks


def evaluate(r: dict) -> list[dict]:
    """The issue's targets, PASS/FAIL each; a check against a floor that moved while the loop
    ran (``floor_moved``) is not passed, whatever its ratio."""
    checks = []
    for key, loop in r["loop"].items():
        f = r["fanout"][key]
        nf = f["rounds"]
        fan_late = max(f["deadline_frac"], 1.0 / nf)
        checks += _against([
            {"target": f"{key} p50 <= 1.3x fan-out", "value": loop.get("rtt_p50_ms", 0.0),
             "bare": f["rtt_p50_ms"], "ratio": _ratio(loop.get("rtt_p50_ms", 0), f["rtt_p50_ms"]),
             "limit": 1.3},
            {"target": f"{key} p99 <= 1.5x fan-out", "value": loop.get("rtt_p99_ms", 0.0),
             "bare": f["rtt_p99_ms"], "ratio": _ratio(loop.get("rtt_p99_ms", 0), f["rtt_p99_ms"]),
             "limit": 1.5},
            {"target": f"{key} misses <= 2x fan-out late", "value": loop["miss_rate"],
             "bare": f["deadline_frac"], "ratio": _ratio(loop["miss_rate"], fan_late),
             "limit": 2.0},
        ], f, f"{key} fan-out")
        ft = r.get("fanout_tls", {}).get(key)
        if ft is not None:  # like for like: the loop runs over the run's TLS
            ft_late = max(ft["deadline_frac"], 1.0 / ft["rounds"])
            p50, p99 = loop.get("rtt_p50_ms", 0.0), loop.get("rtt_p99_ms", 0.0)
            checks += _against([
                {"target": f"{key} p50 <= 1.3x fan-out over TLS", "value": p50,
                 "bare": ft["rtt_p50_ms"], "ratio": _ratio(p50, ft["rtt_p50_ms"]), "limit": 1.3},
                {"target": f"{key} p99 <= 1.5x fan-out over TLS", "value": p99,
                 "bare": ft["rtt_p99_ms"], "ratio": _ratio(p99, ft["rtt_p99_ms"]), "limit": 1.5},
                {"target": f"{key} misses <= 2x fan-out over TLS late", "value": loop["miss_rate"],
                 "bare": ft["deadline_frac"], "ratio": _ratio(loop["miss_rate"], ft_late),
                 "limit": 2.0},
            ], ft, f"{key} fan-out over TLS")
        b = r["bare"][key]
        n = b["rounds"]
        bare_late = max(b["deadline_frac"], 1.0 / n)  # at least one in the run: no 0/0
        p99m = loop.get("rtt_with_misses", {}).get("rtt_p99_ms")
        p99m = float("inf") if p99m is None else p99m
        checks += _against([
            {"target": f"{key} miss rate <= 2x bare late", "value": loop["miss_rate"],
             "bare": b["deadline_frac"], "ratio": _ratio(loop["miss_rate"], bare_late),
             "limit": 2.0},
            {"target": f"{key} p99 <= 1.5x bare", "value": loop.get("rtt_p99_ms", 0.0),
             "bare": b["rtt_p99_ms"], "ratio": _ratio(loop.get("rtt_p99_ms", 0), b["rtt_p99_ms"]),
             "limit": 1.5},
            {"target": f"{key} p99 counting misses <= 1.5x bare", "value": p99m,
             "bare": b["rtt_p99_ms"], "ratio": _ratio(p99m, b["rtt_p99_ms"]), "limit": 1.5},
            {"target": f"{key} p50 <= 1.5x bare", "value": loop.get("rtt_p50_ms", 0.0),
             "bare": b["rtt_p50_ms"], "ratio": _ratio(loop.get("rtt_p50_ms", 0), b["rtt_p50_ms"]),
             "limit": 1.5},
        ], b, f"{key} bare ping-pong")
        checks += [
            {"target": f"{key} run completed", "value": loop["status"], "bare": "",
             "ratio": float(loop["status"] == "completed"), "limit": None},
        ]
    steps_per_s = r["afap"]["steps_per_s"]
    for key, what in (("fanout", "fan-out"), ("fanout_tls", "fan-out over TLS"),
                      ("bare", "bare")):
        f = r.get(key, {}).get("afap")
        if f is None:  # a results file without the TLS floor
            continue
        checks += _against([{"target": f"afap >= 0.6x {what} round trips/s",
                             "value": steps_per_s, "bare": f["round_trips_per_s"],
                             "ratio": _ratio(steps_per_s, f["round_trips_per_s"]),
                             "limit": 0.6}], f,
                           f"afap {'bare ping-pong' if key == 'bare' else what}",
                           AFAP_FLOOR_MOVED)
    if "console" in r:  # the console adds no more than 10 % to p99 (bench/console_bench.py)
        cw = r["console"]
        checks.append({"target": "500Hz p99 with console + bridge <= 1.1x without",
                       "value": cw["with"]["rtt_p99_ms"], "bare": cw["without"]["rtt_p99_ms"],
                       "ratio": cw["p99_ratio"] or float("inf"), "limit": 1.1})
    c = max(r["codec"]["target_us"], r["codec"]["feedback_us"])
    distant = []
    if "distant" in r:  # judged there (bench/distant_bench.py): appended as they are
        from bench.distant_bench import evaluate as evaluate_distant
        distant = evaluate_distant(r["distant"])
    checks.append({"target": "codec < 10 us/message", "value": c, "bare": "", "ratio": c,
                   "limit": 10.0})
    if "cpu" in r:  # CPU per step of all node processes (bench/cpu_bench.py, issue 22)
        from bench.cpu_bench import evaluate as evaluate_cpu
        checks += evaluate_cpu(r["cpu"])
    if "monitors" in r:  # the integrity monitors (bench/monitors_bench.py, issue 21)
        mu = r["monitors"]["step_us_per_site"]
        checks.append({"target": "monitors <= 5 us per site per step", "value": mu,
                       "bare": "", "ratio": mu, "limit": 5.0})
    for ch in checks:
        lim = ch["limit"]
        if lim is None:
            ok = ch["ratio"] == 1.0
        elif ch["target"].startswith("afap"):
            ok = ch["ratio"] >= lim
        else:
            ok = ch["ratio"] <= lim
        ch["pass"] = bool(ok) and not ch.get("floor_moved")
    return checks + distant


def _finite(x: object) -> object:
    """Strict JSON: non-finite floats (a percentile that is a miss, a ratio over 0) -> None."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def print_table(r: dict) -> None:
    from rich.console import Console
    from rich.table import Table
    c = Console(width=150)
    t = Table(title="rths bench: step loop vs bare zenoh ping-pong (same run)")
    for col in ("", "bare p50/p99/p99.9/max ms", "fan-out p50/p99/p99.9/max ms",
                "fan-out TLS p50/p99/p99.9/max ms",
                "loop p50/p99/p99.9/max ms", "bare / fan-out / TLS late",
                "loop misses", "jitter ms (bare/loop)", "overruns (b/l)"):
        t.add_column(col, justify="right")
    for key, lp in r["loop"].items():
        b = r["bare"][key]
        f = r["fanout"][key]
        ft = r.get("fanout_tls", {}).get(key)
        t.add_row(
            key,
            f"{b['rtt_p50_ms']:.3f}/{b['rtt_p99_ms']:.3f}/{b['rtt_p999_ms']:.2f}/"
            f"{b['rtt_max_ms']:.1f}",
            f"{f['rtt_p50_ms']:.3f}/{f['rtt_p99_ms']:.3f}/{f['rtt_p999_ms']:.2f}/"
            f"{f['rtt_max_ms']:.1f}",
            f"{ft['rtt_p50_ms']:.3f}/{ft['rtt_p99_ms']:.3f}/{ft['rtt_p999_ms']:.2f}/"
            f"{ft['rtt_max_ms']:.1f}" if ft else "-",
            f"{lp.get('rtt_p50_ms', 0):.3f}/{lp.get('rtt_p99_ms', 0):.3f}/"
            f"{lp.get('rtt_p999_ms', 0):.2f}/{lp.get('rtt_max_ms', 0):.1f}",
            f"{b['deadline_frac'] * 100:.2f}% / {f['deadline_frac'] * 100:.2f}% / "
            + (f"{ft['deadline_frac'] * 100:.2f}%" if ft else "-"),
            f"{lp['miss_rate'] * 100:.2f}% ({lp.get('deadline_misses', 0)}/{2 * lp['steps']})",
            f"{b['period_jitter_ms']:.3f}/{lp.get('period_jitter_ms', 0):.3f}",
            f"{b['overruns']}/{lp.get('overruns', 0)}",
        )
    c.print(t)
    for key, lp in r["loop"].items():
        for n, v in lp.get("slaves", {}).items():
            if "processing_p50_ms" not in v:
                continue
            c.print(f"  {key} {n:<8} rtt p50 {v['rtt_p50_ms']:.3f} p99 {v['rtt_p99_ms']:.3f} | "
                    f"processing p50 {v['processing_p50_ms']:.3f} | one-way up "
                    f"{v['one_way_up_p50_ms']:.3f} down {v['one_way_down_p50_ms']:.3f} | offset "
                    f"{v['clock_offset_ms']:.3f} ms | longest miss burst "
                    f"{lp.get('longest_miss_burst', {}).get(n, '?')}, bursts of 10: "
                    f"{lp.get('bursts_of_10_misses', {}).get(n, '?')}")
        c.print(f"  {key}: {lp['status']} after {lp['steps']} steps"
                + (f" ({lp['abort_reason']})" if lp.get("abort_reason") else "")
                + f"; recorder lost {lp.get('recording_lost')} of {lp.get('recording_messages')}"
                + f"; machine CPU busy {lp['cpu_busy_frac'] * 100:.0f} % (bare "
                + f"{r['bare'][key]['cpu_busy_frac'] * 100:.0f} %)")
    a, ba, fa = r["afap"], r["bare"]["afap"], r["fanout"]["afap"]
    c.print(f"afap: {a['steps_per_s']:.0f} steps/s ({a['steps']} steps, {a['status']}) vs bare "
            f"{ba['round_trips_per_s']:.0f} / fan-out {fa['round_trips_per_s']:.0f} round "
            f"trips/s; codec target "
            f"{r['codec']['target_us']:.2f} us, feedback {r['codec']['feedback_us']:.2f} us; "
            f"numerics {r['numerics']['steps_per_s']:.0f} steps/s")
    if "monitors" in r:
        from bench.monitors_bench import line as monitors_line
        c.print(monitors_line(r["monitors"]))
    if "cold" in r:  # the per-step Python back to back and after a step's sleep
        from bench.cold_path import lines as cold_lines
        for ln in cold_lines(r["cold"]):
            c.print(ln)
    ps = r.get("per_site", {})
    if ps:
        c.print("afap per site (N-story building, one actuator site per story): " + ", ".join(
            f"{n} site{'s' if n != '1' else ''} {v['steps_per_s']:.0f} steps/s ({v['status']})"
            for n, v in ps.items()))
    if "tls" in r:
        tl = r["tls"]
        t3 = Table(title="security cost: bare ping-pong 500 Hz, mutual TLS + access control vs "
                         "plain TCP (alternating, same run)")
        for col in ("link", "p50 ms", "p99 ms", "p99.9 ms", "max ms", "late > dt"):
            t3.add_column(col, justify="right")
        for k in ("tcp", "tls"):
            b = tl[k]
            t3.add_row(k, f"{b['rtt_p50_ms']:.3f}", f"{b['rtt_p99_ms']:.3f}",
                       f"{b['rtt_p999_ms']:.3f}", f"{b['rtt_max_ms']:.1f}",
                       f"{b['late_frac'] * 100:.2f}%")
        t3.add_row("tls / tcp", f"{tl['p50_ratio']:.2f}x", f"{tl['p99_ratio']:.2f}x", "", "", "")
        c.print(t3)
    if "startup" in r:
        su = r["startup"]
        c.print(f"start-up: a run's CA + certificates {su['certs_ms_median']:.1f} ms (median, max "
                f"{su['certs_ms_max']:.1f} ms); a 100-step afap rths run "
                f"{su['run_wall_s_median']['tls']:.2f} s with them vs "
                f"{su['run_wall_s_median']['insecure']:.2f} s --insecure")
    if "distant" in r:
        from bench.distant_bench import print_table as print_distant
        print_distant(r["distant"], c)
    if "cpu" in r:
        from bench.cpu_bench import print_table as print_cpu
        print_cpu(r["cpu"], c)
    if "opensees" in r:
        from bench.opensees_bench import print_table as print_opensees
        print_opensees(r["opensees"], c)
    t2 = Table(title="targets")
    for col in ("target", "value", "bare", "ratio", "limit", "result"):
        t2.add_column(col, justify="right")
    def fmt(v: object) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    for ch in r["checks"]:
        t2.add_row(ch["target"], fmt(ch["value"]), fmt(ch["bare"]), fmt(ch["ratio"]),
                   fmt(ch["limit"]), "PASS" if ch["pass"] else
                   "FLOOR MOVED" if ch.get("floor_moved") else "FAIL")
    c.print(t2)
    for why in dict.fromkeys(ch["floor_moved"] for ch in r["checks"] if ch.get("floor_moved")):
        c.print(f"  FLOOR MOVED, {why}: its checks not judged (the loop ran between the halves)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench.run_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one-minute smoke version")
    ap.add_argument("--startup-only", action="store_true",
                    help="only the start-up cost of rths run's certificates (TLS vs --insecure)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results.json")
    ap.add_argument("--rates", default="500,1000", help="comma-separated step rates [Hz]")
    ap.add_argument("--loop-s", type=float, help="realtime loop run per rate [s] (default 30)")
    ap.add_argument("--bare-s", type=float, help="bare ping-pong per rate [s] (default 20)")
    ap.add_argument("--max-miss", type=int, default=50,
                    help="timing.max_consecutive_misses and safety.watchdog_steps of the loop "
                         "runs (the defaults: 50; bursts of 10 are counted from the recording)")
    args = ap.parse_args(argv)
    os.chdir(ROOT)
    loop_s = args.loop_s or (6.0 if args.quick else 30.0)
    bare_s = args.bare_s or (4.0 if args.quick else 20.0)
    rates = [float(x) for x in args.rates.split(",") if x]
    out_dir = Path("/tmp") / f"rths-bench-{os.getpid()}"
    t_start = time.monotonic()
    if args.startup_only:
        su = startup_cost(out_dir, 2 if args.quick else 3)
        print(json.dumps(su, indent=2))
        return 0
    r: dict = {"started": time.strftime("%Y-%m-%dT%H:%M:%S"), "quick": args.quick,
               "host": {"platform": platform.platform(), "cpus": os.cpu_count(),
                        "python": sys.version.split()[0]},
               "settings": {"loop_s": loop_s, "bare_s": bare_s, "max_miss": args.max_miss,
                            "nice": os.environ.get("RTHS_NICE", ""),
                            "cpus": os.environ.get("RTHS_CPUS", "")},
               "bare": {}, "fanout": {}, "fanout_tls": {}, "loop": {}}
    # the fan-out over mutual TLS with access control and the nodes' transport too: the loop
    # runs with the run's TLS and Zenoh's low-latency transport (``rths run``'s defaults), so
    # this is its like-for-like floor; the issue's (plain TCP, Zenoh's default transport) kept
    tls_dir = tempfile.TemporaryDirectory()
    from rths.certs import init_lab
    init_lab(Path(tls_dir.name))
    # each floor: (results key, what it is, run tag's letter, bare()'s arguments)
    floors = (("bare", "bare ping-pong", "b", {}),
              ("fanout", "fan-out ping-pong (2 responders)", "f", {"responders": 2}),
              ("fanout_tls", "fan-out ping-pong over TLS (the nodes' transport)", "t",
               {"responders": 2, "tls_dir": tls_dir.name, "lowlatency": NODES_LOWLATENCY}))

    def halves(rate: float, key: str, half: str, seconds: float) -> dict[str, dict]:
        """Half of each floor's run at ``rate`` (0: back to back) for ``seconds`` (``half``:
        "a" before the loop, "b" after)."""
        out = {}
        for name, what, letter, kw in floors:
            print(f"[bench] {key}: {what} {seconds:.0f} s", file=sys.stderr, flush=True)
            out[name] = bare(rate, seconds, f"{letter}{key}{half}", **kw)
        return out

    for rate in rates:
        key = f"{int(rate)}Hz"
        before = halves(rate, key, "a", bare_s / 2)
        print(f"[bench] {key}: step loop {loop_s:.0f} s (4 processes)", file=sys.stderr,
              flush=True)
        r["loop"][key] = step_loop(rate, loop_s, out_dir, args.max_miss)
        after = halves(rate, key, "b", bare_s / 2)
        for name, *_ in floors:
            r[name][key] = pool_bare(before[name], after[name])
    print("[bench] afap: El Centro run and bare back-to-back round trips", file=sys.stderr,
          flush=True)
    # the afap floors in halves too, before and after the afap run (one run of each passed a
    # collapsed floor: 1,661 fan-out round trips/s against ~3,700 in a stall of the VM)
    half_s = 1.0 if args.quick else 2.5
    before = halves(0, "afap", "a", half_s)
    r["afap"] = afap(out_dir, 4.0 if args.quick else None)
    after = halves(0, "afap", "b", half_s)
    for name, *_ in floors:
        r[name]["afap"] = pool_bare(before[name], after[name])
    tls_dir.cleanup()
    print("[bench] afap per site: 1, 2, 4 actuator sites", file=sys.stderr, flush=True)
    r["per_site"] = per_site_cost(out_dir, 4.0 if args.quick else 10.0)
    print("[bench] CPU per step of every node process vs the bare fan-out; py-spy profiles",
          file=sys.stderr, flush=True)
    from bench.cpu_bench import cpu_cost
    # three measurements, the median's shown: one pair of runs moved 1.5x-3.6x within minutes
    r["cpu"] = cpu_cost(args.quick, out_dir, reps=1 if args.quick else 3)
    print("[bench] security: bare ping-pong over TLS + access control vs TCP", file=sys.stderr,
          flush=True)
    r["tls"] = tls_vs_tcp(500.0, 4.0 if args.quick else 16.0)
    print("[bench] console: 500 Hz runs without / with rths console + foxglove-bridge",
          file=sys.stderr, flush=True)
    from bench.console_bench import console_cost
    r["console"] = console_cost(4.0 if args.quick else 10.0, 1 if args.quick else 2,
                                puts=1000 if args.quick else 5000)
    r["startup"] = startup_cost(out_dir, 2 if args.quick else 3)
    print("[bench] delay-tolerant coupling vs lockstep, loopback (realtime, afap)",
          file=sys.stderr, flush=True)
    from bench.distant_bench import distant_cost
    r["distant"] = distant_cost(args.quick, out_dir=out_dir)
    print("[bench] sweep engine: cases/s on 1, 2, 4 local Dask workers vs a bare loop",
          file=sys.stderr, flush=True)
    from bench.sweep_bench import sweep_cost
    r["sweep"] = sweep_cost(8 if args.quick else 24, 1.0 if args.quick else 2.0)
    r["codec"] = codec_bench(10_000 if args.quick else 50_000)
    r["numerics"] = numerics_bench()
    from bench.monitors_bench import monitors_bench
    r["monitors"] = monitors_bench(5_000 if args.quick else 20_000)  # issue 21
    from bench.cold_path import cold_path
    r["cold"] = cold_path(2_000 if args.quick else 20_000, 300 if args.quick else 2_000)
    import importlib.util
    if importlib.util.find_spec("openseespy") is not None:  # rths[opensees]
        print("[bench] OpenSees model: the step cost of its part, by frame size",
              file=sys.stderr, flush=True)
        from bench.opensees_bench import opensees_cost
        r["opensees"] = opensees_cost(args.quick)
    r["checks"] = evaluate(r)
    r["wall_s"] = time.monotonic() - t_start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(_finite(r), indent=2))
    print_table(r)
    from bench.sweep_bench import print_table as print_sweep
    print_sweep(r["sweep"])
    print(f"[bench] {r['wall_s']:.0f} s; results -> {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
