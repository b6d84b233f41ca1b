"""``rths benchmark vrths``: the vRTHS benchmark (Silva et al. 2020), every case with the
nominal plant and N perturbed ones (noise and A/D on), J1..J9 printed the benchmark's way
beside the published sample-controller row, and figures.

The runs are in-process: in pure numerics (``rths.vrths_model.run_loop``: the controller, the
benchmark plant and the partitioned numerical substructure, in the benchmark's loop order), or
with ``--runtime`` from the cases' configs (``examples/benchmarks/vrths/caseN.toml``) through
the step core and the real servo loop (``rths.inprocess``; the runtime's loop order).
The data are the benchmark's own files, from ``--data DIR`` or ``$RTHS_VRTHS``.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np

from rths import vrths_model as vrths
from rths.benchmark_criteria import CRITERIA
from rths.packaged import example
from rths_core.compensator_config import (
    AtsCompensator,
    FilteredAtsCompensator,
    ModelFfCompensator,
)

EXAMPLES = example("benchmarks/vrths")  # the cases' configs, installed with the package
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
    p.add_argument("--jobs", type=int, default=1, help="local worker processes (a Dask "
                                                       "LocalCluster: every run is a sweep case)")
    p.add_argument("--scheduler", metavar="ADDR", default="",
                   help="run on a Dask scheduler instead, e.g. tcp://HOST:8786")
    p.add_argument("--json", metavar="F", help="write every run's criteria to F")
    p.add_argument("--figures", metavar="DIR", help="write the figures (PNG) to DIR")
    p.add_argument("--runtime", action="store_true",
                   help="run each case from its config (examples/benchmarks/vrths/caseN.toml) "
                        "through the step core and the real servo loop instead of the "
                        "pure-numerics loop (the runtime's loop order: the same step's force)")
    p.add_argument("--configs", metavar="DIR", default=str(EXAMPLES),
                   help="with --runtime: the folder of case1.toml .. case4.toml")
    p.set_defaults(fn=cmd_benchmark)


def _parse_list(text: str, allowed, what: str, conv=str) -> list:
    items = [conv(t.strip()) for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise ValueError(f"--{what}: {bad or text!r} not in {', '.join(map(str, allowed))}")
    return items


def controller_overrides(controller: str, coeffs: tuple[float, ...] = ()) -> list[str]:
    """``--set`` items that make the example's site use ``controller`` (as in
    ``rths.vrths_model.make_controller``)."""
    c = "sites.actuator.controller."
    if controller == "sample":
        return []
    if controller == "pid_tsc":
        pid = vrths.PID_TSC
        return [compensator_override(c, pid.compensator), f"{c}p_gain={pid.p_gain!r}",
                f"{c}ti_s={pid.ti_s!r}"]
    if controller in ("ats", "ats_filtered"):
        comp = (AtsCompensator(**vrths.ATS) if controller == "ats" else
                FilteredAtsCompensator(**vrths.ATS, filter_hz=vrths.ATS_CUTOFF_HZ))
        return [compensator_override(c, comp), f"{c}enabled=false"]
    if controller == "model_ff":
        kp, ki = vrths.MODEL_FF_PI
        return [compensator_override(c, ModelFfCompensator(coeffs=tuple(coeffs))),
                f"{c}p_gain={kp}", f"{c}ti_s={kp / ki}"]
    raise ValueError(f"unknown controller {controller!r}")


def compensator_override(controller_key: str, comp) -> str:
    """One ``--set`` item that replaces a controller's whole compensator by ``comp`` (a TOML
    inline table: a dotted key per field would merge into the example's own compensator)."""
    fields = ", ".join(f"{k} = {json.dumps(v)}" for k, v in comp.model_dump(mode="json").items())
    return f"{controller_key}compensator={{{fields}}}"


