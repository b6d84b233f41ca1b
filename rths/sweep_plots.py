"""A sweep's figures, written beside its table (``rths sweep report TABLE``):

- ``ida.png``: incremental dynamic analysis, peak story drift vs the record's scale, one curve
  per record, with the median and the 16/84 % fractiles over the records;
- ``tuning_map.png``: a metric (J2, an energy error, else the peak drift) over the first two
  numeric axes that are not the scale, a seed or the plant;
- ``exceedance.png``: the probability that the AMD stroke exceeds a value, over every case.

Each is drawn only when the table has what it needs (two scales; two numeric axes; strokes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NOT_GAINS = {"ground_motion.scale", "ground_motion.record", "run.seed", "plant", "case",
             "controller"}


def param_columns(names: list[str]) -> list[str]:
    """The axes' columns: between ``index`` and ``status`` (rows start with their params)."""
    if "index" in names and "status" in names:
        return names[names.index("index") + 1:names.index("status")]
    return []


def _completed(t) -> dict[str, np.ndarray]:
    cols = {n: np.asarray(t.column(n).to_pylist(), dtype=object) for n in t.column_names}
    ok = cols["status"] != "error" if "status" in cols else np.ones(t.num_rows, bool)
    return {n: v[ok] for n, v in cols.items()}


def _float(v: np.ndarray) -> np.ndarray:
    return np.array([np.nan if x is None else float(x) for x in v])


def pick_metric(names: list[str]) -> str:
    for m in ("J2", "verdict.energy_error", *[n for n in names if "energy" in n],
              "tracking.actuator.J2", "peak_drift_m"):
        if m in names:
            return m
    raise ValueError("no metric column (J2, an energy error or peak_drift_m) in the table")


def ida(c: dict[str, np.ndarray], path: Path, plt) -> Path | None:
    if "scale" not in c or "peak_drift_m" not in c or len(set(c["scale"])) < 2:
        return None
    scale, drift = _float(c["scale"]), _float(c["peak_drift_m"])
    n = len(scale)
    records = np.array([str(r) for r in c.get("record", ["record"] * n)], dtype=object)
    aborted = np.array([s == "aborted" for s in c.get("status", [""] * n)])
    tripped = np.array([bool(t) for t in c.get("limit_trips", [0] * n)]) & ~aborted
    grid = np.unique(scale)
    fig, ax = plt.subplots(figsize=(6.8, 4.8))
    curves = []
    for i, r in enumerate(sorted(set(records))):
        sel = records == r
        y = np.array([np.median(drift[sel & (scale == s)]) if np.any(sel & (scale == s))
                      else np.nan for s in grid])
        curves.append(y)
        ax.plot(1e3 * y, grid, "-", lw=1, color=f"C{i % 10}", alpha=0.9, label=r)
    ax.plot(1e3 * drift[~aborted & ~tripped], scale[~aborted & ~tripped], "o", ms=3.5,
            color="0.3", label="completed")
    if tripped.any():
        ax.plot(1e3 * drift[tripped], scale[tripped], "^", ms=6, mfc="none", color="C1",
                label="completed, a limit tripped (e.g. the AMD's)")
    if aborted.any():
        ax.plot(1e3 * drift[aborted], scale[aborted], "x", ms=7, color="C3",
                label="aborted (a site's limit)")
    if len(curves) > 1:
        Y = np.array(curves)
        lo, med, hi = (np.nanpercentile(Y, q, axis=0) for q in (16, 50, 84))
        ax.fill_betweenx(grid, 1e3 * lo, 1e3 * hi, color="0.5", alpha=0.18,
                         label="16-84 % over the records")
        ax.plot(1e3 * med, grid, "-", color="k", lw=2.2, label="median")
    ax.legend(fontsize=7, loc="lower right")
    ax.set(xlabel="peak story drift [mm]", ylabel="scale of the record [-]",
           title=f"IDA: {len(curves)} record(s), {len(grid)} scales")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tuning_map(c: dict[str, np.ndarray], params: list[str], path: Path, plt,
               metric: str | None = None) -> Path | None:
    gains = []
    for p in params:
        if p in NOT_GAINS or p not in c:
            continue
        try:
            v = _float(c[p])
        except (TypeError, ValueError):
            continue
        if len(np.unique(v)) >= 2:
            gains.append(p)
    if len(gains) < 2:
        return None
    metric = metric or pick_metric(list(c))
    gx, gy = gains[:2]
    x, y, z = _float(c[gx]), _float(c[gy]), _float(c[metric])
    ux, uy = np.unique(x), np.unique(y)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if len(ux) * len(uy) <= len(x) and all(np.any((x == a) & (y == b)) for a in ux for b in uy):
        Z = np.array([[np.median(z[(x == a) & (y == b)]) for a in ux] for b in uy])
        m = ax.pcolormesh(ux, uy, Z, shading="nearest", cmap="viridis")
        k = np.unravel_index(np.nanargmin(Z), Z.shape)
        ax.plot(ux[k[1]], uy[k[0]], "r*", ms=12, label=f"best {metric} = {Z[k]:.3g}")
    else:  # scattered (random / Latin-hypercube samples)
        m = ax.scatter(x, y, c=z, cmap="viridis", s=28)
        k = int(np.nanargmin(z))
        ax.plot(x[k], y[k], "r*", ms=12, label=f"best {metric} = {z[k]:.3g}")
    fig.colorbar(m, ax=ax, label=metric)
    ax.legend(fontsize=8)
    ax.set(xlabel=gx, ylabel=gy, title=f"tuning map: {metric} (median over the other axes)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def exceedance(c: dict[str, np.ndarray], path: Path, plt) -> Path | None:
    if "peak_amd_stroke_m" not in c:
        return None
    s = np.sort(_float(c["peak_amd_stroke_m"]))
    s = s[np.isfinite(s)]
    if s.size < 2 or not np.any(s > 0):
        return None
    p = 1.0 - np.arange(s.size) / s.size  # P(stroke >= s_i)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.step(1e3 * s, p, where="post", color="C3")
    ax.set(xlabel="peak AMD stroke [mm]", ylabel="probability of exceedance [-]",
           title=f"AMD stroke over {s.size} cases", ylim=(0, 1.02))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report(t, folder: str | Path, metric: str | None = None) -> list[Path]:
    """Every figure the table ``t`` (pyarrow) supports, as PNGs in ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    c = _completed(t)
    if not c or not len(next(iter(c.values()))):
        return []
    params = param_columns(t.column_names)
    out = [ida(c, folder / "ida.png", plt),
           tuning_map(c, params, folder / "tuning_map.png", plt, metric),
           exceedance(c, folder / "exceedance.png", plt)]
    return [p for p in out if p is not None]
