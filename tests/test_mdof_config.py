"""ModelConfig validation, config -> Structure / springs, and the `rths modal` command."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from rths.modal_report import modal_table
from rths_core.config import ModelConfig, load_config
from rths_core.numerics.hysteresis import Bilinear, BoucWen, LinearSpring
from rths_core.numerics.structure import modal
from rths_core.structure_model import build_springs, build_structure

ROOT = Path(__file__).resolve().parents[1]

THREE = {
    "kind": "shear_building",
    "masses_kg": [1.6e5, 1.6e5, 1.6e5],
    "story_stiffness_n_per_m": [25e6, 20e6, 15e6],
    "damping": {"kind": "rayleigh", "ratios": [0.05, 0.05], "modes": [1, 2]},
}


def test_default_is_the_paper_sdof_and_matches_structure_config():
    m = ModelConfig()
    s = build_structure(m)
    assert (m.kind, m.mass_kg, m.stiffness_n_per_m, m.damping_n_s_per_m) == (
        "sdof", 160_000.0, 25e6, 200_000.0)
    assert m.integrator == "chen-ricles"
    assert s.K.tolist() == [[25e6]]
    assert load_config(None).model == m


def test_shear_building_with_springs():
    m = ModelConfig.model_validate({**THREE, "story_springs": {
        "2": {"kind": "bouc_wen", "fy_n": 120e3, "post_yield_ratio": 0.05},
        "3": {"kind": "bilinear", "fy_n": 90e3},
        "1": {"kind": "linear"}}})
    s = build_structure(m)
    assert s.n_dof == 3 and s.story_k == (25e6, 20e6, 15e6)
    assert modal(s).damping_ratio[:2] == pytest.approx([0.05, 0.05])
    sp = build_springs(m, s)
    assert sorted(sp) == [0, 1, 2]
    assert isinstance(sp[0], LinearSpring) and isinstance(sp[1], BoucWen)
    assert isinstance(sp[2], Bilinear)
    assert (sp[1].k0, sp[1].fy, sp[1].r) == (20e6, 120e3, 0.05)
    assert sp[2].k0 == 15e6  # k0 is always the story's stiffness


def test_matrices_kind(tmp_path):
    M, K = np.diag([2.0, 1.0]), np.array([[3.0, -1.0], [-1.0, 1.0]])
    np.savez(tmp_path / "mck.npz", M=M, C=0.01 * K, K=K)
    s = build_structure(ModelConfig(kind="matrices", matrices_file="mck.npz"), tmp_path)
    assert np.array_equal(s.K, K)


@pytest.mark.parametrize(("data", "where"), [
    ({"mass_kg": -1.0}, "mass_kg"),
    ({"stiffness_n_per_m": float("inf")}, "stiffness_n_per_m"),
    ({"damping_n_s_per_m": float("nan")}, "damping_n_s_per_m"),
    ({**THREE, "masses_kg": [1.6e5, float("nan"), 1.6e5]}, "masses_kg"),
    ({**THREE, "masses_kg": [1.6e5, 1.6e5]}, "equal length"),
    ({**THREE, "masses_kg": [1.6e5, -1.0, 1.6e5]}, "masses_kg"),
    ({**THREE, "damping": {"kind": "rayleigh", "modes": [1, 4]}}, "two distinct modes"),
    ({**THREE, "damping": {"kind": "modal", "ratios": [0.05, 0.05]}}, "1 or 3 ratios"),
    ({**THREE, "damping": {"kind": "story", "story_damping_n_s_per_m": [1.0]}}, "3 values"),
    ({**THREE, "story_springs": {"4": {"kind": "linear"}}}, "not a story number in 1..3"),
    ({**THREE, "story_springs": {"first": {"kind": "linear"}}}, "not a story number"),
    ({**THREE, "story_springs": {"2": {"kind": "bilinear"}}}, "needs fy_n"),
    ({**THREE, "story_springs": {"2": {"kind": "bilinear", "fy_n": 1e5,
                                       "post_yield_ratio": 1.0}}}, "post_yield_ratio"),
    ({"kind": "matrices"}, "needs matrices_file"),
    ({"kind": "matrices", "matrices_file": "m.npz", "story_springs": {"1": {"kind": "linear"}}},
     "need a model with stories"),
    ({"integrator": "rk4"}, "integrator"),
    ({"masses": [1.0]}, "masses"),  # extra keys are refused
])
def test_model_config_rejects(data, where):
    with pytest.raises(ValidationError, match=where):
        ModelConfig.model_validate(data)


def test_model_config_is_frozen():
    m = ModelConfig()
    with pytest.raises(ValidationError):
        m.mass_kg = 1.0  # type: ignore[misc]


def test_modal_table_data():
    _, data = modal_table(ModelConfig.model_validate(THREE))
    assert data["n_dof"] == 3
    assert data["period_s"] == pytest.approx([1.21894536, 0.47319561, 0.31780739], rel=1e-6)
    assert sum(data["effective_mass_ratio"]) == pytest.approx(1.0)


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "rths.cli", *argv], capture_output=True,
                          text=True, cwd=ROOT, env=env)


def test_cli_modal(tmp_path):
    cfg = tmp_path / "three.toml"
    cfg.write_text(
        "[model]\nkind = \"shear_building\"\nmasses_kg = [1.6e5, 1.6e5, 1.6e5]\n"
        "story_stiffness_n_per_m = [25e6, 20e6, 15e6]\n"
        "damping = { kind = \"modal\", ratios = [0.02, 0.03, 0.04] }\n")
    out = run_cli("modal", str(cfg), "--json", str(tmp_path / "m.json"))
    assert out.returncode == 0, out.stderr
    assert "T [s]" in out.stdout and "1.2189" in out.stdout
    data = json.loads((tmp_path / "m.json").read_text())
    assert data["damping_ratio"] == pytest.approx([0.02, 0.03, 0.04])
    bad = run_cli("modal", str(cfg), "--set", "model.masses_kg=[1.6e5, 1.6e5]")
    assert bad.returncode == 1
    assert "equal length" in bad.stderr and "Traceback" not in bad.stderr
    sdof_out = run_cli("modal")  # no config: the paper's SDOF
    assert sdof_out.returncode == 0 and "0.5027" in sdof_out.stdout


def test_matrices_n_dof_is_read_by_load_config_never_by_validation(tmp_path):
    """load_config (the I/O edge) reads a matrices model's DOF count into ``model.n_dof``
    and checks the sites against it; validation alone reads no file (a missing one passes,
    its floor checks wait for the build); a stale ``n_dof`` is named at the build."""
    from rths_core.config import ConfigError, validate_config
    from rths_master.model_build import build_model

    M, K = np.diag([2.0e5, 1.0e5]), np.array([[3.0e7, -1.0e7], [-1.0e7, 1.0e7]])
    np.savez(tmp_path / "mck.npz", M=M, C=0.01 * K, K=K)
    f = tmp_path / "m.toml"
    text = ('[model]\nkind = "matrices"\nmatrices_file = "mck.npz"\n'
            '[sites.shake]\nkind = "table"\nfloor = {floor}\n')
    f.write_text(text.format(floor=2))
    cfg = load_config(f)
    assert cfg.model.n_dof == 2 and cfg.n_dof == 2
    assert build_model(cfg).n_dof == 2
    f.write_text(text.format(floor=3))
    with pytest.raises(ConfigError, match="floor = 3: the model has 2 floor"):
        load_config(f)
    (tmp_path / "broken.npz").write_bytes(b"not an npz")
    f.write_text(text.format(floor=1).replace("mck.npz", "broken.npz"))
    with pytest.raises(ConfigError, match="matrices_file"):
        load_config(f)
    # validation alone: no file read (this one does not exist), the floor checked at the build
    data = {"model": {"kind": "matrices", "matrices_file": str(tmp_path / "none.npz")},
            "sites": {"shake": {"kind": "table", "floor": 3}}}
    assert validate_config(data, "<code>").model.n_dof is None
    # the checks that need no DOF count still run: a table site cannot be a partition
    part = {**data, "model": {**data["model"], "partitions": {"shake": {"dofs": [1]}}}}
    with pytest.raises(ValueError, match="a partition stands for a specimen"):
        validate_config(part, "<code>")
    data["model"]["matrices_file"] = str(tmp_path / "mck.npz")
    with pytest.raises(ValueError, match="floor = 3: the model has 2 floor"):
        build_model(validate_config(data, "<code>"))
    data["sites"]["shake"]["floor"] = 1
    data["model"]["n_dof"] = 3  # stale: the file has 2
    with pytest.raises(ValueError, match="model.n_dof = 3, but .*mck.npz has 2 DOFs"):
        build_model(validate_config(data, "<code>"))
    with pytest.raises(ValidationError, match="n_dof = 2: this sdof model has 1"):
        ModelConfig(kind="sdof", n_dof=2)
