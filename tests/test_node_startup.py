"""A node's start-up imports no heavy module it does not use (scipy's signal processing,
matplotlib, cryptography without TLS): ``bench/node_startup.py`` builds the CLI's parser, a
node's modules and its configure-time objects in a fresh interpreter and lists what it loaded.
scipy.signal and scipy.stats alone took ~1.5 s of CPU (seconds of wall time on a loaded
machine) in every node process, and most process tests start four of them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT_DIR = Path(__file__).resolve().parent.parent
HEAVY = ("scipy.signal", "scipy.stats", "scipy.integrate", "scipy.optimize", "scipy.interpolate",
         "matplotlib", "cryptography")


def _modules(role: str, *extra: str) -> set[str]:
    r = subprocess.run([sys.executable, "-m", "bench.node_startup", role, *extra], cwd=ROOT_DIR,
                       capture_output=True, text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    return set(json.loads(r.stdout.splitlines()[-1])["modules"])


@pytest.mark.parametrize("role", ["slave", "master", "recorder"])
def test_node_startup_skips_heavy_modules(role: str) -> None:
    mods = _modules(role)
    assert "numpy" in mods  # the probe sees what the node imported
    assert not [m for m in HEAVY if m in mods], sorted(m for m in mods if m.startswith("scipy"))


def test_probe_sees_scipy_signal_when_used() -> None:
    """The canary: the same probe reports scipy.signal once a function that needs it ran."""
    assert "scipy.signal" in _modules("recorder", "--canary")


@pytest.mark.parametrize("cmd", ["node", "router"])
def test_long_running_commands_build_their_own_parser_alone(cmd: str) -> None:
    """``rths node`` and ``rths router`` parse with their own subcommand only: none of the
    other commands' modules (recordings' window, the benchmark) is imported for them; the
    whole parser (``rths --help``, any other command) is the canary that does import them."""
    probe = f"""
import sys
from rths.cli import build_parser, light_parser
OTHERS = ("recordings.window", "rths.benchmark")
light = light_parser({cmd!r})
print(light._subparsers._group_actions[0].choices.keys() == {{{cmd!r}}},
      light_parser("info") is None, [m for m in OTHERS if m in sys.modules])
build_parser()
print([m for m in OTHERS if m in sys.modules])
"""
    r = subprocess.run([sys.executable, "-c", probe], cwd=ROOT_DIR, capture_output=True,
                       text=True, timeout=120, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.splitlines() == ["True True []", "['recordings.window', 'rths.benchmark']"]
