"""The import contract of the product packages, read with ``ast`` from the source (module-level
and function-local imports alike, ``TYPE_CHECKING`` ones too).

Layers, bottom to top; a package imports only packages of LOWER layers (and itself), so two
packages of one layer never import each other:

    5  rths                                  the application: CLI, nodes, daemons, tools
    4  recordings                            recorder, MCAP io, meta, replay, export, play
    3  rths_slave | rths_master              slave supervisor + site loops | master
    2  rths_slave_actuator | rths_slave_table   the pure step code of each slave kind
    1  rths_core                             config, numerics, ground motion, metrics
    0  protocol | plant_emulators            wire contract and transports | emulators

Besides: no slave package imports rths_master and rths_master imports no slave package (not
even the lower rths_slave_actuator / rths_slave_table), no cycle between packages and no
cycle between modules. A failure names each offending import as file:line.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAYERS: list[tuple[str, ...]] = [
    ("protocol", "plant_emulators"),
    ("rths_core",),
    ("rths_slave_actuator", "rths_slave_table"),
    ("rths_slave", "rths_master"),
    ("recordings",),
    ("rths",),
]
LAYER = {pkg: i for i, pkgs in enumerate(LAYERS) for pkg in pkgs}
SLAVE = {"rths_slave", "rths_slave_actuator", "rths_slave_table"}
MASTER = {"rths_master"}
# folders at the root that are not product packages
NOT_PRODUCT = {"tests", "bench", "examples", "docs", "build", "runs"}


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in LAYER:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


MODULES = _modules()


def _imports() -> list[tuple[str, str, str]]:
    """(importing module, imported product module, "file:line") for every import statement."""
    out = []
    for mod, f in MODULES.items():
        is_pkg = f.name == "__init__.py"
        where = str(f.relative_to(ROOT))
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = mod.split(".")[: None if is_pkg else -1]
                    parts = parts[: len(parts) - node.level + 1]
                    base = ".".join([*parts, base] if base else parts)
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                         for a in node.names]
            for name in names:
                while name and name not in MODULES:
                    name = name.rpartition(".")[0]
                if name and name != mod:
                    out.append((mod, name, f"{where}:{node.lineno}"))
    return out


IMPORTS = _imports()


def _pkg(mod: str) -> str:
    return mod.split(".")[0]


def _fmt(bad: list[tuple[str, str, str]]) -> str:
    return "\n".join(f"  {where}: {src} imports {dst}" for src, dst, where in sorted(set(bad)))


def _sccs(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan, iterative)."""
    index, low, on, stack, out, n = {}, {}, set(), [], [], 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = n
        n += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = n
                n += 1
                stack.append(w)
                on.add(w)
                work.append((w, iter(sorted(graph.get(w, ())))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


def _cycle_report(comps: list[list[str]], key) -> str:
    lines = []
    for comp in comps:
        members = set(comp)
        lines.append("  cycle " + " <-> ".join(comp) + ":")
        lines += [f"    {where}: {s} imports {d}" for s, d, where in sorted(set(IMPORTS))
                  if key(s) in members and key(d) in members and key(s) != key(d)]
    return "\n".join(lines)


def test_every_product_package_has_a_layer():
    tops = {p.name for p in ROOT.iterdir()
            if p.is_dir() and (p / "__init__.py").exists() and p.name not in NOT_PRODUCT}
    assert tops - set(LAYER) == set(), f"packages with no layer: {sorted(tops - set(LAYER))}"
    assert set(LAYER) - tops == set(), f"layers name missing packages: {set(LAYER) - tops}"
    assert len(IMPORTS) > 200  # the scan saw the code's imports (canary)


def test_imports_only_go_down():
    bad = [(s, d, w) for s, d, w in IMPORTS
           if _pkg(s) != _pkg(d) and LAYER[_pkg(d)] >= LAYER[_pkg(s)]]
    assert not bad, "imports upwards or between packages of one layer:\n" + _fmt(bad)
    # canaries: the contract sees real downward imports of each kind
    seen = {(_pkg(s), _pkg(d)) for s, d, _ in IMPORTS}
    assert {("rths", "recordings"), ("recordings", "rths_master"), ("rths_master", "rths_core"),
            ("rths_slave", "rths_slave_actuator"), ("rths_core", "protocol")} <= seen


def test_slave_and_master_never_import_each_other():
    bad = [(s, d, w) for s, d, w in IMPORTS
           if (_pkg(s) in SLAVE and _pkg(d) in MASTER) or (_pkg(s) in MASTER and _pkg(d) in SLAVE)]
    assert not bad, "slave <-> master imports:\n" + _fmt(bad)
    bad = [(s, d, w) for s, d, w in IMPORTS
           if {_pkg(s), _pkg(d)} == {"rths_slave_actuator", "rths_slave_table"}]
    assert not bad, "rths_slave_actuator <-> rths_slave_table imports:\n" + _fmt(bad)


def test_no_package_cycles():
    graph: dict[str, set[str]] = defaultdict(set)
    for s, d, _ in IMPORTS:
        graph[_pkg(s)]
        if _pkg(s) != _pkg(d):
            graph[_pkg(s)].add(_pkg(d))
    comps = _sccs(graph)
    assert not comps, "package cycles:\n" + _cycle_report(comps, _pkg)


def test_no_module_cycles():
    graph: dict[str, set[str]] = defaultdict(set)
    for s, d, _ in IMPORTS:
        graph[s].add(d)
    comps = _sccs(graph)
    assert not comps, "module cycles:\n" + _cycle_report(comps, lambda m: m)


def test_the_cycle_finder_finds_a_cycle():
    """The checker itself: a known 3-cycle and a self-contained DAG."""
    assert _sccs({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _sccs({"a": {"b"}, "b": {"c"}, "c": set()}) == []
