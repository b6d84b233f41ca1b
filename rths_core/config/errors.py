"""``ConfigError`` and the message of a failed validation: one line per error, naming the
file, the field, the value given and the ``--set`` override that set it.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError


class ConfigError(ValueError):
    """A config file or override that cannot be used; the message names the file and field."""


def _got(e: Any) -> str:
    """' (got value)' for a scalar input; nothing for a section (a dict or list: its keys are
    in the message, printing it dumped the whole model section)."""
    if "input" not in e or isinstance(e["input"], (dict, list, tuple)):
        return ""
    text = repr(e["input"])
    return f" (got {text if len(text) <= 80 else text[:77] + '...'})"


def format_errors(err: ValidationError, source: str, overrides: list[str] = ()) -> str:
    """One line per error; an error in a value an override set names that ``--set``."""
    sets = {item.split("=", 1)[0].strip(): item for item in overrides}
    lines = [f"{source}: invalid configuration"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        if not loc:  # a check across sections: its message names the keys, not the whole input
            msg = e["msg"].removeprefix("Value error, ")
            culprit = next((item for key, item in sets.items() if key in msg), None)
            lines.append(f"  {msg}" + (f" — from --set {culprit}" if culprit else ""))
            continue
        culprit = next((item for key, item in sets.items()
                        if loc == key or loc.startswith(key + ".") or key.startswith(loc + ".")),
                       None)
        lines.append(f"  {loc}: {e['msg'].removeprefix('Value error, ')}" + _got(e)
                     + (f" — from --set {culprit}" if culprit else ""))
    return "\n".join(lines)
