"""Servo-hydraulic actuator emulator: first-order lag plus dead time, with sensor effects.

    X(s)/U(s) = α e^(−L s) / (T s + 1)

the model the paper identifies from a step test (L = 0.014 s, T = 0.030 s). Any other transfer
function with dead time can replace it through ``HydraulicActuatorParams.tf``. The measured
displacement is the true displacement (clipped to ± stroke) plus Gaussian sensor noise, then
rounded to the ADC resolution.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from plant_emulators.transfer_function import DeadTimeTF, TransferFunctionParams

__all__ = ["HydraulicActuator", "HydraulicActuatorParams"]


@dataclass(frozen=True, slots=True)
class HydraulicActuatorParams:
    """Parameters of the emulated actuator (the paper's FOPDT identification by default)."""

    lag_s: float = 0.030  # first-order time constant T, s (> 0)
    dead_time_s: float = 0.014  # dead time L, s (>= 0)
    gain: float = 1.0  # static gain α, m/m (> 0)
    stroke_m: float = 0.05  # ± displacement limit, m; the output is clipped and flagged
    noise_std_m: float = 0.0  # displacement sensor noise standard deviation, m (>= 0)
    quantization_m: float = 0.0  # ADC resolution of the measurement, m (0 = none)
    seed: int = 0  # seed of the sensor-noise generator
    tf: TransferFunctionParams | None = None  # if given, replaces (lag_s, dead_time_s, gain)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lag_s) and self.lag_s > 0.0):
            raise ValueError(f"lag_s must be finite and > 0, got {self.lag_s}")
        if not (math.isfinite(self.dead_time_s) and self.dead_time_s >= 0.0):
            raise ValueError(f"dead_time_s must be finite and >= 0, got {self.dead_time_s}")
        if not (math.isfinite(self.gain) and self.gain > 0.0):
            raise ValueError(f"gain must be finite and > 0, got {self.gain}")
        if not (math.isfinite(self.stroke_m) and self.stroke_m > 0.0):
            raise ValueError(f"stroke_m must be finite and > 0, got {self.stroke_m}")
        if not (math.isfinite(self.noise_std_m) and self.noise_std_m >= 0.0):
            raise ValueError(f"noise_std_m must be finite and >= 0, got {self.noise_std_m}")
        if not (math.isfinite(self.quantization_m) and self.quantization_m >= 0.0):
            raise ValueError(f"quantization_m must be finite and >= 0, got {self.quantization_m}")

    def transfer_function(self) -> TransferFunctionParams:
        """The plant model: ``tf`` if given, else α e^(−Ls)/(Ts + 1)."""
        if self.tf is not None:
            return self.tf
        return TransferFunctionParams(
            num=(self.gain,), den=(self.lag_s, 1.0), dead_time_s=self.dead_time_s
        )


class HydraulicActuator:
    """Displacement-commanded actuator advanced one control step per call.

    Parameters
    ----------
    params : HydraulicActuatorParams
    dt_s : float
        Control step, s.

    Notes
    -----
    The stroke limit clips the displacement the specimen sees (and what is measured); the
    internal transfer-function state is not saturated (``stroke_limited`` flags the clip).
    """

    __slots__ = ("params", "dt_s", "_tf", "_rng", "_true", "_meas", "_limited", "_stroke",
                 "_noise", "_q")

    def __init__(self, params: HydraulicActuatorParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = float(dt_s)
        self._tf = DeadTimeTF(params.transfer_function(), dt_s)
        self._rng = random.Random(params.seed)
        self._stroke = params.stroke_m
        self._noise = params.noise_std_m
        self._q = params.quantization_m
        self._true = 0.0
        self._meas = 0.0
        self._limited = False

    def reset(self) -> None:
        """Back to rest at zero displacement; the noise sequence restarts from the seed."""
        self._tf.reset()
        self._rng.seed(self.params.seed)
        self._true = 0.0
        self._meas = 0.0
        self._limited = False

    @property
    def transfer_function(self) -> DeadTimeTF:
        """The underlying plant (read its ``derivatives()`` for velocity and acceleration)."""
        return self._tf

    @property
    def true_disp_m(self) -> float:
        """Actual piston displacement after the stroke clip, m."""
        return self._true

    @property
    def measured_disp_m(self) -> float:
        """Last value returned by ``step``, m."""
        return self._meas

    @property
    def stroke_limited(self) -> bool:
        """True if the last step's displacement was clipped at ± stroke_m."""
        return self._limited

    def step(self, cmd_m: float) -> float:
        """Advance one dt with displacement command ``cmd_m`` (m); return the measured one (m).

        x_meas = q · round((clip(x, ±stroke) + n) / q),  n ~ N(0, σ²)
        """
        x = self._tf.step(cmd_m)
        s = self._stroke
        if x > s:
            x = s
            self._limited = True
        elif x < -s:
            x = -s
            self._limited = True
        else:
            self._limited = False
        self._true = x
        if self._noise > 0.0:
            x += self._rng.gauss(0.0, self._noise)
        q = self._q
        if q > 0.0:
            x = q * round(x / q)
        self._meas = x
        return x
