"""``rths report FILE [--compare OTHER ...] [--format png|pdf|svg] [--out DIR]``.

Figures (titles name the case, record, scale, control and pace), in DIR (default: the
recording's own folder ``<stem>.figures/`` beside it, so runs in one folder never overwrite
each other's figures), plus ``index.html`` with the metrics table and the figures; a figure of
an earlier report in DIR that this one does not draw (e.g. ``amd`` of another model) is
removed:

Every figure is drawn in the style of :mod:`rths.figure_style` (mathtext symbols, a unit in
every axis label, legends outside the axes) in the units asked for (``--units``, default lab:
mm, kN, ms; :mod:`rths_core.units`):

* ``response``: drift x (per story: between floors j-1 and j), absolute floor acceleration
  ẍ+z̈ with z̈, restoring force R (per floor), AMD force on the model (desired u = -G ẋ and
  measured);
* ``tracking``: per site desired vs measured displacement and the error D_m - D_d, with
  J1/J2/J3 (Ou et al. 2015) — not for ``simulate`` recordings (ideal actuators);
* ``hysteresis``: the paper's loops (Fig. 8 / 11): f_m vs x_m (true), f_m vs x_r
  (uncorrected) and f̃_m vs x_r (corrected), x_r = s_d·x, with loop areas ∮ f dx and what
  their sign means (:data:`LOOP_SIGN`); a ``simulate`` recording has the one true loop;
* ``amd``: AMD stroke against the limit sensor and the stoppers, mass velocity and physical
  force against their limits (Table 1);
* ``latency``: per site round trip vs time with the deadline misses marked, and its histogram
  up to the maximum (marked) — not for ``simulate`` recordings;
* ``link_<site>``: delay-tolerant recordings only (the master's ``LinkStats``): per site over
  time the forward and return lag above the fastest delay (p50, p99.9), the feedback's age
  (now and the largest of each sample's period) against the age assumed, and the loss;
* ``fig9_numerical``: drift and floor acceleration against the numerical simulation of the
  same config (``rths simulate``, run on demand into ``numerical.mcap`` when no OTHER is
  given, from the recording's own attachments), or against a simulate OTHER;
* ``fig10_control``: with against without AMD control (an OTHER whose control differs);
  ``compare`` for any other OTHER.

All signals are read through :mod:`recordings.signals`.
"""

from __future__ import annotations

import html
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from recordings.mcap_format import RecordingError
from recordings.meta import attached_ground, attached_record_file
from recordings.signals import (
    RunSignals,
    amd_control_on,
    amd_force_scale,
    amd_limits,
    deadline_s,
    load_signals,
)
from recordings.streams import NativeRecording
from rths import figure_style
from rths.simulation import simulate
from rths_core.config import validate_config
from rths_core.metrics import delay_xcorr, loop_area, tracking_errors
from rths_core.units import LAB, Units, parse_units

FORMATS = figure_style.FORMATS


def case_title(sig: RunSignals) -> str:
    """e.g. ``takatori10_amd — takatori × 0.1, AMD on, pace afap``."""
    name = sig.cfg_value("run.name", "?")
    rec = sig.cfg_value("ground_motion.record", "?")
    scale = sig.cfg_value("ground_motion.scale", 0.0)
    return (f"{name} — {rec} × {scale:g}, AMD {'on' if amd_control_on(sig) else 'off'}, "
            f"pace {sig.pace}")


def label(sig: RunSignals) -> str:
    kind = "numerical (simulate)" if sig.pace == "simulate" else f"RTHS ({sig.pace})"
    return f"{kind}, AMD {'on' if amd_control_on(sig) else 'off'}"


