"""The vRTHS benchmark's control plant (Silva et al., MSSP 2020): a servo-hydraulic actuator
under unity displacement feedback coupled to a linear specimen, with the benchmark's sensor
noise, 18-bit A/D and D/A and its parameter uncertainty (pure numerics).

From the command u [m] to the displacement x [m]:

    G(s) = gain a1b0 / { (s^2 + b1 s + b2) [(s + a3)(me s^2 + ce s + ke) + a2 s] + a1b0 }

realised as the loop it models: the servo-valve v'' + b1 v' + b2 v = a1b0 (gain u - x) drives
the actuator and specimen me x''' + (ce + a3 me) x'' + (ke + a3 ce + a2) x' + a3 ke x = v. The
actuator force is the specimen's restoring force f = me x'' + ce x' + ke x [N] (what the load
cell reads). States z = [v / a1b0, v' / a1b0, x, x', x''], ZOH-exact at ``dt_s``.

Sensors (per sample): x_m = Q_x(x + n_x), f_m = Q_f(f + n_f), n ~ N(0, sigma^2); Q rounds to
the A/D step of +-3.8 V over 18 bits; the displacement saturates at +-3.8 V (30 mm), the force
is not clipped (see ``VrthsPlant``); the command goes through the D/A (same step, +-3.8 V).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["VRTHS_SIGMAS", "VrthsPlant", "VrthsPlantParams", "perturbed_plants"]

# the protocol's standard deviations of the uncertain parameters (independent Gaussians)
VRTHS_SIGMAS = {"a3": 1.3, "b1": 3.3, "b2": 3.3e3, "ke_n_per_m": 5e4}


@dataclass(frozen=True, slots=True)
class VrthsPlantParams:
    """The benchmark's nominal plant (SI), its constraints and its instrumentation."""

    gain: float = 1.0261
    a1b0: float = 2.1283e13
    a2: float = 4.2297e6
    a3: float = 3.3
    b1: float = 425.0
    b2: float = 9.9976e4
    me_kg: float = 29.13  # specimen mass
    ke_n_per_m: float = 1.19e6  # specimen stiffness
    zeta_e: float = 0.0097  # specimen damping ratio: ce = 2 zeta_e sqrt(ke me)
    volts: float = 3.8  # A/D and D/A range +-volts [V]
    bits: int = 18
    m_per_v: float = 7.89e-3  # displacement transducer and command scale [m/V]
    n_per_v: float = 1096.0  # load cell scale [N/V]
    noise_rms_v: float = 0.002  # sensor noise RMS on each channel [V]
    max_force_n: float = 8900.0
    stroke_m: float = 0.007
    max_velocity_mps: float = 0.300

    def __post_init__(self) -> None:
        for name in ("a1b0", "b2", "me_kg", "ke_n_per_m", "volts", "m_per_v", "n_per_v"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be finite and > 0, got {getattr(self, name)!r}")
        for name in ("a2", "b1", "zeta_e", "noise_rms_v"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)!r}")
        if not math.isfinite(self.a3):  # N(3.3, 1.3^2): a draw may be negative
            raise ValueError(f"a3 must be finite, got {self.a3!r}")
        if not 1 <= self.bits <= 32:
            raise ValueError(f"bits must be in 1..32, got {self.bits}")

    @property
    def ce_n_s_per_m(self) -> float:
        return 2.0 * self.zeta_e * math.sqrt(self.ke_n_per_m * self.me_kg)

    @property
    def lsb_v(self) -> float:
        """A/D and D/A step [V]: the range 2 volts over 2^bits levels."""
        return 2.0 * self.volts / 2**self.bits

    def den(self) -> np.ndarray:
        """Denominator of G(s), highest power first (degree 5)."""
        spec = np.polymul([1.0, self.a3], [self.me_kg, self.ce_n_s_per_m, self.ke_n_per_m])
        spec = np.polyadd(spec, [self.a2, 0.0])
        d = np.polymul([1.0, self.b1, self.b2], spec)
        d[-1] += self.a1b0
        return d

    def frequency_response(self, freq_hz: np.ndarray | float) -> np.ndarray:
        """G(j 2 pi f) [-]."""
        s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
        return self.gain * self.a1b0 / np.polyval(self.den(), s)

    def perturbed(self, rng: np.random.Generator) -> VrthsPlantParams:
        """A plant with a3, b1, b2, ke drawn from N(nominal, VRTHS_SIGMAS^2)."""
        return replace(self, **{k: getattr(self, k) + s * rng.standard_normal()
                                for k, s in VRTHS_SIGMAS.items()})


def perturbed_plants(n: int = 20, seed: int = 0,
                     nominal: VrthsPlantParams | None = None) -> list[VrthsPlantParams]:
    """``n`` perturbed plants (reproducible from ``seed``); the protocol asks for >= 20."""
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    base = nominal if nominal is not None else VrthsPlantParams()
    rng = np.random.default_rng(seed)
    return [base.perturbed(rng) for _ in range(n)]


