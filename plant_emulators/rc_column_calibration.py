"""Static cyclic test of the RC column emulator (the paper's Fig. 3B protocol).

    python -m plant_emulators.rc_column_calibration --figure docs/rc_column_static_test.png

prints the summary table (secant stiffness, peak forces, loop energy and residual deformation
per amplitude) and draws the force-deformation figure. This module is the only one of the
package that writes to disk (only from ``main``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from plant_emulators.rc_column import RCColumn, RCColumnParams

__all__ = ["main", "run_protocol", "static_protocol", "summarize"]

PAPER_AMPLITUDES_M = (0.0015, 0.003, 0.0045, 0.006, 0.0075)


def static_protocol(
    amplitudes_m: Sequence[float] = PAPER_AMPLITUDES_M,
    cycles: int = 3,
    points_per_quarter: int = 50,
) -> np.ndarray:
    """Deformation history, m: ``cycles`` full cycles 0 → +a → 0 → −a → 0 per amplitude a.

    Returns an array of length 1 + 4·points_per_quarter·cycles·len(amplitudes_m) that starts
    at 0 and ends at 0; each quarter cycle is sampled linearly.
    """
    if cycles < 1 or points_per_quarter < 1:
        raise ValueError("cycles and points_per_quarter must be >= 1")
    q = np.linspace(0.0, 1.0, points_per_quarter + 1)[1:]
    unit = np.concatenate([q, 1.0 - q, -q, -1.0 + q])
    parts = [np.zeros(1)]
    for a in amplitudes_m:
        if not a > 0.0:
            raise ValueError(f"amplitudes must be > 0, got {a}")
        parts.extend([a * unit] * cycles)
    return np.concatenate(parts)


def run_protocol(column: RCColumn, protocol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Impose ``protocol`` (m) on ``column`` point by point; return (delta_m, force_n)."""
    delta = np.asarray(protocol, dtype=float)
    force = np.empty_like(delta)
    for i, d in enumerate(delta):
        force[i] = column.force(float(d))
    return delta, force


def _cycles(delta: np.ndarray) -> list[tuple[int, int, float]]:
    """(start, end, amplitude) of each full cycle, split at upward zero crossings from 0."""
    starts = [i for i in range(len(delta) - 1) if delta[i] == 0.0 and delta[i + 1] > 0.0]
    out = []
    for j, i0 in enumerate(starts):
        i1 = starts[j + 1] if j + 1 < len(starts) else len(delta) - 1
        out.append((i0, i1, float(np.max(np.abs(delta[i0:i1 + 1])))))
    return out


def summarize(delta: np.ndarray, force: np.ndarray) -> dict[str, list[float]]:
    """Per-amplitude summary of a cyclic test.

    Returns
    -------
    dict
        ``amplitude_m``; ``peak_force_pos_n`` / ``peak_force_neg_n`` (extreme forces over the
        cycles of that amplitude); ``secant_stiffness_n_per_m`` = (F+ − F−)/(δ+ − δ−) at the
        peaks of the first cycle; ``energy_per_cycle_j`` (loop area ∮F dδ of each cycle, mean
        over the cycles of that amplitude); ``energy_first_cycle_j``; ``residual_disp_m``
        (deformation at zero force after the last unloading from +peak, by interpolation).
    """
    delta = np.asarray(delta, float)
    force = np.asarray(force, float)
    cyc = _cycles(delta)
    amps = sorted({round(a, 9) for _, _, a in cyc})
    out: dict[str, list[float]] = {k: [] for k in (
        "amplitude_m", "peak_force_pos_n", "peak_force_neg_n", "secant_stiffness_n_per_m",
        "energy_per_cycle_j", "energy_first_cycle_j", "residual_disp_m")}
    for a in amps:
        mine = [(i0, i1) for i0, i1, aa in cyc if round(aa, 9) == a]
        i0, i1 = mine[0]
        d1, f1 = delta[i0:i1 + 1], force[i0:i1 + 1]
        ip, ineg = int(np.argmax(d1)), int(np.argmin(d1))
        energies = [float(np.trapezoid(force[j0:j1 + 1], delta[j0:j1 + 1])) for j0, j1 in mine]
        allf = np.concatenate([force[j0:j1 + 1] for j0, j1 in mine])
        # residual: last cycle, first zero-force crossing after the positive peak
        j0, j1 = mine[-1]
        dl, fl = delta[j0:j1 + 1], force[j0:j1 + 1]
        k = int(np.argmax(dl))
        res = float("nan")
        for m in range(k, len(fl) - 1):
            if fl[m] > 0.0 >= fl[m + 1]:
                t = fl[m] / (fl[m] - fl[m + 1])
                res = float(dl[m] + t * (dl[m + 1] - dl[m]))
                break
        out["amplitude_m"].append(float(a))
        out["peak_force_pos_n"].append(float(allf.max()))
        out["peak_force_neg_n"].append(float(allf.min()))
        out["secant_stiffness_n_per_m"].append(float((f1[ip] - f1[ineg]) / (d1[ip] - d1[ineg])))
        out["energy_per_cycle_j"].append(float(np.mean(energies)))
        out["energy_first_cycle_j"].append(energies[0])
        out["residual_disp_m"].append(res)
    return out


