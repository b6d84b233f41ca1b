"""Config -> numerics: the Structure and the story springs a ModelConfig describes.

The numerics (:mod:`rths_core.numerics.structure`, :mod:`rths_core.numerics.hysteresis`) never
import the config; this module is the one bridge. Story numbers are 1-based in the config ("2" =
second story) and 0-based in the numerics.
"""

from __future__ import annotations

from pathlib import Path

from rths_core.config import DampingConfig, ModelConfig, SpringConfig
from rths_core.numerics.hysteresis import Bilinear, BoucWen, LinearSpring, Spring
from rths_core.numerics.structure import (
    Damping,
    ModalDamping,
    RayleighDamping,
    StoryDamping,
    Structure,
    from_matrices,
    sdof,
    shear_building,
)


def build_damping(d: DampingConfig) -> Damping:
    if d.kind == "story":
        return StoryDamping(tuple(d.story_damping_n_s_per_m))
    if d.kind == "rayleigh":
        return RayleighDamping((d.ratios[0], d.ratios[1]), (d.modes[0], d.modes[1]))
    return ModalDamping(tuple(d.ratios))


def build_structure(model: ModelConfig, base_dir: str | Path | None = None) -> Structure:
    """The Structure of ``model``; a relative matrices_file is looked up in ``base_dir``."""
    if model.kind == "sdof":
        return sdof(model.mass_kg, model.stiffness_n_per_m, model.damping_n_s_per_m)
    if model.kind == "shear_building":
        return shear_building(model.masses_kg, model.story_stiffness_n_per_m,
                              build_damping(model.damping))
    path = Path(model.matrices_file)
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    return from_matrices(path)


def build_spring(spring: SpringConfig, k0_n_per_m: float) -> Spring:
    """One story spring with initial stiffness k0 = the story's stiffness [N/m]."""
    if spring.kind == "linear":
        return LinearSpring(k0_n_per_m)
    assert spring.fy_n is not None  # validated by SpringConfig
    if spring.kind == "bilinear":
        return Bilinear(k0_n_per_m, spring.fy_n, spring.post_yield_ratio)
    return BoucWen(k0_n_per_m, spring.fy_n, spring.post_yield_ratio, n=spring.n,
                   beta=spring.beta, gamma=spring.gamma)


def build_springs(model: ModelConfig, structure: Structure | None = None) -> dict[int, Spring]:
    """{0-based story: spring} for ``model.story_springs``; k0 from the story stiffnesses."""
    if not model.story_springs:
        return {}
    structure = structure if structure is not None else build_structure(model)
    return {int(key) - 1: build_spring(sp, structure.story_k[int(key) - 1])
            for key, sp in sorted(model.story_springs.items(), key=lambda kv: int(kv[0]))}