class VrthsPlant:
    """The benchmark plant stepped at ``dt_s``: ``step(u)`` holds the command u [m] (after the
    D/A) over one step and returns the measured displacement x_m [m] at the step's end;
    ``force_m`` is the measured force [N]; ``x``, ``velocity``, ``force`` the true ones.

    ``noise``: the benchmark's sensor noise on (False: none); ``quantize``: A/D and D/A on.
    """

    __slots__ = ("params", "dt_s", "noise", "quantize", "seed", "_ad", "_bd", "_z", "_zn",
                 "_rng", "_qx", "_qf", "_qu", "_sx", "_sf", "_lim_x", "_lim_f", "_lim_u",
                 "_fc", "x", "velocity", "force", "x_m", "force_m", "u_applied")

    def __init__(self, params: VrthsPlantParams, dt_s: float, *, noise: bool = True,
                 quantize: bool = True, seed: int = 0) -> None:
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        p = params
        self.params, self.dt_s, self.seed = p, dt_s, seed
        self.noise, self.quantize = noise, quantize
        me, ce, ke = p.me_kg, p.ce_n_s_per_m, p.ke_n_per_m
        a = np.zeros((5, 5))
        a[0, 1] = 1.0
        a[1, 0], a[1, 1], a[1, 2] = -p.b2, -p.b1, -1.0
        a[2, 3] = 1.0
        a[3, 4] = 1.0
        a[4, 0] = p.a1b0 / me
        a[4, 2] = -p.a3 * ke / me
        a[4, 3] = -(ke + p.a3 * ce + p.a2) / me
        a[4, 4] = -(ce + p.a3 * me) / me
        b = np.zeros(5)
        b[1] = p.gain
        # ZOH: expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, 1]]
        big = np.zeros((6, 6))
        big[:5, :5] = a * dt_s
        big[:5, 5] = b * dt_s
        from scipy.linalg import expm  # noqa: PLC0415 (design time only)
        e = expm(big)
        self._ad = [[float(v) for v in row] for row in e[:5, :5]]
        self._bd = [float(v) for v in e[:5, 5]]
        self._fc = (ke, ce, me)
        lsb = p.lsb_v
        self._qx, self._qf, self._qu = lsb * p.m_per_v, lsb * p.n_per_v, lsb * p.m_per_v
        # the force channel is quantised but not clipped: its +-3.8 V would be 4165 N, below
        # the actuator's 8900 N, and the published results (case 3 reaches ~7.6 kN) are those
        # of an unclipped force
        self._lim_x, self._lim_f = p.volts * p.m_per_v, math.inf
        self._lim_u = self._lim_x
        self._sx, self._sf = p.noise_rms_v * p.m_per_v, p.noise_rms_v * p.n_per_v
        self._z = [0.0] * 5
        self._zn = [0.0] * 5
        self._rng = random.Random(seed)
        self.reset()

    def reset(self) -> None:
        for i in range(5):
            self._z[i] = 0.0
        self._rng.seed(self.seed)
        self.x = self.velocity = self.force = 0.0
        self.u_applied = 0.0
        self.x_m = self._read(0.0, self._sx, self._qx, self._lim_x)
        self.force_m = self._read(0.0, self._sf, self._qf, self._lim_f)

    def _read(self, y: float, sigma: float, q: float, lim: float) -> float:
        if self.noise:
            y += self._rng.gauss(0.0, sigma)
        if self.quantize:
            y = q * round(y / q)
            y = lim if y > lim else (-lim if y < -lim else y)
        return y

    def step(self, u: float) -> float:
        """Advance one dt with the command u [m]; return x_m [m] at the end of the step."""
        if self.quantize:
            q = self._qu
            u = q * round(u / q)
            lim = self._lim_u
            u = lim if u > lim else (-lim if u < -lim else u)
        self.u_applied = u
        z, zn, ad, bd = self._z, self._zn, self._ad, self._bd
        for i in range(5):
            row = ad[i]
            zn[i] = (row[0] * z[0] + row[1] * z[1] + row[2] * z[2] + row[3] * z[3]
                     + row[4] * z[4] + bd[i] * u)
        for i in range(5):
            z[i] = zn[i]
        ke, ce, me = self._fc
        self.x, self.velocity = z[2], z[3]
        self.force = ke * z[2] + ce * z[3] + me * z[4]
        self.x_m = self._read(self.x, self._sx, self._qx, self._lim_x)
        self.force_m = self._read(self.force, self._sf, self._qf, self._lim_f)
        return self.x_m


class IdealDelayPlant(VrthsPlant):
    """An ideal actuator that reproduces its command exactly ``delay_samples`` steps later on
    the benchmark's specimen (x_k+1 = u_{k-d}; f = me x'' + ce x' + ke x from backward
    differences), with the same sensors, noise and A/D as :class:`VrthsPlant`: the reference
    "pure delay" the benchmark's global criteria are sensitive to."""

    __slots__ = ("delay_samples", "_buf", "_head", "_x1", "_x2")

    def __init__(self, params: VrthsPlantParams, dt_s: float, *, delay_samples: int = 0,
                 noise: bool = True, quantize: bool = True, seed: int = 0) -> None:
        if delay_samples < 0:
            raise ValueError(f"delay_samples must be >= 0, got {delay_samples}")
        self.delay_samples = delay_samples
        self._buf = [0.0] * (delay_samples + 1)
        super().__init__(params, dt_s, noise=noise, quantize=quantize, seed=seed)

    def reset(self) -> None:
        for i in range(len(self._buf)):
            self._buf[i] = 0.0
        self._head = 0
        self._x1 = self._x2 = 0.0
        super().reset()

    def step(self, u: float) -> float:
        buf, h = self._buf, self._head
        buf[h] = u
        h = h + 1 if h + 1 < len(buf) else 0
        self._head = h
        x = buf[h]  # the command of delay_samples steps ago
        inv = 1.0 / self.dt_s
        v = (x - self._x1) * inv
        a = (x - 2.0 * self._x1 + self._x2) * inv * inv
        self._x2, self._x1 = self._x1, x
        self.u_applied = u
        ke, ce, me = self._fc
        self.x, self.velocity = x, v
        self.force = ke * x + ce * v + me * a
        self.x_m = self._read(x, self._sx, self._qx, self._lim_x)
        self.force_m = self._read(self.force, self._sf, self._qf, self._lim_f)
        return self.x_m
