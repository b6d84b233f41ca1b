"""The delay-tolerant coupling's cost against lockstep on loopback (a section of ``make bench``;
alone: ``python -m bench.distant_bench [--quick] [--duration S] [--reps N] [--out F.json]``).

1. **realtime over Zenoh** (four processes on loopback, ``rths.orchestrate.run_distributed``):
   the default test (El Centro x 0.2 with AMD, dt = 2 ms, ``--duration`` 15 s: 5 s at rest,
   then 10 s of the record) in lockstep and with ``link.coupling = "delay_tolerant"`` sized
   for loopback (``forward_ms`` 0.5, ``playout_ms`` 4), alternating (``--reps``): status,
   steps, overruns and misses, the master's step period's deviation from dt p50/p99/max
   (State t_ns of the recording), machine CPU use and the run's processes' CPU time,
   feedbacks recorded per step, the ``link`` section (age and return lag per site), the late
   (stale) targets, and the peak drift of each against the other;
2. **afap in process** (no network, ``rths.distant_study``): steps/s of the lockstep step core
   with the real slave loops against the delay-tolerant numerics at 0 ms delay (the master's
   ``DistantCoupling`` + one ``SlaveLink`` per site + the same loops);
3. **per-step cost** (``per_step_cost_us``): a synthetic stream through ``SlaveLink.receive`` +
   ``tick`` (the slave's end) and ``DistantCoupling`` feedback + rows + check for two sites (the
   master's end), beside the step core's own predict + correct + check [us per step];
4. **afap over Zenoh**: the delay-tolerant config runs lockstep afap (the mode is defined by a
   clock): its steps/s beside lockstep's.

Checks (``evaluate``): the delay-tolerant realtime run completes; each end's per-step cost
< 5 % of dt; >= 85 % of the steps after the slaves' 250-step warm-up answered (per site).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FORWARD_MS = 0.5   # loopback sizing of link.default
PLAYOUT_MS = 4.0
WARMUP_STEPS = 250  # the slaves' warm-up (SlaveLink.warmup): no feedback expected before
UNANSWERED_MAX = 0.15  # of the steps after the warm-up, per site (``evaluate``)
DT_LINK = ['link.coupling="delay_tolerant"', f"link.default.forward_ms={FORWARD_MS}",
           f"link.default.playout_ms={PLAYOUT_MS}"]


def _sets(duration_s: float, out_dir: Path, name: str) -> list[str]:
    return [f"run.duration_s={duration_s}", "run.tail_s=0", "ground_motion.scale=0.2",
            f"run.out_dir={json.dumps(str(out_dir))}", f"run.name={name}"]


def _pct_diff(a: float, b: float) -> float:
    """(a - b) / b [%]; inf when b is 0 and a is not."""
    return (a / b - 1.0) * 100.0 if b else (0.0 if a == b else math.inf)


def realtime_run(coupling: str, duration_s: float, out_dir: Path, tag: str) -> dict:
    """One realtime run of the four processes on loopback: the summary's figures, the step
    period's deviation from the recording, the machine's CPU use (every process) and the
    CPU time of the run's own processes (``RUSAGE_CHILDREN``: start-up included) [s]."""
    from bench.run_bench import CpuMeter, _cfg, recorded_timing
    from rths.orchestrate import run_distributed
    sets = _sets(duration_s, out_dir, f"dtbench{tag}")
    if coupling == "delay_tolerant":
        sets += DT_LINK
    cfg = _cfg(sets)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with CpuMeter() as cpu:
        _, s = run_distributed(cfg, pace="realtime", quiet=True)
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    nodes_cpu_s = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    lat = s.get("latency", {})
    steps = int(s.get("steps", 0))
    rec = s.get("recording", {})
    sent = rec.get("sent", {})
    fbs = {n: int(sent.get(f"{n}/feedback", 0)) for n in cfg.site_names()}
    res = {"coupling": coupling, "status": s.get("status"), "abort_reason": s.get("abort_reason"),
           "steps": steps, "overruns": lat.get("overruns"),
           "deadline_misses": lat.get("deadline_misses"), "cpu_busy_frac": cpu.busy_frac,
           "nodes_cpu_s": nodes_cpu_s,
           "nodes_cpu_per_sim_s": nodes_cpu_s / (steps * cfg.run.dt_s) if steps else 0.0,
           "peak_drift_m": s.get("peak_drift_m"), "late_targets": s.get("late_targets", {}),
           "feedbacks": fbs,
           "feedback_per_step": {n: v / steps if steps else 0.0 for n, v in fbs.items()},
           "recording_lost": rec.get("lost")}
    if s.get("link"):
        res["link"] = s["link"].get("sites", {})
    if rec.get("path"):
        t = recorded_timing(Path(rec["path"]), cfg.run.dt_s)
        res |= {k: t[k] for k in ("period_dev_p50_ms", "period_dev_p99_ms", "period_max_dev_ms",
                                  "period_jitter_ms", "recording_error") if k in t}
    return res


