"""The test's verdict for people and scripts: the exit code of a test and the verdict's rows
at the top of the printed summary (``rths run``, ``rths simulate``, ``rths info``).

Exit codes of a test: 0 completed and valid or questionable, 2 aborted (or not completed),
4 completed but invalid (a criterion of ``[acceptance]`` failed: docs/monitors.md).
"""

from __future__ import annotations

import re

from rths_core.acceptance import describe, fmt_value

_MARKUP = re.compile(r"\[/?[a-z ]*\]")  # rich's [bold red]...[/]
EXIT_INVALID = 4

COLOURS = {"valid": "green", "questionable": "yellow", "invalid": "red"}


def exit_code(summary: dict) -> int:
    """0 completed (valid or questionable), 4 completed but invalid, 2 otherwise."""
    if summary.get("status") != "completed":
        return 2
    return EXIT_INVALID if (summary.get("verdict") or {}).get("verdict") == "invalid" else 0


def verdict_rows(summary: dict) -> list[tuple[str, str]]:
    """The verdict's rows (label, text) for the top of a summary table ([] without one):
    the verdict and its deciding criteria, the timing as percentages, the longest stall and
    the period's deviation, the saturation events."""
    v = summary.get("verdict")
    if not v:
        return []
    name = v["verdict"]
    rows = [("verdict", f"[bold {COLOURS.get(name, 'white')}]{name.upper()}[/]"
             + ("" if name == "valid" else f" — {v['reason']}"))]
    if summary.get("status") != "completed":
        rows.append(("judged on", f"the {v.get('judged_steps', 0):,} steps run before the "
                                  "stop"))
    warned = [r for r in v.get("criteria", []) if r["code"] == 1 and name == "invalid"]
    if warned:
        rows.append(("warnings", "; ".join(describe(r) for r in warned)))
    steps = max(int(summary.get("steps") or 0), 1)
    t = v.get("timing") or {}
    misses = int((summary.get("latency") or {}).get("deadline_misses") or 0)
    held = int(t.get("held") or 0)
    rows.append(("deadline misses / held", f"{misses / steps:.2%} ({misses:,}) / "
                                           f"{held / steps:.2%} ({held:,}) of steps"))
    if t.get("realtime") or t.get("stall_max_s"):
        stall = fmt_value(t.get("stall_max_s", 0.0), "s")
        dev = fmt_value(t.get("period_dev_max_s", 0.0), "s")
        judged = "" if t.get("realtime") else " (afap: paced by the exchange, not judged)"
        rows.append(("longest stall / period dev.",
                     f"{stall} (step {t.get('stall_step', 0)}) / {dev}{judged}"))
    if t.get("feedback_age_max_s"):  # the delay-tolerant coupling
        rows.append(("feedback age max / skipped",
                     f"{fmt_value(t['feedback_age_max_s'], 's')} / {t.get('skipped', 0):,} "
                     "steps"))
    for site, m in (v.get("sites") or {}).items():
        ev = m.get("saturation_events") or []
        if ev:
            first = ev[0]
            rows.append((f"{site} saturations", f"{m['saturations']} events, first "
                         f"{first['flag']} at step {first['step']} (t = {first['t_s']:.3f} s, "
                         f"{first['value']:+.4g})"))
        rows.append((f"{site} energy error / TI lag",
                     f"{m['energy_error_ratio']:+.1%} ({m['energy_error_j']:+.4g} J) / "
                     f"{m['tracking_indicator_lag_s'] * 1e3:+.1f} ms"))
    return rows


def verdict_lines(summary: dict) -> list[str]:
    """The verdict's rows as plain text (no markup), for ``rths info`` and the report."""
    return [f"{k}: {_MARKUP.sub('', x)}" for k, x in verdict_rows(summary)]
