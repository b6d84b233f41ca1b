"""One config case of a sweep on a worker: the validated config run in this process (afap
numerics) and its summary flattened into a row.

Runners: ``simulate`` (``rths.simulate``: ideal sites, the emulated specimens and AMDs with
their limits) and ``inprocess`` (the step core and every site's real slave loop,
``rths.inprocess.run_inprocess``). The row: status, the summary's figures (peaks, per story,
tracking per site), the limit trips, the verdict's criteria when the summary has one, and
J1..J9 when the config is a vRTHS benchmark case (``Case_N.mat`` with the benchmark plant).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

SCALARS = (bool, int, float, str)
SKIP = {"status", "case", "dt_s", "pace", "sites", "per_story", "tracking", "limit_trips",
        "latency", "recording", "security", "link", "verdict", "wall_s", "realtime_factor",
        "run_id", "run_dir", "exit_codes"}


def flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """Scalars of nested dicts as ``prefix.key`` columns; a list of dicts with a ``name`` (or
    ``criterion``/``id``) keyed by it; other lists as their length."""
    if isinstance(value, dict):
        for k, v in value.items():
            flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, list | tuple):
        named = [v for v in value if isinstance(v, dict)
                 and any(isinstance(v.get(n), str) for n in ("name", "criterion", "id"))]
        if named and len(named) == len(value):
            for v in value:
                nk = next(n for n in ("name", "criterion", "id") if isinstance(v.get(n), str))
                flatten(f"{prefix}.{v[nk]}", {k: x for k, x in v.items() if k != nk}, out)
        else:
            out[f"{prefix}.n"] = len(value)
    elif value is None or isinstance(value, SCALARS):
        out[prefix] = value


def summary_row(summary: dict) -> dict[str, Any]:
    """The row of a run's summary (figures only: no wall time, paths or ids)."""
    row: dict[str, Any] = {"status": summary["status"]}
    for k, v in summary.items():
        if k not in SKIP and (v is None or isinstance(v, SCALARS)):
            row[k] = v
    for s in summary.get("per_story", []):
        for k, v in s.items():
            if k != "story":
                row[f"{k}.story{s['story']}"] = v
    flatten("tracking", summary.get("tracking", {}), row)
    trips = summary.get("limit_trips", [])
    row["limit_trips"] = len(trips)
    row["limit_trip"] = trips[0]["text"] if trips else ""
    if summary.get("verdict") is not None:  # the run's verdict and its criteria (issue 21)
        verdict_columns(summary["verdict"], row)
    if row.get("abort_reason") is None:
        row["abort_reason"] = ""
    return row


def verdict_columns(v: dict, row: dict[str, Any]) -> None:
    """The verdict as columns: ``verdict`` (valid / questionable / invalid), its reason, each
    judged criterion's value and status per site (``verdict.j2.actuator.value``; ``run`` for a
    run-wide one) and the per-site monitor figures (``verdict.sites.<site>.<figure>``). Not
    the timing section (wall clock: a retried case must give the same row) nor each
    criterion's thresholds (the config's). A criterion not judged (a site below
    ``acceptance.min_peak_*``) has no column in its row: null in the table."""
    row["verdict"] = v["verdict"]
    row["verdict.reason"] = v.get("reason", "")
    for r in v.get("criteria", []):
        key = f"verdict.{r['criterion']}.{r.get('site') or 'run'}"
        row[f"{key}.value"] = r["value"]
        row[f"{key}.status"] = r["status"]
    flatten("verdict.sites", v.get("sites", {}), row)


_CASE_MAT = re.compile(r"Case_(\d)\.mat$")


def benchmark_case(cfg) -> int | None:
    """The vRTHS case number of a config that is one (its matrices from ``Case_N.mat``, an
    actuator on the benchmark plant), else None."""
    m = getattr(cfg.model, "matrices_file", "") or ""
    hit = _CASE_MAT.search(str(m))
    site = cfg.sites.get("actuator")
    plant = getattr(site, "plant", None)
    if hit and plant is not None and getattr(plant, "model", "") == "vrths":
        return int(hit.group(1))
    return None


def config_row(payload: dict) -> dict[str, Any]:
    """Run ``payload["config"]`` (a validated config's JSON dump) with ``payload["runner"]``;
    the row."""
    from rths_core.config import validate_config

    cfg = validate_config(payload["config"], "<sweep case>")
    if payload["runner"] == "simulate":
        from rths.simulation import simulate

        summary, rec = simulate(cfg)
    else:
        from rths.inprocess import run_inprocess

        summary, rec = run_inprocess(cfg)
    row = summary_row(summary)
    case = benchmark_case(cfg)
    if case is not None and summary["status"] == "completed":
        from rths.benchmark import runtime_criteria

        j = runtime_criteria(cfg, rec, str(Path(cfg.model.matrices_file).parent), case)
        row.update({k: float(v) for k, v in j.as_dict().items()})
    return row
