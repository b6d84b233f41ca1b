"""Argument helpers shared by the ``rths`` sub-commands (the config argument, --set, --records)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rths_core.config import Config, load_config


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="TOML/JSON config (default: built-in defaults); "
                   "a packaged example by name when no such file: paper/elcentro20_amd.toml")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set ground_motion.scale=0.5")
    p.add_argument("--records", metavar="DIR",
                   help="folder of ground-motion records (or env RTHS_RECORDS)")


def _load(args: argparse.Namespace) -> Config:
    sets = list(args.sets)
    if getattr(args, "records", None):
        sets.append(f"ground_motion.records_dir={json.dumps(args.records)}")
    return load_config(config_path(args.config), sets)


def config_path(name: str | None) -> str | None:
    """``name`` as given, or the packaged example of that name (``paper/elcentro20_amd.toml``,
    also as ``examples/paper/...``) when there is no such file, so that an installed rths
    runs its examples from anywhere."""
    if name is None or Path(name).exists():
        return name
    from rths.packaged import example

    try:
        return str(example(name.removeprefix("examples/")))
    except FileNotFoundError:
        return name  # the config loader says the file is missing
