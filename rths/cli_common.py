"""Argument helpers shared by the ``rths`` sub-commands (the config argument, --set, --records)."""

from __future__ import annotations

import argparse
import json

from rths_core.config import Config, load_config


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", help="TOML/JSON config (default: built-in defaults)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set ground_motion.scale=0.5")
    p.add_argument("--records", metavar="DIR",
                   help="folder of ground-motion records (or env RTHS_RECORDS)")


def _load(args: argparse.Namespace) -> Config:
    sets = list(args.sets)
    if getattr(args, "records", None):
        sets.append(f"ground_motion.records_dir={json.dumps(args.records)}")
    return load_config(args.config, sets)