def realtime_pair(duration_s: float, out_dir: Path, reps: int = 1) -> dict:
    """Lockstep and delay-tolerant realtime runs, alternating ``reps`` times (every run under
    ``runs``; the last of each also as ``lockstep`` and ``delay_tolerant``)."""
    runs: dict[str, list[dict]] = {"lockstep": [], "delay_tolerant": []}
    for i in range(reps):
        for c in runs:
            print(f"[distant bench] realtime {c} {duration_s:g} s ({i + 1}/{reps})",
                  file=sys.stderr, flush=True)
            runs[c].append(realtime_run(c, duration_s, out_dir, f"{c[0]}{i}"))
    return {"duration_s": duration_s, "forward_ms": FORWARD_MS, "playout_ms": PLAYOUT_MS,
            "lockstep": runs["lockstep"][-1], "delay_tolerant": runs["delay_tolerant"][-1],
            "runs": runs,
            "peak_drift_diff_pct": [_pct_diff(d.get("peak_drift_m") or 0.0,
                                              ls.get("peak_drift_m") or 0.0)
                                    for ls, d in zip(runs["lockstep"], runs["delay_tolerant"],
                                                     strict=True)]}


def inprocess_afap(duration_s: float) -> dict:
    """afap in one process, no network: steps/s of lockstep (the step core + the real slave
    loops, ``run_local``) against the delay-tolerant numerics at 0 ms delay (``DistantCoupling``
    + a ``SlaveLink`` per site + the same loops, ``rths.distant_study.run_delayed``; its wall
    includes drawing the emulated link's arrival times), and the peak drift of each."""
    from bench.run_bench import _cfg
    from rths.distant_study import run_delayed
    cfg = _cfg([f"run.duration_s={duration_s}", "run.tail_s=0", "ground_motion.scale=0.2"])
    out = {}
    for key, comp in (("lockstep", "lockstep"), ("delay_tolerant", "stiffness")):
        t0 = time.perf_counter()
        r = run_delayed(cfg, 0.0, comp, jitter=0.0, loss=0.0)
        wall = time.perf_counter() - t0
        out[key] = {"status": r["status"], "steps": r["steps"], "wall_s": wall,
                    "steps_per_s": r["steps"] / wall if wall > 0 else 0.0,
                    "peak_drift_m": r["peak_drift_m"]}
    out["speed_ratio"] = (out["delay_tolerant"]["steps_per_s"] / out["lockstep"]["steps_per_s"]
                          if out["lockstep"]["steps_per_s"] else 0.0)
    out["peak_drift_diff_pct"] = _pct_diff(out["delay_tolerant"]["peak_drift_m"],
                                           out["lockstep"]["peak_drift_m"])
    return out


