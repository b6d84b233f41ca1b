"""Explicit integrators for real-time hybrid simulation.

Chen & Ricles (2008) algorithm for  M a + C v + R(x) = P:

    alpha = 4 M / (4 M + 2 dt C + dt^2 K)
    v_{k+1} = v_k + dt alpha a_k
    x_{k+1} = x_k + dt v_k + dt^2 alpha a_k
    a_{k+1} = (P_{k+1} - C v_{k+1} - R_{k+1}) / M

Displacement and velocity are explicit (known before the specimen is loaded), so the
targets of step k+1 can be sent at once; the scheme is unconditionally stable for linear
and softening systems and equivalent to the trapezoidal rule for linear ones.

The MDOF integrators below share one interface (:class:`MdofIntegrator`): Chen-Ricles,
explicit Newmark (gamma = 1/2, beta = 0) and the operator-splitting average-acceleration
Newmark; equations, stability limits and measured orders are in docs/integrators.md.
"""

from __future__ import annotations

from typing import Literal, Protocol

import numpy as np

# ----------------------------------------------------------------------------------------------
# MDOF integrators: one interface (predict -> targets -> correct), allocation-free steps
# ----------------------------------------------------------------------------------------------


class MdofIntegrator(Protocol):
    """M a + C v + R(x) = f for n DOFs.

    After :meth:`predict`, ``x`` and ``v`` hold the targets of step k+1 (where the restoring
    force is measured or computed) and ``a_pred`` an acceleration estimate for them; after
    :meth:`correct` ``x``, ``v``, ``a`` hold the final state of step k+1.
    """

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    a_pred: np.ndarray

    def reset(self, x0: np.ndarray, v0: np.ndarray, a0: np.ndarray) -> None: ...

    def predict(self) -> None: ...

    def correct(self, f_ext: np.ndarray, restoring: np.ndarray) -> None: ...


