"""``rths sweep``: the spec and its errors, the local engine, a real Dask scheduler with two
workers on loopback (rows equal to the local engine's, a worker SIGKILLed mid-sweep), the
resumption of an interrupted sweep, the figures, and the benchmark's runs as sweep cases."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rths.sweep_api import SpecError, SweepInterrupted, sweep
from rths.sweep_spec import expand, parse_spec
from rths.sweep_table import read_table

ROOT = Path(__file__).resolve().parent.parent
BASE = str(ROOT / "examples" / "paper" / "elcentro20_amd.toml")
BIN = Path(sys.executable).parent
# 12 short cases: 3 scales x 2 AMD gains x 2 seeds, 1 s of El Centro after a 0.2 s lead-in
SPEC = {"sweep": {"name": "t", "base": BASE, "seeds": 2, "workers": 2,
                  "set": ["run.duration_s=1.0", "ground_motion.pad_s=0.2"]},
        "axes": [{"key": "ground_motion.scale", "values": [0.1, 0.25, 0.4]},
                 {"key": "amd_control.gain_n_s_per_m", "values": [6e4, 1.2e5]}]}
UNSTABLE = {"wall_s"}  # the only column that differs between two runs of a case


def rows_of(t) -> list[dict]:
    return sorted(({k: v for k, v in r.items() if k not in UNSTABLE} for r in t.to_pylist()),
                  key=lambda r: r["index"])


def quiet(msg: str) -> None:
    pass


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    res = sweep(SPEC, out=tmp_path_factory.mktemp("local"), bar=False, log=quiet)
    assert res.cases == 12 and res.ran == 12 and res.failed == 0
    return res


# ------------------------------------------------------------------------------ the spec


def test_spec_expands_grid_samples_seeds_and_plants():
    spec = parse_spec({"sweep": {"seeds": 2, "seed": 7},
                       "axes": [{"key": "a.b", "values": [1, 2, 3]},
                                {"key": "c.d", "start": 1.0, "stop": 100.0, "num": 3,
                                 "log": True}],
                       "sample": {"method": "lhs", "n": 4, "seed": 3,
                                  "ranges": {"e.f": [0.0, 1.0]}},
                       "plants": {"n": 2}})
    cases = expand(spec)
    assert len(cases) == 3 * 3 * 2 * 4 * 3
    assert cases[0]["params"]["c.d"] == 1.0 and cases[1]["params"]["plant"] == 1
    assert sorted({c["params"]["c.d"] for c in cases}) == pytest.approx([1.0, 10.0, 100.0])
    assert {c["params"]["run.seed"] for c in cases} == {7, 8}
    # Latin hypercube: one point in each quarter of the range
    e = sorted({c["params"]["e.f"] for c in cases})
    assert [int(4 * v) for v in e] == [0, 1, 2, 3]
    assert cases[0]["sets"][0] == "a.b=1" and cases[0]["sets"][-1].startswith("e.f=")


def test_spec_errors_are_clear(tmp_path):
    with pytest.raises(SpecError, match="axis x.y: give values"):
        parse_spec({"axes": [{"key": "x.y"}]})
    with pytest.raises(SpecError, match="sweep.runnr: Extra inputs"):
        parse_spec({"sweep": {"runnr": "simulate"}})
    with pytest.raises(SpecError, match="a key varied twice: run.seed"):
        parse_spec({"sweep": {"seeds": 2}, "axes": [{"key": "run.seed", "values": [1]}]})
    with pytest.raises(SpecError, match="low < high"):
        parse_spec({"sample": {"n": 2, "ranges": {"a.b": [2.0, 1.0]}}})
    # a value the config refuses names the case before anything runs
    bad = {"sweep": {"base": BASE}, "axes": [{"key": "ground_motion.scale",
                                              "values": [0.2, -1.0]}]}
    with pytest.raises(SpecError,
                       match=r"(?s)case 1 \(ground_motion.scale=-1.0\).*greater than 0"):
        sweep(bad, out=tmp_path, bar=False, log=quiet)
    with pytest.raises(SpecError, match="is not a file"):
        sweep({"sweep": {"base": str(tmp_path / "nope.toml")}}, out=tmp_path, log=quiet)
    f = tmp_path / "s.toml"
    f.write_text("[sweep\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        sweep(f, log=quiet)


# ------------------------------------------------------------------ engines, resumption


def test_local_sweep_rows(local_rows):
    rows = rows_of(local_rows.rows)
    assert [r["index"] for r in rows] == list(range(12))
    assert all(r["status"] == "completed" and r["steps"] == 500 for r in rows)
    # the rows follow their params: drift grows with the scale, the summary agrees
    for r in rows:
        assert r["scale"] == r["ground_motion.scale"] and r["amd_control"] is True
    d = {(r["ground_motion.scale"], r["amd_control.gain_n_s_per_m"], r["run.seed"]):
         r["peak_drift_m"] for r in rows}
    assert d[(0.1, 6e4, 0)] < d[(0.25, 6e4, 0)] < d[(0.4, 6e4, 0)]
    assert rows[0]["peak_drift_m.story1"] == rows[0]["peak_drift_m"] > 0
    assert local_rows.csv.is_file() and read_table(local_rows.csv).num_rows == 12
    # the verdict per case; the tracking criteria only where the site moved enough to judge
    # (scale 0.1 leaves the actuator below acceptance.min_peak_disp_m): null there, a value
    # in the bigger cases, whichever case came first to the table
    assert {r["verdict"] for r in rows} <= {"valid", "questionable", "invalid"}
    assert all(r["verdict.misses.actuator.status"] == "pass" for r in rows)
    j2 = {r["ground_motion.scale"]: r["verdict.j2.actuator.value"] for r in rows}
    assert j2[0.1] is None and j2[0.4] is not None and j2[0.4] >= 0
    assert {p.name for p in local_rows.figures} >= {"ida.png", "exceedance.png"}


def test_the_table_holds_every_rows_columns(tmp_path):
    """Rows with different columns (a criterion judged in one case only): the table has the
    union, nulls where a row has none, whichever row comes first."""
    from rths.sweep_table import ResultTable

    t = ResultTable(tmp_path)
    t.add({"case_hash": "a", "index": 0, "x": 1.0})
    t.add({"case_hash": "b", "index": 1, "x": 2.0, "only_b": "yes"})
    t.flush()
    t.add({"case_hash": "c", "index": 2, "only_c": 3})
    rows = sorted(t.compact().to_pylist(), key=lambda r: r["index"])
    assert rows == [{"case_hash": "a", "index": 0, "x": 1.0, "only_b": None, "only_c": None},
                    {"case_hash": "b", "index": 1, "x": 2.0, "only_b": "yes", "only_c": None},
                    {"case_hash": "c", "index": 2, "x": None, "only_b": None, "only_c": 3}]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster():
    """A real ``dask scheduler`` and two ``dask worker`` processes (no nanny: a killed worker
    stays dead) on loopback, explicit addresses, no dashboards."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ)
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    from dask.distributed import Client

    try:
        for i in range(2):
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", addr, "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"], env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
            workers = {v["name"]: k for k, v in c.scheduler_info()["workers"].items()}
        yield addr, procs, workers
    finally:
        for p in reversed(procs):
            p.kill()
            p.wait(timeout=20)


