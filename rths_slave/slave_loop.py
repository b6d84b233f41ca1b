"""What a slave's pure step code offers its supervisor (``SlaveLoop``: PID + TSC against a
``Plant``, one dt per call, no network, no clock); ``rths_slave.servo.ServoLoop`` implements
it, and the ideal sites of ``rths simulate``."""

from __future__ import annotations

from typing import Protocol

__all__ = ["SlaveLoop"]


class SlaveLoop(Protocol):
    """Pure step code of a slave: no network, no clock."""

    dt: float  # step [s]
    out: list  # Feedback fields from disp_m on (see protocol.messages.Feedback), preallocated
    fault: str  # "" while the plant works; its failure, said (the supervisor then goes safe)
    safe_note: str  # how the last safe ramp ended ("" when there is nothing to say)

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        """Advance the plant exactly one dt towards the target; fill ``out``."""

    def refuse(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> int:
        """0 if the target is within the slave's limits, else FLAG_REFUSED | limit flags."""

    def hold(self, flags: int) -> None:
        """One dt holding the previous target; ``flags`` reported in ``out``."""

    def safe_step(self) -> bool:
        """One step of the ramp to the safe state; True once safe."""

    def reset(self) -> None:
        """Ready for a new test after the safe state (re-armed): controller cleared."""

    def limits(self) -> dict: ...
