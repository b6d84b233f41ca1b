"""The slave's end of the UDP link to a lab controller: one command frame out and one
measurement frame back per inner step (docs/udp_frame.md).

``UdpPlant.exchange(u, q_d, flags)`` sends the command and waits for the measurement that
echoes its seq, at most ``timeout_s``. Frames that fail validation (length, magic, version,
type, CRC, non-finite values) and answers to earlier commands (late) are counted and skipped.
No valid answer in time is a *miss*: the last measurement is held and ``exchange`` returns
False; ``max_consecutive_misses`` in a row set ``failed`` (the slave loop reports it and the
runtime goes safe). A refused port (ICMP port unreachable: no controller listening) ends the
wait at once.

Allocation-light: the frames and the receive buffer are preallocated, the RTT samples go into a
preallocated array; per exchange only the decoded tuple and a float timeout are created.
"""

from __future__ import annotations

import socket
import time

import numpy as np

from protocol import udp_frame as uf

_SEQ = uf.M["seq"]
_T = uf.M["t_ns"]  # t_ns, disp_m, vel_mps, accel_mps2, force_n, amd_stroke_m, amd_vel_mps,
_END = uf.M["status"] + 1  # status: in that order


class PlantLinkError(RuntimeError):
    """The lab controller cannot be reached or answers with the wrong frames."""


def plant_timeout_s(plant_cfg, dt_s: float) -> float:
    """The measurement wait: ``plant.timeout_s``, default half the inner step dt / substeps."""
    return plant_cfg.timeout_s or 0.5 * dt_s / plant_cfg.substeps


class UdpPlant:
    """The lab controller as a ``rths_slave.plant.Plant``. Measured values after the last
    valid measurement: ``disp_m``, ``vel_mps``, ``accel_mps2``, ``force_n``, ``amd_stroke_m``,
    ``amd_vel_mps``, ``status``, ``ctrl_t_ns`` (controller time [ns]). ``ramp_end`` decides
    when a safe ramp ends (default: at once when the command is 0)."""

    def __init__(self, address: str, kind: str, timeout_s: float,
                 max_consecutive_misses: int, rtt_capacity: int = 1 << 20,
                 ramp_end: RampEnd | None = None) -> None:
        self.address = address
        self.ramp_end = ramp_end or RampEnd(float("inf"), 0.0, 1.0)
        self.safe_note = ""  # how the last safe ramp ended
        self.host, self.port = uf.parse_udp_address(address)
        self.timeout_ns = int(timeout_s * 1e9)
        self.max_misses = max_consecutive_misses
        self.cmd = uf.CommandFrame(uf.KINDS[kind])
        self.meas = uf.MeasurementFrame(uf.KINDS[kind])
        self._rx = bytearray(uf.MEASUREMENT.size + 64)  # room to see (and reject) long frames
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect((self.host, self.port))
        self.seq = 0
        self.disp_m = self.vel_mps = self.accel_mps2 = self.force_n = 0.0
        self.amd_stroke_m = self.amd_vel_mps = 0.0
        self.status = 0
        self.ctrl_t_ns = 0
        # counters
        self.exchanges = 0
        self.misses = 0
        self.consecutive_misses = 0
        self.max_run_of_misses = 0
        self.bad_frames = [0] * len(uf.REASONS)
        self.late_frames = 0
        self.refused = 0
        self.failed = False
        self.rtt_ns = np.zeros(rtt_capacity, dtype=np.int64)
        self._n_rtt = 0

    def probe(self, wait_s: float) -> None:
        """Before a test: send probes (seq 0) until the controller answers, at most ``wait_s``;
        PlantLinkError if it does not (or answers with frames that fail validation)."""
        deadline = time.monotonic() + wait_s
        last = "no answer"
        self.sock.settimeout(0.1)
        while time.monotonic() < deadline:
            try:
                self.sock.send(self.cmd.pack(0, time.time_ns(), 0.0, 0.0, uf.CMD_PROBE))
                n = self.sock.recv_into(self._rx)
            except TimeoutError:
                continue
            except ConnectionRefusedError:
                last = "port unreachable (nothing listening)"
                time.sleep(0.1)
                continue
            code = self.meas.decode(self._rx, n)
            if code == uf.OK and self.meas.values[_SEQ] == 0:
                return
            last = f"bad frame ({uf.REASONS[code]})" if code else "unexpected seq"
        raise PlantLinkError(f"no lab controller answering at {self.address} within "
                             f"{wait_s:g} s: {last}")

    def exchange(self, disp_cmd_m: float, force_cmd_n: float, flags: int) -> bool:
        """One inner step: command out, measurement in. True = fresh, False = miss (held)."""
        mono = time.monotonic_ns
        sock = self.sock
        meas = self.meas
        seq = self.seq + 1
        self.seq = seq
        self.exchanges += 1
        t0 = mono()
        deadline = t0 + self.timeout_ns
        try:
            sock.send(self.cmd.pack(seq, time.time_ns(), disp_cmd_m, force_cmd_n, flags))
        except OSError:
            self.refused += 1
            return self._miss()
        rx = self._rx
        while True:
            rem = deadline - mono()
            if rem <= 0:
                break
            sock.settimeout(rem * 1e-9)
            try:
                n = sock.recv_into(rx)
            except TimeoutError:
                break
            except ConnectionRefusedError:
                self.refused += 1
                break
            code = meas.decode(rx, n)
            if code:
                self.bad_frames[code] += 1
                continue
            v = meas.values
            if v[_SEQ] != seq:  # seq: an answer to an earlier command, arrived late
                self.late_frames += 1
                continue
            (self.ctrl_t_ns, self.disp_m, self.vel_mps, self.accel_mps2, self.force_n,
             self.amd_stroke_m, self.amd_vel_mps, self.status) = v[_T:_END]
            i = self._n_rtt
            if i < len(self.rtt_ns):
                self.rtt_ns[i] = mono() - t0
                self._n_rtt = i + 1
            self.consecutive_misses = 0
            return True
        return self._miss()

    def _miss(self) -> bool:
        self.misses += 1
        c = self.consecutive_misses + 1
        self.consecutive_misses = c
        if c > self.max_run_of_misses:
            self.max_run_of_misses = c
        if c >= self.max_misses:
            self.failed = True
        return False

    def end_step(self) -> None:
        """Nothing per master step: every measurement came with its frame."""

    def safe_step(self, u_m: float, substeps: int) -> bool:
        """``substeps`` exchanges of the command ``u_m`` flagged SAFE (no force asked); True
        when the link failed or ``ramp_end`` says the ramp ended (on the command, not on a
        noisy reading; ``safe_note`` says how)."""
        for _ in range(substeps):
            self.exchange(u_m, 0.0, uf.CMD_SAFE)
        if self.failed:
            return True
        if self.ramp_end.done(u_m, self.disp_m):
            self.safe_note = self.ramp_end.note
            return True
        return False

    def send_abort(self) -> None:
        """Tell the controller to go to the lab's safe state; no answer awaited."""
        self.seq += 1
        try:
            self.sock.send(self.cmd.pack(self.seq, time.time_ns(), 0.0, 0.0, uf.CMD_ABORT))
        except OSError:
            pass

    def fault_text(self) -> str:
        """Why the slave must go safe (after ``failed`` or a status with ST_GO_SAFE bits)."""
        if self.failed:
            return (f"lab controller at {self.address}: {self.consecutive_misses} inner steps "
                    "in a row without a valid measurement")
        return (f"lab controller at {self.address} reports status 0x{self.status:04x} "
                "(interlock or fault)")

    def stats(self) -> dict:
        """Counters and the exchange round trip p50/p99/max [ms] of the valid answers."""
        r = self.rtt_ns[:self._n_rtt] * 1e-6
        bad = {uf.REASONS[i]: n for i, n in enumerate(self.bad_frames) if i and n}
        return {
            "address": self.address, "exchanges": self.exchanges, "misses": self.misses,
            "max_consecutive_misses": self.max_run_of_misses, "bad_frames": sum(bad.values()),
            "bad_by_reason": bad, "late_frames": self.late_frames, "refused": self.refused,
            "failed": self.failed,
            "rtt_p50_ms": float(np.percentile(r, 50)) if len(r) else None,
            "rtt_p99_ms": float(np.percentile(r, 99)) if len(r) else None,
            "rtt_max_ms": float(r.max()) if len(r) else None,
        }

    def close(self) -> None:
        self.sock.close()


