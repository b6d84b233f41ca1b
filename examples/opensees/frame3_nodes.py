"""The nodes of the three-story, one-bay frames (frame3_linear.py, frame3_nonlinear.py):
base nodes 1, 2 (fixed), floors 11/12, 21/22, 31/32 (left/right) at H = 3.5 m spacing, bay
L = 6 m; each floor a rigid diaphragm (equalDOF in X) with its mass on the left node's X DOF.
``elements(add)`` calls add(tag, i, j, what) for every column and beam but the specimen (the
first-story left column). Units: N, m, kg."""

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
