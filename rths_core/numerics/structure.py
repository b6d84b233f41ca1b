"""Linear structural models M x'' + C x' + K x = -M iota z'' and their modes.

A :class:`Structure` holds the matrices of the numerical model (SI units: kg, N s/m, N/m) in
relative coordinates x (displacements of the DOFs relative to the ground, [m]) under the ground
acceleration z'' [m/s^2]. ``K`` is the *initial* stiffness of every story, tested stories
included: the integrators use it to build their operators, the restoring force R(x) comes from
the springs and the specimens (see :mod:`rths_core.numerics.restoring`).

Shear buildings number stories from the ground: story s (0-based) joins DOF ``below``
(-1 = ground) and DOF ``above``; its drift is d_s = x_above - x_below = b_s . x.

Builders: :func:`sdof`, :func:`shear_building` (story dampers, Rayleigh or modal damping) and
:func:`from_matrices` (M, C, K and optional iota from ``.npz``, ``.json`` or ``.toml``, the one
function here that reads a file). :func:`modal` solves K phi = omega^2 M phi.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class StructureError(ValueError):
    """Matrices or parameters that do not make a valid structural model."""


@dataclass(frozen=True, eq=False)
class Structure:
    """M x'' + C x' + K x = -M iota z''.

    M, C, K: (n, n) mass [kg], damping [N s/m] and initial stiffness [N/m] matrices.
    iota: (n,) ground influence vector (ones for a shear building).
    stories: story s joins DOF ``stories[s][0]`` (below, -1 = ground) and ``stories[s][1]``
    (above); empty for general matrices. story_k: story stiffnesses [N/m].
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    iota: np.ndarray
    stories: tuple[tuple[int, int], ...] = ()
    story_k: tuple[float, ...] = ()
    ground_mass: np.ndarray | None = None  # the mass the ground loads; None = M (see partitioned)

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    @property
    def ground_load(self) -> np.ndarray:
        """(n,) [kg]: the ground force is -ground_load z'' (M iota, or the full model's mass
        times iota for a numerical substructure, :func:`partitioned`)."""
        Mg = self.M if self.ground_mass is None else self.ground_mass
        return Mg @ self.iota

    def drift_operator(self, story: int) -> np.ndarray:
        """b (n,) with drift d = b . x [m] of ``story`` (0-based): +1 above, -1 below."""
        if not self.stories:
            raise StructureError("this model has no stories (general matrices)")
        if not 0 <= story < len(self.stories):
            raise StructureError(f"story {story} out of range 0..{len(self.stories) - 1}")
        below, above = self.stories[story]
        b = np.zeros(self.n_dof)
        b[above] = 1.0
        if below >= 0:
            b[below] = -1.0
        return b


# ------------------------------------------------------------------------------- damping kinds


@dataclass(frozen=True)
class StoryDamping:
    """A viscous damper per story, assembled like the story springs [N s/m]."""

    story_damping_n_s_per_m: tuple[float, ...]


@dataclass(frozen=True)
class RayleighDamping:
    """C = a0 M + a1 K with damping ratios ``ratios`` at modes ``modes`` (1-based)."""

    ratios: tuple[float, float] = (0.05, 0.05)
    modes: tuple[int, int] = (1, 2)


@dataclass(frozen=True)
class ModalDamping:
    """C = M Phi diag(2 zeta_i omega_i) Phi^T M (mass-normalised Phi): each mode its ratio.

    ratios: one per mode, or a single ratio for all modes.
    """

    ratios: tuple[float, ...]


Damping = StoryDamping | RayleighDamping | ModalDamping


# ------------------------------------------------------------------------------------- builders


def sdof(mass_kg: float, stiffness_n_per_m: float, damping_n_s_per_m: float) -> Structure:
    """One-story model: m x'' + c x' + k x = -m z''."""
    if not (mass_kg > 0 and stiffness_n_per_m > 0 and damping_n_s_per_m >= 0):
        raise StructureError("sdof: mass and stiffness must be > 0, damping >= 0")
    return Structure(
        M=np.array([[float(mass_kg)]]),
        C=np.array([[float(damping_n_s_per_m)]]),
        K=np.array([[float(stiffness_n_per_m)]]),
        iota=np.ones(1),
        stories=((-1, 0),),
        story_k=(float(stiffness_n_per_m),),
    )


