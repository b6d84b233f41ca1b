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

advances from t_k to t_k+1 (ZOH-exact) with a_g(t_k) and the force of the previous sample,
f_m(t_k-1), held (``force_delay_samples = 2``: two samples from the force's measurement to the
end of the step that uses it; this order reproduces the published sample-controller row, J1..J9
within 3 %). A runtime that uses the same step's force is ``force_delay_samples = 0``. The
reference structure (M, C, K alone) is integrated by the same discretisation.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from plant_emulators.vrths_plant import (
    IdealDelayPlant,
    VrthsPlant,
    VrthsPlantParams,
    perturbed_plants,
)
from rths.benchmark_criteria import Criteria, criteria
from rths_core.compensator_config import TscCompensator
from rths_core.config import PidConfig
from rths_core.numerics.compensation import LeadPi, ModelFeedforward, multisine
from rths_core.numerics.control import Ats, FilteredAts, Tracker
from rths_core.numerics.structure import Structure, action_vector, partitioned

__all__ = ["CASES", "CONTROLLERS", "DATA_ENV", "DT_S", "PUBLISHED_SAMPLE", "SCALE", "CaseResult",
           "LoopResult", "data_dir", "identification_record", "load_case", "load_record",
           "make_controller", "numerical_substructure", "reference_response", "run_case",
           "run_loop"]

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


def numerical_substructure(M: np.ndarray, C: np.ndarray, K: np.ndarray,
                           plant: VrthsPlantParams) -> Structure:
    """The benchmark's partition: M - Me, C - Ce, K - Ke with Me, Ce, Ke = diag(me, ce, ke, 0..)
    of ``plant`` (its ke perturbed too, as the benchmark does: K_r = Ke + K_n stays K); the
    ground through the full M."""
    full = Structure(M=np.asarray(M, float), C=np.asarray(C, float), K=np.asarray(K, float),
                     iota=np.ones(M.shape[0]))
    b = action_vector(full, dofs=[0])
    return partitioned(full, b, plant.me_kg, plant.ce_n_s_per_m, plant.ke_n_per_m)


