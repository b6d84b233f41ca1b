"""The nodes and sections of the three-story, one-bay frames (frame3_linear.py,
frame3_nonlinear.py): base nodes 1, 2 (fixed), floors 11/12, 21/22, 31/32 (left/right) at
H = 3.5 m spacing, bay L = 6 m; each floor a rigid diaphragm (equalDOF in X) with its mass on
the left node's X DOF. ``elements(add)`` calls add(tag, i, j, what) for every column and beam
but the specimen (the first-story left column); ``rc_sections`` defines the RC fiber
sections. Units: N, m, kg."""

import openseespy.opensees as ops

H, L = 3.5, 6.0
MASS = (60_000.0, 60_000.0, 45_000.0)  # floors 1..3 [kg]


def nodes() -> None:
    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 3)
    ops.node(1, 0.0, 0.0)
    ops.node(2, L, 0.0)
    ops.fix(1, 1, 1, 1)
    ops.fix(2, 1, 1, 1)
    for f in (1, 2, 3):
        ops.node(10 * f + 1, 0.0, f * H)
        ops.node(10 * f + 2, L, f * H)
        ops.equalDOF(10 * f + 1, 10 * f + 2, 1)  # rigid diaphragm
        ops.mass(10 * f + 1, MASS[f - 1], 0.0, 0.0)


def elements(add) -> None:
    """add(tag, node_i, node_j, "column" | "beam") for the frame less the specimen."""
    tag = 100
    for f in (1, 2, 3):
        below = (1, 2) if f == 1 else (10 * (f - 1) + 1, 10 * (f - 1) + 2)
        for side in (0, 1):
            if f == 1 and side == 0:
                continue  # the specimen: the first-story left column, tested through the site
            tag += 1
            add(tag, below[side], 10 * f + 1 + side, "column")
        tag += 1
        add(tag, 10 * f + 1, 10 * f + 2, "beam")


def rc_sections() -> None:
    """The RC fiber sections: 1 = columns 0.4 x 0.4 m, 2 = beams 0.3 x 0.5 m, 3 phi 25 bars
    top and bottom; confined core and cover in Concrete02, bars in Steel02 (Pa)."""
    fc = -30e6
    ops.uniaxialMaterial("Concrete02", 1, 1.3 * fc, -0.004, 0.2 * fc, -0.014, 0.1, 3.0e6, 1.7e9)
    ops.uniaxialMaterial("Concrete02", 2, fc, -0.002, 0.0, -0.006, 0.1, 3.0e6, 1.7e9)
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

    rc_section(1, 0.40, 0.40, 0.04, 5.1e-4, 3)
    rc_section(2, 0.30, 0.50, 0.04, 5.1e-4, 3)
