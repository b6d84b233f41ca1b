"""A Foxglove layout of a run: the console's charts as Foxglove panels, on the channel names of
the bridge and the export (``rths/<run>/<stream>``; a topic without a leading ``/`` is quoted
in Foxglove's message paths). ``foxglove_layout_paper.json`` (shipped) is the paper's test
(an ``actuator`` and a ``table`` site) for run id ``paper``: ``rths master --run-id paper``,
``rths play FILE --run-id paper``; ``rths foxglove-bridge ... --layout F.json`` writes one for
any run and config.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rths_master.kinds import KINDS

PAPER = Path(__file__).with_name("foxglove_layout_paper.json")


def _p(run: str, stream: str, field: str, label: str) -> dict[str, Any]:
    return {"value": f'"rths/{run}/{stream}".{field}', "enabled": True, "label": label,
            "timestampMethod": "receiveTime"}


def _plot(title: str, paths: list[dict], **extra: Any) -> dict[str, Any]:
    return {"title": title, "paths": paths, "showLegend": True, "legendDisplay": "floating",
            "showXAxisLabels": True, "showYAxisLabels": True, "isSynced": True,
            "xAxisVal": "timestamp", **extra}


def _split(panels: list[str], direction: str) -> Any:
    if len(panels) == 1:
        return panels[0]
    half = len(panels) // 2
    return {"direction": direction, "first": _split(panels[:half], _other(direction)),
            "second": _split(panels[half:], _other(direction)),
            "splitPercentage": 100.0 * half / len(panels)}


def _other(d: str) -> str:
    return "column" if d == "row" else "row"


def layout(run: str, sites: dict[str, str], n_dof: int = 1) -> dict[str, Any]:
    """The layout for run ``run`` with ``sites`` (name -> kind, config order)."""
    cfg: dict[str, Any] = {}
    st = "master/state"
    cfg["Plot!drift"] = _plot("floor displacement x [m]", [
        _p(run, st, f"disp_m[{j}]", f"floor {j + 1}") for j in range(n_dof)])
    cfg["Plot!accel"] = _plot("absolute floor acceleration [m/s^2]", [
        _p(run, st, f"abs_accel_mps2[{j}]", f"floor {j + 1}") for j in range(n_dof)])
    cfg["Plot!rtt"] = _plot("round trip per site [ns] (-1: miss)", [
        _p(run, st, f"rtt_ns[{i}]", name) for i, name in enumerate(sites)])
    for i, (name, kind) in enumerate(sites.items()):
        cfg[f"Plot!track-{name}"] = _plot(f"{name}: target vs measured [m]", [
            _p(run, f"{name}/target", "disp_m", "target"),
            _p(run, f"{name}/feedback", "disp_m", "measured")])
        cfg[f"Plot!force-{name}"] = _plot(f"{name}: force measured / corrected [N]", [
            _p(run, st, f"force_meas_n[{i}]", "measured"),
            _p(run, st, f"force_corr_n[{i}]", "corrected")])
        if KINDS[kind].has_amd:
            cfg[f"Plot!amd-{name}"] = _plot(f"{name}: AMD stroke [m]", [
                _p(run, f"{name}/feedback", "amd_stroke_m", "stroke")])
        else:
            cfg[f"Plot!loop-{name}"] = _plot(
                f"{name}: hysteresis, force [N] vs deformation [m]",
                [_p(run, f"{name}/feedback", "force_n", "force")], xAxisVal="custom",
                xAxisPath={"value": f'"rths/{run}/{name}/feedback".disp_m', "enabled": True})
    cfg["StateTransitions!status"] = {"paths": [
        {"value": f'"rths/{run}/{name}/status".state', "timestampMethod": "receiveTime"}
        for name in sites], "isSynced": True}
    cfg["RawMessages!state"] = {"topicPath": f'"rths/{run}/{st}"', "diffEnabled": False,
                                "expansion": "auto"}
    ids = list(cfg)
    return {"configById": cfg, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": _split(ids, "row")}


def write_layout(path: Path | str, run: str, sites: dict[str, str], n_dof: int = 1) -> Path:
    path = Path(path)
    path.write_text(json.dumps(layout(run, sites, n_dof), indent=2) + "\n")
    return path


if __name__ == "__main__":  # regenerate the shipped layout of the paper's test
    write_layout(PAPER, "paper", {"actuator": "actuator", "table": "table"})
    print(PAPER)
