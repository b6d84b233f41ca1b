"""A linear 2D three-story, one-bay steel moment frame (OpenSeesPy), the numerical substructure
of examples/opensees/frame3_linear.toml: the first-story LEFT column is the specimen (tested
through the site `column`), so it is not in this script. Units: N, m, kg, s.

Floors: nodes 11/12, 21/22, 31/32 (left/right) at 3.5, 7.0, 10.5 m; bay 6 m; base nodes 1, 2.
Each floor is a rigid diaphragm (equalDOF in X), its mass on the left node's X DOF: the model's
DOFs are [11, 1], [21, 1], [31, 1]. Damping: mass-proportional (rayleigh aM).
"""

import sys
from pathlib import Path

import openseespy.opensees as ops

sys.path.insert(0, str(Path(__file__).resolve().parent))
from frame3_nodes import elements, nodes  # noqa: E402

E = 200e9
COL = (1.20e-2, 3.0e-4)   # A [m2], I [m4]  (W360 class)
BEAM = (1.00e-2, 2.5e-4)
A_M = 0.30  # rayleigh aM [1/s]: zeta = aM / (2 omega), 5.5 % at the first mode (0.44 Hz)

nodes()
ops.geomTransf("Linear", 1)
SECTION = {"column": COL, "beam": BEAM}
elements(lambda tag, i, j, what: ops.element(
    "elasticBeamColumn", tag, i, j, SECTION[what][0], E, SECTION[what][1], 1))
ops.rayleigh(A_M, 0.0, 0.0, 0.0)