def _assemble(story_values: Sequence[float], n: int) -> np.ndarray:
    """Sum_s v_s b_s b_s^T for a chain of stories (story s joins DOF s-1 and s)."""
    A = np.zeros((n, n))
    for s, val in enumerate(story_values):
        A[s, s] += val
        if s > 0:
            A[s - 1, s - 1] += val
            A[s - 1, s] -= val
            A[s, s - 1] -= val
    return A


def rayleigh_coefficients(
    omega_i: float, omega_j: float, zeta_i: float, zeta_j: float
) -> tuple[float, float]:
    """a0 [1/s], a1 [s] of C = a0 M + a1 K from zeta = a0 / (2 w) + a1 w / 2 at w_i and w_j."""
    A = np.array([[1.0 / (2.0 * omega_i), omega_i / 2.0], [1.0 / (2.0 * omega_j), omega_j / 2.0]])
    a0, a1 = np.linalg.solve(A, [zeta_i, zeta_j])
    return float(a0), float(a1)


def damping_matrix(M: np.ndarray, K: np.ndarray, damping: Damping) -> np.ndarray:
    """C [N s/m] for Rayleigh or modal damping of (M, K); story dampers need the stories."""
    n = M.shape[0]
    if isinstance(damping, StoryDamping):
        c = damping.story_damping_n_s_per_m
        if len(c) != n:
            raise StructureError(f"story damping: {len(c)} values for {n} stories")
        if any(not (math.isfinite(v) and v >= 0) for v in c):
            raise StructureError("story damping must be finite and >= 0")
        return _assemble(c, n)
    import scipy.linalg  # noqa: PLC0415 (design time; off the nodes' start-up)
    w2, phi = scipy.linalg.eigh(K, M)
    omega = np.sqrt(w2)
    if isinstance(damping, RayleighDamping):
        i, j = damping.modes
        if i == j or not (1 <= i <= n and 1 <= j <= n):
            raise StructureError(f"rayleigh: modes {damping.modes} must be two distinct of 1..{n}")
        a0, a1 = rayleigh_coefficients(omega[i - 1], omega[j - 1], *damping.ratios)
        return a0 * M + a1 * K
    if isinstance(damping, ModalDamping):
        z = np.asarray(damping.ratios, dtype=float)
        if z.size == 1:
            z = np.full(n, z[0])
        if z.size != n:
            raise StructureError(f"modal damping: {z.size} ratios for {n} modes")
        Mphi = M @ phi
        C = Mphi @ np.diag(2.0 * z * omega) @ Mphi.T
        return 0.5 * (C + C.T)
    raise StructureError(f"unknown damping {damping!r}")


def shear_building(
    masses_kg: Sequence[float],
    story_stiffness_n_per_m: Sequence[float],
    damping: Damping,
) -> Structure:
    """N-story shear building: floor i (0 = first floor) carries mass m_i [kg]; story s joins
    floor s-1 (or the ground) and floor s with stiffness k_s [N/m].

    K = sum_s k_s b_s b_s^T (tridiagonal), M = diag(m), iota = 1, C from ``damping``.
    """
    m = np.asarray(masses_kg, dtype=float)
    k = np.asarray(story_stiffness_n_per_m, dtype=float)
    if m.ndim != 1 or m.size == 0 or m.size != k.size:
        raise StructureError(
            f"shear building: {m.size} masses and {k.size} story stiffnesses (need n >= 1 of each)")
    if not (np.all(np.isfinite(m)) and np.all(m > 0) and np.all(np.isfinite(k))
            and np.all(k > 0)):
        raise StructureError("shear building: masses and story stiffnesses must be finite, > 0")
    n = m.size
    M = np.diag(m)
    K = _assemble(k, n)
    C = damping_matrix(M, K, damping)
    return Structure(
        M=M, C=C, K=K, iota=np.ones(n),
        stories=tuple((s - 1, s) for s in range(n)),
        story_k=tuple(float(v) for v in k),
    )


def action_vector(structure: Structure, *, story: int | None = None,
                  dofs: Sequence[int] = (), weights: Sequence[float] = ()) -> np.ndarray:
    """b (n,) along which a site acts: the drift operator of ``story`` (0-based), or the entries
    ``weights`` (default 1 each) on the 0-based ``dofs``; exactly one of the two."""
    if (story is None) == (not dofs):
        raise StructureError("an experimental site acts on a story or on DOFs (give one)")
    if story is not None:
        return structure.drift_operator(story)
    n = structure.n_dof
    w = tuple(weights) if weights else (1.0,) * len(dofs)
    if len(w) != len(dofs):
        raise StructureError(f"{len(w)} weights for {len(dofs)} DOFs")
    if len(set(dofs)) != len(dofs) or not all(0 <= d < n for d in dofs):
        raise StructureError(f"DOFs {[d + 1 for d in dofs]} must be distinct, in 1..{n}")
    b = np.zeros(n)
    for d, v in zip(dofs, w, strict=True):
        b[d] = float(v)
    if not np.any(b):
        raise StructureError("the action vector is zero (all weights 0)")
    return b