def per_step_cost_us(n: int = 20_000, reps: int = 3) -> dict:
    """Per-step cost [us] of each end of the delay-tolerant coupling on a synthetic stream
    (dt = 2 ms, a 2 Hz ground motion, targets 7-8 ms on the way, feedbacks 5 ms back, playout
    4 ms, 5 steps ahead): the slave's ``SlaveLink.receive`` + ``tick``, the master's
    ``DistantCoupling`` feedback (two sites) + rows + check, and the step core's own predict +
    correct + check; ``perf_counter_ns`` around each part, the mean over ``n`` steps, the best
    of ``reps`` runs (the least disturbed by the machine's other load)."""
    from bench.sine_core import sine_core
    from rths_core.config import Config
    from rths_master.core import N_FB
    from rths_master.distant import DistantCoupling
    from rths_slave.distant import SlaveLink
    if n < 100 or reps < 1:
        raise ValueError("n >= 100 steps, reps >= 1")
    cfg = Config()
    dt_ns = int(round(cfg.run.dt_s * 1e9))
    ms = 1_000_000
    pc = time.perf_counter_ns
    best = {"slave_link_us": math.inf, "master_coupling_us": math.inf, "step_core_us": math.inf}
    answered = 0
    for _ in range(reps):
        core, _ = sine_core(cfg, n + 10, force_correction=False)
        cpl = DistantCoupling(cfg, core, compensation="stiffness", max_age_steps=100)
        link = SlaveLink(cfg.run.dt_s, PLAYOUT_MS, 5, 4, warmup=10)
        out = [0.0] * 4
        fb = [0.0] * (N_FB - 1) + [0]
        slave = master = own = 0
        for _ in range(n):
            a = pc()
            seq = core.predict()
            b = pc()
            t_s = seq * dt_ns
            link.receive(seq, t_s, t_s + 7 * ms + (seq * 7919) % ms, core.targets[0])
            e = link.tick(t_s + 12 * ms, out)
            c = pc()
            if e:
                fb[0] = out[0]
                fb[3] = 1e7 * out[0]
                cpl.feedback(0, e, fb, out[0], t_s, t_s + 5 * ms)
                cpl.feedback(1, e, fb, out[3], t_s, t_s + 5 * ms)
            rows = cpl.rows()
            d = pc()
            core.correct(rows)
            core.check()
            f = pc()
            cpl.check()
            g = pc()
            slave += c - b
            master += (d - c) + (g - f)
            own += (b - a) + (f - d)
        answered = cpl.newest[0]
        for k, v in (("slave_link_us", slave), ("master_coupling_us", master),
                     ("step_core_us", own)):
            best[k] = min(best[k], v / n * 1e-3)
    dt_us = cfg.run.dt_s * 1e6
    return {**best, "steps": n, "reps": reps, "newest_seq": answered,
            "slave_frac_of_dt": best["slave_link_us"] / dt_us,
            "master_frac_of_dt": best["master_coupling_us"] / dt_us}


def zenoh_afap(duration_s: float, out_dir: Path, reps: int = 2) -> dict:
    """afap over Zenoh (four processes): the default config and the delay-tolerant one (which
    runs lockstep afap), alternating ``reps`` times; steps/s of each run and their medians."""
    from bench.run_bench import _cfg
    from rths.orchestrate import run_distributed
    out: dict = {"lockstep": {"runs": []}, "delay_tolerant_config": {"runs": []}}
    for i in range(reps):
        for key, extra in (("lockstep", []), ("delay_tolerant_config", DT_LINK)):
            print(f"[distant bench] afap over Zenoh, {key} ({i + 1}/{reps})", file=sys.stderr,
                  flush=True)
            cfg = _cfg(_sets(duration_s, out_dir, f"dtafap{key[0]}{i}") + extra)
            _, s = run_distributed(cfg, pace="afap", quiet=True)
            wall = s.get("wall_s", 0.0)
            out[key]["runs"].append({"status": s.get("status"), "steps": s.get("steps", 0),
                                     "wall_s": wall,
                                     "steps_per_s": s.get("steps", 0) / wall if wall else 0.0,
                                     "link_section": bool(s.get("link"))})
    for v in out.values():
        v["steps_per_s"] = float(np.median([x["steps_per_s"] for x in v["runs"]]))
    ls = out["lockstep"]["steps_per_s"]
    out["ratio"] = out["delay_tolerant_config"]["steps_per_s"] / ls if ls else 0.0
    return out


