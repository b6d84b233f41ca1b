"""``docs/architecture.md`` names only modules that exist: every backticked path
(``pkg/module.py``), every backticked dotted name in one of the project's packages
(``rths_master.driver.Driver``: the module, and the name defined or bound in it) and every
bare ``module.py`` (some package has it). The canary: the driver and the Site interface are
among the names checked."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "architecture.md"
PACKAGES = ("protocol", "plant_emulators", "rths_core", "rths_slave", "rths_slave_actuator",
            "rths_slave_table", "rths_master", "recordings", "rths", "bench", "tests")


def _ticks() -> list[str]:
    return [t.strip() for t in re.findall(r"`([^`\n]+)`", DOC.read_text())]


def _dotted_missing(name: str) -> str | None:
    """Why the dotted ``name`` names nothing (None: it exists)."""
    parts = name.split(".")
    p = ROOT / parts[0]
    i = 1
    while i < len(parts) and ((p / parts[i]).is_dir() or (p / f"{parts[i]}.py").exists()):
        p = p / parts[i] if (p / parts[i]).is_dir() else p / f"{parts[i]}.py"
        i += 1
    if i == 1 and len(parts) > 1 and not (p / "__init__.py").exists():
        return f"no module {parts[0]}.{parts[1]}"
    if i < len(parts):
        src_file = p if p.suffix == ".py" else p / "__init__.py"
        src = src_file.read_text() if src_file.exists() else ""
        if not re.search(rf"\b{re.escape(parts[i])}\b", src):
            return f"{parts[i]} not in {src_file.relative_to(ROOT)}"
    return None


def checked_names() -> tuple[list[str], list[str]]:
    """(every name checked, those that name nothing, with why)."""
    all_py = {p.name for p in ROOT.rglob("*.py") if ".venv" not in p.parts}
    checked, bad = [], []
    for t in _ticks():
        path = re.fullmatch(r"([\w./-]+\.py)(:[\w.]+)?", t)
        if path and "/" in path.group(1):
            checked.append(t)
            if not (ROOT / path.group(1)).exists():
                bad.append(f"{t}: no such file")
        elif path:
            checked.append(t)
            if path.group(1) not in all_py:
                bad.append(f"{t}: no package has it")
        elif re.fullmatch(r"(?:[A-Za-z_]\w*\.)+[A-Za-z_]\w*", t) and t.split(".")[0] in PACKAGES:
            checked.append(t)
            why = _dotted_missing(t)
            if why is not None:
                bad.append(f"{t}: {why}")
    return checked, bad


def test_every_module_architecture_md_names_exists():
    checked, bad = checked_names()
    assert "rths_master/driver.py" in checked and "rths_master/site.py" in checked  # canary
    assert len(checked) > 100
    assert bad == [], "docs/architecture.md names what does not exist:\n" + "\n".join(bad)


def test_the_check_finds_a_missing_module():
    assert _dotted_missing("rths_master.driver.Driver") is None
    assert _dotted_missing("rths_master.no_such_module") is not None
    assert _dotted_missing("rths_master.driver.NoSuchName") is not None
