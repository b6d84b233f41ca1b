"""Numerical stand-ins for the RTHS test hardware (pure numerics: no I/O, clock or logging).

* ``DeadTimeTF`` — any continuous transfer function with input dead time, ZOH-exact.
* ``HydraulicActuator`` — FOPDT servo-hydraulic actuator with stroke, noise, quantization.
* ``RCColumn`` — RC column specimen, trilinear backbone with modified-Takeda hysteresis.
* ``ShakingTable`` — second-order displacement servo with dead time.
* ``ActiveMassDamper`` — AMD moving mass with limits, latch, stoppers and friction.

The names load on first use: a node imports only the emulators its sites run.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {  # name -> module
    "ActiveMassDamper": "amd",
    "ActiveMassDamperParams": "amd",
    "volts_to_newtons": "amd",
    "DeadTimeTF": "transfer_function",
    "TransferFunctionParams": "transfer_function",
    "HydraulicActuator": "hydraulic_actuator",
    "HydraulicActuatorParams": "hydraulic_actuator",
    "RCColumn": "rc_column",
    "RCColumnParams": "rc_column",
    "ShakingTable": "shaking_table",
    "ShakingTableParams": "shaking_table",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name not in _NAMES:
        raise AttributeError(f"module 'plant_emulators' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"plant_emulators.{_NAMES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
