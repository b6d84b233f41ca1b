"""Substructuring as data: a site's Me, Ce, Ke subtracted from any model (shear building or
matrices), the ground through the full mass; the config's errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rths_core.config import ConfigError, ModelConfig, validate_config
from rths_core.numerics.structure import (
    RayleighDamping,
    StructureError,
    action_vector,
    partitioned,
    shear_building,
)
from rths_core.structure_model import build_numerical_structure, build_structure

MASSES = (1000.0, 1100.0, 900.0)
STORY_K = (2.0e7, 1.6e7, 1.2e7)
PART = {"mass_kg": 29.13, "damping_n_s_per_m": 114.2, "stiffness_n_per_m": 1.19e6}


def _matrices_file(tmp_path, structure) -> str:
    f = tmp_path / "m.json"
    f.write_text(json.dumps({k: getattr(structure, k).tolist() for k in ("M", "C", "K")}))
    return str(f)


def _shear(**partitions) -> ModelConfig:
    return ModelConfig(kind="shear_building", masses_kg=MASSES, story_stiffness_n_per_m=STORY_K,
                       damping={"kind": "rayleigh", "ratios": (0.05, 0.05)},
                       partitions=partitions)


@pytest.mark.parametrize(("story", "dofs", "weights"),
                         [(1, (1,), ()), (2, (1, 2), (-1.0, 1.0)), (3, (2, 3), (-1.0, 1.0))])
def test_matrices_with_a_partitioned_dof_equal_the_shear_building_by_story(
        tmp_path, story, dofs, weights):
    sb = _shear(actuator={"story": story, **PART})
    full = build_structure(sb)
    mat = ModelConfig(kind="matrices", matrices_file=_matrices_file(tmp_path, full),
                      partitions={"actuator": {"dofs": dofs, "weights": weights, **PART}})
    a, b = build_numerical_structure(sb), build_numerical_structure(mat)
    for name in ("M", "C", "K", "ground_load"):
        # the file stores the same floats (JSON round-trips doubles exactly): bit for bit
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    i = story - 1
    assert a.story_k[i] == STORY_K[i] - PART["stiffness_n_per_m"]  # the story keeps k - ke
    # the ground loads the full mass, not M - Me
    np.testing.assert_array_equal(a.ground_load, np.asarray(MASSES))
    bvec = action_vector(full, story=i)
    np.testing.assert_allclose(full.M - a.M, PART["mass_kg"] * np.outer(bvec, bvec), rtol=0,
                               atol=1e-12)


def test_benchmark_partition_keeps_k_minus_ke():
    s = shear_building(MASSES, STORY_K, RayleighDamping())
    p = partitioned(s, action_vector(s, dofs=[0]), 29.13, 114.2, 1.19e6)
    assert p.K[0, 0] == s.K[0, 0] - 1.19e6 and p.K[1, 1] == s.K[1, 1]
    assert p.M[0, 0] == MASSES[0] - 29.13 and p.C[0, 0] == s.C[0, 0] - 114.2
    assert p.ground_mass is s.M


def test_ground_influence_from_config():
    m = ModelConfig(kind="sdof", ground_influence=(0.5,))
    np.testing.assert_array_equal(build_numerical_structure(m).ground_load, [0.5 * m.mass_kg])
    with pytest.raises(ValueError, match="ground_influence: 2 values for 1 DOF"):
        ModelConfig(kind="sdof", ground_influence=(1.0, 1.0))


def test_partition_errors_say_what_is_wrong(tmp_path):
    with pytest.raises(StructureError, match="positive definite"):
        build_numerical_structure(_shear(actuator={"dofs": (1,), "mass_kg": 2000.0}))
    with pytest.raises(StructureError, match=r"partitions\.actuator: .*K - Ke.*negative"):
        build_numerical_structure(_shear(actuator={"story": 1, "stiffness_n_per_m": 3e7}))
    full = build_structure(_shear())
    mat = ModelConfig(kind="matrices", matrices_file=_matrices_file(tmp_path, full),
                      partitions={"a": {"dofs": (4,)}})
    with pytest.raises(StructureError, match=r"DOFs \[4\] must be distinct, in 1..3"):
        build_numerical_structure(mat)


@pytest.mark.parametrize(("part", "match"), [
    ({"story": 4}, "partitions.actuator.story = 4: the model has 3 stories"),
    ({"dofs": (5,)}, r"partitions.actuator.dofs = \[5\]: the model has 3 DOF"),
    ({"story": 1, "dofs": (1,)}, "give story .* or dofs, not both"),
    ({}, "give story .* or dofs, not both or neither"),
    ({"dofs": (1, 2), "weights": (1.0,)}, "weights: 1 values for 2 dofs"),
    ({"dofs": (1, 1)}, "repeat a DOF"),
])
def test_partition_config_errors(part, match):
    with pytest.raises(ConfigError, match=match):
        validate_config({"model": {"kind": "shear_building", "masses_kg": list(MASSES),
                                   "story_stiffness_n_per_m": list(STORY_K),
                                   "partitions": {"actuator": part}}})


def test_matrices_model_story_needs_dofs():
    with pytest.raises(ConfigError, match="general matrices: give dofs"):
        validate_config({"model": {"kind": "matrices", "matrices_file": "x.json",
                                   "partitions": {"a": {"story": 1}}}})


def test_validation_errors_name_field_and_value_only():
    """A cross-field error of the model section printed the whole section as "(got {...})"."""
    data = {"model": {"kind": "shear_building", "masses_kg": list(MASSES),
                      "story_stiffness_n_per_m": [1.0, 2.0]}}
    with pytest.raises(ConfigError) as e:
        validate_config(data)
    msg = str(e.value)
    assert "masses_kg and story_stiffness_n_per_m of equal length" in msg
    assert "got {" not in msg and "Value error" not in msg
    with pytest.raises(ConfigError, match=r"run.dt_s: .* \(got -1.0\)"):  # scalars still shown
        validate_config({"run": {"dt_s": -1.0}})


@pytest.mark.parametrize(("gm", "match"), [
    ({"return_s": 0.00049}, "return_s = 0.00049 s: the ground's return to rest needs at least "
                            "1 s"),
    ({"return_s": 0.5}, "a shorter window is a pulse"),
    ({"taper_s": 0.01}, "taper_s = 0.01 s: a taper is 0 \\(none\\) or at least 0.1 s"),
])
def test_ground_windows_have_a_sensible_minimum(gm, match):
    with pytest.raises(ConfigError, match=match):
        validate_config({"ground_motion": gm})
    validate_config({"ground_motion": {"return_s": 1.0, "taper_s": 0.0}})  # the canary: valid
