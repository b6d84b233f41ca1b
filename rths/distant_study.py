"""A delay-tolerant coupling in one process: the master's step core and every site's slave loop
(PID + TSC against the emulated plant, or the ideal sites of ``rths simulate``) joined by an
emulated link of ``delay_ms`` each way, +-``jitter`` (uniform, a fraction of the delay), and
``loss`` (a TCP segment lost: delivered one retransmission later, ``2 delay``, holding up the
stream behind it). No network, no clock: a deterministic study of the numerics, run by the
production driver (``rths_master.driver.Driver``) over the emulated link's sites
(``rths.emulated_link.EmulatedLinkSites``: the production slave end ``SlaveLink`` and the
master's ``DistantCoupling``).

Per step k (time k dt, the master's own clock, never waiting):
    slave:  executes seq s = k - p (p = the playout in steps) from its playout buffer, or
            extrapolated when that target is not there yet (it then arrives stale: dropped)
    master: predicts step k; takes every feedback arrived by k dt; the newest, of seq j, is
            n = k - j steps old; each site's force is compensated for that age
            (``rths_core.numerics.link.AgeCompensator``), then the step is corrected

    python -m rths.distant_study [--json F] [--figure F.png] [--loops real|ideal]
    python -m rths.distant_study --margins docs/distributed_margins.png
    python -m rths.distant_study --multihost     (the multi-host test's cases, in process)

prints peak drift and the actuator's J2 for every compensation and one-way delay; with
``--margins`` the delay margins of the coupled loop (``rths_core.numerics.delay_margin``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

import numpy as np

from rths.emulated_link import EmulatedLinkSites
from rths.ideal_sites import ideal_loops
from rths.inprocess import emulated_loops
from rths.packaged import example
from rths_core.config import Config
from rths_core.numerics.delay_margin import delay_margin_ms
from rths_core.numerics.link import LinkDelayEstimator
from rths_master.core import FB_I, StepCore
from rths_master.driver import Driver, FreeRun
from rths_master.ground import prepare_ground
from rths_master.local import run_local
from rths_master.summary import story_drifts, tracking

CASE = example("paper/elcentro20_amd.toml")
DELAYS_MS = (0.0, 5.0, 10.0, 25.0, 50.0)


def paper_case(duration_s: float | None = None, forgetting: float | None = None) -> Config:
    """El Centro 1940 NS x 0.2 with AMD control (the demo); ``duration_s`` (default: the
    whole record) and ``link.stiffness_forgetting`` as given."""
    with open(CASE, "rb") as f:
        data = tomllib.load(f)
    if duration_s is not None:
        data.setdefault("run", {})["duration_s"] = duration_s
    if forgetting is not None:
        data.setdefault("link", {})["stiffness_forgetting"] = forgetting
    return Config.model_validate(data)


# the multi-host test's cases (tests/test_multihost_distant.py): one way [ms], compensation
MULTIHOST_CASES = ((5.0, "stiffness"), (10.0, "stiffness"), (25.0, "stiffness"),
                   (25.0, "none"), (50.0, "stiffness"))


def multihost_study(loops: str = "real", seed: int = 1) -> dict:
    """The multi-host test's conditions over the emulated link: 15 s (the lead-in and the
    strong motion), playout 0.4 d + 4 ms (``margin_steps`` 2), forgetting 0.99 (0.97 beyond
    30 ms), the slave's extrapolation on when compensated; against lockstep over the same
    15 s. Its figures are the multi-host test's counterparts (docs/distributed.md)."""
    ref = run_delayed(paper_case(15.0), 0.0, "lockstep", loops=loops)
    out = {"reference": ref, "runs": []}
    for d, comp in MULTIHOST_CASES:
        cfg = paper_case(15.0, 0.97 if d > 30 else 0.99)
        out["runs"].append(run_delayed(cfg, d, comp, margin_steps=2, loops=loops, seed=seed,
                                       ahead=1.0 if comp != "none" else 0.0))
    return out


def _loops(cfg: Config, kind: str) -> list:
    if kind == "real":
        return emulated_loops(cfg)
    if kind == "ideal":
        return ideal_loops(cfg)
    raise ValueError(f"loops {kind!r}: real or ideal")


