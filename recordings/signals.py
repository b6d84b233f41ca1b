"""The physical signals the report draws, read from a recording by message field name.

This is the one place that knows which message field carries which quantity; when the
protocol changes (per-DOF / per-site lists in ``State``), only this module changes. Every
signal is a float array on the step grid seq = 0..n (index = step, t = seq·Δt; NaN where a
step has no message). Sites are the streams ``<site>/target`` + ``<site>/feedback``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from recordings.streams import NativeRecording, load_recording
from rths_core.config import upgrade_legacy
from rths_core.site_kinds import spec as site_kind_spec

STATE = "master/state"
LINK = "master/link"


@dataclass(frozen=True)
class RunSignals:
    rec: NativeRecording

    # -- recording-wide

    @property
    def n(self) -> int:
        return self.rec.last_seq + 1

    @property
    def t_s(self) -> np.ndarray:
        return np.arange(self.n) * self.rec.dt_s

    @property
    def pace(self) -> str:
        return self.rec.pace

    @property
    def cfg(self) -> dict[str, Any]:
        return self.rec.config

    def cfg_value(self, dotted: str, default: Any = None) -> Any:
        node: Any = self.cfg
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return default
            node = node[part]
        return node

    @property
    def site_configs(self) -> dict[str, dict]:
        """Per site (config order) its stored config section; a recording of the one-story
        form (sections ``actuator``/``table``) is read as the config reads it."""
        cfg = self.cfg
        if cfg and "sites" not in cfg:
            cfg = upgrade_legacy(cfg, endpoints=False)
        sites = cfg.get("sites") or {}
        return {str(n): (c if isinstance(c, dict) else {}) for n, c in sites.items()}

    @property
    def sites(self) -> list[str]:
        """Site names in the config's order (the order of the State's per-site lists)."""
        named = list(self.site_configs)
        if named:
            return named
        return [s.split("/")[0] for s in self.rec.streams if s.endswith("/feedback")]

    def site_config(self, site: str) -> dict:
        """The stored config of ``site``; a site the recording's config lacks is an error."""
        cfgs = self.site_configs
        if site not in cfgs:
            raise ValueError(f"site {site!r} is not in this recording's config (sites: "
                             f"{', '.join(cfgs) or 'none stored'})")
        return cfgs[site]

    def kind(self, site: str) -> str:
        """The site's kind from the recording's stored config (never from its name)."""
        kind = self.site_config(site).get("kind")
        if not kind:
            raise ValueError(f"site {site!r}: the recording's config names no kind")
        return str(kind)

    def sites_of(self, kind: str) -> list[str]:
        return [s for s in self.site_configs if self.kind(s) == kind]

    def first_of(self, kind: str, site: str | None = None) -> str:
        """``site`` (checked to be a ``kind`` site) or the recording's first ``kind`` site."""
        if site is not None:
            if self.kind(site) != kind:
                raise ValueError(f"site {site!r} is a {self.kind(site)} site, not a {kind}")
            return site
        of = self.sites_of(kind)
        if not of:
            raise ValueError(f"this recording has no {kind} site (sites: "
                             f"{', '.join(self.sites) or 'none'})")
        return of[0]

    @property
    def n_dof(self) -> int:
        s = self.rec.streams.get(STATE)
        cols = s.columns if s is not None else {}
        return sum(1 for c in cols if c.startswith("disp_m["))

    def _site_index(self, site: str) -> int:
        """The site's index in the State's per-site lists (config order)."""
        self.site_config(site)
        return self.sites.index(site)

    def _dof(self, site: str) -> int:
        """The DOF a site acts on, from its kind's location field (rths_core.site_kinds)."""
        return site_kind_spec(self.kind(site)).dofs(self.site_config(site))[0]

    @property
    def status(self) -> tuple[str, str]:
        """("completed" | "aborted" | "incomplete", abort reason)."""
        status, reason = "incomplete", ""
        for e in self.rec.events:
            if e.stream == STATE and e.fields.get("command") in ("end", "abort"):
                status = "completed" if e.fields["command"] == "end" else "aborted"
                reason = e.fields.get("reason", "")
        return status, reason

    def _col(self, stream: str, field: str) -> np.ndarray:
        s = self.rec.streams.get(stream)
        if s is None or field not in s.columns:
            return np.full(self.n, np.nan)
        return s.on_grid(field, self.n)

    def _site_col(self, stream: str, base: str, unit: str, site: str) -> np.ndarray:
        """Per-site field of the master's stream: ``<base>_<site>_<unit>`` / ``<base>_<site>``
        today, ``<base>_<unit>[i]`` (i = the site's index) in the per-site protocol."""
        s = self.rec.streams.get(stream)
        cols = s.columns if s is not None else {}
        named = f"{base}_{site}_{unit}" if unit else f"{base}_{site}"
        if named in cols:
            return self._col(stream, named)
        i = self._site_index(site)
        listed = f"{base}_{unit}[{i}]" if unit else f"{base}[{i}]"
        return self._col(stream, listed)

    # -- the numerical model (state)

    def floor_disp_m(self, dof: int) -> np.ndarray:
        """Relative displacement x of floor ``dof`` (0 = first floor) [m]."""
        return self._col(STATE, f"disp_m[{dof}]")

    def drift_m(self, story: int = 1) -> np.ndarray:
        """Drift of story ``story`` (1-based) of a shear building: x_s - x_{s-1} [m]."""
        x = self.floor_disp_m(story - 1)
        return x - self.floor_disp_m(story - 2) if story > 1 else x

    def vel_mps(self, dof: int = 0) -> np.ndarray:
        return self._col(STATE, f"vel_mps[{dof}]")

    def ground_accel_mps2(self) -> np.ndarray:
        return self._col(STATE, "ground_accel_mps2")

    def abs_accel_mps2(self, dof: int = 0) -> np.ndarray:
        """x'' + z'' (absolute floor acceleration)."""
        return self._col(STATE, f"abs_accel_mps2[{dof}]")

    def restoring_n(self, dof: int = 0) -> np.ndarray:
        return self._col(STATE, f"restoring_n[{dof}]")

    def _actuator(self, site: str | None) -> str:
        return self.first_of("actuator", site)

    def force_meas_n(self, site: str | None = None) -> np.ndarray:
        """Measured specimen force f_m the master received (first actuator site default)."""
        return self._col(STATE, f"force_meas_n[{self._site_index(self._actuator(site))}]")

    def force_corr_n(self, site: str | None = None) -> np.ndarray:
        """Corrected specimen force f~_m the model used."""
        return self._col(STATE, f"force_corr_n[{self._site_index(self._actuator(site))}]")

    def amd_force_model_n(self, site: str | None = None) -> np.ndarray:
        """AMD force on the model (measured reaction x s_amd) at the table's floor (the first
        table site by default; none: NaN)."""
        if site is None and not self.sites_of("table"):
            return np.full(self.n, np.nan)
        return self._col(STATE, f"control_n[{self._dof(self._table(site))}]")

    def amd_cmd_model_n(self, site: str | None = None) -> np.ndarray:
        """Desired control force u = -G x' on the model (the table's target q_d x s_amd)."""
        if site is None and not self.sites_of("table"):
            return np.full(self.n, np.nan)
        site = self._table(site)
        return self._col(f"{site}/target", "force_n") * amd_force_scale(self, site)

    def rtt_ns(self, site: str) -> np.ndarray:
        """Round trip of the site's exchange [ns]; -1 = miss."""
        return self._site_col(STATE, "rtt", "ns", site)

    def misses(self, site: str) -> np.ndarray:
        """Consecutive misses of the site (0 = answered in time)."""
        return self._site_col(STATE, "misses", "", site)

    # -- sites (targets and feedback)

    def desired_disp_m(self, site: str) -> np.ndarray:
        return self._col(f"{site}/target", "disp_m")

    def measured_disp_m(self, site: str) -> np.ndarray:
        return self._col(f"{site}/feedback", "disp_m")

    def _table(self, site: str | None) -> str:
        return self.first_of("table", site)

    def amd_stroke_m(self, site: str | None = None) -> np.ndarray:
        """AMD mass stroke of a table site (the first by default) [m]."""
        return self._col(f"{self._table(site)}/feedback", "amd_stroke_m")

    def amd_vel_mps(self, site: str | None = None) -> np.ndarray:
        return self._col(f"{self._table(site)}/feedback", "amd_vel_mps")

    def amd_reaction_n(self, site: str | None = None) -> np.ndarray:
        """Physical AMD reaction measured by the table site [N]."""
        return self._col(f"{self._table(site)}/feedback", "force_n")

    # -- the delay-tolerant link over time (LinkStats on master/link; none in lockstep)

    def link_sites(self) -> list[str]:
        """The sites with link samples, in config order (none: a lockstep recording)."""
        have = {e.fields.get("site") for e in self.rec.events
                if e.stream == LINK and e.msg_type == "LinkStats"}
        return [s for s in self.sites if s in have]

    def link_stats(self, site: str) -> dict[str, np.ndarray]:
        """The site's link samples in their order: every numeric ``LinkStats`` field (ns,
        fraction, counts; ``protocol.messages``) as an array, plus ``t_s`` = seq·Δt [s] (the
        step sampled; the last sample, after the end, at the last step)."""
        rows = [e.fields for e in self.rec.events if e.stream == LINK
                and e.msg_type == "LinkStats" and e.fields.get("site") == site]
        out = {k: np.array([r[k] for r in rows], dtype=float) for k in (rows[0] if rows else {})
               if k != "site"}
        out["t_s"] = out.get("seq", np.zeros(0)) * self.rec.dt_s
        return out


