"""The recording tools of the ``rths`` command line (``ros2 bag`` conventions):

    rths slice IN OUT [--start S] [--end S] [--topics T ...] [--force]
    rths merge A B ... --out OUT [--force]          (recordings of one run, see recordings.merge)
    rths diff A B [--units lab] [--json] [--figure FILE] [--format png|pdf|svg]

plus the options ``rths export`` (``--start/--end/--topics``) and the commands that print or
draw numbers (``--units``) share.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from recordings.window import Window
from rths_core.units import Units, parse_units

__all__ = ["add_recording_tool_parsers", "add_units_arg", "add_window_args", "units_of",
           "window_of"]


def add_window_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start", type=float, metavar="S",
                   help="first simulated time kept [s] (default: the start)")
    p.add_argument("--end", type=float, metavar="S",
                   help="last simulated time kept [s] (default: the end)")
    p.add_argument("--topics", nargs="+", action="extend", default=[], metavar="T",
                   help="keep these streams or keys only (master/state, '*/feedback', ...)")


def window_of(args: argparse.Namespace) -> Window:
    return Window(args.start, args.end, tuple(args.topics))


def add_units_arg(p: argparse.ArgumentParser, default: str = "lab") -> None:
    """``--units``: lab by default where people read numbers (summary, info, report, diff: what
    they always showed), si for the exports (what they always wrote)."""
    p.add_argument("--units", default=default, metavar="SYSTEM",
                   help=f"units shown: si, lab (mm, mm/s, m/s², kN, ms) or a map such as "
                        f"disp=mm,force=kN or lab,force=N (quantities disp, vel, accel, force, "
                        f"time, t); default {default}; the recording stays SI")


def units_of(args: argparse.Namespace) -> Units:
    return parse_units(getattr(args, "units", None))


def cmd_slice(args: argparse.Namespace) -> int:
    from recordings.slice import slice_recording

    rep = slice_recording(Path(args.src), Path(args.dst), window_of(args), force=args.force)
    print(f"sliced steps {rep.first_seq}..{rep.last_seq}: {rep.messages} messages -> "
          f"{args.dst}" + (f" ({rep.prefix_steps} steps before the window attached for "
                           f"replay)" if rep.prefix_steps else ""))
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    from recordings.merge import merge_recordings

    rep = merge_recordings([Path(p) for p in args.inputs], Path(args.out), force=args.force)
    print(f"merged {len(args.inputs)} recordings of run {rep.run_id}: {rep.messages} messages "
          f"({rep.duplicates} duplicates dropped, {rep.filled} filled in from the later "
          f"inputs) -> {args.out}")
    return 0


def _num(v: float, digits: int = 4) -> str:
    return "nan" if v != v else ("inf" if v == float("inf") else f"{v:.{digits}g}")


def diff_table(d, units: Units) -> str:
    """The diff as an aligned text table in ``units``."""
    head = ("signal", "unit", "peak A", "peak B", "peak B-A", "max |B-A|", "NRMS [%]",
            f"delay [{units.text('time')}]")
    rows = []
    for r in d.rows:
        k = units.factor(r.quantity)
        rows.append((r.signal, units.text(r.quantity), _num(r.peak_a * k), _num(r.peak_b * k),
                     _num(r.peak_diff * k), _num(r.max_abs_diff * k), _num(r.nrms_pct, 3),
                     _num(units.show(r.delay_s, "time"), 3)))
    widths = [max(len(x[i]) for x in (head, *rows)) for i in range(len(head))]
    lines = [f"A: {d.a}", f"B: {d.b}  (B against A on {d.rows[0].steps} common steps, "
                          f"Δt {units.fmt(d.dt_s, 'time')})"]
    for x in (head, *rows):
        lines.append("  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(x, widths, strict=True))))
    return "\n".join(lines)


def cmd_diff(args: argparse.Namespace) -> int:
    from recordings.diff import diff_runs

    units = units_of(args)
    d = diff_runs(Path(args.a), Path(args.b))
    print(json.dumps(d.to_dict(), indent=2) if args.json else diff_table(d, units))
    fig = Path(args.figure) if args.figure else None
    if fig is None and not args.no_figure:
        fig = Path(args.b).with_name(f"diff_{Path(args.a).stem}_{Path(args.b).stem}.{args.format}")
    if fig is not None:
        from rths.diff_figure import diff_figure

        diff_figure(d, fig, units)
        print(f"figure: {fig}", file=sys.stderr)
    return 0


def add_recording_tool_parsers(sub) -> None:
    p = sub.add_parser("slice", help="a window of a recording (time range, topics) as a new "
                                     "self-contained recording")
    p.add_argument("src")
    p.add_argument("dst")
    add_window_args(p)
    p.add_argument("--force", action="store_true", help="overwrite an existing OUT")
    p.set_defaults(fn=cmd_slice)

    p = sub.add_parser("merge", help="merge recordings of one run (e.g. two recorders, or "
                                     "slices) into one")
    p.add_argument("inputs", nargs="+", metavar="IN")
    p.add_argument("--out", required=True)
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.set_defaults(fn=cmd_merge)

    p = sub.add_parser("diff", help="per signal NRMS, peak difference and delay of test B "
                                    "against test A: a table and a figure")
    p.add_argument("a", metavar="A")
    p.add_argument("b", metavar="B")
    add_units_arg(p)
    p.add_argument("--json", action="store_true", help="the table as JSON (SI units)")
    p.add_argument("--figure", help="figure path (default: diff_<A>_<B>.<format> beside B)")
    p.add_argument("--format", choices=("png", "pdf", "svg"), default="png")
    p.add_argument("--no-figure", action="store_true", help="the table only")
    p.set_defaults(fn=cmd_diff)


def _bad_input() -> tuple[type[Exception], ...]:
    from recordings.diff import DiffError
    from recordings.merge import MergeError
    from recordings.window import WindowError
    from rths_core.units import UnitError
    return (WindowError, UnitError, DiffError, MergeError)


BAD_INPUT = _bad_input()  # errors of these tools that are the user's input (exit 1)
