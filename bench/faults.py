"""``make faults``: the fault matrix, every row measured over several runs, at rest and under load.

    .venv/bin/python -m bench.faults [--runs 5] [--conditions load1,hog] [--all] [--update-docs]

Every row of the fault matrix is a test marked ``fault`` (real processes, real Zenoh, network
namespaces where a link is cut); ``make test`` runs them all on every change. The rows whose
figures depend on the load (detection and safing times, waits, what a backlog leaves) are also
marked ``timing``: this runs those (``pytest -m "fault and timing"``; ``--all``: every fault
row) ``--runs`` times in each condition:

* ``load1``: nothing else on the machine but the test (load average about 1);
* ``hog``: the same with a parallel CPU hog (one process spinning on a core for the whole run).

Each fault test reports what it measured through the ``figure`` fixture (``tests/conftest.py``)
into a JSON-lines file. This prints, per row and figure, the median and the worst case over the
runs (worst = max or min, as the test declares), and per test how many runs passed; writes
``bench/faults.json``; with ``--update-docs`` rewrites the table between the markers in
``docs/faults.md``, so the document shows exactly what the command printed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "faults.md"
BEGIN, END = "<!-- fault-matrix:begin -->", "<!-- fault-matrix:end -->"
CONDITIONS = {"load1": "load 1", "hog": "with a CPU hog"}


def _hog() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def run_once(figures: Path, marks: str, extra: list[str]) -> tuple[dict[str, str], float]:
    """One pass of ``pytest -m MARKS``: outcome per test id, wall time [s]."""
    junit = figures.with_suffix(".xml")
    env = dict(os.environ, RTHS_FAULT_FIGURES=str(figures))
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-m", marks, "-p", "no:cacheprovider",
                    f"--junitxml={junit}", *extra], cwd=ROOT, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    outcomes: dict[str, str] = {}
    if junit.exists():
        for case in ET.parse(junit).getroot().iter("testcase"):
            name = f"{case.get('classname')}::{case.get('name')}"
            kinds = {child.tag for child in case}
            outcomes[name] = ("failed" if kinds & {"failure", "error"} else
                              "skipped" if "skipped" in kinds else "passed")
        junit.unlink()
    return outcomes, wall


def aggregate(rows: list[dict]) -> dict[tuple[str, str], dict]:
    by: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        by[(r["row"], r["name"])].append(r)
    out = {}
    for key, rs in by.items():
        vals = [r["value"] for r in rs]
        worst = max(vals) if rs[0]["worse"] == "high" else min(vals)
        out[key] = {"n": len(vals), "median": median(vals), "worst": worst,
                    "unit": rs[0]["unit"], "worse": rs[0]["worse"]}
    return out


def _fmt(v: float) -> str:
    return f"{v:.0f}" if abs(v) >= 100 or v == int(v) else f"{v:.3g}"


def table(results: dict) -> str:
    """Markdown: one line per (row, figure), median / worst per condition."""
    conds = list(results["conditions"])
    head = "| row | figure | " + " | ".join(
        f"{CONDITIONS[c]}: median (worst), n" for c in conds) + " |"
    lines = [head, "|---|---|" + "---|" * len(conds)]
    figs = {c: {(f["row"], f["name"]): f for f in results["conditions"][c]["figures"]}
            for c in conds}
    for row, name in sorted({k for c in conds for k in figs[c]}):
        cells = []
        for c in conds:
            f = figs[c].get((row, name))
            cells.append("–" if f is None else
                         f"{_fmt(f['median'])} ({_fmt(f['worst'])}) {f['unit']}, {f['n']}")
        lines.append(f"| {row} | {name} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("| test | " + " | ".join(f"{CONDITIONS[c]}: passed" for c in conds) + " |")
    lines.append("|---|" + "---|" * len(conds))
    tests = sorted({t for c in conds for t in results["conditions"][c]["tests"]})
    for t in tests:
        cells = []
        for c in conds:
            o = results["conditions"][c]["tests"].get(t, {})
            cells.append(f"{o.get('passed', 0)} of {o.get('runs', 0)}")
        lines.append(f"| `{t}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def update_docs(text: str) -> None:
    doc = DOC.read_text()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"{DOC} has no {BEGIN} ... {END} markers")
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    DOC.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="passes per condition (default 5)")
    ap.add_argument("--conditions", default="load1,hog",
                    help=f"comma-separated, of {', '.join(CONDITIONS)}")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "faults.json")
    ap.add_argument("--all", action="store_true",
                    help="every fault row, not only those marked timing")
    ap.add_argument("--update-docs", action="store_true",
                    help=f"rewrite the table between the markers in {DOC.relative_to(ROOT)}")
    ap.add_argument("pytest_args", nargs="*", help="extra pytest arguments (e.g. -k dead_node)")
    a = ap.parse_args(argv)
    conds = [c.strip() for c in a.conditions.split(",") if c.strip()]
    bad = [c for c in conds if c not in CONDITIONS]
    if bad or a.runs < 1:
        ap.error(f"unknown condition {bad} (known: {', '.join(CONDITIONS)})" if bad
                 else "--runs must be >= 1")
    marks = "fault" if a.all else "fault and timing"
    results: dict = {"runs": a.runs, "marks": marks, "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                     "host_cpus": os.cpu_count(), "conditions": {}}
    with tempfile.TemporaryDirectory(prefix="rths-faults-") as tmp:
        for c in conds:
            rows: list[dict] = []
            tests: dict[str, dict] = defaultdict(lambda: {"runs": 0, "passed": 0})
            hog = _hog() if c == "hog" else None
            try:
                for i in range(a.runs):
                    figs = Path(tmp) / f"{c}-{i}.jsonl"
                    outcomes, wall = run_once(figs, marks, a.pytest_args)
                    for t, o in outcomes.items():
                        if o == "skipped":
                            continue
                        tests[t]["runs"] += 1
                        tests[t]["passed"] += o == "passed"
                    if figs.exists():
                        rows += [json.loads(line) for line in figs.read_text().splitlines()]
                    n_fail = sum(o == "failed" for o in outcomes.values())
                    print(f"[faults] {CONDITIONS[c]}, run {i + 1}/{a.runs}: "
                          f"{sum(o == 'passed' for o in outcomes.values())} passed, "
                          f"{n_fail} failed ({wall:.0f} s)", flush=True)
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
            agg = aggregate(rows)
            results["conditions"][c] = {
                "figures": [{"row": r, "name": n, **v} for (r, n), v in agg.items()],
                "tests": dict(tests)}
    text = (f"`pytest -m \"{marks}\"`, {a.runs} runs per condition, "
            f"{results['started']}, {results['host_cpus']} CPUs.\n\n" + table(results))
    print(text)
    a.out.write_text(json.dumps(results, indent=2))
    print(f"[faults] wrote {a.out}")
    if a.update_docs:
        update_docs(text)
        print(f"[faults] updated {DOC}")
    failed = any(o["passed"] < o["runs"] for c in results["conditions"].values()
                 for o in c["tests"].values())
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
