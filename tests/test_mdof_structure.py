"""Structures and modes: builders, closed-form modes, damping models, the matrices loader."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rths_core.numerics.structure import (
    ModalDamping,
    RayleighDamping,
    StoryDamping,
    StructureError,
    from_matrices,
    modal,
    sdof,
    shear_building,
)

m, k = 1.0e5, 2.0e7


def test_sdof_is_the_paper_model():
    s = sdof(160_000.0, 25e6, 200_000.0)
    md = modal(s)
    assert md.omega_rad_s[0] == pytest.approx(12.5)
    assert md.period_s[0] == pytest.approx(2 * math.pi / 12.5)
    assert md.damping_ratio[0] == pytest.approx(200_000 / (2 * math.sqrt(25e6 * 160_000)))
    assert md.effective_mass_ratio[0] == pytest.approx(1.0)
    assert s.drift_operator(0).tolist() == [1.0]


def test_two_dof_modes_against_closed_form():
    """M = diag(2m, m), stories 2k, k: w^2 = k/(2m), 2k/m; shapes [1/2, 1], [1, -1]."""
    s = shear_building([2 * m, m], [2 * k, k], StoryDamping((0.0, 0.0)))
    md = modal(s)
    assert md.omega_rad_s == pytest.approx([math.sqrt(k / (2 * m)), math.sqrt(2 * k / m)],
                                           rel=1e-12)
    c1, c2 = 1 / math.sqrt(1.5 * m), 1 / math.sqrt(3 * m)
    assert md.shapes[:, 0] == pytest.approx([0.5 * c1, c1], rel=1e-10)
    assert md.shapes[:, 1] == pytest.approx([c2, -c2], rel=1e-10)
    assert md.effective_mass_ratio == pytest.approx([8 / 9, 1 / 9], rel=1e-10)
    assert md.participation == pytest.approx([2 * m * c1, m * c2], rel=1e-10)
    assert np.allclose(md.shapes.T @ s.M @ md.shapes, np.eye(2), atol=1e-12)
    assert np.all(md.damping_ratio == 0.0)


def test_shear_building_matrices_and_drift_operator():
    s = shear_building([1.0, 2.0, 3.0], [10.0, 20.0, 30.0], StoryDamping((1.0, 2.0, 3.0)))
    assert s.K.tolist() == [[30.0, -20.0, 0.0], [-20.0, 50.0, -30.0], [0.0, -30.0, 30.0]]
    assert s.C.tolist() == [[3.0, -2.0, 0.0], [-2.0, 5.0, -3.0], [0.0, -3.0, 3.0]]
    assert s.stories == ((-1, 0), (0, 1), (1, 2))
    assert s.drift_operator(0).tolist() == [1.0, 0.0, 0.0]
    assert s.drift_operator(2).tolist() == [0.0, -1.0, 1.0]
    K_again = sum(kk * np.outer(s.drift_operator(i), s.drift_operator(i))
                  for i, kk in enumerate(s.story_k))
    assert np.array_equal(K_again, s.K)
    with pytest.raises(StructureError, match="out of range"):
        s.drift_operator(3)


@pytest.mark.parametrize("modes", [(1, 2), (1, 3)])
def test_rayleigh_gives_the_target_ratios_at_the_chosen_modes(modes):
    s = shear_building([1.6e5] * 3, [25e6, 20e6, 15e6], RayleighDamping((0.05, 0.02), modes))
    md = modal(s)
    assert md.damping_ratio[modes[0] - 1] == pytest.approx(0.05, rel=1e-10)
    assert md.damping_ratio[modes[1] - 1] == pytest.approx(0.02, rel=1e-10)
    other = ({0, 1, 2} - {modes[0] - 1, modes[1] - 1}).pop()
    w = md.omega_rad_s
    a0a1 = np.linalg.solve([[1 / (2 * w[modes[0] - 1]), w[modes[0] - 1] / 2],
                            [1 / (2 * w[modes[1] - 1]), w[modes[1] - 1] / 2]], [0.05, 0.02])
    assert md.damping_ratio[other] == pytest.approx(a0a1[0] / (2 * w[other])
                                                    + a0a1[1] * w[other] / 2, rel=1e-10)


def test_modal_damping_gives_each_mode_its_ratio():
    ratios = (0.02, 0.05, 0.08)
    s = shear_building([1.6e5] * 3, [25e6, 20e6, 15e6], ModalDamping(ratios))
    md = modal(s)
    assert md.damping_ratio == pytest.approx(ratios, rel=1e-10)
    off = md.shapes.T @ s.C @ md.shapes - np.diag(np.diag(md.shapes.T @ s.C @ md.shapes))
    assert np.max(np.abs(off)) < 1e-10  # classical damping: diagonal in the modes
    assert modal(shear_building([1.0, 1.0], [1.0, 1.0], ModalDamping((0.03,)))).damping_ratio \
        == pytest.approx([0.03, 0.03])


def test_builder_errors():
    with pytest.raises(StructureError, match="2 masses and 3"):
        shear_building([1.0, 1.0], [1.0, 1.0, 1.0], RayleighDamping())
    with pytest.raises(StructureError, match="finite"):
        shear_building([1.0, -1.0], [1.0, 1.0], RayleighDamping())
    with pytest.raises(StructureError, match="distinct"):
        shear_building([1.0], [1.0], RayleighDamping())
    with pytest.raises(StructureError, match="2 ratios for 3"):
        shear_building([1.0] * 3, [1.0] * 3, ModalDamping((0.05, 0.05)))
    with pytest.raises(StructureError, match="1 values for 2"):
        shear_building([1.0] * 2, [1.0] * 2, StoryDamping((1.0,)))
    with pytest.raises(StructureError):
        sdof(0.0, 1.0, 0.0)


# ------------------------------------------------------------------------------ from file

M3 = [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]]
K3 = [[4.0, -2.0, 0.0], [-2.0, 4.0, -2.0], [0.0, -2.0, 2.0]]
C3 = [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]


def test_from_matrices_npz_json_toml_agree(tmp_path):
    np.savez(tmp_path / "m.npz", M=np.array(M3), C=np.array(C3), K=np.array(K3),
             iota=np.array([1.0, 1.0, 0.5]))
    (tmp_path / "m.json").write_text(json.dumps({"M": M3, "C": C3, "K": K3,
                                                 "iota": [1.0, 1.0, 0.5]}))
    (tmp_path / "m.toml").write_text(f"M = {M3}\nC = {C3}\nK = {K3}\niota = [1.0, 1.0, 0.5]\n")
    loaded = [from_matrices(tmp_path / f) for f in ("m.npz", "m.json", "m.toml")]
    for s in loaded:
        assert s.n_dof == 3 and s.stories == ()
        assert np.array_equal(s.K, np.array(K3)) and np.array_equal(s.iota, [1.0, 1.0, 0.5])
    (tmp_path / "n.json").write_text(json.dumps({"M": M3, "C": C3, "K": K3}))
    assert np.array_equal(from_matrices(tmp_path / "n.json").iota, np.ones(3))


@pytest.mark.parametrize(("data", "message"), [
    ({"M": [[1.0, 0.0]], "C": C3, "K": K3}, "square"),
    ({"M": M3, "C": C3, "K": [[4.0, -1.0, 0.0], [-2.0, 4.0, -2.0], [0.0, -2.0, 2.0]]},
     "K is not symmetric"),
    ({"M": [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]], "C": C3, "K": K3},
     "M is not positive definite"),
    ({"M": M3, "C": [[0.1, 0.0], [0.0, 0.1]], "K": K3}, "size mismatch"),
    ({"M": M3, "C": C3, "K": K3, "iota": [1.0, 1.0]}, "iota has shape"),
    ({"M": M3, "K": K3}, "missing C"),
    ({"M": M3, "C": C3, "K": [[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]},
     "K is not positive definite"),
    ({"M": [["a"]], "C": C3, "K": K3}, "not a numeric matrix"),
])
def test_from_matrices_errors(tmp_path, data, message):
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(data))
    with pytest.raises(StructureError, match=message) as err:
        from_matrices(f)
    assert str(f) in str(err.value)


def test_from_matrices_file_errors(tmp_path):
    with pytest.raises(StructureError, match="cannot read"):
        from_matrices(tmp_path / "absent.json")
    (tmp_path / "m.csv").write_text("1,2")
    with pytest.raises(StructureError, match="unknown matrices format"):
        from_matrices(tmp_path / "m.csv")
    (tmp_path / "m.toml").write_text("M = [[1.0")
    with pytest.raises(StructureError, match="not valid toml"):
        from_matrices(tmp_path / "m.toml")
