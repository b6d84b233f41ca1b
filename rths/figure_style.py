"""One look for every figure rths draws (report, diff, benchmark, studies): fonts, mathtext,
line widths, grids, legends that never cover data, vector or raster output.

    fig, ax = figure_style.subplots(plt, 3, 1, figsize=(10, 8), sharex=True)
    ax[0].set_ylabel(figure_style.label(r"drift $x$", units.math("disp")))
    figure_style.legend(ax[0])              # outside the axes, to the right: never on data
    figure_style.save(fig, path, title)     # constrained layout, the format of the suffix

Symbols are matplotlib mathtext (``$\\tilde f_m$``, ``$\\ddot x + \\ddot z$``); every axis
label ends with its unit in brackets (``[mm]``, ``[-]`` for a ratio), which a test checks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["DPI", "FORMATS", "RC", "label", "legend", "pyplot", "save", "subplots"]

FORMATS = ("png", "pdf", "svg")
DPI = 200
RC: dict[str, Any] = {
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "figure.titlesize": 11,
    "mathtext.fontset": "dejavusans",
    "lines.linewidth": 0.8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.frameon": False,
    "savefig.dpi": DPI,
    "pdf.fonttype": 42,  # TrueType in PDFs: editable text in a journal's tools
    "svg.fonttype": "none",  # text stays text in SVGs
}


def pyplot():
    """matplotlib.pyplot on the Agg backend with :data:`RC` applied."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(RC)
    return plt


def subplots(plt, *args: Any, **kwargs: Any):
    """``plt.subplots`` with constrained layout (room for outside legends and the title)."""
    kwargs.setdefault("layout", "constrained")
    return plt.subplots(*args, **kwargs)


def label(text: str, unit: str) -> str:
    """``drift x [mm]``: a quantity and its unit (``-`` for a ratio)."""
    return f"{text} [{unit}]"


def legend(ax, **kwargs: Any):
    """The axes' legend outside it, to the right (never over the data); None without
    labelled artists."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    kwargs.setdefault("loc", "upper left")
    kwargs.setdefault("bbox_to_anchor", (1.01, 1.0))
    kwargs.setdefault("borderaxespad", 0.0)
    return ax.legend(handles, labels, **kwargs)


def save(fig, path: Path, title: str | None = None) -> Path:
    """Write ``fig`` to ``path`` (format from its suffix) with the figure title ``title``."""
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=DPI)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
