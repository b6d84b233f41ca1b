"""The vRTHS benchmark (Silva et al., MSSP 2020) in pure numerics: its data files, its four
cases, the published sample-controller row, and a reference loop that closes any tracking
controller around the benchmark plant and the partitioned numerical substructure.

Data: ``Case_1.mat`` .. ``Case_4.mat`` (M, C, K) and ``ElCentro.mat`` (``ElCentroAccel``,
2 x N: time [s], ground acceleration [m/s^2]) of the benchmark's archive, read from
``data_dir`` (default: ``$RTHS_VRTHS``).

The loop at dt = 1 / 4096 s (the benchmark's order): at step k the target is the numerical
substructure's floor-1 displacement r_k = y_n1(t_k); the controller makes u_k from r_k and the
measurement x_m(t_k); the plant holds u_k over [t_k, t_k+1); the numerical substructure

    (M - Me) y'' + (C - Ce) y' + (K - Ke) y = -M iota a_g - e1 f_m

advances from t_k to t_k+1 (ZOH-exact) with a_g and the measured force f_m(t_k) held, the
force of the previous sample's command. The reference structure (M, C, K alone) is integrated
by the same discretisation.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.linalg import expm

from plant_emulators.vrths_plant import VrthsPlant, VrthsPlantParams
from rths_core.benchmark_criteria import Criteria, criteria

__all__ = ["CASES", "DATA_ENV", "DT_S", "PUBLISHED_SAMPLE", "SCALE", "LoopResult", "data_dir",
           "load_case", "load_record", "partition", "run_loop"]

DATA_ENV = "RTHS_VRTHS"
DT_S = 1.0 / 4096.0
SCALE = 0.4  # El Centro x 0.4
CASES = (1, 2, 3, 4)

# Published J1 [ms], J2..J9 [%] of the sample controller (El Centro x 0.4, nominal, noise)
PUBLISHED_SAMPLE: dict[int, tuple[float, ...]] = {
    1: (4.6, 10.4, 11.5, 36.1, 19.0, 32.3, 32.4, 14.8, 14.8),
    2: (4.6, 9.8, 11.1, 33.1, 17.1, 30.5, 30.5, 15.3, 15.2),
    3: (4.6, 9.1, 10.2, 49.9, 36.7, 49.8, 49.8, 35.5, 35.6),
    4: (4.6, 10.5, 11.3, 72.6, 35.2, 68.5, 68.7, 33.4, 33.3),
}


def data_dir(path: str | os.PathLike[str] | None = None) -> Path:
    """The folder of the benchmark's .mat files: ``path``, else ``$RTHS_VRTHS``."""
    p = path if path is not None else os.environ.get(DATA_ENV, "")
    if not p:
        raise FileNotFoundError(f"vRTHS data: give the folder of the benchmark's .mat files "
                                f"(Case_1.mat .. ElCentro.mat) or set {DATA_ENV}")
    d = Path(p).expanduser()
    if not d.is_dir():
        raise FileNotFoundError(f"vRTHS data: {d} is not a folder")
    return d


def _loadmat(path: Path) -> dict:
    import scipy.io  # noqa: PLC0415 (only here: the benchmark's MATLAB files)

    if not path.is_file():
        raise FileNotFoundError(f"vRTHS data: {path} not found")
    return scipy.io.loadmat(path, variable_names=None)


def load_case(case: int, directory: str | os.PathLike[str] | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M [kg], C [N s/m], K [N/m]) of the reference structure of ``case`` (1..4)."""
    if case not in CASES:
        raise ValueError(f"vRTHS case must be one of {CASES}, got {case!r}")
    d = _loadmat(data_dir(directory) / f"Case_{case}.mat")
    return tuple(np.asarray(d[k], dtype=float) for k in ("M", "C", "K"))  # type: ignore[return-value]


def load_record(directory: str | os.PathLike[str] | None = None, name: str = "ElCentro"
                ) -> tuple[float, np.ndarray]:
    """(dt [s], ground acceleration [m/s^2]) of ``name``.mat (2 x N: time, acceleration)."""
    d = _loadmat(data_dir(directory) / f"{name}.mat")
    key = next(k for k in d if not k.startswith("__"))
    arr = np.asarray(d[key], dtype=float)
    t, a = arr[0], arr[1]
    return float(np.median(np.diff(t))), a


def partition(M: np.ndarray, C: np.ndarray, K: np.ndarray, dof: int, me: float, ce: float,
              ke: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M - Me, C - Ce, K - Ke with Me = me e_dof e_dof^T (likewise C, K), 0-based ``dof``."""
    out = [np.array(A, dtype=float) for A in (M, C, K)]
    for A, v in zip(out, (me, ce, ke), strict=True):
        A[dof, dof] -= v
    return out[0], out[1], out[2]


