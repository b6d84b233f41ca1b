"""Loading a config: read a TOML / JSON file, expand ``$VAR`` in its paths, apply
``--set dotted.key=value`` overrides, read a matrices file's DOF count, validate once.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rths_core.config.errors import ConfigError, format_errors
from rths_core.config.legacy import upgrade_legacy
from rths_core.config.root import Config


def _parse_value(text: str) -> Any:
    """Parse an override's value as TOML (numbers, booleans, strings, arrays), else a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str], source: str) -> dict[str, Any]:
    """Return a copy of ``data`` with ``dotted.key=value`` overrides applied."""
    out = json.loads(json.dumps(data))
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected dotted.key=value")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {item!r}: {p!r} is not a section")
            node = nxt
        node[parts[-1]] = _parse_value(text.strip())
    return out


def read_config_data(path: Path) -> dict[str, Any]:
    """Read a TOML or JSON file into a dict; errors name the file."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config: {exc.strerror}") from exc
    try:
        if path.suffix == ".json":
            return json.loads(raw)
        return tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid {path.suffix.lstrip('.') or 'TOML'}: {exc}") from exc


def validate_config(data: dict[str, Any], source: str = "<config>",
                    overrides: list[str] = ()) -> Config:
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_errors(exc, source, overrides)) from None


PATH_KEYS = (("model", "matrices_file"), ("ground_motion", "record"),
             ("ground_motion", "records_dir"))


def _expand_paths(data: dict[str, Any], source: str) -> None:
    """``$VAR`` / ``${VAR}`` in the path keys (e.g. ``${RTHS_VRTHS}/Case_1.mat``): an unset
    variable is an error that names the key."""
    import os
    import re

    for section, key in PATH_KEYS:
        sec = data.get(section)
        if not isinstance(sec, dict) or not isinstance(sec.get(key), str):
            continue
        value = sec[key]
        for var in re.findall(r"\$\{?([A-Za-z_][A-Za-z0-9_]*)\}?", value):
            if not os.environ.get(var):
                raise ConfigError(f"{source}: {section}.{key} = {value!r} names ${var}, which "
                                  f"is not set (export it, or --set {section}.{key}=...)")
        sec[key] = os.path.expandvars(value)


def load_config(path: str | Path | None, overrides: list[str] | None = None) -> Config:
    """Load ``path`` (TOML/JSON; None = defaults), apply overrides, validate once."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        p = Path(path)
        data = read_config_data(p)
        source = str(p)
        _expand_paths(data, source)
        m = data.get("model")
        if isinstance(m, dict) and isinstance(m.get("matrices_file"), str) and m["matrices_file"]:
            f = Path(m["matrices_file"])  # relative to the config file, not the working dir
            if not f.is_absolute():
                m["matrices_file"] = str((p.parent / f).resolve())
        o = m.get("opensees") if isinstance(m, dict) else None
        if isinstance(o, dict) and isinstance(o.get("script"), str) and o["script"]:
            f = Path(o["script"])  # likewise the OpenSees script
            if not f.is_absolute():
                o["script"] = str((p.parent / f).resolve())
    # sites explicit first, so that --set sites.<name>.... edits a default site
    data = apply_overrides(upgrade_legacy(data, endpoints=False), overrides or [], source)
    _read_matrices_n_dof(data, source)
    return validate_config(data, source, overrides or [])


def _read_matrices_n_dof(data: dict, source: str) -> None:
    """``model.n_dof`` of a matrices model from its file, unless given (load_config is the
    I/O edge: validation reads no file). A file that cannot be read is the config's error,
    naming it."""
    m = data.get("model")
    if not (isinstance(m, dict) and m.get("kind") == "matrices" and m.get("n_dof") is None
            and isinstance(m.get("matrices_file"), str) and m["matrices_file"]):
        return
    from rths_core.numerics.structure import from_matrices

    try:
        m["n_dof"] = from_matrices(m["matrices_file"]).n_dof
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{source}: model.matrices_file: {exc}") from exc
