"""The same model run entirely in OpenSees: the reference an rths run of an OpenSees model is
checked against (tests, ``examples/opensees``, docs/opensees.md).

The script builds the numerical substructure, ``add_specimen`` adds what the sites stand in
for as OpenSees elements, and OpenSees integrates the whole with its own transient analysis:
Newmark average acceleration (gamma = 1/2, beta = 1/4), Newton, the ground acceleration z''
[m/s^2] as a ``UniformExcitation`` along X (a ``Path`` series at dt). Returns x (n_steps + 1, n)
at the given DOFs [m], relative to the ground.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from rths_core.opensees_model import OpenSeesError, opensees, run_script

TS_TAG, PAT_TAG = 1_900_100_000, 1_900_100_001


def column_specimen(base: int, top: int, height_m: float, e_pa: float, i_m4: float,
                    a_m2: float, tag: int = 1_900_200_000) -> Callable[[], None]:
    """The lab's column specimen as an OpenSees element: fixed at ``base``, its top node (new)
    tied to ``top`` in X only and held in Y and rotation by the loading beam, so it resists the
    drift alone with k = 12 E I / h^3 (what a linear ideal site reproduces)."""
    def add() -> None:
        ops = opensees()
        x, y = ops.nodeCoord(base)
        ops.node(tag, x, y + height_m)
        ops.fix(tag, 0, 1, 1)
        ops.equalDOF(top, tag, 1)
        ops.geomTransf("Linear", tag)
        ops.element("elasticBeamColumn", tag, base, tag, a_m2, e_pa, i_m4, tag)
    return add


def transient(script: str | Path, dofs: Sequence[tuple[int, int]], ground_accel_mps2: np.ndarray,
              dt_s: float, add_specimen: Callable[[], None] | None = None, *,
              tolerance_m: float = 1e-12, max_iterations: int = 50) -> np.ndarray:
    """x (n_steps + 1, len(dofs)) [m] of the script's model (plus ``add_specimen``) under
    z'' = ``ground_accel_mps2`` sampled at ``dt_s``, integrated by OpenSees."""
    ops = opensees()
    run_script(Path(script))
    if add_specimen is not None:
        add_specimen()
    ag = np.asarray(ground_accel_mps2, dtype=float)
    ops.timeSeries("Path", TS_TAG, "-dt", float(dt_s), "-values", *ag.tolist())
    ops.pattern("UniformExcitation", PAT_TAG, 1, "-accel", TS_TAG)
    ops.wipeAnalysis()
    ops.constraints("Transformation")
    ops.numberer("RCM")
    ops.system("BandGeneral")
    ops.test("NormDispIncr", tolerance_m, max_iterations)
    ops.algorithm("Newton")
    ops.integrator("Newmark", 0.5, 0.25)
    ops.analysis("Transient")
    x = np.zeros((len(ag), len(dofs)))
    for k in range(1, len(ag)):
        if ops.analyze(1, float(dt_s)) != 0:
            raise OpenSeesError(f"OpenSees transient: no convergence at step {k}")
        for i, (node, dof) in enumerate(dofs):
            x[k, i] = ops.nodeDisp(node, dof)
    return x
