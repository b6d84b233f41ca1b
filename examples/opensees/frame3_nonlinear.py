"""A nonlinear 2D three-story, one-bay RC moment frame (OpenSeesPy): fiber sections with
Concrete02 (core and cover) and Steel02 bars, force-based columns and beams (5 Gauss-Lobatto
points). The numerical substructure of examples/opensees/frame3_nonlinear.toml: the first-story
LEFT column is the specimen (tested through the site `column`), so it is not in this script.
Units: N, m, kg, s.

Nodes, DOFs and damping as in frame3_linear.py: floors 11/12, 21/22, 31/32 at 3.5 m spacing,
bay 6 m, rigid diaphragms, the mass on [11, 1], [21, 1], [31, 1]; mass-proportional damping.
"""

import sys
from pathlib import Path

import openseespy.opensees as ops

sys.path.insert(0, str(Path(__file__).resolve().parent))
from frame3_nodes import elements, nodes, rc_sections  # noqa: E402

A_M = 0.30  # rayleigh aM [1/s]

nodes()

rc_sections()  # 1: columns 0.4 x 0.4 m, 2: beams 0.3 x 0.5 m (frame3_nodes.py)
ops.beamIntegration("Lobatto", 1, 1, 5)
ops.beamIntegration("Lobatto", 2, 2, 5)
ops.geomTransf("Linear", 1)
elements(lambda tag, i, j, what: ops.element(
    "forceBeamColumn", tag, i, j, 1, 1 if what == "column" else 2))
ops.rayleigh(A_M, 0.0, 0.0, 0.0)
