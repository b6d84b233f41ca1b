"""The files installed with rths: the example configs (the repository's ``examples/``).

Found with :mod:`importlib.resources`, so they are there from a wheel, an editable install or
a zip alike: ``example("paper/elcentro20_amd.toml")`` is the paper's test (the demo).
"""

from __future__ import annotations

from importlib.resources import as_file, files
from importlib.resources.abc import Traversable
from pathlib import Path

__all__ = ["example", "examples"]


def examples() -> Traversable:
    """The examples folder (``rths.examples``: ``paper/``, ``mdof/``, ``benchmarks/vrths/``...)."""
    return files("rths.examples")


def example(name: str) -> Path:
    """The example config ``name`` (``"paper/elcentro20_amd.toml"``), or a folder of them
    (``"benchmarks/vrths"``), on disk.

    Raises ``FileNotFoundError`` naming the examples there are when ``name`` is not one.
    """
    res = examples().joinpath(*name.split("/"))
    if not (res.is_file() or res.is_dir()):
        have = sorted(_tomls(examples(), ""))
        raise FileNotFoundError(f"no example {name!r}; the examples are: {', '.join(have)}")
    with as_file(res) as path:  # a real file for an installed package (no zip here)
        return Path(path)


def _tomls(d: Traversable, prefix: str) -> list[str]:
    out: list[str] = []
    for c in d.iterdir():
        if c.is_dir():
            out += _tomls(c, f"{prefix}{c.name}/")
        elif c.name.endswith(".toml"):
            out.append(prefix + c.name)
    return out