def run_delayed(cfg: Config, delay_ms: float, compensation: str, *, jitter: float = 0.2,
                loss: float = 0.001, seed: int = 1, loops: str = "real", order: int = 1,
                margin_steps: int = 1, max_extrapolate: int | None = None,
                max_age_steps: int | None = None,
                force_correction: bool | None = None, ahead: float = 1.0,
                executed_input: bool = True, cut_s: tuple[float, float] | None = None) -> dict:
    """One closed-loop test over the emulated link (``rths.emulated_link.EmulatedLinkSites``,
    stepped by the production driver); returns its figures.

    ``compensation``: ``"none"``, ``"stiffness"``, ``"lead"`` (``order`` 1 or 2), or
    ``"lockstep"`` (no delay at all, the step core's own in-process run). The link's options
    (``jitter``, ``loss``, ``seed``, ``margin_steps``, ``ahead``, ``max_extrapolate``,
    ``max_age_steps``, ``executed_input``, ``cut_s``) are ``EmulatedLinkSites``'; with
    ``cut_s`` the slaves keep ticking after the master's abort and go safe on their watchdog
    (``safety.watchdog_steps`` ticks without a target of their own: ``safe_at_s``)."""
    dt = cfg.run.dt_s
    fc = (loops == "real") if force_correction is None else force_correction
    if compensation == "lockstep":
        summary, core = run_local(cfg, _loops(cfg, loops), pace="inprocess", force_correction=fc)
        return _figures(cfg, core, core.rec.tgt, core.rec.fb, core.k, summary["status"],
                        summary["abort_reason"], {"delay_ms": 0.0, "compensation": "lockstep"})
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg, force_correction=fc)
    names, kinds = core.names, core.kinds
    sites = EmulatedLinkSites(cfg, core, _loops(cfg, loops), delay_ms, compensation,
                              jitter=jitter, loss=loss, seed=seed, order=order,
                              margin_steps=margin_steps, max_extrapolate=max_extrapolate,
                              max_age_steps=max_age_steps, ahead=ahead,
                              executed_input=executed_input, cut_s=cut_s)
    reason = Driver(core).run(sites, FreeRun())
    status = "completed" if reason is None else "aborted"
    k_abort = core.k
    if status == "aborted":  # the slaves go on, on their own, until safe
        sites.drain()
    cpl, links = sites.coupling, sites.links
    mons, comps = cpl.monitors, cpl.comps
    sent, done, meas = sites.sent, sites.done, sites.meas
    counts = {"stale": [lnk.buf.stale for lnk in links],
              "extrapolated": [lnk.buf.extrapolated for lnk in links],
              "missing": [lnk.buf.missing for lnk in links],
              "skipped": [lnk.skipped for lnk in links]}
    extra = {"delay_ms": delay_ms, "compensation": compensation,
             "playout_steps": sites.playout, "ahead_steps": sites.ahead,
             "abort_t_s": k_abort * dt if status == "aborted" else None,
             "safe_at_s": dict(zip(names, sites.safe_at, strict=True)),
             "stale_executed": dict(zip(names, sites.stale_executed, strict=True)),
             "age_steps_p50": {nm: mons[i].age_quantile_steps(0.5) for i, nm in enumerate(names)},
             "age_steps_max": {nm: mons[i].max_age_seen for i, nm in enumerate(names)},
             "forward_lag_ms": {nm: _lags(links[i].est) for i, nm in enumerate(names)},
             "return_lag_ms": {nm: _lags(mons[i].ret) for i, nm in enumerate(names)},
             "link": {nm: mons[i].summary() for i, nm in enumerate(names)},
             "forward_jitter_ms": {nm: links[i].est.jitter_ns * 1e-6
                                   for i, nm in enumerate(names)},
             **{k_: dict(zip(names, v, strict=True)) for k_, v in counts.items()}}
    extra["stiffness_final"] = {nm: float(comps[i].stiff.k) for i, nm in enumerate(names)
                                if comps[i].kind == "stiffness"}
    m = max(cpl.newest) + 1
    # the same against the master's own targets (the executed ones differ by the link's
    # extrapolation): what a summary without the executed target on the wire would report
    extra["tracking_vs_master_targets"] = {
        nm: tracking(sent[i, 1:m, 0], meas[i, 1:m, FB_I["disp_m"]], dt)
        for i, nm in enumerate(names) if kinds[i] == "actuator"}

    def tgt(site, name):  # what each slave executed, by seq
        return done[names.index(site), :, {"disp_m": 0}[name]]

    def fb(site, name):  # what each slave measured, by seq
        return meas[names.index(site), :, FB_I[name]]

    return _figures(cfg, core, tgt, fb, max(cpl.newest), status, reason, extra)


def _lags(est: LinkDelayEstimator) -> dict:
    """The lag quantiles of a stream's last window [ms] (above its fastest delay)."""
    return {f"q{q * 100:g}": est.lag_quantile_ns(q) * 1e-6 for q in (0.5, 0.95, 0.999)}