def load_signals(path: Path | str, needed_for: str = "report") -> RunSignals:
    return RunSignals(load_recording(path, needed_for))


# -- config values the figures need (section names change with the sites refactor)


def _first(sig: RunSignals, *dotted: str, default: Any = None) -> Any:
    for d in dotted:
        v = sig.cfg_value(d)
        if v is not None:
            return v
    return default


def disp_scale(sig: RunSignals, site: str | None = None) -> float:
    """Specimen deformation per story drift s_d [-] of an actuator site (the first)."""
    return float(sig.site_config(sig.first_of("actuator", site)).get("disp_scale", 0.5))


def amd_force_scale(sig: RunSignals, site: str | None = None) -> float:
    """Force on the model per newton of physical AMD reaction s_amd [-] of a table site."""
    return float(sig.site_config(sig.first_of("table", site)).get("amd_force_scale", 1.0))


def amd_control_on(sig: RunSignals) -> bool:
    return bool(_first(sig, "amd_control.enabled", default=False))


def amd_limits(sig: RunSignals, site: str | None = None) -> dict[str, float]:
    """AMD limit sensor and stopper [m], max force [N] and velocity [m/s] (Table 1) of a
    table site (the first)."""
    amd = sig.site_config(sig.first_of("table", site)).get("amd") or {}
    return {k: float(amd.get(k, d)) for k, d in (("limit_sensor_m", 0.395),
                                                  ("stopper_m", 0.408),
                                                  ("max_force_n", 1500.0),
                                                  ("max_velocity_mps", 1.5))}


def deadline_s(sig: RunSignals) -> float:
    """Realtime feedback deadline after a target's send [s]."""
    return float(_first(sig, "timing.deadline_fraction", default=0.85)) * sig.rec.dt_s