def distant_cost(quick: bool = False, duration_s: float | None = None,
                 out_dir: Path | None = None, reps: int = 1) -> dict:
    """The whole section (``quick``: short runs, indicative figures; ``reps``: realtime
    alternations)."""
    dur = duration_s or (7.0 if quick else 15.0)  # the first 5 s at rest (ground_motion.pad_s)
    out_dir = out_dir or Path("/tmp") / f"rths-distant-bench-{os.getpid()}"
    r: dict = {"realtime": realtime_pair(dur, out_dir, reps)}
    print("[distant bench] afap in process: lockstep vs delay-tolerant at 0 ms",
          file=sys.stderr, flush=True)
    r["inprocess_afap"] = inprocess_afap(dur)
    print("[distant bench] per-step cost of each end", file=sys.stderr, flush=True)
    r["per_step"] = per_step_cost_us(5000 if quick else 20_000, 3)
    r["zenoh_afap"] = zenoh_afap(dur, out_dir)
    return r


def evaluate(r: dict) -> list[dict]:
    """The section's checks, in ``bench.run_bench.evaluate``'s form (ratio against limit:
    None = must be 1.0, else ratio <= limit). Thresholds: 5 % of dt per end (measured 0.3-0.4 %
    each); at most 15 % of the steps after the warm-up unanswered per site: measured 0.1-0.7 %
    in runs without a stall, 3.5-7.1 % with stalls of 44-132 ms (the slave skips the ticks a
    stall swallows: never answered), against 27-31 % before the master took the answers of a
    slave ahead of its targets (the regression this catches)."""
    ps = r["per_step"]
    checks = [{"target": "delay-tolerant slave end < 5% of dt", "value": ps["slave_link_us"],
               "bare": "", "ratio": ps["slave_frac_of_dt"], "limit": 0.05},
              {"target": "delay-tolerant master end < 5% of dt",
               "value": ps["master_coupling_us"], "bare": "", "ratio": ps["master_frac_of_dt"],
               "limit": 0.05}]
    runs = r["realtime"]["runs"]["delay_tolerant"]
    for i, d in enumerate(runs):
        tag = f" #{i + 1}" if len(runs) > 1 else ""
        checks.append({"target": f"delay-tolerant realtime run{tag} completed",
                       "value": d["status"], "bare": "",
                       "ratio": float(d["status"] == "completed"), "limit": None})
        due = max(d["steps"] - WARMUP_STEPS, 1)
        for site, n in d["feedbacks"].items():
            checks.append({"target": f"delay-tolerant{tag} {site} unanswered <= 15% after "
                                     f"warm-up", "value": n, "bare": due,
                           "ratio": max(0.0, 1.0 - n / due), "limit": UNANSWERED_MAX})
    for ch in checks:
        ch["pass"] = bool(ch["ratio"] == 1.0 if ch["limit"] is None
                          else ch["ratio"] <= ch["limit"])
    return checks


def _ms(x: object) -> str:
    return f"{x:.3f}" if isinstance(x, float) else "-"


