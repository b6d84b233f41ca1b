"""``rths identify``: step test on a slave's plant, FOPDT fit, proposed PID gains and TSC lead.

Model (the paper's Eq. 1): G(s) = alpha e^(-L s) / (T s + 1), step response of height A:

    y(t) = alpha A (1 - exp(-(t - L) / T))  for t > L,  0 before.

* Tangent at the inflection point (the paper's Fig. 5): at the sample of steepest rise
  (t_i, y_i) with slope s, the tangent crosses y = 0 at L = t_i - y_i / s and the steady
  level alpha A at L + T, so T = alpha A / s. The slope is the steepest secant over 5 samples
  (a boxcar-averaged derivative: no overshoot at the kink a dead time makes) at the test's
  sample rate (``sample_hz``, a DAQ rate); its point is the secant's midpoint. Sensor noise
  biases it (use the least-squares fit then).
* Least squares: (alpha, L, T) minimizing the squared error of the model's step response
  (``scipy.optimize.least_squares``, started from the tangent fit).

Proposed gains (Ziegler-Nichols step-response rule used by the paper, 0.9 T / L and L / 0.3,
divided by alpha for a non-unit gain): P = 0.9 T / (alpha L), Ti = L / 0.3, Td = 0.

TSC lead rule: tau = the delay that remains with the proposed PID alone, measured on the
slave's own loop (the same code the daemon runs) with a 2 Hz sine (the structure's natural
frequency) by cross-correlation. That lead would cancel the residual delay almost fully; the
paper ran with less lead (residual about 0.014 s, corrected by the HPF), so the config's
default TSC lead (``controller.compensator.tau_s``) is smaller on purpose. The residual with
the proposed tau is reported.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from rths_core.compensator_config import TscCompensator
from rths_core.config import Config, load_config
from rths_slave.kinds import emulated_plant

STEP_M = 0.001  # step height A [m]


def step_test(cfg: Config, slave: str, sample_hz: float, duration_s: float = 0.5,
              step_m: float = STEP_M) -> tuple[np.ndarray, np.ndarray]:
    """Open-loop unit-step response of the slave's plant emulator (no controller).

    Returns (t [s], y [m]); the command steps from 0 to ``step_m`` at t = 0 and y[k] is the
    measurement at t[k] (y[0] = 0: at rest).
    """
    dt = 1.0 / sample_hz
    n = int(round(duration_s / dt))
    y = np.zeros(n + 1)
    plant = emulated_plant(cfg, slave, dt, dt)  # the site's seed
    for k in range(n):
        plant.exchange(step_m, 0.0, 0)
        y[k + 1] = plant.disp_m
    return np.arange(n + 1) * dt, y


def fopdt_step(t: np.ndarray, gain: float, dead_time_s: float, lag_s: float,
               step_m: float = STEP_M) -> np.ndarray:
    """alpha A (1 - exp(-(t - L)/T)) for t > L, else 0."""
    tt = np.maximum(t - dead_time_s, 0.0)
    return gain * step_m * (1.0 - np.exp(-tt / lag_s))


def fit_tangent(t: np.ndarray, y: np.ndarray, step_m: float = STEP_M) -> dict:
    """FOPDT by the tangent at the inflection point; returns {"L_s", "T_s", "gain"}."""
    dt = float(t[1] - t[0])
    tail = max(3, y.size // 10)
    y_ss = float(np.mean(y[-tail:]))
    w = max(1, min(5, y.size // 20))  # secant over w samples: a boxcar-averaged slope
    slope = (y[w:] - y[:-w]) / (w * dt)
    i = int(np.argmax(slope))
    s = float(slope[i])
    t_i, y_i = 0.5 * (t[i] + t[i + w]), 0.5 * (y[i] + y[i + w])
    dead = t_i - y_i / s
    return {"L_s": float(dead), "T_s": float(y_ss / s), "gain": y_ss / step_m}


def fit_least_squares(t: np.ndarray, y: np.ndarray, guess: dict,
                      step_m: float = STEP_M) -> dict:
    """FOPDT (alpha, L, T) by nonlinear least squares on the step response."""
    x0 = [guess["gain"], max(guess["L_s"], 0.0), max(guess["T_s"], 1e-4)]

    def resid(p: np.ndarray) -> np.ndarray:
        return (fopdt_step(t, p[0], p[1], p[2], step_m) - y) / step_m

    from scipy import optimize  # noqa: PLC0415 (design time; off the nodes' start-up)
    r = optimize.least_squares(resid, x0, bounds=([1e-6, 0.0, 1e-5], [np.inf, 1.0, 10.0]),
                               x_scale=[1.0, 0.01, 0.01])
    rms = float(np.sqrt(np.mean(r.fun ** 2)))
    return {"gain": float(r.x[0]), "L_s": float(r.x[1]), "T_s": float(r.x[2]),
            "rms_rel": rms}


def propose_pid(dead_time_s: float, lag_s: float, gain: float) -> dict:
    """P = 0.9 T / (alpha L), Ti = L / 0.3, Td = 0."""
    return {"P": 0.9 * lag_s / (gain * dead_time_s), "Ti_s": dead_time_s / 0.3, "Td_s": 0.0}


def _with_controller(cfg: Config, slave: str, **upd) -> Config:
    sc = cfg.sites[slave]
    return cfg.with_site(slave, sc.model_copy(
        update={"controller": sc.controller.model_copy(update=upd)}))


def identify(cfg: Config, slave: str = "actuator", sample_hz: float = 10_000.0) -> dict:
    """Step test + both fits + proposed PID gains and TSC lead (see the module docstring)."""
    from rths.delay_test import sine_delay

    t, y = step_test(cfg, slave, sample_hz)
    tan = fit_tangent(t, y)
    ls = fit_least_squares(t, y, tan)
    pid = propose_pid(tan["L_s"], tan["T_s"], tan["gain"])
    pid_cfg = _with_controller(cfg, slave, enabled=True, p_gain=pid["P"], ti_s=pid["Ti_s"],
                               td_s=0.0, compensator=TscCompensator(order=0))
    pid_only = sine_delay(pid_cfg, slave, 2.0)["delay_xcorr_s"]
    tau = max(pid_only, 0.0)
    with_tau = _with_controller(pid_cfg, slave, compensator=TscCompensator(order=1, tau_s=tau))
    residual = sine_delay(with_tau, slave, 2.0)["delay_xcorr_s"]
    from rths.delay_test import CONVENTION
    return {"slave": slave, "convention": CONVENTION, "model_ff": model_feedforward(cfg, slave),
            "method": "tangent at the inflection point", "sample_hz": sample_hz,
            "L_s": tan["L_s"], "T_s": tan["T_s"], "gain": tan["gain"], **pid,
            "tsc_tau_s": tau, "pid_only_delay_2hz_s": pid_only,
            "residual_delay_2hz_s": residual,
            "least_squares": ls}


def model_feedforward(cfg: Config, slave: str, duration_s: float = 20.0,
                      order: int = 3) -> dict:
    """The inverse plant model of ``compensator = "model_ff"``: a multisine command (0.2..20
    Hz, 1 mm) through the site's emulated plant at its inner step, then the all-pole fit of
    the filtered record (``identify_all_pole``); returns the proposed ``model_coeffs``."""
    from rths_core.numerics.compensation import identify_all_pole, multisine

    site = cfg.sites[slave]
    dt = cfg.run.dt_s / site.plant.substeps
    u = multisine(int(round(duration_s / dt)), dt, 1e-3)
    plant = emulated_plant(cfg, slave, dt, dt)
    y = np.empty(u.size)
    for k, v in enumerate(u):
        plant.exchange(float(v), 0.0, 0)
        y[k] = plant.disp_m
    c = identify_all_pole(u, y, dt, order=order)
    return {"model_coeffs": list(c), "order": order, "record_s": duration_s, "dt_s": dt}


def _print(res: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    ls = res["least_squares"]
    t = Table(title=f"rths identify — {res['slave']} (step test at {res['sample_hz']:g} Hz)",
              caption="delays: " + res.get("convention", ""))
    t.add_column("quantity")
    t.add_column("tangent", justify="right")
    t.add_column("least squares", justify="right")
    t.add_row("dead time L", f"{res['L_s'] * 1e3:.2f} ms", f"{ls['L_s'] * 1e3:.2f} ms")
    t.add_row("lag T", f"{res['T_s'] * 1e3:.2f} ms", f"{ls['T_s'] * 1e3:.2f} ms")
    t.add_row("gain alpha", f"{res['gain']:.4f}", f"{ls['gain']:.4f}")
    t.add_row("P = 0.9 T / (alpha L)", f"{res['P']:.3f}", "")
    t.add_row("Ti = L / 0.3", f"{res['Ti_s'] * 1e3:.1f} ms", "")
    t.add_row("Td", f"{res['Td_s']:.3f} s", "")
    t.add_row("delay with PID alone (2 Hz)", f"{res['pid_only_delay_2hz_s'] * 1e3:.1f} ms", "")
    t.add_row("proposed TSC lead tau", f"{res['tsc_tau_s'] * 1e3:.1f} ms", "")
    t.add_row("residual delay with tau (2 Hz)", f"{res['residual_delay_2hz_s'] * 1e3:.1f} ms",
              "")
    mf = res.get("model_ff")
    if mf:
        t.add_row("model_ff: compensator.coeffs (1/G = c0 + c1 s + ...)",
                  "[" + ", ".join(f"{c:.4g}" for c in mf["model_coeffs"]) + "]", "")
    Console().print(t)


def cmd_identify(args: argparse.Namespace) -> int:
    from rths.delay_test import tool_site

    cfg = load_config(args.config, args.sets)
    args.slave = tool_site(cfg, args.slave)
    res = identify(cfg, args.slave, args.sample_hz)
    _print(res)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0 if all(math.isfinite(res[k]) for k in ("L_s", "T_s", "gain")) else 1


def add_identify_parser(subparsers) -> argparse.ArgumentParser:
    """``rths identify CONFIG [--slave SITE] [--json FILE] [--sample-hz F]``."""
    p = subparsers.add_parser("identify", help="step test: FOPDT fit, PID gains, TSC lead; "
                                               "multisine: model_ff's inverse plant model")
    p.add_argument("config", nargs="?", help="TOML/JSON config (default: built-in defaults)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value")
    p.add_argument("--slave", default=None, metavar="SITE",
                   help="a site of the config (default: its first actuator site, else its "
                        "first site)")
    p.add_argument("--json", metavar="FILE", help="write the result as JSON")
    p.add_argument("--sample-hz", type=float, default=10_000.0,
                   help="sample rate of the step test (DAQ rate) [Hz]")
    p.set_defaults(fn=cmd_identify)
    return p
