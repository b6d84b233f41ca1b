"""``rths summary schema`` (the run summary's JSON Schema) and ``rths summary validate FILE``
(is FILE a run summary: ``rths_master.summary_model.RunSummary``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rths_master.summary_model import SummaryError, parse, schema


def add_summary_parser(sub) -> None:
    p = sub.add_parser("summary", help="the run summary's JSON Schema, or check a summary file",
                       description="`rths summary schema [--out FILE]` prints (or writes) the "
                       "JSON Schema of summary.json; `rths summary validate FILE` checks a "
                       "summary file against it (exit 0, or 1 naming each missing or "
                       "mistyped key).")
    ssub = p.add_subparsers(dest="what", required=True)
    q = ssub.add_parser("schema", help="print the JSON Schema of the run summary")
    q.add_argument("--out", type=Path, metavar="FILE", help="write it to FILE instead")
    q.set_defaults(fn=cmd_schema)
    q = ssub.add_parser("validate", help="check a summary file (summary.json)")
    q.add_argument("file", type=Path)
    q.set_defaults(fn=cmd_validate)


def cmd_schema(args: argparse.Namespace) -> int:
    text = json.dumps(schema(), indent=2)
    if args.out is None:
        print(text)
    else:
        args.out.write_text(text + "\n")
        print(f"summary schema: {args.out}", file=sys.stderr)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    try:
        data = json.loads(args.file.read_text())
    except json.JSONDecodeError as exc:
        print(f"rths: {args.file} is not JSON: {exc}", file=sys.stderr)
        return 1
    try:
        s = parse(data)
    except SummaryError as exc:
        print(f"rths: {args.file} is not a run summary: {exc}", file=sys.stderr)
        return 1
    print(f"{args.file}: a run summary ({s.status}, {s.steps:,} steps"
          + (f", verdict {s.verdict.verdict}" if s.verdict is not None else "") + ")")
    return 0
