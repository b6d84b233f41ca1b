"""The numerical substructure (``[model]``): an SDOF, a shear building, M, C, K from a file or
an OpenSeesPy script; its damping, story springs and the partitions the sites stand in for.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from rths_core.config.base import NonNeg, Positive, _FrozenFinite


class DampingConfig(_FrozenFinite):
    """Damping of a shear building: story dampers, Rayleigh C = a0 M + a1 K, or modal."""

    kind: Literal["story", "rayleigh", "modal"] = "rayleigh"
    story_damping_n_s_per_m: tuple[NonNeg, ...] = Field(
        (), description="story: one damper per story [N s/m]")
    ratios: tuple[NonNeg, ...] = Field(
        (0.05, 0.05), description="rayleigh: ratios at the two modes; modal: one per mode (or "
        "one for all) [-]")
    modes: tuple[int, int] = Field((1, 2), description="rayleigh: the two modes (1-based)")


class SpringConfig(_FrozenFinite):
    """Numerical story spring for a story that is not tested; k0 = the story's stiffness."""

    kind: Literal["linear", "bilinear", "bouc_wen"] = "bilinear"
    fy_n: Positive | None = Field(None, description="bilinear, bouc_wen: yield force [N]")
    post_yield_ratio: float = Field(0.0, ge=0, lt=1, description="post-yield / initial stiffness")
    n: Positive = Field(2.0, description="bouc_wen: transition exponent [-]")
    beta: float = Field(0.5, description="bouc_wen: beta [-]")
    gamma: float = Field(0.5, description="bouc_wen: gamma [-]")

    @model_validator(mode="after")
    def _fy(self) -> SpringConfig:
        if self.kind != "linear" and self.fy_n is None:
            raise ValueError(f"{self.kind} spring needs fy_n")
        if self.kind == "bouc_wen" and not (self.beta + self.gamma > 0
                                            and self.gamma - self.beta <= 1):
            raise ValueError("bouc_wen needs beta + gamma > 0 and gamma - beta <= 1")
        return self


class PartitionConfig(_FrozenFinite):
    """The part of the model a site's specimen stands in for (substructuring as data): the
    site acts along b (a story's drift operator, or weights on DOFs) and the numerical model
    keeps M - mass b b^T, C - damping b b^T, K - stiffness b b^T; the ground loads the full M.
    vRTHS benchmark: dofs = [1], mass 29.13 kg, damping 114.2 N s/m, stiffness 1.19e6 N/m."""

    story: int = Field(0, ge=0, description="sdof / shear_building shorthand: the 1-based story "
                       "whose drift the specimen follows (0 = give dofs)")
    dofs: tuple[Annotated[int, Field(ge=1)], ...] = Field(
        (), description="the 1-based DOFs the site acts on (any model)")
    weights: tuple[float, ...] = Field(
        (), description="entries of b on dofs (default 1 each; a story between DOFs i < j: "
        "[-1, 1])")
    mass_kg: NonNeg = Field(0.0, description="experimental mass me taken out of M [kg]")
    damping_n_s_per_m: NonNeg = Field(0.0, description="experimental damping ce [N s/m]")
    stiffness_n_per_m: NonNeg = Field(0.0, description="experimental stiffness ke [N/m]")

    @model_validator(mode="after")
    def _one_form(self) -> PartitionConfig:
        if bool(self.story) == bool(self.dofs):
            raise ValueError("give story (a shear building's story) or dofs, not both or neither")
        if self.weights and len(self.weights) != len(self.dofs):
            raise ValueError(f"weights: {len(self.weights)} values for {len(self.dofs)} dofs")
        if len(set(self.dofs)) != len(self.dofs):
            raise ValueError(f"dofs {list(self.dofs)} repeat a DOF")
        return self


class OpenSeesConfig(_FrozenFinite):
    """An OpenSeesPy script as the numerical substructure (``rths_core.opensees_model``; see
    docs/opensees.md): the master integrates the DOFs named here, OpenSees returns the
    restoring force at them for imposed displacements (static condensation of the rest)."""

    script: str = Field("", description="OpenSeesPy script that builds the model with ops.* "
                        "(path relative to the config file); no specimen in it")
    dofs: tuple[tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]], ...] = Field(
        (), description="the model's DOFs, [node tag, 1-based DOF] each (model DOF i = entry i, "
        "as model.partitions.<site>.dofs counts them); each carries mass, all other DOFs none")
    tolerance_m: Positive = Field(1e-12, description="Newton's test on the displacement "
                                  "increment of the condensed DOFs [m]")
    max_iterations: int = Field(50, ge=1, description="Newton iterations per step at most")