def _profilers(client) -> dict:
    """Per worker name, which of the statistical profiler's periodic callbacks it runs."""
    def which(dask_worker):
        return sorted(k for k in dask_worker.periodic_callbacks if k.startswith("profile"))

    info = client.scheduler_info()["workers"]
    return {info[a]["name"]: v for a, v in client.run(which).items()}


def test_scheduler_rows_equal_the_local_engines(local_rows, dask_cluster, tmp_path):
    """The rows equal the local engine's; the lab's workers' profiler is stopped by the sweep
    (they ran it before: `dask worker`'s default)."""
    addr, _, _ = dask_cluster
    from dask.distributed import Client

    with Client(addr, timeout="30s") as c:
        assert _profilers(c) == {"w0": ["profile", "profile-cycle"],
                                 "w1": ["profile", "profile-cycle"]}
        res = sweep(SPEC, scheduler=addr, out=tmp_path, bar=False, log=quiet)
        assert _profilers(c) == {"w0": [], "w1": []}
    assert res.ran == 12 and res.failed == 0
    assert rows_of(res.rows) == rows_of(local_rows.rows)


def test_the_local_engines_workers_run_no_profiler():
    """``local_cluster``'s workers start without the statistical profiler (a LocalCluster
    made without ``NO_PROFILER`` runs it: the canary)."""
    from dask.distributed import Client, LocalCluster

    from rths.sweep_engine import local_cluster

    for cluster, want in ((local_cluster(1), []),
                          (LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                        dashboard_address=None), ["profile", "profile-cycle"])):
        with cluster, Client(cluster) as c:
            assert list(_profilers(c).values()) == [want]


