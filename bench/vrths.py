"""The vRTHS benchmark table in pure numerics (``rths_core.vrths``'s reference loop): every
controller on the four cases, the nominal plant and 20 perturbed ones each, with the
benchmark's noise and A/D, El Centro x 0.4; J1..J9 the benchmark's way beside the published
sample-controller row.

    RTHS_VRTHS=<folder of the benchmark's .mat files> .venv/bin/python -m bench.vrths \
        [--controllers sample,pid_tsc,ats,ats_filtered,model_ff] [--cases 1,2,3,4] \
        [--perturbed 20] [--jobs 2] [--out bench/vrths_results.json]

Heavy (about 3..15 s per run, 21 runs per case and controller): not a test.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from rths_core import vrths
from rths_core.benchmark_criteria import CRITERIA
from rths_core.numerics.compensation import identify_all_pole


def _one(args: tuple) -> dict:
    controller, case, n_perturbed, coeffs, directory = args
    t0 = time.monotonic()
    r = vrths.run_case(controller, case, directory, n_perturbed=n_perturbed, model_coeffs=coeffs)
    return {"controller": controller, "case": case, "seconds": time.monotonic() - t0,
            "nominal": r.nominal.as_dict(), "nominal_peak_force_n": r.nominal.peak_force_n,
            "perturbed": [c.as_dict() for c in r.perturbed],
            "worst": {j: r.worst(j) for j in CRITERIA},
            "peak_force_n": max([r.nominal.peak_force_n,
                                 *(c.peak_force_n for c in r.perturbed)]),
            "force_limit_hit": r.force_limit_hit}


def _row(label: str, vals) -> str:
    return f"{label:<22}" + "".join(f"{v:7.1f}" for v in vals)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.vrths", description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="folder of the .mat files (else $RTHS_VRTHS)")
    ap.add_argument("--controllers", default=",".join(vrths.CONTROLLERS))
    ap.add_argument("--cases", default="1,2,3,4")
    ap.add_argument("--perturbed", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default="bench/vrths_results.json")
    a = ap.parse_args(argv)
    directory = str(vrths.data_dir(a.data))
    controllers = a.controllers.split(",")
    cases = [int(c) for c in a.cases.split(",")]
    u, y = vrths.identification_record()
    coeffs = identify_all_pole(u, y, vrths.DT_S, order=3)
    print("model-based feedforward: identified 1/G(s) ~ "
          + " + ".join(f"{c:.4g} s^{i}" for i, c in enumerate(coeffs)), flush=True)
    jobs = [(c, k, a.perturbed, coeffs, directory) for c in controllers for k in cases]
    results = []
    with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as ex:
        for r in ex.map(_one, jobs):
            results.append(r)
            print(f"  done {r['controller']} case {r['case']} ({r['seconds']:.0f} s)", flush=True)
    head = f"{'':<22}" + "".join(f"{j:>7}" for j in CRITERIA)
    for k in cases:
        print(f"\ncase {k} (J1 ms, J2..J9 %)\n{head}")
        print(_row("published sample", vrths.PUBLISHED_SAMPLE[k]))
        for r in (r for r in results if r["case"] == k):
            print(_row(f"{r['controller']} nominal", r["nominal"].values()))
            print(_row(f"{r['controller']} worst of {1 + a.perturbed}", r["worst"].values())
                  + (f"  force {r['peak_force_n']:.0f} N"
                     + (" LIMIT" if r["force_limit_hit"] else "")))
    Path(a.out).write_text(json.dumps({"model_coeffs": coeffs, "results": results}, indent=1))
    print(f"\nwrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
