"""rths: real-time hybrid simulation of structures, distributed over Zenoh.

The Python API (everything else in the project is internal and may move):

- ``load_config(path, overrides=None)`` -> ``Config``: a TOML/JSON file (None: the paper's
  test) with ``section.key=value`` overrides, validated and frozen.
- ``simulate(cfg, out=None)`` -> ``(summary, record)``: the test in this process with ideal
  sites, as fast as possible; ``out`` writes a native MCAP recording.
- ``run(cfg, out=None, pace=None, ...)`` -> ``(exit_code, summary)``: the test with one process
  per node (master, slaves, recorder) over Zenoh on this machine, as ``rths run`` does.
- ``open_recording(path)`` -> ``NativeRecording``: a native recording as arrays per stream,
  ``rec.streams["master/state"].columns["disp_m[0]"]`` on ``.seq``, with ``.units`` from the
  protocol's models.
- ``sweep(spec, scheduler=None, workers=None, out=None)`` -> ``SweepResult``: a parameter
  study (a TOML spec, its dict or a ``SweepSpec``) on Dask, rows in a Parquet table
  (``rths[sweep]``; docs/sweeps.md).

The names load on first use, so that ``import rths`` (and the CLI's start) stays quick.
"""

from __future__ import annotations

import importlib
from typing import Any

_API = {  # name -> (module, attribute)
    "load_config": ("rths_core.config", "load_config"),
    "Config": ("rths_core.config", "Config"),
    "simulate": ("rths.simulation", "simulate"),
    "run": ("rths.orchestrate", "run_distributed"),
    "open_recording": ("recordings.streams", "load_recording"),
    "sweep": ("rths.sweep_api", "sweep"),
}

__all__ = sorted(_API)


def __getattr__(name: str) -> Any:
    if name not in _API:
        raise AttributeError(f"module 'rths' has no attribute {name!r}")
    module, attr = _API[name]
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
