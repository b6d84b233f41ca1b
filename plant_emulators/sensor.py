"""Displacement sensor model: Gaussian noise, then ADC quantization (pure numerics)."""

from __future__ import annotations

import random

__all__ = ["Sensor"]


class Sensor:
    """y_meas = q round((y + n) / q), n ~ N(0, std^2); q = 0 or std = 0 switch a part off."""

    __slots__ = ("std", "q", "seed", "_rng")

    def __init__(self, noise_std: float = 0.0, quantization: float = 0.0, seed: int = 0) -> None:
        if noise_std < 0 or quantization < 0:
            raise ValueError("noise_std and quantization must be >= 0")
        self.std = noise_std
        self.q = quantization
        self.seed = seed
        self._rng = random.Random(seed)

    def reset(self) -> None:
        self._rng.seed(self.seed)

    def read(self, y: float) -> float:
        if self.std > 0.0:
            y += self._rng.gauss(0.0, self.std)
        q = self.q
        if q > 0.0:
            y = q * round(y / q)
        return y
