"""Numerical stand-ins for the RTHS test hardware (pure numerics: no I/O, clock or logging).

* ``DeadTimeTF`` — any continuous transfer function with input dead time, ZOH-exact.
* ``HydraulicActuator`` — FOPDT servo-hydraulic actuator with stroke, noise, quantization.
* ``RCColumn`` — RC column specimen, trilinear backbone with modified-Takeda hysteresis.
* ``ShakingTable`` — second-order displacement servo with dead time.
* ``ActiveMassDamper`` — AMD moving mass with limits, latch, stoppers and friction.
"""

from plant_emulators.amd import ActiveMassDamper, ActiveMassDamperParams, volts_to_newtons
from plant_emulators.hydraulic_actuator import HydraulicActuator, HydraulicActuatorParams
from plant_emulators.rc_column import RCColumn, RCColumnParams
from plant_emulators.shaking_table import ShakingTable, ShakingTableParams
from plant_emulators.transfer_function import DeadTimeTF, TransferFunctionParams

__all__ = [
    "ActiveMassDamper",
    "ActiveMassDamperParams",
    "DeadTimeTF",
    "HydraulicActuator",
    "HydraulicActuatorParams",
    "RCColumn",
    "RCColumnParams",
    "ShakingTable",
    "ShakingTableParams",
    "TransferFunctionParams",
    "volts_to_newtons",
]
