"""The report's first page (``rths report``): the test's verdict with its deciding criteria
and every criterion's result (from the summary stored in the recording), and the figure of
the integrity monitors over time (the recording's ``Quality`` samples, master/quality):
per site the tracking indicator, the energy error ratio and the on-line delay, with the
criteria's thresholds."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import msgpack

from protocol.messages import Quality
from recordings.mcap_reader import read_messages
from rths_core.acceptance import AcceptanceConfig, describe

COLOURS = {"valid": "#1a7f37", "questionable": "#9a6700", "invalid": "#cf222e"}


def quality_samples(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Per site its ``Quality`` samples in the order recorded ({} for a recording without)."""
    names = list(Quality.model_fields)
    out: dict[str, list[dict[str, Any]]] = {}
    for m in read_messages(path):
        if m.msg_type != "Quality":
            continue
        try:
            d = dict(zip(names, msgpack.unpackb(m.payload, raw=False)[2:], strict=True))
        except (ValueError, TypeError, msgpack.UnpackException):
            continue  # not this schema (an exported file): no samples from it
        out.setdefault(str(d["site"]), []).append(d)
    return out


def sites_of_kind(info: dict[str, Any], kind: str) -> list[str]:
    """The recording's sites of ``kind`` (``info``: its ``recordings.info.run_info``)."""
    return [n for n, k in info["sites"].items() if k == kind]


def verdict_html(info: dict[str, Any]) -> str:
    """The verdict block at the top of ``index.html`` ("" for a recording without one;
    ``info``: its ``recordings.info.run_info``)."""
    v = info.get("verdict")
    if not v:
        return ""
    name = v["verdict"]
    rows = "".join(
        f"<tr><td>{html.escape(r['criterion'])}</td><td>{html.escape(r.get('site') or 'run')}"
        f"</td><td style='color:{COLOURS[('valid', 'questionable', 'invalid')[r['code']]]}'>"
        f"{r['status']}</td><td>{html.escape(describe(r))}</td></tr>"
        for r in v.get("criteria", []))
    table = (f"<table><tr><th>criterion</th><th>site</th><th>status</th><th>value against "
             f"its thresholds</th></tr>{rows}</table>") if rows else ""
    why = "" if name == "valid" else f": {html.escape(v['reason'])}"
    return (f"<h2 style='color:{COLOURS.get(name, '#000')}'>verdict: {name.upper()}{why}</h2>"
            f"<p>judged on {v.get('judged_steps') or 0:,} steps by the acceptance criteria "
            f"(docs/monitors.md)</p>{table}")


def quality_figure(f, path: Path, dt_s: float, info: dict[str, Any]) -> None:
    """The monitors over time (``quality``), drawn first; nothing without Quality samples.
    ``f``: the report's figure writer (``rths.report._Figures``); ``info``: the recording's
    ``recordings.info.run_info``."""
    samples = quality_samples(path)
    if not samples:
        return
    acc = AcceptanceConfig()  # the thresholds drawn (the defaults; the verdict has the run's)
    plt = f.plt
    from rths import figure_style

    fig, axes = figure_style.subplots(plt, 3, 1, figsize=(9, 7.5), sharex=True)
    tables = set(sites_of_kind(info, "table"))
    ti_ax = {False: axes[0], True: axes[0].twinx() if tables else axes[0]}
    for j, (site, qs) in enumerate(samples.items()):
        t = [q["seq"] * dt_s for q in qs]
        colour = f"C{j}"
        table = site in tables  # a table's indicator is in acceleration: its own axis
        ti_ax[table].plot(t, [q["tracking_indicator"] * (1 if table else 1e6) for q in qs],
                          color=colour, label=site)
        axes[1].plot(t, [100 * q["energy_error_ratio"] for q in qs], color=colour, label=site)
        axes[2].plot(t, [1e3 * q["delay_s"] for q in qs], color=colour, label=site)
    if tables:
        ti_ax[True].set_ylabel(figure_style.label("table", "$(\\mathrm{m/s^2})^2$"))
        figure_style.legend(ti_ax[True], bbox_to_anchor=(1.08, 0.0), loc="lower left")
    for ax, cr, scale in ((axes[1], acc.energy_error, 100), (axes[2], acc.delay, 1e3)):
        for lim, style in ((cr.warn, ":"), (cr.fail, "--")):
            ax.axhline(scale * lim, color="#cf222e", ls=style, lw=0.8)
            ax.axhline(-scale * lim, color="#cf222e", ls=style, lw=0.8)
    axes[0].set_ylabel(figure_style.label("tracking indicator $TI$, actuators", "mm$^2$"))
    axes[1].set_ylabel(figure_style.label("energy error $E_{err}/E_{in}$", "%"))
    axes[2].set_ylabel(figure_style.label("delay (window) $\\tau$", "ms"))
    axes[2].set_xlabel(figure_style.label("simulated time $t$", "s"))
    for ax in axes:
        ax.grid(alpha=0.3)
        figure_style.legend(ax, bbox_to_anchor=(1.08 if tables else 1.01, 1.0))
    f.save(fig, "quality", "Integrity monitors over time (> 0: lag, energy added; "
           "thresholds: warn dotted, fail dashed)")
