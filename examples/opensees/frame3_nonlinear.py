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
from frame3_nodes import elements, nodes  # noqa: E402

A_M = 0.30  # rayleigh aM [1/s]

nodes()

# materials: confined core, unconfined cover (Concrete02, Pa), bars (Steel02, Pa)
FC = -30e6
ops.uniaxialMaterial("Concrete02", 1, 1.3 * FC, -0.004, 0.2 * FC, -0.014, 0.1, 3.0e6, 1.7e9)
ops.uniaxialMaterial("Concrete02", 2, FC, -0.002, 0.0, -0.006, 0.1, 3.0e6, 1.7e9)
ops.uniaxialMaterial("Steel02", 3, 420e6, 200e9, 0.01, 18.0, 0.925, 0.15)


def rc_section(tag: int, b: float, h: float, cover: float, bar_area: float, bars: int) -> None:
    """A rectangular RC fiber section b x h [m], `bars` bars top and bottom."""
    y, z = h / 2, b / 2
    yc, zc = y - cover, z - cover
    ops.section("Fiber", tag)
    ops.patch("rect", 1, 10, 1, -yc, -zc, yc, zc)
    ops.patch("rect", 2, 10, 1, yc, -z, y, z)
    ops.patch("rect", 2, 10, 1, -y, -z, -yc, z)
    ops.patch("rect", 2, 2, 1, -yc, -z, yc, -zc)
    ops.patch("rect", 2, 2, 1, -yc, zc, yc, z)
    ops.layer("straight", 3, bars, bar_area, yc, zc, yc, -zc)
    ops.layer("straight", 3, bars, bar_area, -yc, zc, -yc, -zc)


rc_section(1, 0.40, 0.40, 0.04, 5.1e-4, 3)   # columns: 3 phi 25 top and bottom
rc_section(2, 0.30, 0.50, 0.04, 5.1e-4, 3)   # beams
ops.beamIntegration("Lobatto", 1, 1, 5)
ops.beamIntegration("Lobatto", 2, 2, 5)
ops.geomTransf("Linear", 1)
elements(lambda tag, i, j, what: ops.element(
    "forceBeamColumn", tag, i, j, 1, 1 if what == "column" else 2))
ops.rayleigh(A_M, 0.0, 0.0, 0.0)