class RampEnd:
    """When a safe ramp through a lab controller ends: once its command is 0, as soon as the
    measured displacement is within ``tolerance_m`` of 0 (sized to the sensor noise), at the
    latest ``settle_s`` later (a reading that never gets there). ``note`` says which, with the
    measured value. Called once per master step ``dt_s``."""

    def __init__(self, tolerance_m: float, settle_s: float, dt_s: float) -> None:
        self.tol = tolerance_m
        self.settle_s = settle_s
        self.max_n = max(1, int(np.ceil(settle_s / dt_s - 1e-9)))
        self.n = 0
        self.note = ""

    def done(self, u: float, y_m: float) -> bool:
        if u != 0.0:
            self.n = 0
            return False
        self.n += 1
        if abs(y_m) <= self.tol:
            self.note = (f"safe ramp ended: command 0, measured {y_m * 1e3:+.3f} mm (within "
                         f"{self.tol * 1e3:g} mm)")
        elif self.n >= self.max_n:
            self.note = (f"safe ramp ended: command 0 for {self.settle_s:g} s, measured "
                         f"{y_m * 1e3:+.3f} mm still beyond {self.tol * 1e3:g} mm (sensor "
                         f"offset or fault?)")
        else:
            return False
        self.n = 0
        return True


def open_udp_plant(plant_cfg, kind: str, dt_s: float) -> UdpPlant | None:
    """The factory the servo loop calls: a ``UdpPlant`` for ``plant.kind = "udp"`` (its safe
    ramp ends per ``plant.safe_tolerance_m`` / ``safe_settle_s``), None for the emulator (the
    loop then builds the kind's emulated plant)."""
    if plant_cfg.kind != "udp":
        return None
    return UdpPlant(plant_cfg.address, kind, plant_timeout_s(plant_cfg, dt_s),
                    plant_cfg.max_consecutive_misses,
                    ramp_end=RampEnd(plant_cfg.safe_tolerance_m, plant_cfg.safe_settle_s, dt_s))
