"""``Config``: the whole test's configuration, its checks across sections (sites, partitions,
endpoints, link), its fingerprint ``config_hash`` and its JSON Schema.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from pydantic import Field, model_validator

from rths_core.acceptance import AcceptanceConfig
from rths_core.config.base import _Frozen
from rths_core.config.feedback import AmdControlConfig, ForceCorrectionConfig
from rths_core.config.legacy import upgrade_legacy
from rths_core.config.link import LinkConfig
from rths_core.config.model import ModelConfig
from rths_core.config.network import NetworkConfig
from rths_core.config.run import GroundMotionConfig, RunConfig
from rths_core.config.runtime import RecordingConfig, SafetyConfig, TimingConfig
from rths_core.config.sites import RESERVED_NODE_NAMES, ActuatorSite, SiteConfig, TableSite
from rths_core.site_kinds import SPECS as SITE_KIND_SPECS
from rths_core.site_kinds import spec as site_kind_spec


def _default_sites() -> dict[str, Any]:
    return {"actuator": ActuatorSite(), "table": TableSite()}


class Config(_Frozen):
    run: RunConfig = RunConfig()
    ground_motion: GroundMotionConfig = GroundMotionConfig()
    model: ModelConfig = Field(
        ModelConfig(), description="the numerical substructure (default: the paper's SDOF, "
        "Table 3)")
    amd_control: AmdControlConfig = AmdControlConfig()
    force_correction: ForceCorrectionConfig = ForceCorrectionConfig()
    sites: dict[str, SiteConfig] = Field(
        default_factory=_default_sites,
        description="the slaves of the test by name (node name and key segment "
        "rths/<run>/<site>/...), each of a kind with its own setup, controller, plant, limits")
    timing: TimingConfig = TimingConfig()
    network: NetworkConfig = NetworkConfig()
    recording: RecordingConfig = RecordingConfig()
    safety: SafetyConfig = SafetyConfig()
    link: LinkConfig = LinkConfig()
    acceptance: AcceptanceConfig = Field(
        AcceptanceConfig(), description="the criteria the test is judged by, the Quality "
        "channel's rate, the abort rules (rths_core.acceptance, docs/monitors.md)")

    @model_validator(mode="before")
    @classmethod
    def _legacy(cls, data: Any) -> Any:
        return upgrade_legacy(data)

    @model_validator(mode="after")
    def _sites(self) -> Config:
        if not self.sites:
            raise ValueError("sites: a test needs at least one site")
        for name, site in self.sites.items():
            bad = set(name) & set("/*$#?@ \t.")
            if not name or bad or name in RESERVED_NODE_NAMES:
                raise ValueError(f"sites: {name!r} is not a usable site name (key-safe, not "
                                 f"{', '.join(RESERVED_NODE_NAMES)})")
            sk = site_kind_spec(site.kind)
            n_dof = self.model.known_n_dof
            if name in self.model.partitions:  # it acts where its partition says
                if sk.location != "story":  # a kind whose specimen is part of the model
                    raise ValueError(f"model.partitions.{name}: site {name!r} is a "
                                     f"{site.kind}; a partition stands for a specimen "
                                     f"(an actuator site)")
            elif n_dof is not None or sk.location == "story":  # else matrices whose file
                # was not read: the build checks it (build_model), validation reads no file
                bad = sk.beyond(name, site, self.n_stories, n_dof or 0)
                if bad:
                    raise ValueError(bad)
        unknown = sorted(set(self.model.partitions) - set(self.sites))
        if unknown:
            raise ValueError(f"model.partitions: {', '.join(unknown)} not among the sites "
                             f"({', '.join(self.sites)})")
        for sk in SITE_KIND_SPECS.values():
            at = [sk.where(self.sites[n]) for n in self.site_names(sk.kind)
                  if n not in self.model.partitions]
            dup = {w for w in at if at.count(w) > 1} if sk.exclusive else set()
            if dup:
                raise ValueError(f"sites: more than one {sk.kind} site on {sk.location} "
                                 f"{sorted(dup)}")
        missing = [n for n in ("master", *self.sites, "recorder")
                   if n not in self.network.endpoints]
        if missing:
            raise ValueError(f"network.endpoints: no endpoint for {', '.join(missing)}")
        return self

    @model_validator(mode="after")
    def _link(self) -> Config:
        unknown = sorted(set(self.link.sites) - set(self.sites))
        if unknown:
            verb = "is" if len(unknown) == 1 else "are"
            raise ValueError(f"link.sites: {', '.join(unknown)} {verb} not a site of the test "
                             f"({', '.join(self.sites)})")
        if self.link.coupling == "delay_tolerant":
            for name in self.sites:
                ls = self.link.site(name)
                if ls.playout_ms < self.run.dt_s * 1e3:
                    raise ValueError(f"link: playout_ms of site {name!r} is "
                                     f"{ls.playout_ms:g} ms, less than one step "
                                     f"({self.run.dt_s * 1e3:g} ms): the slave takes its "
                                     f"targets once per tick, so the playout must cover a tick "
                                     f"plus the link's jitter (docs/distributed.md). Size "
                                     f"it from the link: e.g. `--set link.default."
                                     f"playout_ms={3 * self.run.dt_s * 1e3:g}` to start; the "
                                     f"master measures the link at the handshake and proposes "
                                     f"forward_ms and playout_ms (its log, the summary's "
                                     f"link_sizing)")
                if ls.max_age_steps(self.run.dt_s) < ls.ahead_steps(self.run.dt_s):
                    raise ValueError(f"link: max_age_ms of site {name!r} is shorter than its "
                                     f"forward_ms + playout_ms")
        return self

    @property
    def n_dof(self) -> int:
        """Model DOFs (floors), from the model section (``model.n_dof`` for general matrices,
        which load_config reads from the file); a matrices config built in code without it
        reads the file here, at use, never during validation."""
        n = self.model.known_n_dof
        if n is not None:
            return n
        from rths_core.numerics.structure import from_matrices
        return from_matrices(self.model.matrices_file).n_dof

    @property
    def n_stories(self) -> int:
        return self.model.n_stories

    def with_site(self, name: str, site: ActuatorSite | TableSite) -> Config:
        """A copy with site ``name`` replaced by ``site`` (same position)."""
        sites = dict(self.sites)
        sites[name] = site
        return self.model_copy(update={"sites": sites})

    def site_names(self, kind: str | None = None) -> list[str]:
        """Site names in config order (the order of per-site lists on the wire)."""
        return [n for n, s in self.sites.items() if kind is None or s.kind == kind]


def config_hash(cfg: Config) -> str:
    """SHA-256 (16 hex) of what all nodes must agree on: everything but network and out_dir."""
    d = cfg.model_dump(mode="json")
    d.pop("network", None)
    d["run"].pop("out_dir", None)
    d["run"].pop("pace", None)
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_schema() -> dict[str, Any]:
    return Config.model_json_schema()
