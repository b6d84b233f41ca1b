"""rths: real-time hybrid simulation of structures, distributed over Zenoh.

The Python API (everything else in the project is internal and may move); SI units, quiet,
and files only where asked for:

- ``load_config(path=None, overrides=None)`` -> ``Config``: a TOML/JSON file (None: the
  paper's test) with ``section.key=value`` overrides, validated and frozen.
- ``simulate(cfg, out=None)`` -> ``SimulationResult`` ``(summary, record, recording)``: the
  test in this process with ideal sites, as fast as possible; ``out`` writes an MCAP.
- ``run(cfg, out=None, pace=None, ...)`` -> ``RunResult`` ``(exit_code, summary, ...)``: the
  test with one process per node (master, slaves, recorder) over Zenoh on this machine, as
  ``rths run`` does.
- ``open_recording(path)`` -> ``Recording``: a native recording as a ``Stream`` per stream,
  ``rec["master/state"]["disp_m[floor1]"]`` on ``.seq`` / ``.t_s``, with ``.units``;
  ``.to_dataframe()`` (pandas) and ``.to_xarray()``.
- ``example(name)``: a packaged example config (``"paper/elcentro20_amd.toml"``, the demo).
- ``__version__``: the installed distribution's version.
- ``sweep(spec, scheduler=None, workers=None, out=None)`` -> ``SweepResult``: a parameter
  study (a TOML spec, its dict or a ``SweepSpec``) on Dask, rows in a Parquet table
  (``rths[sweep]``; docs/sweeps.md).

The names load on first use, so that ``import rths`` (and the CLI's start) stays quick.
"""

from __future__ import annotations

import importlib
from typing import Any

_API = {  # name -> (module, attribute)
    "load_config": ("rths.api", "load_config"),
    "Config": ("rths.api", "Config"),
    "simulate": ("rths.api", "simulate"),
    "run": ("rths.api", "run"),
    "open_recording": ("rths.api", "open_recording"),
    "RunResult": ("rths.api", "RunResult"),
    "SimulationResult": ("rths.api", "SimulationResult"),
    "Recording": ("rths.recording_api", "Recording"),
    "Stream": ("rths.recording_api", "Stream"),
    "example": ("rths.packaged", "example"),
    "sweep": ("rths.sweep_api", "sweep"),
}

__all__ = sorted(_API)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rths")
    except PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"


def __getattr__(name: str) -> Any:
    if name == "__version__":
        value: Any = _version()
    elif name in _API:
        module, attr = _API[name]
        value = getattr(importlib.import_module(module), attr)
    else:
        raise AttributeError(f"module 'rths' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__ + ["__version__"])
