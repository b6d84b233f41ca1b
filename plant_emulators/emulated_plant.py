"""What every emulated site plant shares as a ``rths_slave.plant.Plant``: the measured values
it reports (zero at rest), and no link to lose or lab controller to tell."""

from __future__ import annotations


class EmulatedPlant:
    """Base of the kinds' emulated plants (``rths_slave_actuator.plant.ActuatorEmulator``,
    ``rths_slave_table.plant.TableEmulator``)."""

    def __init__(self) -> None:
        self.disp_m = self.vel_mps = self.accel_mps2 = self.force_n = 0.0  # m, m/s, m/s^2, N
        self.amd_stroke_m = self.amd_vel_mps = 0.0  # m, m/s
        self.status = 0  # protocol.udp_frame.ST_* bits
        self.failed = False  # an emulator is never lost
        self.safe_note = ""

    def send_abort(self) -> None:
        """Nothing to tell an emulator."""

    def fault_text(self) -> str:
        return ""
