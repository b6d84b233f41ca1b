"""``rths delay``: the actuator slave's tracking delay, with and without compensation.

Drives the site's own servo loop (``rths_slave.servo.ServoLoop``, the code the daemon runs,
seeded with the site's seed) target by target at the master step dt, with

* sines of 0.5-5 Hz (amplitude ``amp_m``; 2 s settling, then whole periods, >= 4 s);
* band-limited random motion: Gaussian white noise through a 4th-order Butterworth band-pass
  (0.1-5 Hz, zero phase), scaled to RMS ``amp_m / 2``, 30 s (first 2 s dropped).

"Uncompensated" is the command straight to the plant (PID off, no TSC/ATS: u = r);
"compensated" is the config's controller. Delay of the measurement behind the target by the
cross-correlation peak and by the frequency-domain index I = sum(X_m X_d*) / sum |X_d|^2
(``rths_core.metrics``): amplitude ratio |I|, delay -arg(I) / (2 pi f_c).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from protocol.slave_out import DISP
from rths_core.compensator_config import TscCompensator
from rths_core.config import Config, ConfigError, load_config
from rths_core.metrics import delay_frequency_domain, delay_xcorr
from rths_slave.site_loops import make_loop as site_loop

SINE_FREQS_HZ = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0)
CONVENTION = ("physical delay: the measurement at t_k (reported after the plant ran the step "
              "that ends at t_k) against the reference for t_k (target k); 0 = perfect "
              "tracking, positive = the measurement lags")
AMP_M = 0.002
RANDOM_BAND_HZ = (0.1, 5.0)


def uncompensated(cfg: Config, slave: str = "actuator") -> Config:
    """``cfg`` with the slave's command going straight to the plant (u = r)."""
    sc = cfg.sites[slave]
    c = sc.controller.model_copy(update={"enabled": False,
                                         "compensator": TscCompensator(order=0)})
    return cfg.with_site(slave, sc.model_copy(update={"controller": c}))


def make_loop(cfg: Config, slave: str):
    """The site's own servo loop, as its daemon builds it (``rths_slave.site_loops``: seeded
    with the site's seed); an unknown site is a ValueError."""
    return site_loop(cfg, slave)


def drive(cfg: Config, slave: str, r: np.ndarray) -> np.ndarray:
    """Run the slave's loop on the targets r [m] (velocity and acceleration by differences);
    returns the measurement it reports after each target [m]."""
    loop = make_loop(cfg, slave)
    dt = cfg.run.dt_s
    y = np.empty_like(r)
    out = loop.out
    r1 = r2 = 0.0
    for k in range(r.size):
        rk = float(r[k])
        loop.step(rk, (rk - r1) / dt, (rk - 2.0 * r1 + r2) / (dt * dt), 0.0)
        r2, r1 = r1, rk
        y[k] = out[DISP]
    return y


def sine_delay(cfg: Config, slave: str, freq_hz: float, amp_m: float = AMP_M) -> dict:
    """Delay and amplitude ratio of the slave on a sine of ``freq_hz``."""
    dt = cfg.run.dt_s
    n_settle = int(round(2.0 / dt))
    periods = max(4, math.ceil(4.0 * freq_hz))
    n_win = int(round(periods / freq_hz / dt))
    t = np.arange(n_settle + n_win) * dt
    r = amp_m * np.sin(2.0 * math.pi * freq_hz * t)
    y = drive(cfg, slave, r)
    rd, ym = r[n_settle:], y[n_settle:]
    amp, _, d_fd = delay_frequency_domain(rd, ym, dt, 0.5 * freq_hz, 1.5 * freq_hz)
    return {"freq_hz": freq_hz, "delay_xcorr_s": delay_xcorr(rd, ym, dt), "delay_fd_s": d_fd,
            "amp_ratio": amp}


