"""The ``Plant`` a servo loop drives: an emulated one (``rths_slave_actuator.plant``,
``rths_slave_table.plant``, also served by ``rths controller-emulator``) or a lab controller
over UDP (``protocol.udp_plant.UdpPlant``)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class Plant(Protocol):
    """Measured values after the last exchange: ``disp_m``, ``vel_mps``, ``accel_mps2``,
    ``force_n``, ``amd_stroke_m``, ``amd_vel_mps`` and ``status`` (``protocol.udp_frame.ST_*``
    bits: those of ``ST_FEEDBACK_BITS`` are the feedback's ``FLAG_*`` bits of the same names;
    ``ST_GO_SAFE`` sends the slave safe). ``failed``: the plant is lost (the slave goes safe).
    ``safe_note``: how the last safe ramp ended ("" when there is nothing to say)."""

    disp_m: float
    vel_mps: float
    accel_mps2: float
    force_n: float
    amd_stroke_m: float
    amd_vel_mps: float
    status: int
    failed: bool
    safe_note: str

    def exchange(self, disp_cmd_m: float, force_cmd_n: float, flags: int) -> bool:
        """One inner step with the displacement command [m] and the desired force [N] (the
        AMD's reaction; 0 for an actuator). False: no fresh measurement (the last is held)."""

    def end_step(self) -> None:
        """Once per master step, after its inner steps: the per-step measurements."""

    def safe_step(self, u_m: float, substeps: int) -> bool:
        """``substeps`` inner steps of the safe ramp at the command ``u_m``; True once it
        ended (the plant at rest, or a lab controller's ramp end or loss)."""

    def send_abort(self) -> None:
        """Tell a lab controller to reach its own safe state."""

    def fault_text(self) -> str:
        """Why the slave must go safe (after ``failed`` or a status with ST_GO_SAFE bits)."""
