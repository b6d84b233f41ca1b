"""The numerical part of the restoring force R(x) of a model with tested and spring stories.

    R(x) = K_num x + sum_{s in springs} b_s f_s(b_s . x) + sum_{s tested} b_s f_s,measured
    K_num = K - sum_{s in tested or springs} k_s b_s b_s^T

:class:`NumericalRestoring` computes the first two terms; the tested stories' forces come
from the sites (the caller adds b_s * force, see :meth:`NumericalRestoring.add_story_force`).
Energy bookkeeping for a run (pure, on recorded arrays) is :func:`energy_balance`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rths_core.numerics.hysteresis import Spring
from rths_core.numerics.structure import Structure, StructureError


class NumericalRestoring:
    """R_num(x) [N] into a preallocated ``out`` (n,); springs keyed by 0-based story."""

    def __init__(
        self,
        structure: Structure,
        tested_stories: set[int] | frozenset[int] = frozenset(),
        springs: Mapping[int, Spring] | None = None,
    ) -> None:
        springs = dict(springs or {})
        tested = set(tested_stories)
        n_st = len(structure.stories)
        if (tested or springs) and not n_st:
            raise StructureError("tested stories and story springs need a model with stories "
                                 "(a shear building); general matrices have none")
        bad = sorted(s for s in tested | set(springs) if not 0 <= s < n_st)
        if bad:
            raise StructureError(f"stories {bad} out of range 0..{n_st - 1}")
        both = sorted(tested & set(springs))
        if both:
            raise StructureError(f"stories {both} are both tested and numerical springs")
        K_num = np.array(structure.K, dtype=float)
        for s in tested | set(springs):
            b = structure.drift_operator(s)
            K_num -= structure.story_k[s] * np.outer(b, b)
        self.structure = structure
        self.tested_stories = frozenset(tested)
        self.K_num = K_num
        self._springs = tuple(
            (structure.stories[s][0], structure.stories[s][1], sp)
            for s, sp in sorted(springs.items())
        )
        self._tmp = np.zeros(structure.n_dof)

    def reset(self) -> None:
        for _, _, sp in self._springs:
            sp.reset()

    def compute(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out = K_num x + sum_s b_s f_s(b_s . x); advances the springs' state (once a step)."""
        np.dot(self.K_num, x, out=out)
        for below, above, sp in self._springs:
            d = x[above] - x[below] if below >= 0 else x[above]
            f = sp.force(float(d))
            out[above] += f
            if below >= 0:
                out[below] -= f
        return out

    def add_story_force(self, story: int, force_n: float, out: np.ndarray) -> None:
        """out += b_story * force_n: a tested story's measured force into R."""
        below, above = self.structure.stories[story]
        out[above] += force_n
        if below >= 0:
            out[below] -= force_n


@dataclass(frozen=True)
class Energy:
    """Energies [J] at the end of a run, each (n_steps + 1,) from step 0.

    input_j = -int v^T M iota z'' dt; kinetic_j = 1/2 v^T M v; damping_j = int v^T C v dt;
    restoring_j = int R^T dx (elastic strain + hysteretic dissipation). All integrals by the
    trapezoidal rule on the steps. error_j = input - (kinetic + damping + restoring).
    """

    input_j: np.ndarray
    kinetic_j: np.ndarray
    damping_j: np.ndarray
    restoring_j: np.ndarray

    @property
    def error_j(self) -> np.ndarray:
        return self.input_j - (self.kinetic_j + self.damping_j + self.restoring_j)


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1])) * dt
    return out


def energy_balance(
    structure: Structure,
    dt_s: float,
    x: np.ndarray,
    v: np.ndarray,
    restoring: np.ndarray,
    ground_accel_mps2: np.ndarray,
    control_force_n: np.ndarray | None = None,
) -> Energy:
    """Energy balance of a relative-coordinate run, arrays (n_steps + 1, n) and (n_steps + 1,).

    Control forces F (n_steps + 1, n), if given, add int v^T F dt to the input.
    """
    M, C, iota = structure.M, structure.C, structure.iota
    p_in = -(v @ (M @ iota)) * ground_accel_mps2
    if control_force_n is not None:
        p_in = p_in + np.einsum("ij,ij->i", v, control_force_n)
    kinetic = 0.5 * np.einsum("ij,jk,ik->i", v, M, v)
    kinetic = kinetic - kinetic[0]
    damping = _cumtrapz(np.einsum("ij,jk,ik->i", v, C, v), dt_s)
    dx = np.diff(x, axis=0)
    r_mid = 0.5 * (restoring[1:] + restoring[:-1])
    work = np.zeros(len(x))
    work[1:] = np.cumsum(np.einsum("ij,ij->i", r_mid, dx))
    return Energy(_cumtrapz(p_in, dt_s), kinetic, damping, work)