class ModelConfig(_FrozenFinite):
    """Numerical model M x'' + C x' + R(x) = -M iota z'' + F: an SDOF (Table 3 of the paper), an
    N-story shear building, M, C, K from a file (.npz / .json / .toml) or an OpenSeesPy script."""

    kind: Literal["sdof", "shear_building", "matrices", "opensees"] = "sdof"
    mass_kg: Positive = Field(160_000.0, description="sdof: floor mass [kg]")
    stiffness_n_per_m: Positive = Field(
        25_000_000.0, description="sdof: initial story stiffness K = 2k [N/m]")
    damping_n_s_per_m: NonNeg = Field(200_000.0, description="sdof: damping [N s/m]")
    masses_kg: tuple[Positive, ...] = Field(
        (), description="shear_building: floor masses, first floor first [kg]")
    story_stiffness_n_per_m: tuple[Positive, ...] = Field(
        (), description="shear_building: initial story stiffnesses, first story first [N/m]")
    damping: DampingConfig = DampingConfig()
    matrices_file: str = Field("", description="matrices: file with M, C, K (and iota)")
    n_dof: int | None = Field(
        None, ge=1, description="matrices: the DOF count of matrices_file, read from the file "
        "by load_config (validation reads no file); a config built in code may give it, else "
        "the site checks that need it wait for the model's build. Other kinds: their own "
        "count (set, it must agree)")
    integrator: Literal["chen-ricles", "newmark-explicit", "newmark-implicit"] = "chen-ricles"
    story_springs: dict[str, SpringConfig] = Field(
        default_factory=dict, description="nonlinear springs of untested stories, keyed by the "
        "1-based story number as a string (\"2\"); other untested stories are linear")
    ground_influence: tuple[float, ...] = Field(
        (), description="ground influence vector iota, one entry per DOF (default: the file's "
        "iota, or ones)")
    partitions: dict[str, PartitionConfig] = Field(
        default_factory=dict, description="per experimental site (by name): the part of the "
        "model its specimen stands in for, subtracted from the numerical model")
    opensees: OpenSeesConfig = OpenSeesConfig()

    @property
    def n_stories(self) -> int:
        """Stories of an sdof / shear building; 0 for general matrices and OpenSees."""
        return {"sdof": 1, "shear_building": len(self.masses_kg)}.get(self.kind, 0)

    @property
    def own_n_dof(self) -> int | None:
        """The DOFs the model section itself says (sdof, shear building, OpenSees DOFs)."""
        return {"sdof": 1, "shear_building": len(self.masses_kg),
                "opensees": len(self.opensees.dofs)}.get(self.kind)

    @property
    def known_n_dof(self) -> int | None:
        """The DOFs known without reading a file: its own, or ``n_dof`` (matrices, filled by
        load_config); None for matrices whose file was not read."""
        own = self.own_n_dof
        return own if own is not None else self.n_dof

    @model_validator(mode="after")
    def _consistent(self) -> ModelConfig:
        if self.kind == "shear_building":
            n = len(self.masses_kg)
            if n == 0 or n != len(self.story_stiffness_n_per_m):
                raise ValueError(f"shear_building needs masses_kg and story_stiffness_n_per_m of "
                                 f"equal length >= 1 (got {n} and "
                                 f"{len(self.story_stiffness_n_per_m)})")
            d = self.damping
            if d.kind == "story" and len(d.story_damping_n_s_per_m) != n:
                raise ValueError(f"damping.story_damping_n_s_per_m: {n} values needed")
            if d.kind == "rayleigh" and (len(d.ratios) != 2 or d.modes[0] == d.modes[1]
                                         or not all(1 <= m <= n for m in d.modes)):
                raise ValueError(f"rayleigh damping needs 2 ratios and two distinct modes in "
                                 f"1..{n}")
            if d.kind == "modal" and len(d.ratios) not in (1, n):
                raise ValueError(f"modal damping needs 1 or {n} ratios")
        if self.kind == "matrices" and not self.matrices_file:
            raise ValueError("kind = 'matrices' needs matrices_file")
        if self.kind == "opensees":
            _check_opensees(self)
        own = self.own_n_dof
        if own is not None and self.n_dof is not None and self.n_dof != own:
            raise ValueError(f"n_dof = {self.n_dof}: this {self.kind} model has {own} DOF(s)")
        n_dof = self.known_n_dof
        if n_dof is not None and self.ground_influence and len(self.ground_influence) != n_dof:
            raise ValueError(f"ground_influence: {len(self.ground_influence)} values for "
                             f"{n_dof} DOF(s)")
        for name, part in self.partitions.items():
            if part.story and part.story > self.n_stories:
                raise ValueError(f"partitions.{name}.story = {part.story}: the model has "
                                 f"{self.n_stories} stor{'y' if self.n_stories == 1 else 'ies'}"
                                 + (" (general matrices: give dofs)" if not self.n_stories
                                    else ""))
            if n_dof is not None and part.dofs and max(part.dofs) > n_dof:
                raise ValueError(f"partitions.{name}.dofs = {list(part.dofs)}: the model has "
                                 f"{n_dof} DOF(s)")
        for key in self.story_springs:
            if not key.isdigit() or not 1 <= int(key) <= self.n_stories:
                raise ValueError(f"story_springs: {key!r} is not a story number in "
                                 f"1..{self.n_stories}" if self.n_stories else
                                 "story_springs need a model with stories (sdof or "
                                 "shear_building)")
        return self


def _check_opensees(m: ModelConfig) -> None:
    o = m.opensees
    if not o.script or not o.dofs:
        raise ValueError("kind = 'opensees' needs opensees.script and opensees.dofs "
                         "([[node, dof], ...])")
    if len(set(o.dofs)) != len(o.dofs):
        raise ValueError(f"opensees.dofs {[list(d) for d in o.dofs]} repeat a DOF")
    for name, part in m.partitions.items():
        if part.mass_kg or part.damping_n_s_per_m:
            raise ValueError(f"partitions.{name}: an OpenSees model's script leaves the specimen "
                             "out; give only stiffness_n_per_m (the integrator's estimate)")
