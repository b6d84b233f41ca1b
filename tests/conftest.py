"""Shared fixtures. ``recorded``: the CLI tests' short recordings, one run per session;
``figure``: a fault-matrix test reports what it measured (``make faults``);
``netns_hosts``: hosts as network namespaces (``harness.NetnsHosts``), deleted after the test."""

from __future__ import annotations

import json
import os

import pytest

FIGURES_ENV = "RTHS_FAULT_FIGURES"  # a JSON-lines file that `make faults` (bench.faults) reads

# Modules whose tests measure or depend on real time: a realtime run (its deadlines, the
# verdict's timing criteria), a watchdog or a latency bound, a paced playback, a browser, the
# network namespaces. They are marked ``serial``: `make test` runs them alone, after the rest
# has run on two workers (pytest-xdist), so no other test's CPU shifts their clock. A module
# whose tests mostly read recordings marks its realtime ones ``@pytest.mark.serial`` itself
# (test_e2e_zenoh); one whose realtime recording tolerates a loaded machine (``REALTIME``:
# misses held and counted) and only reads it runs on the workers (test_figures,
# test_recording_tools).
SERIAL = {
    "test_compose", "test_console", "test_console_browser", "test_console_live",
    "test_console_run", "test_daemons", "test_deadline_policy",
    "test_delay_proxy", "test_distant_stop", "test_distant_zenoh",
    "test_fault_dead_node", "test_fault_link_cut", "test_fault_recorder",
    "test_fault_rogue_payload", "test_fault_run_ends",
    "test_late_target", "test_latency_tool", "test_link_sizing",
    "test_multihost", "test_multihost_distant", "test_netns",
    "test_orphans", "test_play",
    "test_supervisor", "test_supervisor_strategies",
    "test_supervisor_zenoh", "test_udp_e2e", "test_udp_plant", "test_verdict",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module.__name__.rsplit(".", 1)[-1] in SERIAL:
            item.add_marker(pytest.mark.serial)


@pytest.fixture
def figure(request):
    """``figure(row, name, value, unit="ms", worse="high")``: print a measured figure of a fault
    row and, under ``make faults``, append it to ``$RTHS_FAULT_FIGURES`` as one JSON line.
    ``worse``: which direction is the bad one ("high": the worst case is the maximum; "low":
    the minimum), so the matrix can report medians and worst cases over runs."""
    path = os.environ.get(FIGURES_ENV)

    def report(row: str, name: str, value: float, unit: str = "ms",
               worse: str = "high") -> float:
        if worse not in ("high", "low"):
            raise ValueError(f"worse must be 'high' or 'low', not {worse!r}")
        value = float(value)
        print(f"[figure] {row}: {name} = {value:g} {unit}".rstrip())
        if path:
            with open(path, "a", encoding="utf-8") as f:
                f.write(json.dumps({"row": row, "name": name, "value": value, "unit": unit,
                                    "worse": worse, "test": request.node.nodeid}) + "\n")
        return value

    return report


@pytest.fixture(scope="session")
def recorded(tmp_path_factory):
    """``recorded(tmp, name, case, *sets, simulate=False)``: ``rths_cli_helpers.record``'s
    recording, made once per session and copied to ``tmp/<name>.mcap`` for each caller."""
    from rths_cli_helpers import RecordingCache

    return RecordingCache(tmp_path_factory.mktemp("recordings"))


@pytest.fixture
def netns_hosts():
    """``netns_hosts(tag, hub, *hosts, net=N)``: a ``harness.NetnsHosts`` (namespaces on a
    bridge in the hub's, addresses ``10.N.<n>.i``); every one made is deleted after the test.
    Skips where namespaces cannot be made (mark the test ``harness.needs_netns`` too)."""
    from harness import NetnsHosts

    made: list = []

    def make(tag: str, *hosts: str, net: int):
        h = NetnsHosts(tag, hosts, net)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()
