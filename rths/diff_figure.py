"""The figure of ``rths diff A B``: per signal, A and B over time, and the difference B - A.

One row per signal (:func:`recordings.diff.signals_of`): on the left both runs, on the right
e = b - a on the same time axis; the row's title gives NRMS, peak difference and delay.
"""

from __future__ import annotations

from pathlib import Path

from recordings.diff import RunDiff
from rths import figure_style
from rths_core.units import Units


def diff_figure(d: RunDiff, path: Path, units: Units) -> Path:
    """Draw ``d`` into ``path`` (png, pdf or svg from its suffix) in ``units``."""
    plt = figure_style.pyplot()
    rows = d.rows
    fig, ax = figure_style.subplots(plt, len(rows), 2, figsize=(12, 1.9 * len(rows) + 1.2),
                                    sharex=True, squeeze=False,
                                    gridspec_kw={"width_ratios": [3, 2]})
    t = units.show(d.t_s, "t")
    for i, r in enumerate(rows):
        a, b = d.series[r.signal]
        k = units.factor(r.quantity)
        unit = units.math(r.quantity)
        left, right = ax[i]
        left.plot(t, a * k, lw=0.9, label=f"A: {d.a.name}")
        left.plot(t, b * k, lw=0.7, label=f"B: {d.b.name}")
        left.set_ylabel(figure_style.label(r.signal, unit), fontsize=8)
        left.set_title(f"{r.signal}: NRMS {r.nrms_pct:.3g} %, peak B−A "
                       f"{units.fmt(r.peak_diff, r.quantity, 3)}, delay "
                       f"{units.fmt(r.delay_s, 'time', 3)}", loc="left")
        right.plot(t, (b - a) * k, lw=0.6, color="C3")
        right.set_ylabel(figure_style.label("B − A", unit), fontsize=8)
        if i == 0:
            figure_style.legend(left, loc="lower left", bbox_to_anchor=(0.0, 1.12), ncols=2)
    for a in ax[-1]:
        a.set_xlabel(figure_style.label("simulated time $t$", units.math("t")))
    return figure_style.save(fig, Path(path), f"B against A, per signal\nA: {d.a}\nB: {d.b}")