def _figures(cfg: Config, core: StepCore, tgt, fb, steps_tracked: int, status: str,
             reason: str | None, extra: dict) -> dict:
    k = core.k
    drifts = story_drifts(core.rec.x[:k + 1], core.stories)
    peak = float(np.abs(drifts).max()) if drifts.size else 0.0
    tr = {}
    for name in cfg.site_names("actuator"):
        m = steps_tracked + 1
        tr[name] = tracking(tgt(name, "disp_m")[1:m], fb(name, "disp_m")[1:m], cfg.run.dt_s)
    return {"status": status, "abort_reason": reason, "steps": k, "peak_drift_m": peak,
            "tracking": tr, **extra}


def study(cfg: Config, delays_ms=DELAYS_MS, compensations=("none", "lead", "stiffness"),
          aheads=(0.0, 1.0), **kw) -> dict:
    """Every compensation at every delay, with and without the slave's extrapolation over its
    playout, plus the lockstep reference (no delay)."""
    out = {"reference": run_delayed(cfg, 0.0, "lockstep", **kw), "runs": []}
    for ah in aheads:
        for c in compensations:
            for d in delays_ms:
                out["runs"].append(run_delayed(cfg, d, c, ahead=ah, **kw))
    return out


def table(res: dict) -> str:
    ref = res["reference"]
    d0 = ref["peak_drift_m"]
    j0 = next(iter(ref["tracking"].values()))["J2"]
    lines = [f"reference (lockstep, no delay): peak drift {d0 * 1e3:.3f} mm, J2 {j0:.3f}",
             f"{'compensation':>12} {'ahead':>5} {'delay':>6} {'status':>9} {'drift mm':>9} "
             f"{'vs ref':>7} {'J2':>6} {'age p50':>7} {'stale':>5} {'extrap':>6}"]
    for r in res["runs"]:
        j2 = next(iter(r["tracking"].values()))["J2"] if r["tracking"] else float("nan")
        age = max(r.get("age_steps_p50", {0: 0}).values())
        lines.append(f"{r['compensation']:>12} {r['ahead_steps']:>5} {r['delay_ms']:>4.0f}ms "
                     f"{r['status']:>9} "
                     f"{r['peak_drift_m'] * 1e3:>9.3f} {r['peak_drift_m'] / d0 - 1:>+7.1%} "
                     f"{j2:>6.3f} {age:>7.0f} {sum(r.get('stale', {0: 0}).values()):>5} "
                     f"{sum(r.get('extrapolated', {0: 0}).values()):>6}")
    return "\n".join(lines)


SHARES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
FREQS_HZ = (1.0, 2.0, 5.0)
MARGIN_CASES = (("none", 0.0), ("stiffness", -0.1), ("stiffness_hold", -0.1),
                ("stiffness", -0.05), ("stiffness", 0.1), ("stiffness_hold", 0.1))


def margins(max_ms: float = 100.0, zeta: float = 0.05, dt_s: float = 0.002) -> dict:
    """One-way delay margin [ms] per case (variant, stiffness error), frequency and share."""
    out = {}
    for variant, eps in MARGIN_CASES:
        for f in FREQS_HZ:
            out[f"{variant} eps={eps:+g} f={f:g}Hz"] = [
                delay_margin_ms(variant, share=r, f_hz=f, zeta=zeta, dt_s=dt_s, eps=eps,
                                max_ms=max_ms) for r in SHARES]
    return out


