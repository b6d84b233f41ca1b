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
from rths_core.opensees_model import OpenSeesRestoring, load_opensees
from rths_core.site_kinds import spec
from rths_core.structure_model import build_numerical_structure, build_springs


@dataclass
class NumericalModel:
    structure: Structure
    integrator: MdofIntegrator
    numerical: NumericalRestoring | OpenSeesRestoring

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
    if cfg.model.kind == "opensees":
        return _build_opensees(cfg)
    s = build_numerical_structure(cfg.model)  # less the partitions, the ground on the full M
    for name, site in cfg.sites.items():  # a matrices config validated without its file
        bad = None if name in cfg.model.partitions else \
            spec(site.kind).beyond(name, site, cfg.model.n_stories, s.n_dof)
        if bad:
            raise ValueError(bad)
    tested = {spec(site.kind).tested_story(site) for name, site in cfg.sites.items()
              if name not in cfg.model.partitions} - {None}
    springs = build_springs(cfg.model, s)
    both = sorted(k + 1 for k in tested & set(springs))
    if both:
        raise ValueError(f"model.story_springs: stor{'y' if len(both) == 1 else 'ies'} {both} "
                         f"{'is' if len(both) == 1 else 'are'} tested by a site")
    integ = make_integrator(cfg.model.integrator, s.M, s.C, s.K, cfg.run.dt_s)
    return NumericalModel(structure=s, integrator=integ,
                          numerical=NumericalRestoring(s, tested, springs))


def _build_opensees(cfg: Config) -> NumericalModel:
    """An OpenSees script's model (``rths_core.opensees_model``): the script is the numerical
    substructure, OpenSees its restoring force; the integrator's K is the whole structure's
    (the script's condensed K plus each partition's ke b b^T), so Chen-Ricles follows the
    trapezoidal rule on a linear test."""
    bare = sorted(n for n, site in cfg.sites.items()  # a specimen of a story: no partition
                  if spec(site.kind).location == "story" and n not in cfg.model.partitions)
    if bare:
        raise ValueError(f"model.kind = 'opensees': site{'s' if len(bare) > 1 else ''} {bare} "
                         f"need model.partitions.<site>.dofs (the model DOFs the specimen acts "
                         f"on; an OpenSees model has no shear-building stories)")
    om = load_opensees(cfg.model)
    om.restoring.reset()  # the undeformed model (the script again if a run stepped it)
    s = om.structure
    integ = make_integrator(cfg.model.integrator, s.M, s.C, om.whole.K, cfg.run.dt_s)
    return NumericalModel(structure=s, integrator=integ, numerical=om.restoring)
