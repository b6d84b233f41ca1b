"""Response of a structure to a sampled ground acceleration: exact (linear) and by an integrator.

:func:`exact_response` is the exact solution of the linear system for a ground acceleration
linear between samples (first-order hold), by the matrix exponential of the state-space form

    s = [x; v],  s' = A s + B z'',  A = [[0, I], [-M^-1 K, -M^-1 C]],  B = [0; -iota]
    s_{k+1} = Phi s_k + Gamma1 z''_k + Gamma2 (z''_{k+1} - z''_k)

with [[Phi, Gamma1, Gamma2], ...] = expm([[A dt, B dt, 0], [0, 0, 1], [0, 0, 0]]).

:func:`integrate_response` runs an MDOF integrator on the same input, the restoring force
computed at the target displacement of every step (R = K x, or a given ``restoring``).
Both are verification tools: they allocate their outputs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rths_core.numerics.integrators import IntegratorKind, make_integrator
from rths_core.numerics.structure import Structure


def foh_matrices(structure: Structure, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi, Gamma1, Gamma2) of the first-order-hold discretisation, state [x; v]."""
    M, C, K, iota = structure.M, structure.C, structure.K, structure.iota
    n = structure.n_dof
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.concatenate([np.zeros(n), -iota])
    big = np.zeros((2 * n + 2, 2 * n + 2))
    big[: 2 * n, : 2 * n] = A * dt_s
    big[: 2 * n, 2 * n] = B * dt_s
    big[2 * n, 2 * n + 1] = 1.0
    import scipy.linalg  # noqa: PLC0415 (design time; off the nodes' start-up)
    E = scipy.linalg.expm(big)
    return E[: 2 * n, : 2 * n], E[: 2 * n, 2 * n], E[: 2 * n, 2 * n + 1]


def exact_response(
    structure: Structure,
    dt_s: float,
    ground_accel_mps2: np.ndarray,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact x [m], v [m/s], each (len(ag), n), for z'' linear between the samples."""
    n = structure.n_dof
    ag = np.asarray(ground_accel_mps2, dtype=float)
    Phi, G1, G2 = foh_matrices(structure, dt_s)
    s = np.zeros((ag.size, 2 * n))
    s[0, :n] = 0.0 if x0 is None else x0
    s[0, n:] = 0.0 if v0 is None else v0
    for k in range(ag.size - 1):
        s[k + 1] = Phi @ s[k] + G1 * ag[k] + G2 * (ag[k + 1] - ag[k])
    return s[:, :n], s[:, n:]


def integrate_response(
    kind: IntegratorKind,
    structure: Structure,
    dt_s: float,
    ground_accel_mps2: np.ndarray,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    restoring: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Integrate M a + C v + R(x) = -M iota z''; returns x, v, a, r (each (len(ag), n)).

    ``restoring(x_target, out)`` writes R [N] at the target into ``out``; default R = K x.
    r[k] is the restoring force used at step k (at the target x of that step).
    """
    M, C, K = structure.M, structure.C, structure.K
    n = structure.n_dof
    ag = np.asarray(ground_accel_mps2, dtype=float)
    if restoring is None:
        def restoring(x: np.ndarray, out: np.ndarray) -> np.ndarray:
            return np.dot(K, x, out=out)
    integ = make_integrator(kind, M, C, K, dt_s)
    Miota = M @ structure.iota
    xs, vs, as_, rs = (np.zeros((ag.size, n)) for _ in range(4))
    xs[0] = 0.0 if x0 is None else x0
    vs[0] = 0.0 if v0 is None else v0
    r = np.zeros(n)
    f = np.zeros(n)
    restoring(xs[0], r)
    rs[0] = r
    as_[0] = np.linalg.solve(M, -Miota * ag[0] - C @ vs[0] - r)
    integ.reset(xs[0], vs[0], as_[0])
    for k in range(1, ag.size):
        integ.predict()
        restoring(integ.x, r)
        np.multiply(Miota, -ag[k], out=f)
        integ.correct(f, r)
        xs[k], vs[k], as_[k], rs[k] = integ.x, integ.v, integ.a, r
    return {"x": xs, "v": vs, "a": as_, "r": rs}