def partitioned(structure: Structure, b: np.ndarray, mass_kg: float = 0.0,
                damping_n_s_per_m: float = 0.0, stiffness_n_per_m: float = 0.0) -> Structure:
    """The numerical substructure once an experimental part is taken out along b (n,):

        M_n = M - me b b^T,  C_n = C - ce b b^T,  K_n = K - ke b b^T,
        M_n x'' + C_n x' + K_n x + b f_e = -M iota z''   (the ground through the full mass)

    with f_e = me b.x'' + ce b.x' + ke b.x the specimen's force (vRTHS: b = e_1, Me, Ce, Ke =
    diag(me, ce, ke, 0, ..)). A story along b loses ke of its story stiffness. M_n must stay
    positive definite and K_n, C_n positive semi-definite."""
    b = np.asarray(b, dtype=float)
    n = structure.n_dof
    if b.shape != (n,):
        raise StructureError(f"action vector of shape {b.shape}, expected ({n},)")
    vals = (mass_kg, damping_n_s_per_m, stiffness_n_per_m)
    if not all(math.isfinite(v) and v >= 0 for v in vals):
        raise StructureError("partition: mass, damping and stiffness must be finite and >= 0")
    bb = np.outer(b, b)
    M, C, K = (A - v * bb for A, v in zip((structure.M, structure.C, structure.K), vals,
                                          strict=True))
    if not _is_pos_def(M):
        raise StructureError(f"partition: the numerical mass M - Me is not positive definite "
                             f"(the experimental mass {mass_kg:g} kg is as large as the model's)")
    for name, A, v in (("K - Ke", K, stiffness_n_per_m), ("C - Ce", C, damping_n_s_per_m)):
        lam = float(np.min(np.linalg.eigvalsh(A)))
        if lam < -1e-9 * max(float(np.max(np.abs(A))), 1.0):
            raise StructureError(f"partition: the numerical {name} has a negative eigenvalue "
                                 f"({lam:.3g}): the experimental part ({v:g}) exceeds the model's")
    story_k = list(structure.story_k)
    for s in range(len(structure.stories)):
        if np.array_equal(structure.drift_operator(s), b):
            story_k[s] -= stiffness_n_per_m
    Mg = structure.M if structure.ground_mass is None else structure.ground_mass
    return Structure(M=M, C=C, K=K, iota=structure.iota, stories=structure.stories,
                     story_k=tuple(story_k), ground_mass=Mg)


# ------------------------------------------------------------------------------ file loader


def _read_arrays(path: Path) -> dict[str, object]:
    suffix = path.suffix.lower()
    try:
        if suffix == ".mat":  # MATLAB (e.g. the vRTHS benchmark's Case_N.mat: M, C, K)
            import scipy.io  # noqa: PLC0415

            return {k: v for k, v in scipy.io.loadmat(path).items() if not k.startswith("__")}
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                return {key: z[key] for key in z.files}
        raw = path.read_bytes()
    except OSError as exc:
        raise StructureError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    except ValueError as exc:  # not a zip / pickled content
        raise StructureError(f"{path}: not a valid {suffix} file: {exc}") from exc
    try:
        if suffix == ".json":
            data = json.loads(raw)
        elif suffix == ".toml":
            data = tomllib.loads(raw.decode())
        else:
            raise StructureError(f"{path}: unknown matrices format {suffix!r} "
                                 "(use .npz, .json, .toml or .mat)")
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StructureError(f"{path}: not valid {suffix.lstrip('.')}: {exc}") from exc
    if not isinstance(data, dict):
        raise StructureError(f"{path}: expected a table with keys M, C, K (and optional iota)")
    return data


