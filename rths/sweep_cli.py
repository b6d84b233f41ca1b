"""``rths sweep SPEC.toml`` (run or resume a parameter study) and ``rths sweep report TABLE``
(its figures and a summary of its rows). See docs/sweeps.md."""

from __future__ import annotations

import argparse
import sys

EXIT_OK, EXIT_BAD_INPUT, EXIT_ABORTED, EXIT_FAILED_CASES = 0, 1, 2, 3


def add_sweep_parser(sub) -> None:
    p = sub.add_parser("sweep", help="a parameter study (records, scales, seeds, gains, "
                                     "perturbed plants) on Dask; `rths sweep report TABLE`",
                       description="Run every case of SPEC (a TOML sweep spec, docs/sweeps.md) "
                       "in-process on Dask workers, rows into <out>/table.parquet and "
                       "table.csv as they arrive; rerun to finish an interrupted sweep. "
                       "`rths sweep report TABLE` draws the figures of a table. Exit codes: "
                       "0 every case ran, 1 bad spec, 2 interrupted, 3 some cases failed "
                       "(their rows hold the error).")
    p.add_argument("spec", help="the sweep spec (TOML/JSON), or `report`")
    p.add_argument("table", nargs="?", help="with report: the table (.parquet, .csv or its "
                                            "folder)")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="a running Dask scheduler, e.g. tcp://HOST:8786 (default: [sweep] "
                        "scheduler, else a local cluster)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: [sweep] workers, else the cores)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: [sweep] out, else "
                                                "runs/sweeps/<name>)")
    p.add_argument("--fresh", action="store_true", help="forget the rows of an earlier run")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--metric", help="with report: the tuning map's column (default: J2, an "
                                    "energy error, else peak_drift_m)")
    p.set_defaults(fn=cmd_sweep)


def _err(msg: str) -> None:
    print(f"rths sweep: {msg}", file=sys.stderr)


def cmd_report(path: str, metric: str | None) -> int:
    from pathlib import Path

    from rths.sweep_plots import report
    from rths.sweep_table import read_table

    try:
        t = read_table(path)
    except (FileNotFoundError, OSError, ValueError) as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    status = t.column("status").to_pylist() if "status" in t.column_names else []
    errors = [(i, e) for i, (s, e) in enumerate(zip(status, t.column("error").to_pylist()
                                                    if "error" in t.column_names
                                                    else [""] * len(status), strict=True))
              if s == "error"]
    print(f"{t.num_rows} rows: {sum(s == 'completed' for s in status)} completed, "
          f"{sum(s not in ('completed', 'error') for s in status)} aborted, "
          f"{len(errors)} failed")
    for i, e in errors[:10]:
        print(f"  row {i}: {e}")
    try:
        figs = report(t, folder, metric)
    except ValueError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    for f in figs:
        print(f"wrote {f}")
    if not figs:
        print("no figure: the table has no two scales (IDA), two numeric axes (tuning map) "
              "or AMD strokes (exceedance)")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    from rths.sweep_api import SpecError, SweepInterrupted, sweep

    if args.spec == "report":
        if not args.table:
            _err("report needs the TABLE: rths sweep report runs/sweeps/NAME/table.parquet")
            return EXIT_BAD_INPUT
        return cmd_report(args.table, args.metric)
    if args.table:
        _err(f"unexpected argument {args.table!r} (did you mean `rths sweep report ...`?)")
        return EXIT_BAD_INPUT
    if args.workers is not None and args.workers < 1:
        _err("--workers must be >= 1")
        return EXIT_BAD_INPUT
    try:
        res = sweep(args.spec, scheduler=args.scheduler, workers=args.workers, out=args.out,
                    fresh=args.fresh, figures=not args.no_figures, bar=not args.no_progress)
    except SpecError as exc:
        _err(str(exc))
        return EXIT_BAD_INPUT
    except SweepInterrupted as exc:
        _err(f"interrupted: {exc.done} of {exc.total} cases written; run the same command "
             "again to run the rest")
        return EXIT_ABORTED
    print(f"{res.cases} cases ({res.ran} run now, {res.failed} failed) -> {res.table} and "
          f"{res.csv.name}")
    for f in res.figures:
        print(f"wrote {f}")
    return EXIT_FAILED_CASES if res.failed else EXIT_OK
