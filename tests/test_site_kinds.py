"""A site kind is one unit: the registries (``rths_slave.kinds``, ``rths_master.kinds``, the
spec ``rths_core.site_kinds``) are the one place that knows the kinds; a site's index, kind
and seed come from the config, never its name."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from protocol.slave_out import DISP
from rths.delay_test import make_loop as delay_loop
from rths_core.config import load_config
from rths_slave import kinds
from rths_slave.servo import ServoLoop
from rths_slave.site_loops import make_loop

ROOT = Path(__file__).resolve().parent.parent
PRODUCT = ("protocol", "plant_emulators", "rths_core", "rths_slave", "rths_slave_actuator",
           "rths_slave_table", "rths_master", "recordings", "rths")
REGISTRY_FILES = {"kinds.py", "site_kinds.py"}
KIND_TEST = re.compile(r"""kind\s*[!=]=\s*["'](actuator|table)["']""")


def _offenders(root: Path = ROOT) -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for pkg in PRODUCT:
        for f in sorted((root / pkg).rglob("*.py")):
            if f.name in REGISTRY_FILES:
                continue
            rel = str(f.relative_to(root))
            for i, line in enumerate(f.read_text().splitlines(), 1):
                if KIND_TEST.search(line):
                    found.setdefault(rel, []).append(f"{rel}:{i}: {line.strip()}")
    return found


def test_the_grep_finds_a_kind_switch(tmp_path):
    assert KIND_TEST.search('if site.kind == "table":')
    assert KIND_TEST.search("x = s.kind != 'actuator'")
    assert not KIND_TEST.search('kinds.KINDS["table"]')


def test_no_file_but_the_registries_switches_on_a_kind(tmp_path):
    # the canary: the same scan finds a switch planted in a product package, not in a registry
    (tmp_path / "rths_master").mkdir()
    (tmp_path / "rths_master" / "kinds.py").write_text('ok = site.kind == "table"\n')
    (tmp_path / "rths_master" / "loop.py").write_text('bad = site.kind == "table"\n')
    assert list(_offenders(tmp_path)) == ["rths_master/loop.py"]
    found = _offenders()
    lines = [line for rel in sorted(found) for line in found[rel]]
    assert not lines, "kind switches outside the registries:\n" + "\n".join(lines)


def test_every_config_kind_has_a_registry_entry():
    cfg = load_config(None, [])
    for name in cfg.site_names():
        assert kinds.kind_of(cfg.sites[name]).name == cfg.sites[name].kind


def test_an_unknown_site_is_a_clear_error():
    cfg = load_config(None, [])
    from rths.controller_emulator import make_plant

    for fn in (kinds.site_config, kinds.site_index, kinds.site_seed, make_loop, delay_loop,
               kinds.check_emulated_site, lambda c, n: make_plant(n, c)):
        with pytest.raises(ValueError, match="unknown site 'nope': the config's sites are "
                                             "actuator, table"):
            fn(cfg, "nope")


def test_site_index_and_seed_come_from_the_config_order():
    # the same two kinds under other names, the table first: nothing is read from a name
    cfg = load_config(None, [])
    sites = {"shaker": cfg.sites["table"], "column": cfg.sites["actuator"]}
    cfg2 = cfg.model_copy(update={"sites": sites})
    assert kinds.site_index(cfg2, "shaker") == 0 and kinds.site_index(cfg2, "column") == 1
    assert kinds.site_seed(cfg2, "column") == cfg.run.seed + 100
    assert make_loop(cfg2, "shaker").kind.name == "table"


def _trace(loop, n=300):
    y = np.empty(n)
    for k in range(n):
        r = 0.002 * np.sin(2 * np.pi * 2.0 * k * loop.dt)
        loop.step(r, 0.0, 0.0, 0.0)
        y[k] = loop.out[DISP]
    return y


def test_the_delay_test_seeds_with_the_sites_seed():
    cfg = load_config(None, ["sites.table.plant.disp_noise_std_m=1e-4",
                             "sites.table.plant.quantization_m=0"])
    site = cfg.sites["table"]
    own = _trace(ServoLoop(site, cfg.run.dt_s, seed=kinds.site_seed(cfg, "table")))
    run_seed = _trace(ServoLoop(site, cfg.run.dt_s, seed=cfg.run.seed))
    assert not np.array_equal(own, run_seed)  # the seed does show in the measurement
    np.testing.assert_array_equal(_trace(delay_loop(cfg, "table")), own)


def test_the_emulated_plants_and_the_udp_plant_are_plants():
    from protocol.udp_plant import UdpPlant
    from rths.controller_emulator import make_plant
    from rths_slave.plant import Plant

    cfg = load_config(None, [])
    for name in cfg.site_names():
        loop = make_loop(cfg, name)
        assert isinstance(loop.plant, Plant)
        # the controller emulator serves the very class the slave steps
        assert type(make_plant(name, cfg)) is type(loop.plant)
    udp = UdpPlant("udp/127.0.0.1:9", "table", 0.001, 3)
    try:
        assert isinstance(udp, Plant)
    finally:
        udp.close()
