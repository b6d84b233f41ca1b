"""The paper's eight cases in-process (the distributed step code, no network): peak drift and
the actuator's J1-J3, with the ground processing of your choice, as a markdown table.

    .venv/bin/python -m bench.paper_cases [--set ground_motion.processing=legacy ...] [--json]

Used for issue 10's note: with ``processing = "legacy"`` the figures equal those of the code
before the step core (bit for bit in this run), with the default ``baseline`` they move a little.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench.paper_cases")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args(argv)
    os.environ.setdefault("RTHS_RECORDS", str(ROOT.parent / "shared" / "ground_motions"))
    from rths.inprocess import run_inprocess
    from rths_core.config import load_config

    out = {}
    for f in sorted((ROOT / "examples" / "paper").glob("*.toml")):
        s, _ = run_inprocess(load_config(f, args.sets))
        a = s["tracking"]["actuator"]
        out[f.stem] = {"status": s["status"], "peak_drift_mm": s["peak_drift_m"] * 1e3,
                       "J1_mm": a["J1_mm"], "J2": a["J2"], "J3": a["J3"]}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print("| case | status | peak drift mm | J1 mm | J2 | J3 |\n|---|---|---|---|---|---|")
    for k, d in out.items():
        print(f"| {k} | {d['status']} | {d['peak_drift_mm']:.2f} | {d['J1_mm']:.4f} | "
              f"{d['J2']:.4f} | {d['J3']:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
