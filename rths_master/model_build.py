"""Config -> the numerical substructure the step core integrates: mass matrix, ground
influence, stories, integrator and the numerical part of the restoring force (the stories no
site tests: linear, or nonlinear story springs). Design-time code: everything here is built
once, before the first step (``rths_core.structure_model`` bridges config and numerics)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rths_core.config import Config
from rths_core.numerics.integrators import MdofIntegrator, make_integrator
from rths_core.numerics.restoring import NumericalRestoring
from rths_core.numerics.structure import Structure
from rths_core.site_kinds import spec
from rths_core.structure_model import build_springs, build_structure


@dataclass
class NumericalModel:
    structure: Structure
    integrator: MdofIntegrator
    numerical: NumericalRestoring

    @property
    def M(self) -> np.ndarray:
        return self.structure.M

    @property
    def iota(self) -> np.ndarray:
        return self.structure.iota

    @property
    def n_dof(self) -> int:
        return self.structure.n_dof

    @property
    def stories(self) -> list[tuple[int, int]]:
        """(DOF below or -1 = ground, DOF above) per story; for general matrices one entry per
        DOF relative to the ground."""
        st = self.structure.stories
        return list(st) if st else [(-1, i) for i in range(self.n_dof)]


def build_model(cfg: Config) -> NumericalModel:
    s = build_structure(cfg.model)
    tested = {spec(site.kind).tested_story(site) for site in cfg.sites.values()} - {None}
    springs = build_springs(cfg.model, s)
    both = sorted(k + 1 for k in tested & set(springs))
    if both:
        raise ValueError(f"model.story_springs: stor{'y' if len(both) == 1 else 'ies'} {both} "
                         f"{'is' if len(both) == 1 else 'are'} tested by a site")
    integ = make_integrator(cfg.model.integrator, s.M, s.C, s.K, cfg.run.dt_s)
    return NumericalModel(structure=s, integrator=integ,
                          numerical=NumericalRestoring(s, tested, springs))