def random_signal(cfg: Config, amp_m: float = AMP_M, duration_s: float = 30.0) -> np.ndarray:
    dt = cfg.run.dt_s
    rng = np.random.default_rng(cfg.run.seed)
    n = int(round(duration_s / dt))
    from scipy import signal  # noqa: PLC0415 (design time; off the nodes' start-up)
    sos = signal.butter(4, RANDOM_BAND_HZ, btype="bandpass", fs=1.0 / dt, output="sos")
    x = signal.sosfiltfilt(sos, rng.standard_normal(n))
    x *= np.hanning(n) ** 0.1  # soft start and end
    return 0.5 * amp_m * x / float(np.sqrt(np.mean(x * x)))


def random_delay(cfg: Config, slave: str, r: np.ndarray) -> tuple[dict, np.ndarray]:
    dt = cfg.run.dt_s
    y = drive(cfg, slave, r)
    m = int(round(2.0 / dt))
    amp, _, d_fd = delay_frequency_domain(r[m:], y[m:], dt, *RANDOM_BAND_HZ)
    return {"delay_xcorr_s": delay_xcorr(r[m:], y[m:], dt), "delay_fd_s": d_fd,
            "amp_ratio": amp}, y


def delay_report(cfg: Config, slave: str = "actuator", freqs_hz=SINE_FREQS_HZ,
                 amp_m: float = AMP_M) -> tuple[dict, dict]:
    """The sine table and the random test; returns (report, time histories for the figure)."""
    unc = uncompensated(cfg, slave)
    sine = []
    for f in freqs_hz:
        a = sine_delay(unc, slave, f, amp_m)
        b = sine_delay(cfg, slave, f, amp_m)
        sine.append({"freq_hz": f,
                     "delay_uncompensated_s": a["delay_xcorr_s"],
                     "delay_compensated_s": b["delay_xcorr_s"],
                     "delay_fd_uncompensated_s": a["delay_fd_s"],
                     "delay_fd_compensated_s": b["delay_fd_s"],
                     "amp_ratio_uncompensated": a["amp_ratio"],
                     "amp_ratio_compensated": b["amp_ratio"]})
    r = random_signal(cfg, amp_m)
    ru, yu = random_delay(unc, slave, r)
    rc, yc = random_delay(cfg, slave, r)
    rnd = {"band_hz": list(RANDOM_BAND_HZ), "rms_m": float(np.sqrt(np.mean(r * r))),
           "delay_uncompensated_s": ru["delay_xcorr_s"], "delay_compensated_s": rc["delay_xcorr_s"],
           "delay_fd_uncompensated_s": ru["delay_fd_s"], "delay_fd_compensated_s": rc["delay_fd_s"],
           "amp_ratio_uncompensated": ru["amp_ratio"], "amp_ratio_compensated": rc["amp_ratio"]}
    c = cfg.sites[slave].controller
    report = {"slave": slave, "convention": CONVENTION, "dt_s": cfg.run.dt_s, "amp_m": amp_m,
              "controller": c.model_dump(mode="json"), "sine": sine, "random": rnd}
    return report, {"r": r, "y_unc": yu, "y_comp": yc}


def _print(rep: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"rths delay — {rep['slave']} (xcorr / frequency-domain index)")
    for col in ("test", "delay w/o [ms]", "delay with [ms]", "amp w/o", "amp with"):
        t.add_column(col, justify="right")
    rows = [(f"sine {s['freq_hz']:g} Hz", s) for s in rep["sine"]]
    r = rep["random"]
    rows.append((f"random {r['band_hz'][0]:g}-{r['band_hz'][1]:g} Hz", r))
    for name, d in rows:
        t.add_row(name,
                  f"{d['delay_uncompensated_s'] * 1e3:.1f} / "
                  f"{d['delay_fd_uncompensated_s'] * 1e3:.1f}",
                  f"{d['delay_compensated_s'] * 1e3:.1f} / "
                  f"{d['delay_fd_compensated_s'] * 1e3:.1f}",
                  f"{d['amp_ratio_uncompensated']:.3f}", f"{d['amp_ratio_compensated']:.3f}")
    t.caption = CONVENTION
    Console().print(t)