def margin_figure(res: dict, path: Path, max_ms: float = 100.0) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(FREQS_HZ), figsize=(12, 4), sharey=True)
    for ax, f in zip(axes, FREQS_HZ, strict=True):
        for variant, eps in MARGIN_CASES:
            y = [min(v, max_ms) for v in res[f"{variant} eps={eps:+g} f={f:g}Hz"]]
            label = {"none": "no compensation",
                     "stiffness": f"stiffness + slave extrapolation, K error {eps:+.0%}",
                     "stiffness_hold": f"stiffness, slave without extrapolation, K error "
                                       f"{eps:+.0%}"}[variant]
            ax.plot(SHARES, y, marker="o", ms=3, label=label)
        ax.set_title(f"model frequency {f:g} Hz, damping 5 %")
        ax.set_xlabel("specimen share of the stiffness k_e / k")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"one-way delay margin [ms] (top = stable to {max_ms:g} ms)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study_figure(res: dict, path: Path) -> None:
    """Peak drift and J2 against the one-way delay, per compensation (relative to lockstep)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = res["reference"]
    d0 = ref["peak_drift_m"]
    j0 = ref["tracking"]["actuator"]["J2"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    keys = sorted({(r["compensation"], r["ahead_steps"] > 0) for r in res["runs"]})
    for comp, ahead in keys:
        rs = [r for r in res["runs"] if r["compensation"] == comp and (r["ahead_steps"] > 0)
              == ahead]
        x = [r["delay_ms"] for r in rs]
        label = f"{comp}{' + slave extrapolation' if ahead else ''}"
        style = "-" if ahead else "--"
        a1.plot(x, [r["peak_drift_m"] / d0 for r in rs], style, marker="o", label=label)
        a2.plot(x, [r["tracking"]["actuator"]["J2"] / j0 for r in rs], style, marker="o",
                label=label)
    for ax, what in ((a1, "peak drift"), (a2, "actuator J2")):
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel("one-way delay per link [ms] (+-20 % jitter, 0.1 % loss)")
        ax.set_ylabel(f"{what} / lockstep without delay")
        ax.grid(True, alpha=0.3)
    a1.axhspan(0.95, 1.05, color="g", alpha=0.15)
    a1.set_yscale("log")
    a2.axhspan(0.5, 2.0, color="g", alpha=0.1)
    a1.legend(fontsize=7)
    fig.suptitle("El Centro x 0.2 with AMD, real slave loops, dt = 2 ms")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def seed_sweep(n: int, delay_ms: float, loss: float, forgetting: float | None = None,
               max_extrapolate: int | None = None, loops: str = "real") -> str:
    """The chosen scheme (stiffness, the slave ahead) at one delay over ``n`` seeds of the
    link's jitter and loss: per seed the peak drift against lockstep (the spread a single
    run hides: at 50 ms a retransmission in the strong motion holds 2 d of the stream)."""
    cfg = paper_case()
    if forgetting is not None:
        cfg = cfg.model_copy(update={"link": cfg.link.model_copy(
            update={"stiffness_forgetting": forgetting})})
    ref = run_delayed(cfg, 0.0, "lockstep", loops=loops)
    lines = [f"{delay_ms:g} ms one way, loss {loss:g}, forgetting "
             f"{cfg.link.stiffness_forgetting:g}, max_extrapolate {max_extrapolate}: peak "
             f"drift vs lockstep ({ref['peak_drift_m'] * 1e3:.3f} mm) per seed"]
    for seed in range(1, n + 1):
        r = run_delayed(cfg, delay_ms, "stiffness", seed=seed, loss=loss, loops=loops,
                        max_extrapolate=max_extrapolate)
        d = r["peak_drift_m"] / ref["peak_drift_m"] - 1
        lines.append(f"  seed {seed}: {d:+.1%} ({r['status']})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loops", choices=("real", "ideal"), default="real")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--figure", type=Path, metavar="FIG.png", help="the study's figure")
    ap.add_argument("--from-json", type=Path, metavar="F",
                    help="draw the study's figure and table from an earlier --json")
    ap.add_argument("--margins", type=Path, metavar="FIG.png",
                    help="the delay margins of the coupled loop instead (figure, and --json)")
    ap.add_argument("--seeds", type=int, metavar="N",
                    help="instead: the chosen scheme at --delay-ms over N seeds of the link's "
                         "jitter and loss, peak drift against lockstep per seed")
    ap.add_argument("--multihost", action="store_true",
                    help="instead: the multi-host test's cases and conditions (15 s, its "
                         "playout and forgetting) over the emulated link")
    ap.add_argument("--delay-ms", type=float, default=50.0)
    ap.add_argument("--loss", type=float, default=0.001)
    ap.add_argument("--forgetting", type=float, help="link.stiffness_forgetting")
    ap.add_argument("--max-extrapolate", type=int, help="link.max_extrapolate_steps")
    a = ap.parse_args(argv)
    if a.seeds:
        print(seed_sweep(a.seeds, a.delay_ms, a.loss, a.forgetting, a.max_extrapolate,
                         loops=a.loops))
        return 0
    if a.multihost:
        res = multihost_study(loops=a.loops, seed=a.seed)
        print(table(res))
        if a.json:
            a.json.write_text(json.dumps(res, indent=1, default=float))
        return 0
    if a.margins:
        m = margins()
        margin_figure(m, a.margins)
        for name, v in m.items():
            print(f"{name:>36}: " + " ".join(f"{x:5.0f}" for x in v))
        if a.json:
            a.json.write_text(json.dumps({"shares": SHARES, "margins_ms": m}, indent=1))
        return 0
    if a.from_json:
        res = json.loads(a.from_json.read_text())
    else:
        res = study(paper_case(), loops=a.loops, seed=a.seed)
    if a.figure:
        study_figure(res, a.figure)
    print(table(res))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