def plant_overrides(p) -> list[str]:
    """``--set`` items for a (perturbed) benchmark plant: the emulated plant's a3, b1, b2, ke
    and, as the benchmark does, the partition's ke and ce."""
    v = "sites.actuator.plant.vrths."
    part = "model.partitions.actuator."
    return [f"{v}a3={p.a3!r}", f"{v}b1={p.b1!r}", f"{v}b2={p.b2!r}",
            f"{v}ke_n_per_m={p.ke_n_per_m!r}", f"{part}stiffness_n_per_m={p.ke_n_per_m!r}",
            f"{part}damping_n_s_per_m={p.ce_n_s_per_m!r}"]


def runtime_criteria(cfg, rec, directory: str, case: int):
    """J1..J9 of an in-process run's record: y_n the model's DOFs, x_m the site's measured
    displacement read one sample later (the runtime's feedback of step k follows the command
    of step k; the benchmark's x_m(t_k) precedes u_k), x_r the reference structure alone."""
    from rths.benchmark_criteria import criteria
    from rths_master.ground import prepare_ground

    ag, _ = prepare_ground(cfg)
    n = len(ag)
    M, C, K = vrths.load_case(case, directory)
    y_n = np.asarray(rec.x)[:n]
    x_m = np.roll(np.asarray(rec.fb("actuator", "disp_m"))[:n], 1)
    x_r = vrths.reference_response(M, C, K, ag, cfg.run.dt_s)
    return criteria(x_m, y_n, x_r, cfg.run.dt_s,
                    force_n=np.asarray(rec.fb("actuator", "force_n"))[:n])


def run_case_runtime(controller: str, case: int, directory: str, configs: str, *,
                     n_perturbed: int = 20, seed: int = 0, model_coeffs: tuple = ()):
    """The case's config run in-process (step core + servo loop) with the nominal plant and
    ``n_perturbed`` perturbed ones (the same draws as ``rths.vrths_model.run_case``)."""
    out = [run_plant(controller, case, i, directory, seed=seed, model_coeffs=model_coeffs,
                     configs=configs) for i in range(1 + n_perturbed)]
    return vrths.CaseResult(controller, case, out[0], tuple(out[1:]))


@functools.lru_cache(maxsize=8)
def _case_inputs(case: int, directory: str):
    """(M, C, K, ag, x_r) of a case, once per process (the reference run is a long loop)."""
    M, C, K = vrths.load_case(case, directory)
    dt_rec, accel = vrths.load_record(directory)
    ag = vrths.ground_at(dt_rec, accel, vrths.DT_S)
    return M, C, K, ag, vrths.reference_response(M, C, K, ag, vrths.DT_S)


def run_plant(controller: str, case: int, plant: int, directory: str, *, seed: int = 0,
              model_coeffs: tuple = (), configs: str = ""):
    """One run of the table: ``controller`` on ``case`` with plant ``plant`` (0 the nominal,
    i the i-th of ``perturbed_plants(.., seed=seed + case)``), seeded ``seed + 1000 case +
    plant`` as ``rths.vrths_model.run_case`` (``configs``: through the runtime, as
    ``run_case_runtime``); returns its Criteria. One case of the benchmark's sweep."""
    from plant_emulators.vrths_plant import VrthsPlantParams, perturbed_plants

    p = perturbed_plants(plant, seed=seed + case)[-1] if plant else VrthsPlantParams()
    run_seed = seed + 1000 * case + plant
    if configs:
        import os

        from rths.inprocess import run_inprocess
        from rths_core.config import load_config

        os.environ[vrths.DATA_ENV] = directory  # the example configs name ${RTHS_VRTHS}
        sets = [*controller_overrides(controller, model_coeffs), *plant_overrides(p),
                f"run.seed={run_seed}"]
        cfg = load_config(Path(configs) / f"case{case}.toml", sets)
        summary, rec = run_inprocess(cfg)
        if summary["status"] != "completed":
            raise RuntimeError(f"case {case}, {controller}, plant {plant}: {summary['status']}"
                               f": {summary.get('reason')}")
        return runtime_criteria(cfg, rec, directory, case)
    M, C, K, ag, x_r = _case_inputs(case, directory)
    return vrths.run_loop(vrths.make_controller(controller, model_coeffs=model_coeffs),
                          M, C, K, ag, plant=p, seed=run_seed, x_r=x_r).j


