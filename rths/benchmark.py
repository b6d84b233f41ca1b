"""``rths benchmark vrths``: the vRTHS benchmark (Silva et al. 2020), every case with the
nominal plant and N perturbed ones (noise and A/D on), J1..J9 printed the benchmark's way
beside the published sample-controller row, and figures.

The runs are in-process, in pure numerics (``rths_core.vrths.run_loop``: the controller, the
benchmark plant and the partitioned numerical substructure, in the benchmark's loop order).
The data are the benchmark's own files, from ``--data DIR`` or ``$RTHS_VRTHS``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from rths_core import vrths
from rths_core.benchmark_criteria import CRITERIA

LABELS = {"sample": "sample (lead + PI)", "pid_tsc": "PID + TSC", "ats": "ATS",
          "ats_filtered": "ATS, filtered", "model_ff": "model feedforward"}


def add_benchmark_parser(sub) -> None:
    p = sub.add_parser("benchmark", help="run a community benchmark in-process and print its "
                                         "criteria beside the published results (vrths)")
    p.add_argument("name", choices=("vrths",), help="vrths: the NHERI/IISL RTHS benchmark")
    p.add_argument("--data", metavar="DIR", help="folder of the benchmark's .mat files "
                                                 f"(default ${vrths.DATA_ENV})")
    p.add_argument("--controllers", default="sample,pid_tsc,ats_filtered,model_ff",
                   help=f"comma-separated, of {','.join(vrths.CONTROLLERS)}")
    p.add_argument("--cases", default="1,2,3,4")
    p.add_argument("--perturbed", type=int, default=20, metavar="N",
                   help="perturbed plants per case beside the nominal one (the protocol: 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the perturbed plants and noise")
    p.add_argument("--jobs", type=int, default=1, help="worker processes")
    p.add_argument("--json", metavar="F", help="write every run's criteria to F")
    p.add_argument("--figures", metavar="DIR", help="write the figures (PNG) to DIR")
    p.set_defaults(fn=cmd_benchmark)


def _parse_list(text: str, allowed, what: str, conv=str) -> list:
    items = [conv(t.strip()) for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise ValueError(f"--{what}: {bad or text!r} not in {', '.join(map(str, allowed))}")
    return items


def _job(args: tuple) -> dict:
    controller, case, n, seed, coeffs, directory = args
    t0 = time.monotonic()
    r = vrths.run_case(controller, case, directory, n_perturbed=n, seed=seed, model_coeffs=coeffs)
    runs = [r.nominal, *r.perturbed]
    return {"controller": controller, "case": case, "seconds": round(time.monotonic() - t0, 1),
            "runs": [c.as_dict() for c in runs], "peak_force_n": [c.peak_force_n for c in runs],
            "force_limit_hit": [c.force_limit_hit for c in runs]}


def table(results: list[dict], case: int) -> str:
    """The benchmark's table of one case: the published sample row, then per controller the
    nominal run and, over the perturbed ones, mean, standard deviation and worst."""
    w = 29
    lines = [f"case {case}  (J1 [ms], J2..J9 [%]; El Centro x {vrths.SCALE:g}, noise and A/D)",
             " " * w + "".join(f"{j:>7}" for j in CRITERIA) + "   peak force",
             f"{'published sample':<{w}}"
             + "".join(f"{v:7.1f}" for v in vrths.PUBLISHED_SAMPLE[case])]
    for r in (r for r in results if r["case"] == case):
        J = np.array([[run[j] for j in CRITERIA] for run in r["runs"]])
        name = LABELS.get(r["controller"], r["controller"])
        hit = " LIMIT" if r["force_limit_hit"][0] else ""
        lines.append(f"{name + ', nominal':<{w}}" + "".join(f"{v:7.1f}" for v in J[0])
                     + f"   {r['peak_force_n'][0]:6.0f} N{hit}")
        if len(J) > 1:
            P = J[1:]
            n_hit = sum(r["force_limit_hit"][1:])
            lines.append(f"{f'  {len(P)} perturbed, mean':<{w}}"
                         + "".join(f"{v:7.1f}" for v in P.mean(axis=0)))
            lines.append(f"{'  std':<{w}}" + "".join(f"{v:7.1f}" for v in P.std(axis=0)))
            lines.append(f"{'  worst':<{w}}" + "".join(f"{v:7.1f}" for v in P.max(axis=0))
                         + f"   {max(r['peak_force_n'][1:]):6.0f} N"
                         + (f" LIMIT in {n_hit}" if n_hit else ""))
    return "\n".join(lines)


def figures(results: list[dict], out_dir: Path, directory: str, coeffs) -> list[Path]:
    """Per case: the tracking error of each controller (nominal, 1 s of the strong motion)
    and J2 over the perturbed plants; one PNG per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    dt_rec, accel = vrths.load_record(directory)
    ag = vrths.ground_at(dt_rec, accel, vrths.DT_S)
    for case in sorted({r["case"] for r in results}):
        M, C, K = vrths.load_case(case, directory)
        x_r = vrths.reference_response(M, C, K, ag, vrths.DT_S)
        rs = [r for r in results if r["case"] == case]
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
        win = slice(int(7.0 / vrths.DT_S), int(8.0 / vrths.DT_S))
        t = np.arange(ag.size)[win] * vrths.DT_S
        for i, r in enumerate(rs):  # (re-runs the nominal runs, keeping their time series)
            res = vrths.run_loop(vrths.make_controller(r["controller"], model_coeffs=coeffs),
                                 M, C, K, ag, x_r=x_r, seed=1000 * case)
            if i == 0:
                ax1.plot(t, 1e3 * res.y_n[win, 0], color="0.8", lw=3,
                         label=f"target y_n1 ({LABELS.get(r['controller'], r['controller'])})")
            ax1.plot(t, 1e3 * (res.x_m[win] - res.y_n[win, 0]), lw=1,
                     label=f"x_m - y_n1, {LABELS.get(r['controller'], r['controller'])}: "
                           f"J2 {res.j['J2']:.1f} %")
        ax1.set(xlabel="t [s]", ylabel="[mm]",
                title=f"case {case}: tracking error (each run against its own target)")
        ax1.legend(fontsize=8)
        names = [LABELS.get(r["controller"], r["controller"]) for r in rs]
        ax2.boxplot([[run["J2"] for run in r["runs"]] for r in rs], tick_labels=names)
        ax2.axhline(vrths.PUBLISHED_SAMPLE[case][1], color="grey", ls="--",
                    label="published sample, nominal")
        ax2.set(ylabel="J2 [%]", title=f"case {case}: J2, nominal + {len(rs[0]['runs']) - 1} "
                                         "perturbed plants")
        ax2.tick_params(axis="x", labelsize=8)
        ax2.legend(fontsize=8)
        fig.tight_layout()
        p = out_dir / f"vrths_case{case}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def run(data: str | None, controllers: list[str], cases: list[int], n_perturbed: int,
        seed: int = 0, jobs: int = 1, progress=print) -> tuple[list[dict], tuple[float, ...]]:
    """All runs; returns (results, the model feedforward's identified coefficients)."""
    from rths_core.numerics.compensation import identify_all_pole

    directory = str(vrths.data_dir(data))
    coeffs: tuple[float, ...] = ()
    if "model_ff" in controllers:
        u, y = vrths.identification_record()
        coeffs = identify_all_pole(u, y, vrths.DT_S, order=3)
        progress("model feedforward: identified from a 20 s noisy multisine record, 1/G(s) = "
                 + " + ".join(f"{c:.4g} s^{i}" for i, c in enumerate(coeffs)))
    todo = [(c, k, n_perturbed, seed, coeffs, directory) for c in controllers for k in cases]
    total = len(todo) * (1 + n_perturbed)
    results: list[dict] = []
    t0 = time.monotonic()
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as ex:
        for r in ex.map(_job, todo):
            results.append(r)
            done = len(results) * (1 + n_perturbed)
            eta = (time.monotonic() - t0) / done * (total - done)
            progress(f"[{done:4d}/{total} runs] {LABELS.get(r['controller'], r['controller'])}"
                     f", case {r['case']}: nominal J2 {r['runs'][0]['J2']:.1f} %"
                     f" ({r['seconds']:.0f} s; about {eta:.0f} s left)")
    return results, coeffs


def cmd_benchmark(args: argparse.Namespace) -> int:
    try:
        controllers = _parse_list(args.controllers, vrths.CONTROLLERS, "controllers")
        cases = _parse_list(args.cases, vrths.CASES, "cases", int)
        if args.perturbed < 0 or args.jobs < 1:
            raise ValueError("--perturbed must be >= 0 and --jobs >= 1")
        directory = str(vrths.data_dir(args.data))
    except (ValueError, FileNotFoundError) as exc:
        print(f"rths benchmark: {exc}", file=sys.stderr)
        return 1

    def progress(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    results, coeffs = run(directory, controllers, cases, args.perturbed, args.seed, args.jobs,
                          progress)
    for k in cases:
        print("\n" + table(results, k))
    if args.json:
        Path(args.json).write_text(json.dumps({"model_coeffs": coeffs, "results": results},
                                              indent=1))
        progress(f"wrote {args.json}")
    if args.figures:
        for p in figures(results, Path(args.figures), directory, coeffs):
            progress(f"wrote {p}")
    return 0
