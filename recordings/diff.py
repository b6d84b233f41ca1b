"""``rths diff A B``: how far test B is from test A, per signal, on their common steps.

For every signal the two recordings share (story drifts, absolute floor accelerations and
restoring forces of the model; per actuator site its measured displacement and force; per
table site the AMD stroke and reaction), on the steps k where both have a finite value
(t = k·Δt; both recordings must have the same Δt):

    e = b - a
    NRMS  = 100 · rms(e) / rms(a)                    [%]   (0 when e = 0; inf when a = 0 ≠ e)
    peak difference = max|b| - max|a|                 [SI unit of the signal]
    max |e|                                           [SI unit]
    delay = lag of b behind a from the cross-correlation peak (``rths_core.metrics.delay_xcorr``,
            sub-sample; NaN for a signal without motion)   [s]

The peaks are the ones ``rths report`` tabulates (``peak_drift_mm`` of B minus that of A is the
drift row's peak difference, in mm). A against itself is all zeros.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from recordings.signals import RunSignals, load_signals
from rths_core.metrics import delay_xcorr

__all__ = ["DiffError", "DiffRow", "RunDiff", "diff_runs", "signals_of"]


class DiffError(ValueError):
    """Two recordings that cannot be compared step by step (the message says why)."""


@dataclass(frozen=True)
class DiffRow:
    """One signal of A against B; values in the signal's SI unit (``unit``), delay in s."""

    signal: str  # e.g. "drift, story 1"
    quantity: str  # rths_core.units quantity: disp, accel, force
    unit: str  # SI unit of the values
    steps: int  # common steps compared
    peak_a: float
    peak_b: float
    peak_diff: float  # max|b| - max|a|
    max_abs_diff: float  # max|b - a|
    nrms_pct: float  # 100 rms(b - a) / rms(a)
    delay_s: float  # b behind a (NaN: no motion to correlate)


@dataclass(frozen=True)
class RunDiff:
    a: Path
    b: Path
    dt_s: float
    rows: list[DiffRow]
    series: dict[str, tuple[np.ndarray, np.ndarray]]  # signal -> (a, b) on the common grid
    t_s: np.ndarray

    def to_dict(self) -> dict:
        return {"a": str(self.a), "b": str(self.b), "dt_s": self.dt_s,
                "signals": [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                             for k, v in asdict(r).items()} for r in self.rows]}


Signal = tuple[str, str, str, Callable[[RunSignals], np.ndarray]]


def signals_of(s: RunSignals) -> list[Signal]:
    """(name, quantity, SI unit, getter) of every signal a diff compares, in report order.
    Naming: story j = between floors j-1 and j (drift); floor j = DOF j (acceleration,
    restoring force)."""
    n = max(1, s.n_dof)
    out: list[Signal] = []
    for j in range(1, n + 1):
        out.append((f"drift, story {j}", "disp", "m", lambda r, j=j: r.drift_m(j)))
    for j in range(1, n + 1):
        out.append((f"abs. accel., floor {j}", "accel", "m/s^2",
                    lambda r, j=j: r.abs_accel_mps2(j - 1)))
    for j in range(1, n + 1):
        out.append((f"restoring force, floor {j}", "force", "N",
                    lambda r, j=j: r.restoring_n(j - 1)))
    for site in s.sites_of("actuator"):
        out.append((f"{site}: measured disp.", "disp", "m",
                    lambda r, site=site: r.measured_disp_m(site)))
        out.append((f"{site}: measured force", "force", "N",
                    lambda r, site=site: r.force_meas_n(site)))
    for site in s.sites_of("table"):
        out.append((f"{site}: AMD stroke", "disp", "m", lambda r, site=site: r.amd_stroke_m(site)))
        out.append((f"{site}: AMD force", "force", "N",
                    lambda r, site=site: r.amd_reaction_n(site)))
    return out


def _row(name: str, q: str, unit: str, a: np.ndarray, b: np.ndarray, dt_s: float) -> DiffRow:
    e = b - a
    rms_a, rms_e = float(np.sqrt(np.mean(a * a))), float(np.sqrt(np.mean(e * e)))
    nrms = 0.0 if rms_e == 0 else (100.0 * rms_e / rms_a if rms_a > 0 else math.inf)
    if rms_e == 0:
        delay = 0.0 if np.ptp(a) > 0 else math.nan
    elif np.ptp(a) > 0 and np.ptp(b) > 0:
        delay = delay_xcorr(a, b, dt_s)
    else:
        delay = math.nan
    pa, pb = float(np.max(np.abs(a))), float(np.max(np.abs(b)))
    return DiffRow(name, q, unit, int(a.size), pa, pb, pb - pa, float(np.max(np.abs(e))), nrms,
                   delay)


def diff_runs(path_a: Path | str, path_b: Path | str) -> RunDiff:
    """Compare recording B against recording A (see the module docstring)."""
    sa, sb = load_signals(path_a, "diff"), load_signals(path_b, "diff")
    if sa.rec.dt_s != sb.rec.dt_s:
        raise DiffError(f"{path_a} has Δt {sa.rec.dt_s * 1e3:g} ms, {path_b} "
                        f"{sb.rec.dt_s * 1e3:g} ms: a step-by-step diff needs the same Δt")
    names_b = {name for name, *_ in signals_of(sb)}
    n = min(sa.n, sb.n)
    rows, series = [], {}
    for name, q, unit, get in signals_of(sa):
        if name not in names_b:
            continue
        a, b = get(sa)[:n], get(sb)[:n]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.sum() < 2:
            continue
        rows.append(_row(name, q, unit, a[ok], b[ok], sa.rec.dt_s))
        series[name] = (np.where(ok, a, np.nan), np.where(ok, b, np.nan))
    if not rows:
        raise DiffError(f"{path_a} and {path_b} share no signal with common steps")
    return RunDiff(Path(path_a), Path(path_b), sa.rec.dt_s, rows, series,
                   np.arange(n) * sa.rec.dt_s)