def plant_row(payload: dict) -> dict:
    """The sweep row of ``run_plant(**payload)``: J1..J9, peak force, force limit hit."""
    j = run_plant(payload["controller"], payload["case"], payload["plant"], payload["data"],
                  seed=payload["seed"], model_coeffs=tuple(payload["model_coeffs"]),
                  configs=payload["configs"])
    return {"status": "completed", **j.as_dict(), "peak_force_n": j.peak_force_n,
            "force_limit_hit": bool(j.force_limit_hit)}


def table(results: list[dict], case: int, how: str = "pure numerics, the benchmark's loop order"
          ) -> str:
    """The benchmark's table of one case: the published sample row, then per controller the
    nominal run and, over the perturbed ones, mean, standard deviation and worst."""
    w = 29
    lines = [f"case {case}  (J1 [ms], J2..J9 [%]; El Centro x {vrths.SCALE:g}, noise and A/D; "
             f"{how})",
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

    from rths import figure_style
    plt = figure_style.pyplot()

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    dt_rec, accel = vrths.load_record(directory)
    ag = vrths.ground_at(dt_rec, accel, vrths.DT_S)
    for case in sorted({r["case"] for r in results}):
        M, C, K = vrths.load_case(case, directory)
        x_r = vrths.reference_response(M, C, K, ag, vrths.DT_S)
        rs = [r for r in results if r["case"] == case]
        fig, (ax1, ax2) = figure_style.subplots(plt, 1, 2, figsize=(13, 4.6),
                                                gridspec_kw={"width_ratios": [3, 2]})
        win = slice(int(7.0 / vrths.DT_S), int(8.0 / vrths.DT_S))
        t = np.arange(ag.size)[win] * vrths.DT_S
        for i, r in enumerate(rs):  # (re-runs the nominal runs, keeping their time series)
            res = vrths.run_loop(vrths.make_controller(r["controller"], model_coeffs=coeffs),
                                 M, C, K, ag, x_r=x_r, seed=1000 * case)
            if i == 0:
                ax1.plot(t, 1e3 * res.y_n[win, 0], color="0.8", lw=3,
                         label=f"target $y_{{n1}}$ "
                               f"({LABELS.get(r['controller'], r['controller'])})")
            ax1.plot(t, 1e3 * (res.x_m[win] - res.y_n[win, 0]), lw=1,
                     label=f"$x_m - y_{{n1}}$, {LABELS.get(r['controller'], r['controller'])}: "
                           f"$J_2$ {res.j['J2']:.1f} %")
        ax1.set(xlabel="simulated time $t$ [s]",
                ylabel="target $y_{n1}$, tracking error $x_m - y_{n1}$ [mm]",
                title=f"case {case}: tracking error (each run against its own target)")
        figure_style.legend(ax1, loc="upper left", bbox_to_anchor=(0.0, -0.2), ncols=2)
        names = [LABELS.get(r["controller"], r["controller"]) for r in rs]
        ax2.boxplot([[run["J2"] for run in r["runs"]] for r in rs], tick_labels=names)
        ax2.axhline(vrths.PUBLISHED_SAMPLE[case][1], color="grey", ls="--",
                    label="published sample, nominal")
        ax2.set(ylabel="$J_2$ [%]", title=f"case {case}: $J_2$, nominal + "
                                           f"{len(rs[0]['runs']) - 1} perturbed plants")
        ax2.tick_params(axis="x", labelsize=8)
        figure_style.legend(ax2, loc="upper left", bbox_to_anchor=(0.0, -0.2))
        paths.append(figure_style.save(fig, out_dir / f"vrths_case{case}.png"))
    return paths


def model_ff_coeffs(progress=None) -> tuple[float, ...]:
    """The model feedforward's 1/G(s) identified from a 20 s noisy multisine record."""
    from rths_core.numerics.compensation import identify_all_pole

    u, y = vrths.identification_record()
    coeffs = tuple(float(c) for c in identify_all_pole(u, y, vrths.DT_S, order=3))
    if progress is not None:
        progress("model feedforward: identified from a 20 s noisy multisine record, 1/G(s) = "
                 + " + ".join(f"{c:.4g} s^{i}" for i, c in enumerate(coeffs)))
    return coeffs


def sweep_cases(controllers: list[str], cases: list[int], n_perturbed: int, seed: int,
                coeffs: tuple[float, ...], directory: str, configs: str = "") -> list[dict]:
    """The table as sweep cases: controller x case x plant (0 the nominal, 1..n perturbed),
    each one ``plant_row`` (``rths.sweep_engine``), keyed by the hash of its payload."""
    from rths.sweep_engine import case_hash

    out = []
    for c in controllers:
        for k in cases:
            for i in range(1 + n_perturbed):
                payload = {"controller": c, "case": k, "plant": i, "seed": seed,
                           "data": directory, "configs": configs,
                           "model_coeffs": list(coeffs) if c == "model_ff" else []}
                out.append({"index": len(out), "params": {"controller": c, "case": k,
                                                          "plant": i},
                            "payload": payload, "case_hash": case_hash("vrths", payload)})
    return out


def results_of(rows: list[dict]) -> list[dict]:
    """The sweep's rows regrouped per (controller, case), plants in order: the table's input
    (as ``_job`` returned it); a failed run stops with its error."""
    bad = [r for r in rows if r["status"] == "error"]
    if bad:
        r = bad[0]
        raise RuntimeError(f"case {r['case']}, {r['controller']}, plant {r['plant']}: "
                           f"{r['error']}")
    groups: dict[tuple, list[dict]] = {}
    for r in sorted(rows, key=lambda r: r["index"]):
        groups.setdefault((r["controller"], r["case"]), []).append(r)
    return [{"controller": c, "case": k, "seconds": round(sum(r["wall_s"] for r in g), 1),
             "runs": [{j: r[j] for j in CRITERIA} for r in g],
             "peak_force_n": [r["peak_force_n"] for r in g],
             "force_limit_hit": [r["force_limit_hit"] for r in g]} for (c, k), g in
            groups.items()]


def run(data: str | None, controllers: list[str], cases: list[int], n_perturbed: int,
        seed: int = 0, jobs: int = 1, progress=print, configs: str = "", scheduler: str = ""
        ) -> tuple[list[dict], tuple[float, ...]]:
    """All runs as a sweep on Dask (``jobs`` local workers, or ``scheduler``; ``configs``:
    the runtime from those case configs, else pure numerics); returns (results, the model
    feedforward's identified coefficients)."""
    from rths.sweep_engine import execute

    directory = str(vrths.data_dir(data))
    coeffs = model_ff_coeffs(progress) if "model_ff" in controllers else ()
    todo = sweep_cases(controllers, cases, n_perturbed, seed, coeffs, directory, configs)
    t0 = time.monotonic()

    def on_row(r: dict, done: int, total: int) -> None:
        eta = (time.monotonic() - t0) / done * (total - done)
        j2 = f"J2 {r['J2']:.1f} %" if r["status"] != "error" else r["error"]
        progress(f"[{done:4d}/{total} runs] {LABELS.get(r['controller'], r['controller'])}, "
                 f"case {r['case']}, plant {r['plant']}: {j2} ({r['wall_s']:.0f} s; about "
                 f"{eta:.0f} s left)")

    ran = execute(todo, plant_row, scheduler=scheduler, workers=max(1, jobs), bar=False,
                  on_row=on_row, log=progress)
    return results_of(ran.rows), coeffs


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
                          progress, configs=args.configs if args.runtime else "",
                          scheduler=args.scheduler)
    how = ("the runtime: step core + servo loop, the same step's force" if args.runtime else
           "pure numerics, the benchmark's loop order")
    for k in cases:
        print("\n" + table(results, k, how))
    if args.json:
        Path(args.json).write_text(json.dumps({"model_coeffs": coeffs, "results": results},
                                              indent=1))
        progress(f"wrote {args.json}")
    if args.figures:
        for p in figures(results, Path(args.figures), directory, coeffs):
            progress(f"wrote {p}")
    return 0
