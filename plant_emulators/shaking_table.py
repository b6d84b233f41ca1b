"""Shaking-table emulator: second-order displacement servo plus dead time.

    Y(s)/U(s) = α ω² e^(−L s) / (s² + 2 ζ ω s + ω²)

The paper gives no model of its shaking table; the defaults (10 Hz, ζ = 0.7, 10 ms) are
assumptions of a typical, well-tuned small uniaxial table. Any other transfer function with
dead time can replace it through ``ShakingTableParams.tf``. The table is assumed stiff enough
that the AMD reaction does not disturb it.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from plant_emulators.transfer_function import DeadTimeTF, TransferFunctionParams

__all__ = ["ShakingTable", "ShakingTableParams"]


@dataclass(frozen=True, slots=True)
class ShakingTableParams:
    """Parameters of the emulated table (assumed values, see the module docstring)."""

    natural_freq_hz: float = 10.0  # servo-loop natural frequency f = ω/2π, Hz (> 0)
    damping_ratio: float = 0.7  # servo-loop damping ratio ζ, - (> 0)
    dead_time_s: float = 0.010  # dead time L, s (>= 0)
    gain: float = 1.0  # static gain α, m/m (> 0)
    stroke_m: float = 0.15  # ± table displacement limit, m; clipped and flagged
    noise_std_mps2: float = 0.0  # accelerometer noise standard deviation, m/s² (>= 0)
    seed: int = 0  # seed of the sensor-noise generator
    tf: TransferFunctionParams | None = None  # if given, replaces the second-order model

    def __post_init__(self) -> None:
        for name in ("natural_freq_hz", "damping_ratio", "gain", "stroke_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.dead_time_s) and self.dead_time_s >= 0.0):
            raise ValueError(f"dead_time_s must be finite and >= 0, got {self.dead_time_s}")
        if not (math.isfinite(self.noise_std_mps2) and self.noise_std_mps2 >= 0.0):
            raise ValueError(f"noise_std_mps2 must be finite and >= 0, got {self.noise_std_mps2}")

    def transfer_function(self) -> TransferFunctionParams:
        """The plant model: ``tf`` if given, else α ω² e^(−Ls)/(s² + 2ζωs + ω²)."""
        if self.tf is not None:
            return self.tf
        w = 2.0 * math.pi * self.natural_freq_hz
        return TransferFunctionParams(
            num=(self.gain * w * w,),
            den=(1.0, 2.0 * self.damping_ratio * w, w * w),
            dead_time_s=self.dead_time_s,
        )


class ShakingTable:
    """Displacement-commanded table advanced one control step per call.

    Parameters
    ----------
    params : ShakingTableParams
    dt_s : float
        Control step, s.

    Notes
    -----
    ``vel_mps`` and ``accel_mps2`` come from the continuous state of the servo model
    (``DeadTimeTF.derivatives``), so they are smooth and consistent with ``disp_m``:
    ÿ = ω²(α u − y) − 2ζω ẏ with u the mean of the held inputs either side of the instant.
    With a ``tf`` of relative degree < 2 they fall back to backward differences.
    The stroke clip acts on ``disp_m`` only (flagged by ``stroke_limited``).
    """

    __slots__ = ("params", "dt_s", "_tf", "_rng", "_d", "_v", "_a", "_am", "_limited",
                 "_stroke", "_noise")

    def __init__(self, params: ShakingTableParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = float(dt_s)
        self._tf = DeadTimeTF(params.transfer_function(), dt_s)
        self._rng = random.Random(params.seed)
        self._stroke = params.stroke_m
        self._noise = params.noise_std_mps2
        self._d = 0.0
        self._v = 0.0
        self._a = 0.0
        self._am = 0.0
        self._limited = False

    def reset(self) -> None:
        """Back to rest at zero displacement; the noise sequence restarts from the seed."""
        self._tf.reset()
        self._rng.seed(self.params.seed)
        self._d = self._v = self._a = self._am = 0.0
        self._limited = False

    def step(self, cmd_m: float) -> None:
        """Advance one dt with the table displacement command ``cmd_m`` (m)."""
        tf = self._tf
        y = tf.step(cmd_m)
        v, a = tf.derivatives()
        s = self._stroke
        if y > s:
            y = s
            self._limited = True
        elif y < -s:
            y = -s
            self._limited = True
        else:
            self._limited = False
        self._d = y
        self._v = v
        self._a = a
        self._am = a + self._rng.gauss(0.0, self._noise) if self._noise > 0.0 else a

    @property
    def disp_m(self) -> float:
        """Absolute table displacement, m."""
        return self._d

    @property
    def vel_mps(self) -> float:
        """Absolute table velocity, m/s."""
        return self._v

    @property
    def accel_mps2(self) -> float:
        """Absolute table acceleration (noise-free), m/s²."""
        return self._a

    @property
    def measured_accel_mps2(self) -> float:
        """Accelerometer reading: accel_mps2 plus Gaussian noise, m/s²."""
        return self._am

    @property
    def stroke_limited(self) -> bool:
        """True if the last step's displacement was clipped at ± stroke_m."""
        return self._limited