def figure(rep: dict, hist: dict, path: str | Path) -> None:
    """Delay and amplitude ratio vs frequency, and 2 s of the random test."""
    from rths import figure_style
    plt = figure_style.pyplot()

    f = [s["freq_hz"] for s in rep["sine"]]
    fig, ax = figure_style.subplots(plt, 3, 1, figsize=(8.5, 9))
    for key, lab, st in (("delay_uncompensated_s", "w/o, xcorr", "o-"),
                         ("delay_fd_uncompensated_s", "w/o, freq. index", "x--"),
                         ("delay_compensated_s", "with, xcorr", "s-"),
                         ("delay_fd_compensated_s", "with, freq. index", "+--")):
        ax[0].plot(f, [s[key] * 1e3 for s in rep["sine"]], st, label=lab)
    ax[0].set_ylabel("delay [ms]")
    ax[0].set_xlabel("frequency [Hz]")
    ax[1].plot(f, [s["amp_ratio_uncompensated"] for s in rep["sine"]], "o-", label="w/o")
    ax[1].plot(f, [s["amp_ratio_compensated"] for s in rep["sine"]], "s-", label="with")
    ax[1].set_xlabel("frequency [Hz]")
    ax[1].set_ylabel("amplitude ratio [-]")
    dt = rep["dt_s"]
    i0 = int(round(10.0 / dt))
    sl = slice(i0, i0 + int(round(2.0 / dt)))
    t = np.arange(hist["r"].size)[sl] * dt
    ax[2].plot(t, hist["r"][sl] * 1e3, "k", label="command")
    ax[2].plot(t, hist["y_unc"][sl] * 1e3, label="measured w/o")
    ax[2].plot(t, hist["y_comp"][sl] * 1e3, label="measured with")
    ax[2].set_xlabel("time $t$ [s]")
    ax[2].set_ylabel("displacement [mm]")
    for a in ax:
        figure_style.legend(a)
    figure_style.save(fig, Path(path), f"rths delay — {rep['slave']}: delay and amplitude "
                                       f"ratio, without and with compensation")


def tool_site(cfg: Config, slave: str | None) -> str:
    """The site a tool (``rths delay``, ``rths identify``) runs on: ``--slave``, by default the
    config's first actuator site, else its first site; ConfigError for an unknown one."""
    if slave is None:
        slave = (cfg.site_names("actuator") or cfg.site_names())[0]
    if slave not in cfg.sites:
        raise ConfigError(f"--slave {slave}: not a site of this config (sites: "
                          f"{', '.join(cfg.site_names())})")
    return slave


def cmd_delay(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.sets)
    args.slave = tool_site(cfg, args.slave)
    rep, hist = delay_report(cfg, args.slave, amp_m=args.amp_mm * 1e-3)
    _print(rep)
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=2))
    if args.figure:
        figure(rep, hist, args.figure)
    return 0


def add_delay_parser(subparsers) -> argparse.ArgumentParser:
    """``rths delay CONFIG [--json FILE] [--figure FILE.png] [--slave] [--amp-mm]``."""
    p = subparsers.add_parser("delay", help="sine and random delay tests, w/o and with "
                              "compensation")
    p.add_argument("config", nargs="?", help="TOML/JSON config (default: built-in defaults)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value")
    p.add_argument("--slave", default=None, metavar="SITE",
                   help="a site of the config (default: its first actuator site, else its "
                        "first site)")
    p.add_argument("--amp-mm", type=float, default=AMP_M * 1e3,
                   help="sine amplitude (random: half of it as RMS) [mm]")
    p.add_argument("--json", metavar="FILE", help="write the report as JSON")
    p.add_argument("--figure", metavar="FILE.png", help="write a matplotlib figure")
    p.set_defaults(fn=cmd_delay)
    return p