def _zoh(M: np.ndarray, C: np.ndarray, K: np.ndarray, dt_s: float, n_in: int
         ) -> tuple[np.ndarray, np.ndarray]:
    """Ad, Bd of s = [y; y'], M y'' + C y' + K y = [-M 1, -e1][a_g, f] (n_in inputs)."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ C
    B = np.zeros((2 * n, n_in))
    B[n:, 0] = -np.ones(n)  # -M^-1 M iota, iota = 1
    if n_in > 1:
        B[n:, 1] = -Minv[:, 0]
    big = np.zeros((2 * n + n_in, 2 * n + n_in))
    big[:2 * n, :2 * n] = A * dt_s
    big[:2 * n, 2 * n:] = B * dt_s
    e = expm(big)
    return e[:2 * n, :2 * n], e[:2 * n, 2 * n:]


def reference_response(M: np.ndarray, C: np.ndarray, K: np.ndarray, ag: np.ndarray,
                       dt_s: float) -> np.ndarray:
    """Floor displacements (len(ag), n) of the reference structure alone, ZOH-exact."""
    Ad, Bd = _zoh(M, C, K, dt_s, 1)
    n = M.shape[0]
    s = np.zeros(2 * n)
    out = np.empty((ag.size, n))
    for k in range(ag.size):
        out[k] = s[:n]
        s = Ad @ s + Bd[:, 0] * ag[k]
    return out


def ground_at(dt_rec_s: float, accel: np.ndarray, dt_s: float, scale: float = SCALE
              ) -> np.ndarray:
    """The record scaled and linearly interpolated at dt_s over its duration."""
    t_rec = np.arange(accel.size) * dt_rec_s
    t = np.arange(int(math.floor(t_rec[-1] / dt_s)) + 1) * dt_s
    return scale * np.interp(t, t_rec, accel)


class Controller(Protocol):
    def step(self, r: float, y_m: float) -> float: ...


@dataclass(frozen=True, eq=False)
class LoopResult:
    """Time series of one run (n samples at dt_s) and its criteria."""

    dt_s: float
    y_n: np.ndarray  # (n, 3) numerical substructure's floors [m]
    x_r: np.ndarray  # (n, 3) reference structure [m]
    x_m: np.ndarray  # (n,) measured displacement [m]
    u: np.ndarray  # (n,) command [m]
    force_n: np.ndarray  # (n,) actuator force [N]
    j: Criteria


def run_loop(controller: Controller, M: np.ndarray, C: np.ndarray, K: np.ndarray,
             ag: np.ndarray, *, plant: VrthsPlantParams | None = None, dt_s: float = DT_S,
             noise: bool = True, quantize: bool = True, seed: int = 0,
             x_r: np.ndarray | None = None) -> LoopResult:
    """Close ``controller`` around the benchmark plant and the partitioned substructure of
    (M, C, K) under ``ag`` [m/s^2] sampled at dt_s (see the module notes for the order)."""
    p = plant if plant is not None else VrthsPlantParams()
    pl = VrthsPlant(p, dt_s, noise=noise, quantize=quantize, seed=seed)
    Mn, Cn, Kn = partition(M, C, K, 0, p.me_kg, p.ce_n_s_per_m, p.ke_n_per_m)
    # the ground loads the full mass: B[:, 0] = -Mn^-1 M 1
    Ad, Bd = _zoh(Mn, Cn, Kn, dt_s, 2)
    n = M.shape[0]
    ratio = np.linalg.solve(Mn, M @ np.ones(n))
    Bg = np.zeros(2 * n)
    Bg[n:] = -ratio
    Bd_g = _zoh_input(Mn, Cn, Kn, dt_s, Bg)
    Bd_f = Bd[:, 1]
    N = ag.size
    y_n = np.empty((N, n))
    x_m = np.empty(N)
    u_out = np.empty(N)
    f_out = np.empty(N)
    s = np.zeros(2 * n)
    ym, fm = pl.x_m, pl.force_m
    for k in range(N):
        y_n[k] = s[:n]
        r = float(s[0])
        u = controller.step(r, ym)
        x_m[k] = ym
        u_out[k] = u
        f_out[k] = pl.force
        s = Ad @ s + Bd_g * ag[k] + Bd_f * fm
        ym = pl.step(u)
        fm = pl.force_m
    if x_r is None:
        x_r = reference_response(M, C, K, ag, dt_s)
    j = criteria(x_m, y_n, x_r, dt_s, force_n=f_out, max_force_n=p.max_force_n)
    return LoopResult(dt_s, y_n, x_r, x_m, u_out, f_out, j)


def _zoh_input(M: np.ndarray, C: np.ndarray, K: np.ndarray, dt_s: float, b: np.ndarray
               ) -> np.ndarray:
    """Bd of one input with continuous input vector b (2n,) for the (M, C, K) state space."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    big = np.zeros((2 * n + 1, 2 * n + 1))
    big[:n, n:2 * n] = np.eye(n) * dt_s
    big[n:2 * n, :n] = -Minv @ K * dt_s
    big[n:2 * n, n:2 * n] = -Minv @ C * dt_s
    big[:2 * n, 2 * n] = b * dt_s
    return expm(big)[:2 * n, 2 * n]