def test_a_worker_killed_mid_sweep(local_rows, dask_cluster, tmp_path):
    """SIGKILL worker w0 while it holds a task of cases, after it ran another: the scheduler
    gives its cases to w1 and the sweep ends with every row, each equal to the local engine's
    (short cases go several to a task: the tasks are counted, not the cases)."""
    addr, procs, workers = dask_cluster
    from dask.distributed import Client

    killed: dict = {}
    stop = threading.Event()
    with Client(addr, timeout="30s") as c:
        def killer() -> None:
            seen: set = set()  # the tasks w0 was given so far
            while not stop.is_set():
                busy = set(c.processing().get(workers["w0"], ()))
                ran = seen - busy  # given to w0 earlier, no longer there: done
                seen.update(busy)
                if busy and ran:  # mid-sweep: w0 ran a task and holds another
                    killed["held"] = list(busy)
                    procs[1].send_signal(signal.SIGKILL)
                    procs[1].wait(timeout=20)
                    return
                time.sleep(0.02)

        th = threading.Thread(target=killer, daemon=True)
        th.start()
        try:
            res = sweep(SPEC, scheduler=addr, out=tmp_path, bar=False, log=quiet)
        finally:
            stop.set()
            th.join(timeout=10)
        assert killed.get("held"), "w0 was never killed while it held a case"
        assert list(c.scheduler_info()["workers"]) == [workers["w1"]]
    assert res.ran == 12 and res.failed == 0, [r for r in res.rows if r["status"] == "error"]
    assert rows_of(res.rows) == rows_of(local_rows.rows)


def test_an_interrupted_sweep_resumes_with_the_missing_cases(local_rows, tmp_path):
    def stop_at_5(row, done, total):
        if done == 5:
            raise KeyboardInterrupt

    with pytest.raises(SweepInterrupted) as e:
        sweep(SPEC, out=tmp_path, bar=False, log=quiet, on_row=stop_at_5)
    assert (e.value.done, e.value.total) == (5, 12)
    first = read_table(tmp_path)
    assert first.num_rows == 5  # written before the interrupt went up
    logs: list[str] = []
    res = sweep(SPEC, out=tmp_path, bar=False, log=logs.append)
    assert res.ran == 7 and "12 cases, 5 with a row already, 7 to run" in logs[0]
    assert rows_of(res.rows) == rows_of(local_rows.rows)
    again = sweep(SPEC, out=tmp_path, bar=False, log=quiet, figures=False)
    assert again.ran == 0 and again.rows.num_rows == 12


def test_a_failing_case_is_a_row_with_its_error(tmp_path):
    """A record that does not exist: validation passes (the file is read on the worker), the
    run fails, its row says why; the other case completes."""
    spec = {"sweep": {"base": BASE, "workers": 1,
                      "set": ["run.duration_s=0.5", "ground_motion.pad_s=0.1"]},
            "axes": [{"key": "ground_motion.record",
                      "values": ["elcentro", str(tmp_path / "missing.csv")]}]}
    res = sweep(spec, out=tmp_path / "o", bar=False, log=quiet)
    rows = rows_of(res.rows)
    assert res.failed == 1 and [r["status"] for r in rows] == ["completed", "error"]
    assert "missing.csv" in rows[1]["error"] and rows[0]["error"] == ""


