"""Config -> the numerical substructure the step core integrates: mass matrix, ground
influence, integrator and the numerical part of the restoring force (the stories no site
tests). Design-time code: everything here is built once, before the first step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rths.config import Config


class ChenRiclesVec:
    """Chen-Ricles for M a + C v + R = P, any number of DOFs (rths.numerics.integrators)."""

    def __init__(self, M: np.ndarray, C: np.ndarray, K: np.ndarray, dt_s: float) -> None:
        self.dt = dt_s
        alpha = 4.0 * np.linalg.solve(4.0 * M + 2.0 * dt_s * C + dt_s * dt_s * K, M)
        self._dta = dt_s * alpha
        self._dt2a = dt_s * dt_s * alpha
        self._minv = np.linalg.inv(M)
        self._c = C
        n = M.shape[0]
        self.x = np.zeros(n)
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self.a_pred = self.a
        self._t = np.zeros(n)

    def reset(self, x0, v0, a0) -> None:
        self.x[:] = x0
        self.v[:] = v0
        self.a[:] = a0

    def predict(self) -> None:
        t = self._t
        np.dot(self._dt2a, self.a, out=t)
        self.x += t
        np.multiply(self.v, self.dt, out=t)
        self.x += t
        np.dot(self._dta, self.a, out=t)
        self.v += t

    def correct(self, f_ext: np.ndarray, restoring: np.ndarray) -> None:
        t = self._t
        np.dot(self._c, self.v, out=t)
        np.subtract(f_ext, t, out=t)
        t -= restoring
        np.dot(self._minv, t, out=self.a)


class NoNumericalStories:
    """R_num = 0: every story is tested (the paper's SDOF)."""

    def reset(self) -> None:
        pass

    def compute(self, x: np.ndarray, out: np.ndarray) -> None:
        out.fill(0.0)


@dataclass
class NumericalModel:
    M: np.ndarray
    iota: np.ndarray
    integrator: ChenRiclesVec
    numerical: NoNumericalStories
    stories: list[tuple[int, int]]  # (DOF below or -1 = ground, DOF above) per story

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]


def build_model(cfg: Config) -> NumericalModel:
    s = cfg.structure
    M = np.array([[s.mass_kg]])
    C = np.array([[s.damping_n_s_per_m]])
    K = np.array([[s.stiffness_n_per_m]])
    return NumericalModel(M=M, iota=np.ones(1), integrator=ChenRiclesVec(M, C, K, cfg.run.dt_s),
                          numerical=NoNumericalStories(), stories=[(-1, 0)])