def _matrix(data: dict[str, object], name: str, path: Path) -> np.ndarray:
    if name not in data:
        raise StructureError(f"{path}: missing {name} (need M, C, K; iota optional)")
    try:
        A = np.asarray(data[name], dtype=float)
    except (TypeError, ValueError) as exc:
        raise StructureError(f"{path}: {name} is not a numeric matrix ({exc})") from None
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise StructureError(f"{path}: {name} must be a non-empty square matrix, got shape "
                             f"{A.shape}")
    if not np.all(np.isfinite(A)):
        raise StructureError(f"{path}: {name} has non-finite entries")
    scale = max(float(np.max(np.abs(A))), 1e-300)
    if np.max(np.abs(A - A.T)) > 1e-9 * scale:
        raise StructureError(f"{path}: {name} is not symmetric (max |{name} - {name}^T| = "
                             f"{np.max(np.abs(A - A.T)):.3g})")
    return 0.5 * (A + A.T)


def _is_pos_def(A: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return False
    return True


def from_matrices(path: str | Path) -> Structure:
    """Read M [kg], C [N s/m], K [N/m] (n x n) and optional iota (n,) from a file.

    ``.npz`` / ``.mat``: arrays named M, C, K, iota. ``.json`` / ``.toml``: keys M, C, K as
    nested lists (rows), iota a list. M and K must be symmetric positive definite, C symmetric; iota
    defaults to ones. The model has no stories (tested stories cannot be expressed).
    """
    p = Path(path)
    data = _read_arrays(p)
    M, C, K = (_matrix(data, name, p) for name in ("M", "C", "K"))
    n = M.shape[0]
    if C.shape != (n, n) or K.shape != (n, n):
        raise StructureError(f"{p}: size mismatch: M {M.shape}, C {C.shape}, K {K.shape}")
    if not _is_pos_def(M):
        raise StructureError(f"{p}: M is not positive definite")
    if not _is_pos_def(K):
        raise StructureError(f"{p}: K is not positive definite (unrestrained or negative mode)")
    if "iota" in data:
        iota = np.asarray(data["iota"], dtype=float)
        if iota.ndim == 2 and 1 in iota.shape:  # a MATLAB row or column
            iota = iota.reshape(-1)
        if iota.shape != (n,):
            raise StructureError(f"{p}: iota has shape {iota.shape}, expected ({n},)")
        if not np.all(np.isfinite(iota)):
            raise StructureError(f"{p}: iota has non-finite entries")
    else:
        iota = np.ones(n)
    return Structure(M=M, C=C, K=K, iota=iota)


# ------------------------------------------------------------------------------------- modes


@dataclass(frozen=True, eq=False)
class Modal:
    """Modes of a Structure, sorted by frequency.

    omega_rad_s, freq_hz, period_s: (n,). shapes: (n, n), mode i in column i, mass-normalised
    (phi^T M phi = 1), sign fixed so the entry of largest magnitude is positive.
    damping_ratio: zeta_i = phi_i^T C phi_i / (2 omega_i) (the diagonal of the modal damping;
    exact for classical damping). participation: Gamma_i = phi_i^T M iota [kg^0.5];
    effective_mass_ratio: Gamma_i^2 / (iota^T M iota) (sums to 1 over all modes).
    """

    omega_rad_s: np.ndarray
    freq_hz: np.ndarray
    period_s: np.ndarray
    shapes: np.ndarray
    damping_ratio: np.ndarray
    participation: np.ndarray
    effective_mass_ratio: np.ndarray


def modal(structure: Structure) -> Modal:
    """Solve K phi = omega^2 M phi (scipy.linalg.eigh) and derive the modal quantities."""
    M, C, K, iota = structure.M, structure.C, structure.K, structure.iota
    import scipy.linalg  # noqa: PLC0415 (design time; off the nodes' start-up)
    w2, phi = scipy.linalg.eigh(K, M)
    if np.any(w2 <= 0):
        raise StructureError("K is not positive definite: a mode has omega^2 <= 0")
    idx = np.argmax(np.abs(phi), axis=0)
    phi = phi * np.sign(phi[idx, np.arange(phi.shape[1])])
    omega = np.sqrt(w2)
    gamma = phi.T @ M @ iota
    total = float(iota @ M @ iota)
    return Modal(
        omega_rad_s=omega,
        freq_hz=omega / (2.0 * math.pi),
        period_s=2.0 * math.pi / omega,
        shapes=phi,
        damping_ratio=np.einsum("ij,ik,kj->j", phi, C, phi) / (2.0 * omega),
        participation=gamma,
        effective_mass_ratio=gamma**2 / total if total > 0 else np.zeros_like(gamma),
    )
