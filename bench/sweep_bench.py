"""The sweep engine's throughput: cases per second on 1, 2 and 4 local Dask workers, and its
overhead per case against a bare loop of the same cases in one process (target <= 5 %).

    .venv/bin/python -m bench.sweep_bench [--cases 24] [--record-s 2] [--workers 1,2,4]

Each case is a ``simulate`` run of the paper's model (``--record-s`` of El Centro after a
0.2 s lead-in). The bare loop runs ``rths.sweep_case.config_row`` back to back after one
warm-up case. Per worker count: the engine's own cluster (``rths.sweep_engine.local_cluster``)
is started and warmed (one case per worker, the imports), then the timed sweep runs through
``rths.sweep_engine.execute`` on it; the cluster's start is reported apart.

This VM's speed drifts by tens of per cent within a minute (the same bare loop: 240 to 314 ms
a case), more than the target, so the overhead per case is measured block by block
(``blocked_overhead``): 48 cases as a sweep (``execute`` on one warm worker, batched and
pipelined as every sweep is) against the same 48 back to back in this process, in turn, five
times; overhead = the median of (sweep / bare) - 1. Beside it: each case submitted alone
through the engine against the same case bare, interleaved (``interleaved_overhead``: the
round trip a sweep overlaps), the 1-worker sweep time per case against the bare loop run
before and after, and the dispatch overhead (workers x sweep time / the cases' own time on
the workers - 1). ``make bench`` runs it (``bench.run_bench``); the load average is printed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASE = str(ROOT / "examples" / "paper" / "elcentro20_amd.toml")


def cases_for(n: int, record_s: float) -> list[dict]:
    from rths.sweep_api import resolve
    from rths.sweep_spec import parse_spec

    scales = [round(0.05 + 0.35 * i / max(1, n - 1), 4) for i in range(n)]
    spec = parse_spec({"sweep": {"base": BASE, "set": [f"run.duration_s={record_s + 0.2}",
                                                       "ground_motion.pad_s=0.2"]},
                       "axes": [{"key": "ground_motion.scale", "values": scales}]})
    return resolve(spec, ROOT)


def bare_loop(cases: list[dict]) -> float:
    """Seconds per case, the cases back to back in this process (after one warm-up)."""
    from rths.sweep_case import config_row

    config_row(cases[0]["payload"])
    t0 = time.perf_counter()
    for c in cases:
        config_row(c["payload"])
    return (time.perf_counter() - t0) / len(cases)


def engine(cases: list[dict], workers: int) -> dict:

    from dask.distributed import Client

    from rths.sweep_case import config_row
    from rths.sweep_engine import execute, local_cluster

    t0 = time.perf_counter()
    cluster = local_cluster(workers)  # the engine's own (its workers' environment)
    client = Client(cluster)
    try:
        start_s = time.perf_counter() - t0
        # warm-up: one case per worker (imports, the record read)
        warm = [dict(c, case_hash=f"warm{i}{c['case_hash']}") for i, c in
                enumerate(cases[:workers])]
        execute(warm, config_row, client=client, bar=False, log=lambda m: None)
        t1 = time.perf_counter()
        run = execute(cases, config_row, client=client, bar=False, log=lambda m: None)
        dt = time.perf_counter() - t1
        assert run.failed == 0 and len(run.rows) == len(cases)
    finally:
        client.close()
        cluster.close()
    in_case = sum(r["wall_s"] for r in run.rows)  # the cases' own time on the workers
    return {"workers": workers, "cluster_start_s": round(start_s, 2), "sweep_s": round(dt, 3),
            "cases_per_s": round(len(cases) / dt, 3), "s_per_case": round(dt / len(cases), 4),
            "worker_s_per_case": round(in_case / len(cases), 4),
            "dispatch_pct": round(100 * (workers * dt / in_case - 1), 1)}


@contextlib.contextmanager
def warm_worker(case: dict):
    """A client of the engine's own 1-worker cluster, the worker and this process both warmed
    by ``case`` (imports, the record read); closed on exit."""
    from dask.distributed import Client

    from rths.sweep_case import config_row
    from rths.sweep_engine import execute, local_cluster

    cluster = local_cluster(1)
    client = Client(cluster)
    try:
        warm = [dict(case, case_hash="warm" + case["case_hash"])]
        execute(warm, config_row, client=client, bar=False, log=lambda m: None)
        config_row(case["payload"])
        yield client
    finally:
        client.close()
        cluster.close()


def interleaved_overhead(cases: list[dict], rounds: int = 1) -> dict:
    """Per case, A/B in turn: bare in this process, then the engine's task on one warm worker
    (submitted alone and waited for: no pipelining to hide the round trip). The median
    ratio - 1."""
    import statistics

    from rths.sweep_case import config_row
    from rths.sweep_engine import run_task

    ratios, bare_s, eng_s = [], [], []
    with warm_worker(cases[0]) as client:
        for k in range(rounds):
            for i, c in enumerate(cases):
                one = [dict(c, case_hash=f"ab{k}-{i}-{c['case_hash']}")]
                t0 = time.perf_counter()
                config_row(c["payload"])
                t1 = time.perf_counter()
                row = client.submit(run_task, config_row, one[0], pure=False).result()
                t2 = time.perf_counter()
                assert row["status"] == "completed", row
                bare_s.append(t1 - t0)
                eng_s.append(t2 - t1)
                ratios.append((t2 - t1) / (t1 - t0))
    return {"pairs": len(ratios), "bare_ms_median": round(1e3 * statistics.median(bare_s), 1),
            "engine_ms_median": round(1e3 * statistics.median(eng_s), 1),
            "overhead_pct_median": round(100 * (statistics.median(ratios) - 1), 1),
            "overhead_pct_quartiles": [round(100 * (q - 1), 1) for q in
                                       statistics.quantiles(ratios, n=4)[::2]]}


def blocked_overhead(cases: list[dict], rounds: int = 5) -> dict:
    """The sweep's own overhead per case as a user meets it: the cases as a sweep (pipelined,
    ``execute`` on one warm worker) against the same cases back to back in this process,
    block by block in turn (bare block, engine block, ``rounds`` times; the VM's drift is
    slower than a block). The median of (engine block / bare block) - 1."""
    import statistics

    from rths.sweep_case import config_row
    from rths.sweep_engine import execute

    ratios, bare_s, eng_s = [], [], []
    with warm_worker(cases[0]) as client:
        for k in range(rounds):
            t0 = time.perf_counter()
            for c in cases:
                config_row(c["payload"])
            t1 = time.perf_counter()
            block = [dict(c, case_hash=f"blk{k}-{c['case_hash']}") for c in cases]
            run = execute(block, config_row, client=client, bar=False, log=lambda m: None)
            t2 = time.perf_counter()
            assert run.failed == 0 and len(run.rows) == len(cases)
            bare_s.append((t1 - t0) / len(cases))
            eng_s.append((t2 - t1) / len(cases))
            ratios.append((t2 - t1) / (t1 - t0))
    return {"rounds": rounds, "cases_per_block": len(cases),
            "bare_ms_median": round(1e3 * statistics.median(bare_s), 1),
            "engine_ms_median": round(1e3 * statistics.median(eng_s), 1),
            "overhead_pct_median": round(100 * (statistics.median(ratios) - 1), 1),
            "overhead_pct_range": [round(100 * (min(ratios) - 1), 1),
                                   round(100 * (max(ratios) - 1), 1)]}


def sweep_cost(n_cases: int = 24, record_s: float = 2.0, workers=(1, 2, 4)) -> dict:
    cases = cases_for(n_cases, record_s)
    load0 = os.getloadavg()
    bare1 = bare_loop(cases)  # before and after the engine's runs: the load drifts
    runs = [engine(cases, w) for w in workers]
    bare2 = bare_loop(cases)
    bare = 0.5 * (bare1 + bare2)
    one = next((r for r in runs if r["workers"] == 1), None)
    ab = interleaved_overhead(cases)
    blk = blocked_overhead(cases_for(2 * n_cases, record_s))  # a sweep's start and end
    # (its first case's hand-out and its last row's return, ~50 ms) spread over 48 cases
    return {"interleaved": ab, "blocked": blk, "cases": n_cases, "record_s": record_s,
            "cpus": os.cpu_count(),
            "load_avg_1m": [round(load0[0], 1), round(os.getloadavg()[0], 1)],
            "bare_s_per_case": round(bare, 4), "bare_cases_per_s": round(1 / bare, 3),
            "bare_s_per_case_before_after": [round(bare1, 4), round(bare2, 4)],
            "engine": runs,
            "overhead_pct_1_worker": (round(100 * (one["s_per_case"] / bare - 1), 1)
                                      if one else None),
            "overhead_pct": blk["overhead_pct_median"], "overhead_target_pct": 5.0}


def print_table(r: dict) -> None:
    print(f"sweep engine: {r['cases']} cases of {r['record_s']:g} s of record, "
          f"{r['cpus']} CPUs, load average {r['load_avg_1m'][0]} -> {r['load_avg_1m'][1]} "
          "(loaded: the figures move with it)")
    b1, b2 = r["bare_s_per_case_before_after"]
    print(f"  bare loop           {r['bare_cases_per_s']:7.2f} cases/s  "
          f"({1e3 * r['bare_s_per_case']:.0f} ms per case; {1e3 * b1:.0f} before, "
          f"{1e3 * b2:.0f} after)")
    for e in r["engine"]:
        print(f"  {e['workers']} worker(s)         {e['cases_per_s']:7.2f} cases/s  "
              f"({1e3 * e['s_per_case']:.0f} ms per case; a case's own time on its worker "
              f"{1e3 * e['worker_s_per_case']:.0f} ms, dispatch {e['dispatch_pct']:+.1f} %; "
              f"cluster start {e['cluster_start_s']:.1f} s)")
    o = r["overhead_pct_1_worker"]
    if o is not None:
        print(f"  1-worker sweep per case vs the bare loop around it: {o:+.1f} % (the VM's "
              "drift in it)")
    ab = r["interleaved"]
    print(f"  one case submitted alone, interleaved A/B ({ab['pairs']} pairs: bare "
          f"{ab['bare_ms_median']:.0f} ms, engine {ab['engine_ms_median']:.0f} ms, medians): "
          f"{ab['overhead_pct_median']:+.1f} % (quartiles {ab['overhead_pct_quartiles'][0]:+.1f} "
          f"/ {ab['overhead_pct_quartiles'][1]:+.1f} %: the round trip, not pipelined)")
    b = r.get("blocked")
    if b:
        ok = "ok" if b["overhead_pct_median"] <= r["overhead_target_pct"] else "ABOVE TARGET"
        print(f"  overhead per case, the sweep (1 worker) against the bare loop, block by block "
              f"({b['rounds']} x {b['cases_per_block']} cases: bare {b['bare_ms_median']:.0f} "
              f"ms, engine {b['engine_ms_median']:.0f} ms, medians): "
              f"{b['overhead_pct_median']:+.1f} % (range {b['overhead_pct_range'][0]:+.1f} / "
              f"{b['overhead_pct_range'][1]:+.1f} %; target <= {r['overhead_target_pct']:g} %: "
              f"{ok})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench.sweep_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=24)
    ap.add_argument("--record-s", type=float, default=2.0)
    ap.add_argument("--workers", default="1,2,4")
    ap.add_argument("--out", type=Path, help="write the figures as JSON")
    args = ap.parse_args(argv)
    r = sweep_cost(args.cases, args.record_s, [int(w) for w in args.workers.split(",")])
    print_table(r)
    if args.out:
        args.out.write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
