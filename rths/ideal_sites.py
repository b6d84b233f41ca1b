"""Ideal sites for ``rths simulate``: the specimen is deformed exactly to the target and the
table reproduces it exactly; the emulated specimen (RC column or linear) and the emulated AMD
(with its limits) still give the forces. Same ``SlaveLoop`` interface as the real loops
(``step`` fills ``out`` in ``protocol.messages.FEEDBACK_VALUES`` order), no delay, no noise.
"""

from __future__ import annotations

from rths_core.config import ActuatorSite, TableSite
from rths_slave_actuator.loop import make_specimen
from rths_slave_table.loop import AmdDrive, amd_flags


class IdealActuator:
    def __init__(self, site: ActuatorSite, dt_s: float) -> None:
        self.specimen = make_specimen(site, dt_s)
        self.out: list = [0.0] * 11 + [0]

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        out = self.out
        out[0] = disp_m
        out[1] = vel_mps
        out[3] = self.specimen.force(disp_m)
        out[4] = disp_m
        out[8] = disp_m


class IdealTable:
    def __init__(self, site: TableSite, dt_s: float) -> None:
        self.drive = AmdDrive(site, dt_s)
        self.amd = self.drive.amd
        self.out: list = [0.0] * 11 + [0]

    def step(self, disp_m: float, vel_mps: float, accel_mps2: float, force_n: float) -> None:
        out = self.out
        amd = self.amd
        out[0] = disp_m
        out[1] = vel_mps
        out[2] = accel_mps2
        out[3] = self.drive.step(force_n, accel_mps2)
        out[4] = disp_m
        out[8] = disp_m
        out[9] = amd.stroke_m
        out[10] = amd.vel_mps
        out[11] = amd_flags(amd.flags)


def ideal_loop(site, dt_s: float) -> IdealActuator | IdealTable:
    return IdealActuator(site, dt_s) if site.kind == "actuator" else IdealTable(site, dt_s)