def _zoh(s: Structure, inputs: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Ad (2n, 2n), Bd (2n, m) of q = [y; y'] for M y'' + C y' + K y = inputs @ w (inputs:
    (n, m) force patterns), ZOH-exact at dt_s: expm([[A, B], [0, 0]] dt)."""
    n, m = s.n_dof, inputs.shape[1]
    Minv = np.linalg.inv(s.M)
    big = np.zeros((2 * n + m, 2 * n + m))
    big[:n, n:2 * n] = np.eye(n)
    big[n:2 * n, :n] = -Minv @ s.K
    big[n:2 * n, n:2 * n] = -Minv @ s.C
    big[n:2 * n, 2 * n:] = Minv @ inputs
    from scipy.linalg import expm  # noqa: PLC0415 (design time only)
    e = expm(big * dt_s)
    return e[:2 * n, :2 * n], e[:2 * n, 2 * n:]


def reference_response(M: np.ndarray, C: np.ndarray, K: np.ndarray, ag: np.ndarray,
                       dt_s: float) -> np.ndarray:
    """Floor displacements (len(ag), n) of the reference structure alone, ZOH-exact."""
    full = Structure(M=np.asarray(M, float), C=np.asarray(C, float), K=np.asarray(K, float),
                     iota=np.ones(M.shape[0]))
    Ad, Bd = _zoh(full, -full.ground_load[:, None], dt_s)
    n = full.n_dof
    q = np.zeros(2 * n)
    out = np.empty((ag.size, n))
    for k in range(ag.size):
        out[k] = q[:n]
        q = Ad @ q + Bd[:, 0] * ag[k]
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
             x_r: np.ndarray | None = None, force_delay_samples: int = 2,
             ideal_delay_samples: int | None = None) -> LoopResult:
    """Close ``controller`` around the benchmark plant and the partitioned substructure of
    (M, C, K) under ``ag`` [m/s^2] sampled at dt_s (see the module notes for the order).
    ``force_delay_samples`` d: the step t_k -> t_k+1 takes f_m(t_k+1-d): 2 = the benchmark's
    (the previous sample's force), 1 = the force at t_k, 0 = the force at t_k+1 that followed
    the command u_k (a runtime that uses the same step's force). ``ideal_delay_samples``:
    replace the plant by an ideal actuator that reproduces the command that many steps later
    (``IdealDelayPlant``, same sensors)."""
    if force_delay_samples not in (0, 1, 2):
        raise ValueError("force_delay_samples must be 0, 1 or 2")
    p = plant if plant is not None else VrthsPlantParams()
    pl = (VrthsPlant(p, dt_s, noise=noise, quantize=quantize, seed=seed)
          if ideal_delay_samples is None else
          IdealDelayPlant(p, dt_s, delay_samples=ideal_delay_samples, noise=noise,
                          quantize=quantize, seed=seed))
    num = numerical_substructure(M, C, K, p)
    n = num.n_dof
    b = np.zeros(n)
    b[0] = 1.0
    # inputs: the ground (-M iota a_g, full mass) and the specimen's force (-b f_m)
    Ad, Bd = _zoh(num, np.stack([-num.ground_load, -b], axis=1), dt_s)
    Bd_g, Bd_f = Bd[:, 0].copy(), Bd[:, 1].copy()
    N = ag.size
    y_n = np.empty((N, n))
    x_m = np.empty(N)
    u_out = np.empty(N)
    f_out = np.empty(N)
    s = np.zeros(2 * n)
    ym = pl.x_m
    f_prev = f_now = pl.force_m  # f_m(t_{k-1}), f_m(t_k)
    for k in range(N):
        y_n[k] = s[:n]
        r = float(s[0])
        u = controller.step(r, ym)
        x_m[k] = ym
        u_out[k] = u
        f_out[k] = pl.force
        ym = pl.step(u)
        f_next = pl.force_m
        fm = f_now if force_delay_samples == 1 else (f_next if force_delay_samples == 0
                                                     else f_prev)
        s = Ad @ s + Bd_g * ag[k] + Bd_f * fm
        f_prev, f_now = f_now, f_next
    if x_r is None:
        x_r = reference_response(M, C, K, ag, dt_s)
    j = criteria(x_m, y_n, x_r, dt_s, force_n=f_out, max_force_n=p.max_force_n)
    return LoopResult(dt_s, y_n, x_r, x_m, u_out, f_out, j)


# ------------------------------------------------------------------ controllers and the table

CONTROLLERS = ("sample", "pid_tsc", "ats", "ats_filtered", "model_ff")
# PID+TSC tuned on the nominal plant of case 1 (El Centro x 0.4, noise): P, Ti, TSC order 2
PID_TSC = PidConfig(p_gain=2.0, ti_s=0.02, compensator=TscCompensator(order=2, tau_s=0.010))
# ATS (today's and filtered; the fields of compensator_config.AtsCompensator): a1 starts at
# the plant's ~25 ms lag
ATS = {"window_s": 1.0, "a0_bounds": (0.5, 2.0), "a1_bounds_s": (0.0, 0.1),
       "a2_bounds_s2": (0.0, 0.002), "rate_per_s": (0.5, 0.05, 0.002), "min_rms_m": 1e-4,
       "a1_init_s": 0.025}
ATS_CUTOFF_HZ = 20.0
MODEL_FF_PI = (0.5, 20.0)  # kp [-], ki [1/s] of the feedback beside the model feedforward


def identification_record(plant: VrthsPlantParams | None = None, dt_s: float = DT_S,
                          duration_s: float = 20.0, amplitude_m: float = 1e-3, seed: int = 1
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(u, x_m): a multisine command 0.2..20 Hz through the plant with noise and A/D, the
    record a lab would take to identify the plant (``x_m[k]`` follows ``u[k]``)."""
    p = plant if plant is not None else VrthsPlantParams()
    u = multisine(int(round(duration_s / dt_s)), dt_s, amplitude_m, seed=seed)
    pl = VrthsPlant(p, dt_s, seed=seed)
    y = np.array([pl.step(float(v)) for v in u])
    return u, y


def make_controller(name: str, dt_s: float = DT_S, model_coeffs: tuple[float, ...] = ()
                    ) -> Controller:
    """A fresh controller by name (CONTROLLERS); ``model_coeffs`` for "model_ff"."""
    if name == "sample":
        return LeadPi(dt_s)
    if name == "pid_tsc":
        return Tracker(PID_TSC, dt_s)
    if name == "ats":
        return _Feedforward(Ats(dt_s, **ATS))
    if name == "ats_filtered":
        return _Feedforward(FilteredAts(dt_s, **ATS, cutoff_hz=ATS_CUTOFF_HZ))
    if name == "model_ff":
        if not model_coeffs:
            raise ValueError("model_ff needs the identified model's coefficients")
        return ModelFeedforward(model_coeffs, dt_s, kp=MODEL_FF_PI[0], ki_per_s=MODEL_FF_PI[1])
    raise ValueError(f"unknown controller {name!r}; one of {CONTROLLERS}")


class _Feedforward:
    """ATS alone as a controller: u = ATS(r) from y_m (no PID)."""

    __slots__ = ("ats",)

    def __init__(self, ats) -> None:
        self.ats = ats

    def step(self, r: float, y_m: float) -> float:
        return self.ats.step(r, y_m)


@dataclass(frozen=True)
class CaseResult:
    """One controller on one case: the nominal run and the perturbed ones."""

    controller: str
    case: int
    nominal: Criteria
    perturbed: tuple[Criteria, ...]

    def worst(self, name: str) -> float:
        return max([self.nominal[name], *(c[name] for c in self.perturbed)])

    @property
    def force_limit_hit(self) -> bool:
        return self.nominal.force_limit_hit or any(c.force_limit_hit for c in self.perturbed)


def run_case(controller: str, case: int, directory: str | os.PathLike[str] | None = None, *,
             n_perturbed: int = 20, seed: int = 0, model_coeffs: tuple[float, ...] = (),
             progress=None) -> CaseResult:
    """The nominal plant and ``n_perturbed`` perturbed ones (seeded), noise and A/D on."""
    M, C, K = load_case(case, directory)
    dt_rec, accel = load_record(directory)
    ag = ground_at(dt_rec, accel, DT_S)
    x_r = reference_response(M, C, K, ag, DT_S)
    plants = [VrthsPlantParams(), *perturbed_plants(n_perturbed, seed=seed + case)]
    out = []
    for i, p in enumerate(plants):
        res = run_loop(make_controller(controller, model_coeffs=model_coeffs), M, C, K, ag,
                       plant=p, seed=seed + 1000 * case + i, x_r=x_r)
        out.append(res.j)
        if progress is not None:
            progress(controller, case, i, len(plants), res.j)
    return CaseResult(controller, case, out[0], tuple(out[1:]))
