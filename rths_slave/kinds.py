"""The slave side's site-kind registry: one ``SiteKind`` per ``kind`` of a site config, giving
everything kind-specific (the emulated plant, the ideal site, the limits, the safe ramp and
what the servo loop checks). Adding a kind: one entry here and the kind's own package.
Nothing else on the slave side switches on a kind."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from rths_core.config import Config, check_amd_substep
from rths_slave_actuator import plant as actuator
from rths_slave_table import plant as table


@dataclass(frozen=True)
class SiteKind:
    name: str
    # (site, inner_dt_s, step_dt_s, seed) -> rths_slave.plant.Plant: the emulated plant
    emulator: Callable
    # (site, dt_s) -> a loop with ``step`` and ``out``: the ideal site of ``rths simulate``
    ideal: Callable
    # (site, output_limit_m) -> dict: the limits reported in the Hello
    limits: Callable[..., dict]
    safe_ramp_mps: float  # the safe ramp's rate of the command [m/s]
    force_command: bool  # the target's force_n goes to the plant (the AMD's desired reaction)
    refuse_accel: bool  # targets beyond plant.max_accel_mps2 are refused
    flag_saturated_command: bool  # a command at the controller's output limit is flagged
    flag_force: bool  # a measured force beyond plant.max_force_n is flagged
    # (name, site, dt_s) -> None, a ConfigError when the emulated plant cannot run at dt_s
    check_emulator: Callable | None = None


KINDS: dict[str, SiteKind] = {
    "actuator": SiteKind("actuator", actuator.ActuatorEmulator, actuator.IdealActuator,
                         actuator.actuator_limits, actuator.SAFE_RAMP_MPS, force_command=False,
                         refuse_accel=False, flag_saturated_command=True, flag_force=True),
    "table": SiteKind("table", table.TableEmulator, table.IdealTable, table.table_limits,
                      table.SAFE_RAMP_MPS, force_command=True, refuse_accel=True,
                      flag_saturated_command=False, flag_force=False,
                      check_emulator=check_amd_substep),
}


def kind_of(site) -> SiteKind:
    """The registry entry of a site config (its ``kind``)."""
    try:
        return KINDS[site.kind]
    except KeyError:
        raise ValueError(f"unknown site kind {site.kind!r} (kinds: {', '.join(KINDS)})") \
            from None


def site_config(cfg: Config, name: str):
    """The config of site ``name``; an unknown site is a ValueError naming the known ones."""
    if name not in cfg.sites:
        raise ValueError(f"unknown site {name!r}: the config's sites are "
                         f"{', '.join(cfg.site_names())}")
    return cfg.sites[name]


def site_index(cfg: Config, name: str) -> int:
    """Position of site ``name`` in the config (its slot in a Targets message); an unknown
    site is a ValueError."""
    site_config(cfg, name)
    return cfg.site_names().index(name)


def site_seed(cfg: Config, name: str) -> int:
    """Noise seed of site ``name``: run.seed + 100 x its position in the config."""
    return cfg.run.seed + 100 * site_index(cfg, name)


def check_emulated_site(cfg: Config, name: str) -> None:
    """Before a slave starts: its emulated plant can run at the step (a clear error now
    rather than a diverging plant later); nothing to check for a lab controller."""
    site = site_config(cfg, name)
    check = kind_of(site).check_emulator
    if site.plant.kind == "emulator" and check is not None:
        check(name, site, cfg.run.dt_s)


def emulated_plant(cfg: Config, name: str, inner_dt_s: float, step_dt_s: float):
    """Site ``name``'s emulated plant, seeded with the site's seed (``site_seed``)."""
    site = site_config(cfg, name)
    return kind_of(site).emulator(site, inner_dt_s, step_dt_s, site_seed(cfg, name))


def ideal_loop(site, dt_s: float):
    """The ideal site of ``rths simulate`` for a site config."""
    return kind_of(site).ideal(site, dt_s)
