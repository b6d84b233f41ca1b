"""A site kind is one unit: the slave side's registry (``rths_slave.kinds``) is the one place
that knows the kinds; a site's index, kind and seed come from the config, never its name."""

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
# the files of this part of the redesign (the slave side): none may switch on a kind
SLAVE_SIDE = ("rths_slave/", "rths_slave_actuator/", "rths_slave_table/", "plant_emulators/",
              "protocol/udp_plant.py", "rths/controller_emulator.py", "rths/ideal_sites.py",
              "rths/delay_test.py", "rths/identify.py", "rths/nodes.py")
# offenders in other parts, to be emptied when their registries are merged (printed meanwhile)
KNOWN = {"rths_core/config.py", "rths_master/core.py", "rths_master/setup.py",
         "rths_master/model_build.py", "rths_master/summary.py"}
KIND_TEST = re.compile(r"""kind\s*[!=]=\s*["'](actuator|table)["']""")


def _offenders() -> dict[str, list[str]]:
    found: dict[str, list[str]] = {}
    for pkg in PRODUCT:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            if f.name in REGISTRY_FILES:
                continue
            rel = str(f.relative_to(ROOT))
            for i, line in enumerate(f.read_text().splitlines(), 1):
                if KIND_TEST.search(line):
                    found.setdefault(rel, []).append(f"{rel}:{i}: {line.strip()}")
    return found


def test_the_grep_finds_a_kind_switch(tmp_path):
    assert KIND_TEST.search('if site.kind == "table":')
    assert KIND_TEST.search("x = s.kind != 'actuator'")
    assert not KIND_TEST.search('kinds.KINDS["table"]')


def test_no_slave_side_file_switches_on_a_kind():
    found = _offenders()
    for rel in sorted(found):
        if rel in KNOWN:
            print("known (another part's file):", *found[rel], sep="\n  ")
    ours = [line for rel, lines in found.items() if rel.startswith(SLAVE_SIDE)
            for line in lines]
    assert not ours, "kind switches outside the registry:\n" + "\n".join(ours)
    new = sorted(set(found) - KNOWN - {r for r in found if r.startswith(SLAVE_SIDE)})
    print("new offenders in other parts (for the lead):", new)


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