def _peak(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else 0.0


def _peak_of(sig: RunSignals, kind: str, signal) -> float:
    """The peak of ``signal(site)`` over the recording's ``kind`` sites (none: 0)."""
    return max((_peak(signal(site)) for site in sig.sites_of(kind)), default=0.0)


def run_metrics(sig: RunSignals) -> dict[str, Any]:
    """The metrics table row of one run (SI units in the names)."""
    status, reason = sig.status
    m: dict[str, Any] = {
        "case": sig.cfg_value("run.name", "?"), "pace": sig.pace, "status": status,
        "abort_reason": reason, "steps": sig.n - 1,
        "record": f"{sig.cfg_value('ground_motion.record')} × "
                  f"{sig.cfg_value('ground_motion.scale', 0):g}",
        "amd_control": amd_control_on(sig),
        "peak_drift_mm": max(_peak(sig.drift_m(j)) for j in range(1, max(1, sig.n_dof) + 1))
        * 1e3,
        "peak_abs_accel_mps2": max(_peak(sig.abs_accel_mps2(j))
                                   for j in range(max(1, sig.n_dof))),
        "peak_specimen_force_kn": _peak_of(sig, "actuator", sig.force_meas_n) / 1e3,
        "peak_amd_stroke_mm": _peak_of(sig, "table", sig.amd_stroke_m) * 1e3,
        "peak_amd_vel_mps": _peak_of(sig, "table", sig.amd_vel_mps),
        "peak_amd_force_n": _peak_of(sig, "table", sig.amd_reaction_n),
    }
    if sig.pace == "simulate":
        return m
    for site in sig.sites:
        d, mm = sig.desired_disp_m(site), sig.measured_disp_m(site)
        ok = np.isfinite(d) & np.isfinite(mm)
        if ok.sum() > 10 and np.any(d[ok]):
            j = tracking_errors(d[ok], mm[ok])
            m[f"{site}_J1_mm"] = float(j["J1"]) * 1e3
            m[f"{site}_J2"] = float(j["J2"])
            m[f"{site}_J3"] = float(j["J3"])
            m[f"{site}_delay_ms"] = float(delay_xcorr(d[ok], mm[ok], sig.rec.dt_s)) * 1e3
        r = sig.rtt_ns(site)
        good = r[np.isfinite(r) & (r >= 0)] * 1e-6
        if good.size:
            m[f"{site}_rtt_p50_ms"] = float(np.median(good))
            m[f"{site}_rtt_p99_ms"] = float(np.percentile(good, 99))
            m[f"{site}_rtt_max_ms"] = float(good.max())
        m[f"{site}_misses"] = int(np.sum(r == -1))
    return m


# --------------------------------------------------------------------------- figures

# the sign of a loop area ∮ f dx (rths_core.metrics.loop_area), in every hysteresis figure
LOOP_SIGN = ("loop area ∮ f dx: > 0 clockwise, energy the specimen dissipates; < 0 "
             "counter-clockwise, energy put into the model\n(a measured force late behind the "
             "displacement, e.g. the actuator's delay against x_r, acts as negative damping)")


class _Figures:
    def __init__(self, out_dir: Path, fmt: str, header: str, units: Units = LAB) -> None:
        self.plt = figure_style.pyplot()
        self.out_dir = out_dir
        self.fmt = fmt
        self.header = header
        self.u = units
        self.files: list[Path] = []

    def lab(self, text: str, quantity: str) -> str:
        """An axis label: ``text [unit]`` in the report's units (mathtext)."""
        return figure_style.label(text, self.u.math(quantity))

    def save(self, fig: Any, name: str, what: str) -> None:
        path = self.out_dir / f"{name}.{self.fmt}"
        figure_style.save(fig, path, f"{what}\n{self.header}")
        self.files.append(path)


def _time_axis(f: _Figures, ax: Any) -> None:
    ax.set_xlabel(f.lab("simulated time $t$", "t"))


def _response(f: _Figures, s: RunSignals) -> None:
    u = f.u
    t = u.show(s.t_s, "t")
    n = max(1, s.n_dof)
    fig, ax = figure_style.subplots(f.plt, 4, 1, figsize=(10, 9), sharex=True)
    for j in range(1, n + 1):  # story j between floors j-1 and j (shear building); DOF j = floor j
        ax[0].plot(t, u.show(s.drift_m(j), "disp"), label=f"story {j}" if n > 1 else None)
        ax[1].plot(t, s.abs_accel_mps2(j - 1) * u.factor("accel"),
                   label=f"floor {j}: $\\ddot x_{j} + \\ddot z$" if n > 1
                   else r"floor: $\ddot x + \ddot z$")
        ax[2].plot(t, u.show(s.restoring_n(j - 1), "force"),
                   label=f"floor {j}" if n > 1 else None)
    ax[0].set_ylabel(f.lab(r"story drift $x_j - x_{j-1}$", "disp") if n > 1
                     else f.lab("drift $x$", "disp"))
    ax[1].plot(t, s.ground_accel_mps2() * u.factor("accel"), lw=0.6, alpha=0.7,
               label=r"ground $\ddot z$")
    ax[1].set_ylabel(f.lab("absolute accel.", "accel"))
    ax[2].set_ylabel(f.lab("restoring force $R$", "force"))
    ax[3].plot(t, u.show(s.amd_cmd_model_n(), "force"), label=r"desired $u = -G\dot x$")
    ax[3].plot(t, u.show(s.amd_force_model_n(), "force"), lw=0.6,
               label=r"measured $s_{amd}\,q_m$")
    ax[3].set_ylabel(f.lab("AMD force on the model", "force"))
    _time_axis(f, ax[3])
    for a in ax:
        figure_style.legend(a)
    f.save(fig, "response", "Response of the numerical model"
           + (" (story j: between floors j−1 and j)" if n > 1 else ""))


def _tracking(f: _Figures, s: RunSignals, m: dict[str, Any]) -> None:
    u = f.u
    t = u.show(s.t_s, "t")
    sites = s.sites
    fig, ax = figure_style.subplots(f.plt, 2 * len(sites), 1,
                                    figsize=(10, 3.2 * len(sites) + 1.5), sharex=True,
                                    gridspec_kw={"height_ratios": [2, 1] * len(sites)})
    for i, site in enumerate(sites):
        d, mm = u.show(s.desired_disp_m(site), "disp"), u.show(s.measured_disp_m(site), "disp")
        a, e = ax[2 * i], ax[2 * i + 1]
        a.plot(t, d, lw=0.9, label="desired $D_d$")
        a.plot(t, mm, lw=0.7, label="measured $D_m$")
        a.set_ylabel(f.lab(f"{site}: disp.", "disp"))
        figure_style.legend(a)
        js = (f"$J_1$ = {u.fmt(m[f'{site}_J1_mm'] * 1e-3, 'disp')}, $J_2$ = "
              f"{m[f'{site}_J2']:.4f}, $J_3$ = {m[f'{site}_J3']:.5f}, delay "
              f"{u.fmt(m[f'{site}_delay_ms'] * 1e-3, 'time', 3)}"
              if f"{site}_J1_mm" in m else "no motion")
        a.set_title(f"{site}: {js}")
        e.plot(t, mm - d, lw=0.6, color="C3")
        e.set_ylabel(f.lab("error\n$D_m - D_d$", "disp"))
    _time_axis(f, ax[-1])
    f.save(fig, "tracking", "Tracking: desired vs measured, and the error")


def _hysteresis(f: _Figures, s: RunSignals) -> None:
    acts = s.sites_of("actuator")
    for site in acts:
        _hysteresis_of(f, s, site, "hysteresis" if len(acts) == 1 else f"hysteresis_{site}")


def _hysteresis_of(f: _Figures, s: RunSignals, site: str, name: str) -> None:
    u = f.u
    # x_r: the deformation the model asked for (the site's target, s_d times the story drift)
    x_r = s.desired_disp_m(site)
    f_m = s.force_meas_n(site)
    if s.pace == "simulate":
        loops = ((x_r, f_m, r"$f_m$ vs $\delta = s_d\,x$ (ideal actuator)"),)
    else:
        loops = ((s.measured_disp_m(site), f_m, "$f_m$ vs $x_m$ (true)"),
                 (x_r, f_m, "$f_m$ vs $x_r$ (uncorrected)"),
                 (x_r, s.force_corr_n(site), r"$\tilde f_m$ vs $x_r$ (corrected)"))
    fig, ax = figure_style.subplots(f.plt, 1, len(loops), figsize=(4.4 * len(loops) + 0.6, 4.9),
                                    sharey=True, squeeze=False)
    for a, (xx, ff, title) in zip(ax[0], loops, strict=True):
        ok = np.isfinite(xx) & np.isfinite(ff)
        a.plot(u.show(xx[ok], "disp"), u.show(ff[ok], "force"), lw=0.5)
        area = loop_area(xx[ok], ff[ok]) if ok.sum() > 3 else 0.0
        a.set_title(f"{title}\nloop area {area:+.2f} J")
        a.set_xlabel(f.lab("specimen deformation", "disp"))
    ax[0][0].set_ylabel(f.lab(f"{site}: specimen force", "force"))
    fig.supxlabel(LOOP_SIGN, fontsize=7)  # the caption: what the sign of an area means
    f.save(fig, name, f"Specimen hysteresis loops of {site} (paper Fig. 8 / 11)")


def _amd(f: _Figures, s: RunSignals, site: str) -> None:
    u = f.u
    t = u.show(s.t_s, "t")
    lim = amd_limits(s, site)
    fig, ax = figure_style.subplots(f.plt, 3, 1, figsize=(10, 7.5), sharex=True)
    series = ((s.amd_stroke_m(site), "stroke", "disp",
               ((lim["limit_sensor_m"], "limit sensor"), (lim["stopper_m"], "stopper"))),
              (s.amd_vel_mps(site), "mass velocity", "vel",
               ((lim["max_velocity_mps"], "max. velocity"),)),
              (s.amd_reaction_n(site), "physical force", "force",
               ((lim["max_force_n"], "max. force"),)))
    for a, (y, what, q, limits) in zip(ax, series, strict=True):
        a.plot(t, u.show(y, q))
        peak = _peak(y)
        for (v, name), style in zip(limits, ("--", ":"), strict=False):
            a.axhline(u.show(v, q), color="r", ls=style, lw=0.9, label=f"± {name} {u.fmt(v, q)}")
            a.axhline(-u.show(v, q), color="r", ls=style, lw=0.9)
        a.set_ylabel(f.lab(what, q))
        a.set_title(f"peak |{what}| {u.fmt(peak, q, 3)} = {peak / limits[0][0] * 100:.0f} % of "
                    f"the {limits[0][1]} ({u.fmt(limits[0][0], q, 3)})")
        figure_style.legend(a)
    _time_axis(f, ax[-1])
    f.save(fig, "amd", f"AMD against its limits (physical device; "
                       f"$s_{{amd}}$ = {amd_force_scale(s, site):g})")


def _latency(f: _Figures, s: RunSignals, m: dict[str, Any]) -> None:
    u = f.u
    t = u.show(s.t_s, "t")
    k = u.factor("time", "ms")  # the metrics are in ms

    def ms(v):
        return v * k
    dl = ms(deadline_s(s) * 1e3)
    fig, ax = figure_style.subplots(f.plt, 2, 1, figsize=(10, 7.5))
    top = 0.0
    tu = u.text("time")
    for i, site in enumerate(s.sites):
        r = s.rtt_ns(site)
        ok = np.isfinite(r) & (r >= 0)
        rm = ms(r[ok] * 1e-6)
        if not rm.size:
            continue
        top = max(top, float(rm.max()))
        c = f"C{i}"
        ax[0].plot(t[ok], rm, ".", ms=1.5, color=c, label=site)
        miss = np.isfinite(r) & (r == -1)
        if miss.any():
            ax[0].plot(t[miss], np.full(int(miss.sum()), dl * (1.04 + 0.04 * i)), "x",
                       color=c, ms=5, label=f"{site} misses ({int(miss.sum())}), at the deadline")
        bins = np.linspace(0, rm.max() * 1.02 + 1e-9, 150)
        ax[1].hist(rm, bins=bins, histtype="step", color=c, log=True,
                   label=f"{site}: p50 {ms(m[f'{site}_rtt_p50_ms']):.4g}, p99 "
                         f"{ms(m[f'{site}_rtt_p99_ms']):.4g}, max {rm.max():.4g} {tu}, "
                         f"{m[f'{site}_misses']} misses")
        ax[1].axvline(rm.max(), color=c, ls=":", lw=1)
        ax[1].annotate(f"max {rm.max():.3g} {tu}", (rm.max(), 1), xytext=(-3, 10 + 14 * i),
                       ha="right", textcoords="offset points", color=c, fontsize=8)
    if s.pace == "realtime":
        ax[0].axhline(dl, color="r", ls="--", lw=0.8, label=f"deadline {dl:.3g} {tu}")
        ax[1].axvline(dl, color="r", ls="--", lw=0.8, label=f"deadline {dl:.3g} {tu}")
    for a in ax:
        figure_style.legend(a)
    ax[0].set_ylabel(f.lab("round trip", "time"))
    _time_axis(f, ax[0])
    ax[0].set_ylim(0, max(top, dl) * 1.08)
    ax[1].set_xlabel(f.lab("round-trip time", "time"))
    ax[1].set_ylabel(figure_style.label("steps", "count"))
    what = (f"Latency (step {u.fmt(s.rec.dt_s, 'time')}; misses: no answer by the deadline)"
            if s.pace == "realtime" else f"Latency (pace {s.pace}: lockstep, no deadline)")
    f.save(fig, "latency", what)


def _link(f: _Figures, s: RunSignals, site: str) -> None:
    u = f.u
    d = s.link_stats(site)
    t = u.show(d["t_s"], "t")
    fig, ax = figure_style.subplots(f.plt, 3, 1, figsize=(10, 8), sharex=True)
    for w, name, c in (("fwd", "forward (master → site)", "C0"),
                       ("ret", "return (site → master)", "C1")):
        ax[0].plot(t, u.show(d[f"{w}_lag_p50_ns"], "time", "ns"), "-", color=c, lw=1,
                   label=f"{name} p50")
        ax[0].plot(t, u.show(d[f"{w}_lag_p999_ns"], "time", "ns"), "--", color=c, lw=1,
                   label=f"{name} p99.9")
        ax[2].plot(t, d[f"{w}_loss"] * 100, ".-", color=c, lw=0.8, ms=3, label=name)
    ax[0].set_ylabel(f.lab("lag above the\nfastest delay", "time"))
    dt = u.show(s.rec.dt_s, "time")
    for key, what in (("age_ns", "at the sample"), ("age_max_ns", "largest in the period")):
        age = u.show(d[key], "time", "ns")
        ax[1].plot(t, np.where(age > 0, age, np.nan), ".-", lw=0.8, ms=3,
                   label=f"{what} (max {_peak(age):g} {u.text('time')})")
    assumed = float(u.show(d["age_assumed_ns"][-1], "time", "ns"))
    ax[1].axhline(assumed, color="r", ls="--", lw=0.9,
                  label=f"assumed (max_age) {assumed:g} {u.text('time')}: beyond it the master "
                        f"aborts")
    ax[1].set_yscale("log")  # a few steps against a sizing of hundreds of ms
    ax[1].set_ylim(dt * 0.5, assumed * 2)
    ax[1].set_ylabel(f.lab("feedback age", "time"))
    ax[2].set_ylabel(figure_style.label("loss (seq gaps)", "%"))
    ax[2].set_xlabel(f.lab("simulated time $t$ (the step sampled)", "t"))
    for a in ax:
        figure_style.legend(a)
    last = {k: int(d[k][-1]) for k in ("bridged", "held", "skipped", "late")}
    ax[0].set_title(f"at the end: {last['bridged']} steps bridged, {last['held']} held, "
                    f"{last['skipped']} skipped, {last['late']} stale targets "
                    f"({len(t)} samples)")
    f.save(fig, f"link_{site}", f"The delay-tolerant link of {site} over time")


def _overlay(f: _Figures, runs: list[RunSignals], name: str, what: str) -> None:
    u = f.u
    fig, ax = figure_style.subplots(f.plt, 2, 1, figsize=(10, 6.5), sharex=True)
    for i, s in enumerate(runs):
        lw = 1.0 if i == 0 else 0.8
        d, a = s.drift_m(), s.abs_accel_mps2()
        t = u.show(s.t_s, "t")
        ax[0].plot(t, u.show(d, "disp"), lw=lw, label=f"{label(s)}: peak {u.fmt(_peak(d), 'disp')}")
        ax[1].plot(t, u.show(a, "accel"), lw=lw,
                   label=f"{label(s)}: peak {u.fmt(_peak(a), 'accel')}")
    ax[0].set_ylabel(f.lab("drift $x$", "disp"))
    ax[1].set_ylabel(f.lab(r"abs. floor accel. $\ddot x + \ddot z$", "accel"))
    _time_axis(f, ax[1])
    for a in ax:
        figure_style.legend(a)
    f.save(fig, name, what)


def numerical_twin(path: Path, out: Path) -> Path:
    """Run ``rths simulate`` of the recording's config into ``out`` (an MCAP), from the record
    file attached to the recording (no records folder needed); checks that the simulation's
    ground input equals the recorded one."""
    _twin(path, load_signals(path).rec, out)
    return out


def _twin(path: Path, rec: NativeRecording, out: Path) -> RunSignals:
    """``numerical_twin`` of the recording ``path`` already read (``rec``); the twin's
    signals, read once (for the ground check and the figures)."""
    data = json.loads(json.dumps(rec.config))
    with tempfile.TemporaryDirectory() as tmp:
        rec_file = attached_record_file(path, Path(tmp))
        if rec_file is not None and data["ground_motion"]["record"].lower() != "elcentro":
            data["ground_motion"]["record"] = str(rec_file)  # built-in elcentro: by name
            data["ground_motion"]["records_dir"] = ""
        cfg = validate_config(data, f"{path} (metadata)")
        simulate(cfg, out, f"{rec.run_id or 'run'}-numerical")
    twin = load_signals(out)
    ground = attached_ground(path)
    if ground is not None:
        ag = twin.ground_accel_mps2()
        n = min(len(ag), len(ground[0]))
        if not np.array_equal(ag[1:n], ground[0][1:n]):
            raise RecordingError(out, "the numerical simulation's ground input differs from "
                                      "the recording's; Fig. 9 would compare different inputs")
    return twin


def make_report(path: Path | str, out_dir: Path | str | None = None, *,
                compare: list[Path] | None = None, fmt: str = "png",
                numerical: bool = True, units: Units | str = "lab") -> list[Path]:
    """Write the figures and ``index.html``; returns the files written (index last).

    ``numerical``: with no ``compare``, run the numerical simulation for Fig. 9. ``units``:
    of the figures and the metrics table (``rths_core.units``; default lab: mm, kN, ms).
    """
    units = parse_units(units)
    if fmt not in FORMATS:
        raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    path = Path(path)
    out_dir = Path(out_dir) if out_dir else figures_dir(path)
    out_dir.mkdir(parents=True, exist_ok=True)
    s = load_signals(path)
    others = [load_signals(p) for p in (compare or [])]
    m = run_metrics(s)
    f = _Figures(out_dir, fmt, case_title(s), units)
    from recordings.info import run_info
    from rths.report_verdict import quality_figure, verdict_html
    info = run_info(path)  # its sites and verdict (one scan of the file)
    if s.pace != "simulate":  # the first page: the verdict's monitors (ideal sites: none)
        quality_figure(f, path, s.rec.dt_s, info)
    _response(f, s)
    if s.pace != "simulate":
        _tracking(f, s, m)
    _hysteresis(f, s)
    for site in s.sites_of("table"):
        if _peak(s.amd_stroke_m(site)) > 0:  # an AMD that moved
            _amd(f, s, site)
    if s.pace != "simulate":
        _latency(f, s, m)
    for site in s.link_sites():  # delay-tolerant recordings only
        _link(f, s, site)
    if not others and numerical and s.pace != "simulate":
        twin = out_dir / "numerical.mcap"
        twin.unlink(missing_ok=True)  # derived from this recording: made again
        others = [_twin(path, s.rec, twin)]
    sims = [o for o in others if o.pace == "simulate"]
    ctrl = [o for o in others if o.pace != "simulate" and amd_control_on(o) != amd_control_on(s)]
    rest = [o for o in others if o not in sims and o not in ctrl]
    if sims and s.pace != "simulate":
        _overlay(f, [s, *sims], "fig9_numerical", "RTHS against the numerical simulation "
                                                  "(paper Fig. 9)")
    if ctrl:
        _overlay(f, [s, *ctrl], "fig10_control", "With against without AMD control "
                                                 "(paper Fig. 10)")
    if rest or (sims and s.pace == "simulate"):
        _overlay(f, [s, *rest, *(sims if s.pace == "simulate" else [])], "compare",
                 "Comparison of runs")
    rows = [m, *(run_metrics(o) for o in others)]
    f.files.append(_index(out_dir, case_title(s), [shown_metrics(r, units) for r in rows],
                          f.files, [s, *others], verdict_html(info)))
    for stale in out_dir.glob(f"*.{fmt}"):  # an earlier report's figure this one did not draw
        if stale not in f.files and (stale.stem in FIGURES
                                     or stale.stem.startswith(("amd_", "link_"))):
            stale.unlink()
    return f.files


FIGURES = ("quality", "response", "tracking", "hysteresis", "amd", "latency", "fig9_numerical",
           "fig10_control", "compare")


# metric key suffix -> (quantity, the unit the value is in)
_METRIC_UNITS = (("_mm", "disp", "mm"), ("_kn", "force", "kN"), ("_mps2", "accel", "m/s^2"),
                 ("_mps", "vel", "m/s"), ("_ms", "time", "ms"), ("_n", "force", "N"))


def shown_metrics(row: dict[str, Any], units: Units) -> dict[str, Any]:
    """A metrics row with its quantities in ``units``: a key keeps its name where its unit is
    the one shown (``peak_drift_mm`` in lab units), else it names the unit shown
    (``peak_drift [m]`` in SI)."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        for suffix, q, unit in _METRIC_UNITS:
            if k.endswith(suffix) and isinstance(v, int | float) and not isinstance(v, bool):
                key = k if units.unit(q) == unit else f"{k[: -len(suffix)]} [{units.text(q)}]"
                out[key] = units.show(v, q, unit)
                break
        else:
            out[k] = v
    return out


def figures_dir(path: Path | str) -> Path:
    """The default folder of a recording's figures: ``<stem>.figures/`` beside it."""
    path = Path(path)
    return path.parent / f"{path.stem}.figures"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "on" if v else "off"
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _index(out_dir: Path, title: str, rows: list[dict[str, Any]], figs: list[Path],
           runs: list[RunSignals], verdict: str = "") -> Path:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    head = "<th>metric</th>" + "".join(f"<th>{html.escape(run.rec.path.name)}</th>"
                                       for run in runs)
    body = "".join(f"<tr><td>{html.escape(k)}</td>"
                   + "".join(f"<td>{_fmt(r.get(k, ''))}</td>" for r in rows) + "</tr>"
                   for k in keys)
    imgs = "".join(
        (f'<h2>{html.escape(p.stem)}</h2><img src="{html.escape(p.name)}" width="900">'
         if p.suffix != ".pdf" else
         f'<h2>{html.escape(p.stem)}</h2><p><a href="{html.escape(p.name)}">{p.name}</a></p>')
        for p in figs)
    text = (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>body{{font-family:sans-serif}} table{{border-collapse:collapse}}"
            f" td,th{{border:1px solid #ccc;padding:2px 6px;font-size:12px}}</style></head>"
            f"<body><h1>{html.escape(title)}</h1>{verdict}<h2>metrics</h2><table><tr>{head}</tr>"
            f"{body}</table>{imgs}</body></html>")
    path = out_dir / "index.html"
    path.write_text(text)
    return path
