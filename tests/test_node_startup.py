"""A node's start-up imports no scipy module it does not use: the CLI's parser (every
subcommand registered), the node's modules and its configure-time objects (each site's servo
loop, the master's ground motion) run in a fresh interpreter, which then lists the heavy
modules it holds. scipy.signal and scipy.stats alone took ~1.5 s of CPU (seconds of wall time
on a loaded machine) in every node process, and most process tests start four of them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT_DIR = Path(__file__).resolve().parent.parent
HEAVY = ("scipy.signal", "scipy.stats", "scipy.integrate", "scipy.optimize", "scipy.interpolate",
         "matplotlib")

PROBE = """
import json, sys
from rths.cli import build_parser
build_parser()
from rths_core.config import load_config
import rths.nodes, rths.daemon, rths.operator, protocol.zenoh_transport
cfg = load_config("examples/paper/elcentro20_amd.toml")
role = sys.argv[1]
if role == "slave":
    import rths_slave.runtime
    from rths_slave.site_loops import make_loop
    for s in cfg.site_names():
        make_loop(cfg, s).step(0.001, 0.0, 0.0, 0.0)
elif role == "master":
    import rths_master.loop, rths_master.summary, rths.preflight
    from rths_master.ground import prepare_ground
    prepare_ground(cfg)
else:
    import recordings.recorder, recordings.meta, rths.preflight
if len(sys.argv) > 2:  # the canary: a module that does use scipy.signal
    import rths_core.metrics, numpy as np
    rths_core.metrics.delay_xcorr(np.ones(8), np.ones(8), 0.01)
print(json.dumps(sorted(m for m in sys.modules if m.startswith(("scipy", "matplotlib", "numpy")))))
"""


def _modules(role: str, *extra: str) -> set[str]:
    r = subprocess.run([sys.executable, "-c", PROBE, role, *extra], cwd=ROOT_DIR,
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    return set(json.loads(r.stdout.splitlines()[-1]))


@pytest.mark.parametrize("role", ["slave", "master", "recorder"])
def test_node_startup_skips_heavy_modules(role: str) -> None:
    mods = _modules(role)
    assert "numpy" in mods  # the probe sees what the node imported
    assert not [m for m in HEAVY if m in mods], sorted(m for m in mods if m.startswith("scipy"))


def test_probe_sees_scipy_signal_when_used() -> None:
    """The canary: the same probe reports scipy.signal once a function that needs it ran."""
    assert "scipy.signal" in _modules("recorder", "canary")
