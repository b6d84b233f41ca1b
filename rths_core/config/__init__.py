"""Run configuration: frozen, validated data loaded from TOML (or JSON) and passed explicitly.

Every field carries its unit in its name or in its description. ``load_config`` reads a file,
applies ``--set dotted.key=value`` overrides and validates once; errors name the file and the
field. ``config_hash`` fingerprints what every node must agree on (the handshake compares it).

One module per job, every public name re-exported here (``from rths_core.config import X``):
``base`` (the frozen, finite base), ``run`` (run, ground motion), ``model`` (the numerical
substructure), ``feedback`` (AMD control, force correction), ``plants`` (emulated plants and
specimens), ``sites`` (the site kinds, their controller), ``runtime`` (timing, recording,
safety), ``network``, ``link`` (the coupling), ``legacy`` (the old one-story form), ``root``
(``Config``, its hash and schema), ``errors`` (``ConfigError``), ``loading`` (file, overrides,
validation).
"""

from rths_core.config.base import NonNeg, Positive
from rths_core.config.errors import ConfigError
from rths_core.config.feedback import AmdControlConfig, ForceCorrectionConfig
from rths_core.config.legacy import upgrade_legacy
from rths_core.config.link import LinkConfig, LinkSiteConfig
from rths_core.config.loading import (
    PATH_KEYS,
    apply_overrides,
    load_config,
    read_config_data,
    validate_config,
)
from rths_core.config.model import (
    DampingConfig,
    ModelConfig,
    OpenSeesConfig,
    PartitionConfig,
    SpringConfig,
)
from rths_core.config.network import NetworkConfig, SecurityConfig, default_endpoints
from rths_core.config.plants import (
    AmdPlantConfig,
    HydraulicPlantConfig,
    RCColumnConfig,
    TablePlantConfig,
    VrthsPlantConfig,
)
from rths_core.config.root import Config, config_hash, config_schema
from rths_core.config.run import MIN_RETURN_S, MIN_TAPER_S, GroundMotionConfig, RunConfig
from rths_core.config.runtime import RecordingConfig, SafetyConfig, TimingConfig
from rths_core.config.sites import (
    RESERVED_NODE_NAMES,
    SITE_KINDS,
    ActuatorSite,
    ActuatorSlaveConfig,
    PidConfig,
    SiteConfig,
    TableSite,
    TableSlaveConfig,
    check_amd_substep,
)

__all__ = [
    "Positive", "NonNeg", "RunConfig", "MIN_RETURN_S", "MIN_TAPER_S", "GroundMotionConfig",
    "DampingConfig", "SpringConfig", "PartitionConfig", "OpenSeesConfig", "ModelConfig",
    "AmdControlConfig", "ForceCorrectionConfig", "PidConfig", "VrthsPlantConfig",
    "HydraulicPlantConfig", "RCColumnConfig", "ActuatorSite", "ActuatorSlaveConfig",
    "TablePlantConfig", "AmdPlantConfig", "TableSite", "TableSlaveConfig", "SiteConfig",
    "SITE_KINDS", "RESERVED_NODE_NAMES", "TimingConfig", "default_endpoints", "SecurityConfig",
    "NetworkConfig", "RecordingConfig", "SafetyConfig", "LinkSiteConfig", "LinkConfig",
    "upgrade_legacy", "check_amd_substep", "Config", "ConfigError", "apply_overrides",
    "read_config_data", "validate_config", "PATH_KEYS", "load_config", "config_hash",
    "config_schema",
]