def format_table(summary: dict[str, list[float]]) -> str:
    """Markdown table of ``summarize`` output in mm, kN, kN/mm and J."""
    lines = [
        "| amplitude (mm) | F+ (kN) | F− (kN) | secant (kN/mm) | energy/cycle (J) "
        "| 1st cycle (J) | residual (mm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, a in enumerate(summary["amplitude_m"]):
        lines.append(
            f"| {a * 1e3:.1f} | {summary['peak_force_pos_n'][i] / 1e3:.1f} "
            f"| {summary['peak_force_neg_n'][i] / 1e3:.1f} "
            f"| {summary['secant_stiffness_n_per_m'][i] / 1e6:.2f} "
            f"| {summary['energy_per_cycle_j'][i]:.1f} "
            f"| {summary['energy_first_cycle_j'][i]:.1f} "
            f"| {summary['residual_disp_m'][i] * 1e3:.3f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """Run the paper's protocol (and a larger one to show the backbone), print, and plot."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figure", default=None, help="write the hysteresis figure (PNG) here")
    args = ap.parse_args(argv)

    params = RCColumnParams()
    col = RCColumn(params)
    delta, force = run_protocol(col, static_protocol())
    summary = summarize(delta, force)
    print("Backbone: "
          f"crack ({params.crack_disp_m * 1e3:.2f} mm, {params.crack_force_n / 1e3:.1f} kN), "
          f"yield ({params.yield_disp_m * 1e3:.2f} mm, {params.yield_force_n / 1e3:.1f} kN), "
          f"peak ({params.peak_disp_m * 1e3:.2f} mm, {params.peak_force_n / 1e3:.1f} kN); "
          f"k0 {params.k0_n_per_m / 1e6:.2f}, k1 {params.cracked_stiffness_n_per_m / 1e6:.2f}, "
          f"k2 {params.hardening_stiffness_n_per_m / 1e6:.2f}, "
          f"k3 {params.softening_n_per_m / 1e6:.2f} kN/mm")
    print("\nPaper protocol (±1.5 … 7.5 mm, 3 cycles each):")
    print(format_table(summary))

    big = static_protocol((0.0075, 0.010, 0.015, 0.020, 0.030), cycles=2)
    col2 = RCColumn(params)
    d2, f2 = run_protocol(col2, big)
    print("\nExtended protocol (7.5 … 30 mm, 2 cycles each):")
    print(format_table(summarize(d2, f2)))

    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        env = np.linspace(-0.032, 0.032, 801)
        bb = np.array([params.backbone(float(x)) for x in env])
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
        ax = axes[0]
        ax.plot(delta * 1e3, force / 1e3, lw=1.0, label="emulator, paper protocol")
        ax.plot(env * 1e3, bb / 1e3, "k--", lw=0.8, label="backbone")
        ax.plot(env * 1e3, params.k0_n_per_m * env / 1e3, ":", color="grey", lw=0.8,
                label="k0 = 12.5 kN/mm")
        ax.set_xlim(-9, 9)
        ax.set_ylim(-100, 100)
        ax.set_title("Static cyclic test ±1.5 … ±7.5 mm, 3 cycles (cf. paper Fig. 3B)")
        ax1 = axes[1]
        ax1.plot(d2 * 1e3, f2 / 1e3, lw=1.0, color="C1", label="emulator, extended protocol")
        ax1.plot(env * 1e3, bb / 1e3, "k--", lw=0.8, label="backbone")
        ax1.set_title("Extended protocol ±7.5 … ±30 mm, 2 cycles")
        for a in axes:
            a.set_xlabel("deformation δ (mm)")
            a.set_ylabel("restoring force (kN)")
            a.grid(True, lw=0.3)
            a.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
        print(f"\nfigure written to {args.figure}")


if __name__ == "__main__":
    main()