def print_table(r: dict, console=None) -> None:
    from rich.console import Console
    from rich.table import Table
    c = console or Console(width=150)
    rt = r["realtime"]
    t = Table(title=f"delay-tolerant coupling vs lockstep, loopback, realtime "
                    f"{rt['duration_s']:g} s (forward {rt['forward_ms']:g} ms, playout "
                    f"{rt['playout_ms']:g} ms)")
    for col in ("coupling", "status", "steps", "overruns / misses",
                "period dev p50/p99/max ms", "CPU machine / nodes", "feedbacks / step",
                "late targets", "peak drift mm"):
        t.add_column(col, justify="right")
    for x in (x for pair in zip(*rt["runs"].values(), strict=True) for x in pair):
        t.add_row(x["coupling"], str(x["status"]), str(x["steps"]),
                  f"{x.get('overruns')} / {x.get('deadline_misses')}",
                  f"{_ms(x.get('period_dev_p50_ms'))}/{_ms(x.get('period_dev_p99_ms'))}/"
                  f"{x.get('period_max_dev_ms', math.nan):.1f}",
                  f"{x['cpu_busy_frac'] * 100:.0f} % / {x['nodes_cpu_s']:.1f} s",
                  " ".join(f"{v:.3f}" for v in x["feedback_per_step"].values()),
                  " ".join(str(v) for v in x["late_targets"].values()),
                  f"{(x.get('peak_drift_m') or 0.0) * 1e3:.3f}")
    c.print(t)
    c.print("  peak drift delay-tolerant vs lockstep (per alternation): " + ", ".join(
        f"{v:+.2f} %" for v in rt["peak_drift_diff_pct"]))
    for i, d in enumerate(rt["runs"]["delay_tolerant"]):
        for site, v in d.get("link", {}).items():
            c.print(f"  delay-tolerant #{i + 1} {site}: age p50/p99/max {v['age_p50_ms']:.1f}/"
                    f"{v['age_p99_ms']:.1f}/{v['age_max_ms']:.1f} ms (sized for "
                    f"{v['age_assumed_max_ms']:.1f} ms), steps over it "
                    f"{v['steps_over_sizing']}, "
                    f"return lag p50 {v['return_lag_p50_ms']:.3f} p99.9 "
                    f"{v['return_lag_p999_ms']:.3f} ms")
    ip, ps, za = r["inprocess_afap"], r["per_step"], r["zenoh_afap"]
    c.print(f"  afap in process: lockstep {ip['lockstep']['steps_per_s']:.0f} steps/s, "
            f"delay-tolerant at 0 ms {ip['delay_tolerant']['steps_per_s']:.0f} steps/s "
            f"({ip['speed_ratio']:.2f}x; peak drift {ip['peak_drift_diff_pct']:+.2f} %)")
    c.print(f"  per step: slave SlaveLink.receive + tick {ps['slave_link_us']:.1f} us, master "
            f"DistantCoupling (2 sites) {ps['master_coupling_us']:.1f} us, step core "
            f"{ps['step_core_us']:.1f} us (best of {ps['reps']} x {ps['steps']} steps)")
    def each(key: str) -> str:
        return ", ".join(f"{x['steps_per_s']:.0f}" for x in za[key]["runs"])

    c.print(f"  afap over Zenoh, median steps/s: lockstep {za['lockstep']['steps_per_s']:.0f} "
            f"({each('lockstep')}), delay-tolerant config "
            f"{za['delay_tolerant_config']['steps_per_s']:.0f} ({each('delay_tolerant_config')})"
            f": {za['ratio']:.2f}x (it runs lockstep afap)")


def main(argv: list[str] | None = None) -> int:
    from bench.run_bench import _finite
    ap = argparse.ArgumentParser(prog="bench.distant_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs (indicative figures)")
    ap.add_argument("--duration", type=float, help="simulated s per run (default 15)")
    ap.add_argument("--reps", type=int, default=1, help="realtime alternations (the last "
                    "of each is reported)")
    ap.add_argument("--out", type=Path, help="write the figures and checks as JSON")
    args = ap.parse_args(argv)
    os.chdir(ROOT)
    r = distant_cost(args.quick, args.duration, reps=args.reps)
    r["checks"] = evaluate(r)
    if args.out:
        args.out.write_text(json.dumps(_finite(r), indent=2))
    print_table(r)
    for ch in r["checks"]:
        print(f"  {'PASS' if ch['pass'] else 'FAIL'} {ch['target']}: {ch['ratio']:.4g}"
              f" (limit {ch['limit']})")
    return 0 if all(ch["pass"] for ch in r["checks"]) else 1


if __name__ == "__main__":
    sys.exit(main())