# ------------------------------------------------------------------------------ CLI, plots


def test_cli_sweep_and_report(tmp_path, local_rows):
    from rths.cli import main

    table = local_rows.table
    out = tmp_path / "fig"
    out.mkdir()
    (out / "table.parquet").write_bytes(table.read_bytes())
    assert main(["sweep", "report", str(out / "table.parquet")]) == 0
    assert (out / "ida.png").stat().st_size > 10_000
    assert main(["sweep", "report"]) == 1
    assert main(["sweep", "report", str(tmp_path / "none.parquet")]) == 1
    f = tmp_path / "bad.toml"
    f.write_text('[sweep]\nrunner = "magic"\n')
    assert main(["sweep", str(f)]) == 1


def test_tuning_map_over_two_gains(tmp_path):
    import pyarrow as pa

    from rths.sweep_plots import report

    g1, g2 = np.meshgrid([1.0, 2.0, 3.0], [0.1, 0.2])
    t = pa.Table.from_pylist([{"case_hash": str(i), "index": i, "kp": a, "ti_s": b,
                               "status": "completed", "J2": (a - 2) ** 2 + b}
                              for i, (a, b) in enumerate(zip(g1.ravel(), g2.ravel(), strict=True))])
    figs = report(t, tmp_path)
    assert [p.name for p in figs] == ["tuning_map.png"]


# ------------------------------------------------------------------ the benchmark's cases

DATA = Path(os.environ.get("RTHS_VRTHS", "/work/shared/benchmarks/vrths"))


@pytest.mark.skipif(not (DATA / "Case_1.mat").is_file(), reason=f"no benchmark files in {DATA}")
def test_benchmark_case_as_a_sweep_case_gives_todays_numbers():
    """One case of the table (sample controller, case 2, nominal + 1 perturbed plant): the
    sweep's per-plant runs equal ``rths.vrths_model.run_case`` (today's table) exactly."""
    from rths import vrths_model
    from rths.benchmark import plant_row, sweep_cases

    ref = vrths_model.run_case("sample", 2, DATA, n_perturbed=1, seed=0)
    cases = sweep_cases(["sample"], [2], 1, 0, (), str(DATA))
    rows = [plant_row(c["payload"]) for c in cases]
    for row, j in zip(rows, [ref.nominal, *ref.perturbed], strict=True):
        assert {k: row[k] for k in j.as_dict()} == j.as_dict()
        assert row["peak_force_n"] == j.peak_force_n
    assert rows[0]["J2"] != rows[1]["J2"]  # the perturbed plant is another plant
    assert len({c["case_hash"] for c in cases}) == 2



def test_the_batcher_sizes_tasks_by_the_cases_time():
    """Short cases go several to a task (a Dask task's own cost spread over them); the first go
    alone to be timed; never more than an even share of what is left; a fixed batch is kept."""
    from rths.sweep_engine import MAX_BATCH, Batcher

    cases = [{"case_hash": f"c{i}"} for i in range(100)]
    b = Batcher(cases, target_s=1.0)
    assert [len(b.take(2)) for _ in range(3)] == [1, 1, 1]  # nothing timed yet
    b.saw([{"wall_s": 0.1}, {"wall_s": 0.1}, {"wall_s": 0.0}])  # 0: an engine's error row
    assert b.size(2) == 10  # 1 s of 0.1 s cases
    got = b.take(2)
    assert [c["case_hash"] for c in got] == [f"c{i}" for i in range(3, 13)]  # in order
    b.saw([{"wall_s": 0.001}] * 100)
    assert b.size(2) == MAX_BATCH  # very short cases: capped
    b.left = b.left[-6:]
    assert b.size(2) == 3  # the tail shared out between the 2 workers
    b.saw([{"wall_s": 50.0}] * 10)
    assert b.size(1) == 1  # long cases: one to a task
    fixed = Batcher(cases, batch=4)
    assert len(fixed.take(8)) == 4
    seen = []
    rest = Batcher(cases, target_s=1.0)
    while rest.left:
        seen += rest.take(3)
        rest.saw([{"wall_s": 0.05}])
    assert seen == cases  # every case once, in order
