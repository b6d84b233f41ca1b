"""The one-story, one-actuator-one-table config form (``[structure]``, ``[actuator]``,
``[table]``, ``[coupling]``) mapped onto ``[model]`` and ``[sites]``.
"""

from __future__ import annotations

from typing import Any

from rths_core.compensator_config import upgrade_controller
from rths_core.config.network import default_endpoints
from rths_core.config.sites import SITE_KINDS


def upgrade_legacy(data: dict[str, Any], *, endpoints: bool = True) -> dict[str, Any]:
    """Map the one-story, one-actuator-one-table form (sections ``structure``, ``actuator``,
    ``table``, ``coupling``) onto ``model`` and ``sites``; the result has no legacy keys. A file
    may mix both forms: legacy sections merge into the sites of the same name (so
    ``--set actuator.plant.stroke_m=...`` still works). A site's controller of the flat
    compensator form (``compensator = "ats"``, ``tsc_tau_s``, ...) gets its compensator as a
    table (``compensator_config.upgrade_controller``)."""
    if not isinstance(data, dict):
        return data
    legacy = {k: data[k] for k in ("actuator", "table", "coupling", "structure") if k in data}
    out = {k: v for k, v in data.items() if k not in legacy}
    st = legacy.get("structure")
    if isinstance(st, dict):  # the one-story model: [structure] = an sdof [model]
        model = out.get("model")
        model = dict(model) if isinstance(model, dict) else {"kind": "sdof"}
        model.update(st)
        out["model"] = model
    sites = out.get("sites")
    if sites is None:
        sites = {"actuator": {"kind": "actuator"}, "table": {"kind": "table"}}
    elif not isinstance(sites, dict):
        return out  # pydantic reports the type error
    sites = {name: (dict(s) if isinstance(s, dict) else s) for name, s in sites.items()}
    for name in ("actuator", "table"):
        if name in legacy:
            base = sites.setdefault(name, {"kind": name})
            if isinstance(base, dict) and isinstance(legacy[name], dict):
                base.update(legacy[name])
    c = legacy.get("coupling")
    if isinstance(c, dict):
        for key, site in (("disp_scale", "actuator"), ("force_scale", "actuator"),
                          ("amd_force_scale", "table")):
            if key in c and isinstance(sites.get(site), dict):
                sites[site][key] = c[key]
    for name, s in sites.items():
        if isinstance(s, dict) and "kind" not in s and name in SITE_KINDS:
            s["kind"] = name  # a site called "actuator" or "table" is of that kind
        if isinstance(s, dict) and "controller" in s:
            s["controller"] = upgrade_controller(s["controller"])
    out["sites"] = sites
    net = out.get("network")
    if endpoints and (not isinstance(net, dict) or "endpoints" not in net):
        net = dict(net) if isinstance(net, dict) else {}
        net["endpoints"] = default_endpoints(["master", *sites, "recorder"])
        out["network"] = net
    return out
