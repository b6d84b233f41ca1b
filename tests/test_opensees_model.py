"""An OpenSeesPy script as the numerical substructure (``model.kind = "opensees"``): the
three-story frames of examples/opensees, the first-story left column the specimen through an
ideal site, against the same model run entirely in OpenSees (the specimen an OpenSees element).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("openseespy.opensees", reason="needs rths[opensees] and libblas3/liblapack3")

from rths.ideal_sites import ideal_loop  # noqa: E402
from rths_core.config import ConfigError, load_config  # noqa: E402
from rths_core.ground.named import elcentro  # noqa: E402
from rths_core.numerics.structure import modal  # noqa: E402
from rths_core.opensees_model import OpenSeesError, load_opensees  # noqa: E402
from rths_core.opensees_reference import column_specimen, transient  # noqa: E402
from rths_core.structure_model import build_structure  # noqa: E402
from rths_master.core import StepCore  # noqa: E402

EX = Path(__file__).resolve().parents[1] / "examples" / "opensees"
LINEAR = EX / "frame3_linear.toml"
NONLINEAR = EX / "frame3_nonlinear.toml"
H_M = 3.5


def nrms(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - ref) ** 2)) / np.sqrt(np.mean(ref ** 2)))


def ground(dt_s: float, seconds: float, scale: float) -> np.ndarray:
    """El Centro's first ``seconds`` x ``scale`` at dt_s (linear interpolation), 0.5 s at rest
    before it."""
    gm = elcentro()
    t = np.arange(0.0, seconds, dt_s)
    a = np.interp(t, np.arange(len(gm.accel_mps2)) * gm.dt_s, gm.accel_mps2)
    return np.concatenate([np.zeros(int(round(0.5 / dt_s))), scale * a])


def run_rths(cfg, ag: np.ndarray) -> StepCore:
    """The step core with ideal sites, as fast as possible (what ``rths simulate`` runs)."""
    core = StepCore(cfg, ag, np.zeros_like(ag), force_correction=False)
    loops = [ideal_loop(cfg.sites[n], cfg.run.dt_s) for n in cfg.site_names()]
    for _ in range(core.n_steps):
        core.predict()
        for lp, tg in zip(loops, core.targets, strict=True):
            lp.step(*tg)
        core.correct([lp.out for lp in loops])
    return core


def test_condensed_model_matches_opensees_eigen():
    """M, K of the three floor DOFs (mass from the script, K probed) give OpenSees's own periods
    of the whole frame (specimen as an element), and R(x) = K x for the linear frame."""
    from rths_core.opensees_model import opensees, run_script

    cfg = load_config(LINEAR)
    whole = build_structure(cfg.model)
    periods = modal(whole).period_s
    ops = opensees()
    run_script(Path(cfg.model.opensees.script))
    column_specimen(1, 11, H_M, 200e9, 3.0e-4, 1.2e-2)()
    ops.wipeAnalysis()
    ops.constraints("Transformation")
    ops.system("FullGeneral")
    w2 = np.asarray(ops.eigen("-fullGenLapack", 3))  # 3 modes of 3 masses: Arpack cannot
    assert periods == pytest.approx(2 * np.pi / np.sqrt(w2), rel=1e-6)
    om = load_opensees(cfg.model)  # the one model again: the eigen run replaced its domain
    x = np.array([0.01, -0.02, 0.03])
    r = np.zeros(3)
    with pytest.raises(OpenSeesError, match="no longer frame3_linear.py's"):
        om.restoring.compute(x, r)
    om.restoring.reset()  # builds it again
    om.restoring.compute(x, r)
    assert r == pytest.approx(om.structure.K @ x, rel=1e-9, abs=1e-6)
    assert np.allclose(om.structure.K, om.structure.K.T)
    assert np.diag(om.structure.M) == pytest.approx([60_000.0, 60_000.0, 45_000.0])


def test_linear_frame_agrees_with_opensees():
    """Done-when: rths (ideal site) and OpenSees alone agree to NRMS <= 0.1 % in drift."""
    cfg = load_config(LINEAR)
    dt = cfg.run.dt_s
    ag = ground(dt, 6.0, 0.5)
    core = run_rths(cfg, ag)
    x_rths = core.rec.x.copy()
    spec = column_specimen(1, 11, H_M, 200e9, 3.0e-4, 1.2e-2)
    x_os = transient(cfg.model.opensees.script, cfg.model.opensees.dofs, ag, dt, spec)
    assert np.max(np.abs(x_os[:, 0])) > 0.01  # a real response (1 cm first-story drift and more)
    drift = (x_rths[:, 0], x_rths[:, 1] - x_rths[:, 0], x_rths[:, 2] - x_rths[:, 1])
    ref = (x_os[:, 0], x_os[:, 1] - x_os[:, 0], x_os[:, 2] - x_os[:, 1])
    errors = [nrms(a, b) for a, b in zip(drift, ref, strict=True)]
    assert max(errors) <= 1e-3, errors
    # the canary: without the specimen's force the same comparison fails by far
    f = core.rec.fb("column", "force_n")
    assert np.max(np.abs(f)) > 1e5


def test_nonlinear_frame_within_opensees_step_size_error():
    """Done-when: the fiber-section frame (Concrete02, Steel02): rths at 2 ms is as close to
    the converged answer (OpenSees at 0.2 ms) as OpenSees itself at 2 ms."""
    cfg = load_config(NONLINEAR)
    dt = cfg.run.dt_s
    seconds = 3.0
    ag = ground(dt, seconds, 1.0)
    core = run_rths(cfg, ag)
    x_rths = core.rec.x[:, 0].copy()
    # nonlinear for real: the frame's force departs from K x by far more than the tolerance
    linear = core.rec.x @ load_opensees(cfg.model).whole.K.T  # K x with the initial K
    assert nrms(linear[:, 0], core.rec.restoring[:, 0]) > 0.05
    spec = column_specimen(1, 11, H_M, 30e9, 0.4 ** 4 / 12 * 0.5, 0.16)
    dofs = cfg.model.opensees.dofs
    x_os = transient(cfg.model.opensees.script, dofs, ag, dt, spec)[:, 0]
    fine = transient(cfg.model.opensees.script, dofs, ground(dt / 10, seconds, 1.0), dt / 10,
                     spec)[::10, 0][:len(x_os)]
    assert np.max(np.abs(x_os)) > 0.015  # beyond yield (0.4 % drift and more)
    opensees_own = nrms(x_os, fine)
    rths_err = nrms(x_rths, fine)
    assert 0 < opensees_own < 0.01
    assert rths_err <= opensees_own, (rths_err, opensees_own)


def test_site_without_partition_and_bad_dofs_are_clear_errors(tmp_path):
    cfg = load_config(LINEAR, ["sites.column.story=1"])
    bare = cfg.model_copy(update={"model": cfg.model.model_copy(update={"partitions": {}})})
    with pytest.raises(ValueError, match="need model.partitions"):
        StepCore(bare, np.zeros(3), np.zeros(3))
    with pytest.raises(OpenSeesError, match="node 99 is not in the script"):
        load_opensees(load_config(LINEAR, ["model.opensees.dofs=[[11, 1], [21, 1], [99, 1]]"])
                      .model)
    with pytest.raises(OpenSeesError, match=r"node 31 DOF 1 has mass .* not one of"):
        load_opensees(load_config(LINEAR, ["model.opensees.dofs=[[11, 1], [21, 1]]",
                                           "model.partitions.column.dofs=[1]"]).model)
    with pytest.raises(OpenSeesError, match="node 11 DOF 2 has no mass"):
        load_opensees(load_config(LINEAR, ["model.opensees.dofs=[[11, 1], [21, 1], [31, 1], "
                                           "[11, 2]]"]).model)
    with pytest.raises(ConfigError, match="give only stiffness_n_per_m"):
        load_config(LINEAR, ["model.partitions.column.mass_kg=10"])
    with pytest.raises(ConfigError, match="needs opensees.script"):
        load_config(None, ['model.kind="opensees"'])
    broken = tmp_path / "broken.py"
    broken.write_text("import openseespy.opensees as ops\nops.model('basic', '-ndm', 2)\n"
                      "raise RuntimeError('bad section')\n")
    with pytest.raises(OpenSeesError, match="broken.py failed: RuntimeError: bad section"):
        load_opensees(load_config(LINEAR, [f'model.opensees.script="{broken}"']).model)
    broken.write_text("import openseespy.opensees as ops\nops.node(1, 0.0)\n")  # no model()
    with pytest.raises(OpenSeesError, match="broken.py failed: .*OpenSees's own message"):
        load_opensees(load_config(LINEAR, [f'model.opensees.script="{broken}"']).model)


def test_without_openseespy_the_error_says_how_to_install(tmp_path):
    """A Python where openseespy cannot be imported: the model's error names the extra."""
    code = ("import sys; sys.modules['openseespy'] = None; sys.modules['openseespy.opensees'] = "
            "None\nfrom rths_core.config import load_config\nfrom rths_core.opensees_model "
            "import load_opensees\ntry:\n    load_opensees(load_config(sys.argv[1]).model)\n"
            "except Exception as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code, str(LINEAR)], capture_output=True,
                         text=True, timeout=120).stdout
    assert "pip install 'rths[opensees]'" in out and "libblas3" in out
