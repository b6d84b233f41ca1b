"""The wheel's layout (the metadata is in pyproject.toml).

The repository keeps its layers as top-level folders (``protocol/``, ``recordings/``,
``rths_core/``...), imported as top-level packages (``from protocol import keys``). Installed
that way, a wheel would own ``site-packages/protocol`` and ``site-packages/recordings``, which
other distributions on the index also claim (there is one named ``protocol``). So the wheel
installs one top-level package, ``rths``: each layer goes to ``rths/_layers/<layer>/`` and
the build rewrites the layers' imports (``from protocol.codec import x`` ->
``from rths._layers.protocol.codec import x``), as pip vendors its libraries. The top-level
``examples/`` folder becomes the package data ``rths/examples`` (``rths.packaged``).

An editable install (``pip install -e .``, ``make venv``) keeps the repository as it is: the
layers stay top-level packages there.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

LAYERS = ("protocol", "plant_emulators", "recordings", "rths_core", "rths_master",
          "rths_slave", "rths_slave_actuator", "rths_slave_table")
PREFIX = "rths._layers."
EDITABLE = "editable_wheel" in sys.argv
DATA = {"rths.console": ["*.json"], "rths.console.static": ["*.*"],  # the console's assets
        "rths.console.static.vendor": ["*"]}
# `from protocol.codec import x`, `from rths_core import config`: every import of a layer in
# the project is of this form (tests/test_layers.py parses the same statements)
_FROM = re.compile(r"^(\s*)from (" + "|".join(LAYERS) + r")(?=[.\s])", re.MULTILINE)


_IMPORT = re.compile(r"^\s*import (" + "|".join(LAYERS) + r")\b", re.MULTILINE)


def rewrite_imports(source: str, name: str = "<module>") -> str:
    """The module's source with its layer imports under ``rths._layers``; an ``import
    <layer>`` statement (not rewritten) stops the build, naming the module."""
    m = _IMPORT.search(source)
    if m:
        raise SystemExit(f"{name}: `{m.group(0).strip()}`: import a layer as `from <layer>... "
                         "import ...` (setup.py rewrites only that form for the wheel)")
    return _FROM.sub(lambda m: f"{m.group(1)}from {PREFIX}{m.group(2)}", source)


def _examples(root: Path) -> list[str]:
    """``examples/`` and its folders as the data packages ``rths.examples[.*]``."""
    return ["rths.examples"] + sorted(
        "rths.examples." + ".".join(d.relative_to(root / "examples").parts)
        for d in (root / "examples").rglob("*") if d.is_dir() and d.name != "__pycache__")


def _packages(root: Path) -> tuple[list[str], dict[str, str]]:
    """The packages and their folders: the layers top-level (editable) or under rths._layers."""
    def below(top: str) -> list[str]:
        return sorted(".".join(p.parent.relative_to(root).parts)
                      for p in (root / top).rglob("__init__.py"))
    rths = below("rths") + _examples(root) + [p for p in DATA if p not in below("rths")]
    if EDITABLE:
        return rths + [p for layer in LAYERS for p in below(layer)], {"rths.examples": "examples"}
    pkgs, dirs = rths, {"rths.examples": "examples"}
    for layer in LAYERS:
        for p in below(layer):
            pkgs.append(PREFIX + p)
            dirs[PREFIX + p] = p.replace(".", "/")
    return pkgs, dirs


class BuildPy(build_py):
    """build_py that rewrites the layers' imports in every module it copies (not editable)."""

    def build_module(self, module, module_file, package):  # noqa: ANN001, ANN201
        out = super().build_module(module, module_file, package)
        if not EDITABLE and out and out[0].endswith(".py"):
            path = Path(out[0])
            path.write_text(rewrite_imports(path.read_text(encoding="utf-8"), module_file),
                            encoding="utf-8")
        return out

    def run(self) -> None:
        super().run()
        if not EDITABLE:  # the layers' parent package (no folder in the repository)
            init = Path(self.build_lib, "rths", "_layers", "__init__.py")
            init.parent.mkdir(parents=True, exist_ok=True)
            init.write_text('"""The layers of rths, installed under the rths package '
                            '(see setup.py)."""\n', encoding="utf-8")


_ROOT = Path(__file__).resolve().parent
_PKGS, _DIRS = _packages(_ROOT)
setup(packages=_PKGS, package_dir=_DIRS, cmdclass={"build_py": BuildPy},
      package_data={**DATA, **{p: ["*.toml", "*.ipynb", "*.md"] for p in _PKGS
                               if p.startswith("rths.examples")}})