def _check_mck(M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    M, C, K = (np.array(A, dtype=float, ndmin=2) for A in (M, C, K))
    n = M.shape[0]
    if M.shape != (n, n) or C.shape != (n, n) or K.shape != (n, n):
        raise ValueError(f"M, C, K must be n x n: got {M.shape}, {C.shape}, {K.shape}")
    if not (dt > 0 and np.isfinite(dt)):
        raise ValueError("dt must be > 0")
    return M, C, K


class _MdofBase:
    """State arrays and scratch space shared by the MDOF integrators."""

    def __init__(self, M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float) -> None:
        self.M, self.C, self.K = _check_mck(M, C, K, dt)
        self.dt = float(dt)
        n = self.M.shape[0]
        self.n = n
        self.x = np.zeros(n)
        self.v = np.zeros(n)
        self.a = np.zeros(n)
        self.a_pred = np.zeros(n)
        self._t1 = np.zeros(n)
        self._t2 = np.zeros(n)

    def reset(self, x0: np.ndarray, v0: np.ndarray, a0: np.ndarray) -> None:
        """Set the state of step k = 0; a0 should satisfy M a0 = f0 - C v0 - R(x0)."""
        self.x[:] = x0
        self.v[:] = v0
        self.a[:] = a0
        self.a_pred[:] = a0


class ChenRiclesMdof(_MdofBase):
    """Chen & Ricles (2008) for n DOFs.

        alpha1 = alpha2 = 4 (4 M + 2 dt C + dt^2 K)^-1 M
        v_{k+1} = v_k + dt alpha1 a_k
        x_{k+1} = x_k + dt v_k + dt^2 alpha2 a_k
        a_{k+1} = M^-1 (f_{k+1} - C v_{k+1} - R(x_{k+1}))

    x and v are explicit (the targets are final); unconditionally stable for linear and
    softening systems; for linear ones the displacements follow the trapezoidal rule.
    """

    def __init__(self, M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float) -> None:
        super().__init__(M, C, K, dt)
        dt = self.dt
        alpha = 4.0 * np.linalg.solve(4.0 * self.M + 2.0 * dt * self.C + dt * dt * self.K, self.M)
        self.alpha = alpha
        self._dt_alpha = dt * alpha
        self._dt2_alpha = dt * dt * alpha
        self._m_inv = np.linalg.inv(self.M)

    def predict(self) -> None:
        np.copyto(self.a_pred, self.a)
        np.dot(self._dt2_alpha, self.a, out=self._t1)
        np.multiply(self.v, self.dt, out=self._t2)
        self.x += self._t2
        self.x += self._t1
        np.dot(self._dt_alpha, self.a, out=self._t1)
        self.v += self._t1

    def correct(self, f_ext: np.ndarray, restoring: np.ndarray) -> None:
        np.dot(self.C, self.v, out=self._t1)
        np.subtract(f_ext, self._t1, out=self._t2)
        self._t2 -= restoring
        np.dot(self._m_inv, self._t2, out=self.a)


class _NewmarkOS(_MdofBase):
    """Newmark (gamma = 1/2) in operator-splitting form (Nakashima; Combescure & Pegon).

        predictor:  x~ = x_k + dt v_k + dt^2 (1/2 - beta) a_k,   v~ = v_k + dt/2 a_k
        (restoring force R(x~) measured or computed at the target x~)
        (M + dt/2 C + beta dt^2 K) a_{k+1} = f_{k+1} - C v~ - R(x~)
        x_{k+1} = x~ + beta dt^2 a_{k+1},   v_{k+1} = v~ + dt/2 a_{k+1}

    For R = K x this is exactly Newmark's method with (gamma, beta) = (1/2, beta).
    """

    beta: float = 0.0

    def __init__(self, M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float) -> None:
        super().__init__(M, C, K, dt)
        dt, b = self.dt, self.beta
        self._m_eff_inv = np.linalg.inv(self.M + 0.5 * dt * self.C + b * dt * dt * self.K)
        self._cx = dt * dt * (0.5 - b)
        self._bx = b * dt * dt
        self._hv = 0.5 * dt

    def predict(self) -> None:
        np.copyto(self.a_pred, self.a)
        np.multiply(self.v, self.dt, out=self._t1)
        self.x += self._t1
        np.multiply(self.a, self._cx, out=self._t1)
        self.x += self._t1
        np.multiply(self.a, self._hv, out=self._t1)
        self.v += self._t1

    def correct(self, f_ext: np.ndarray, restoring: np.ndarray) -> None:
        np.dot(self.C, self.v, out=self._t1)
        np.subtract(f_ext, self._t1, out=self._t2)
        self._t2 -= restoring
        np.dot(self._m_eff_inv, self._t2, out=self.a)
        if self._bx:
            np.multiply(self.a, self._bx, out=self._t1)
            self.x += self._t1
        np.multiply(self.a, self._hv, out=self._t1)
        self.v += self._t1


class NewmarkExplicit(_NewmarkOS):
    """Explicit Newmark, gamma = 1/2, beta = 0 (central difference):

        x_{k+1} = x_k + dt v_k + dt^2/2 a_k
        (M + dt/2 C) a_{k+1} = f_{k+1} - C (v_k + dt/2 a_k) - R(x_{k+1})
        v_{k+1} = v_k + dt/2 (a_k + a_{k+1})

    Stable for omega_max dt <= 2 (undamped); ``v`` after predict is v_k + dt/2 a_k.
    """

    beta = 0.0


class NewmarkImplicit(_NewmarkOS):
    """Average acceleration Newmark (gamma = 1/2, beta = 1/4), operator-splitting form.

    The target is the predictor x~ = x_k + dt v_k + dt^2/4 a_k; the final displacement adds
    dt^2/4 a_{k+1} (K-based correction). Unconditionally stable for linear and softening R.
    """

    beta = 0.25


IntegratorKind = Literal["chen-ricles", "newmark-explicit", "newmark-implicit"]
_KINDS: dict[str, type[_MdofBase]] = {
    "chen-ricles": ChenRiclesMdof,
    "newmark-explicit": NewmarkExplicit,
    "newmark-implicit": NewmarkImplicit,
}


def make_integrator(
    kind: IntegratorKind, M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float
) -> MdofIntegrator:
    """The MDOF integrator named ``kind`` for (M, C, K) [SI] and step dt [s]."""
    try:
        cls = _KINDS[kind]
    except KeyError:
        raise ValueError(f"unknown integrator {kind!r}; choose one of {sorted(_KINDS)}") from None
    return cls(M, C, K, dt)
