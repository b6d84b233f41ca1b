"""Config -> numerics: the Structure and the story springs a ModelConfig describes.

The numerics (:mod:`rths_core.numerics.structure`, :mod:`rths_core.numerics.hysteresis`) never
import the config; this module is the one bridge. Story numbers are 1-based in the config ("2" =
second story) and 0-based in the numerics.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from rths_core.config import DampingConfig, ModelConfig, PartitionConfig, SpringConfig
from rths_core.numerics.hysteresis import Bilinear, BoucWen, LinearSpring, Spring
from rths_core.numerics.structure import (
    Damping,
    ModalDamping,
    RayleighDamping,
    StoryDamping,
    Structure,
    StructureError,
    action_vector,
    from_matrices,
    partitioned,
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
    """The Structure of ``model`` (the whole model, the reference structure) with its
    ``ground_influence``; a relative matrices_file is looked up in ``base_dir``. The numerical
    substructure, less the ``partitions``: :func:`build_numerical_structure`."""
    if model.kind == "sdof":
        s = sdof(model.mass_kg, model.stiffness_n_per_m, model.damping_n_s_per_m)
    elif model.kind == "shear_building":
        s = shear_building(model.masses_kg, model.story_stiffness_n_per_m,
                           build_damping(model.damping))
    elif model.kind == "opensees":  # the whole: the script plus the partitions' specimens
        from rths_core.opensees_model import load_opensees
        return load_opensees(model).whole
    else:
        path = Path(model.matrices_file)
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        s = from_matrices(path)
        if model.n_dof is not None and model.n_dof != s.n_dof:
            raise StructureError(f"model.n_dof = {model.n_dof}, but {path} has {s.n_dof} DOFs "
                                 "(a matrices_file changed after the config was loaded?)")
    if model.ground_influence:
        iota = np.asarray(model.ground_influence, dtype=float)
        if iota.shape != (s.n_dof,):
            raise StructureError(f"model.ground_influence: {iota.size} values for the model's "
                                 f"{s.n_dof} DOFs")
        s = replace(s, iota=iota)
    return s


def build_numerical_structure(model: ModelConfig, base_dir: str | Path | None = None
                              ) -> Structure:
    """The numerical substructure: :func:`build_structure` less ``model.partitions`` (the
    ground still through the full mass, ``Structure.ground_load``); an OpenSees model's is
    its script's."""
    if model.kind == "opensees":
        from rths_core.opensees_model import load_opensees
        return load_opensees(model).structure
    return partition_structure(build_structure(model, base_dir), model)


def site_action_vector(structure: Structure, part: PartitionConfig) -> np.ndarray:
    """b (n,) of a partition: its story's drift operator or its weights on its DOFs."""
    if part.story:
        return action_vector(structure, story=part.story - 1)
    return action_vector(structure, dofs=[d - 1 for d in part.dofs], weights=part.weights)


def partition_structure(structure: Structure, model: ModelConfig) -> Structure:
    """``structure`` less each of ``model.partitions`` (errors name the site)."""
    for name, part in model.partitions.items():
        try:
            b = site_action_vector(structure, part)
            structure = partitioned(structure, b, part.mass_kg, part.damping_n_s_per_m,
                                    part.stiffness_n_per_m)
        except StructureError as exc:
            raise StructureError(f"model.partitions.{name}: {exc}") from None
    return structure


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
