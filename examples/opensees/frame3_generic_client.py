"""OpenSees drives an rths site: the linear three-story frame of frame3_linear.py with its
first-story left column as a ``genericClient`` element (OpenFresco's remote site) on the first
floor's X DOF, integrated by OpenSees itself (Newmark average acceleration, Newton). An
unmodified OpenSees model: nothing in it knows about rths but the element's port.

    python frame3_generic_client.py GROUND.txt DT_S PORT OUT.npy [--element] [--alpha-os]

GROUND.txt: the ground acceleration [m/s^2], one value a line at DT_S. OUT.npy: the floors' X
displacements (n_steps + 1, 3) [m]. ``--element``: the specimen as an OpenSees element instead
(the reference). ``--alpha-os``: OpenSees's alpha-OS integrator (alpha = 1: a predictor and a
corrector trial a step, the initial stiffness; what a physical specimen needs, whose measured
force would never let Newton converge to 1e-12) instead of Newmark with Newton. The site:
``rths openfresco-site column frame3_site.toml --listen tcp/127.0.0.1:PORT ...`` (README.md).
"""

import runpy
import sys
from pathlib import Path

import numpy as np
import openseespy.opensees as ops

here = Path(__file__).resolve().parent
ground_file, dt, port, out = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
element = "--element" in sys.argv[5:]
alpha_os = "--alpha-os" in sys.argv[5:]
ag = np.loadtxt(ground_file)

runpy.run_path(str(here / "frame3_linear.py"))  # the frame without the specimen
if element:  # the lab's column: fixed-fixed, 12 E I / h^3 on the drift
    ops.node(1000, 0.0, 3.5)
    ops.fix(1000, 0, 1, 1)
    ops.equalDOF(11, 1000, 1)
    ops.geomTransf("Linear", 1000)
    ops.element("elasticBeamColumn", 1000, 1, 1000, 1.2e-2, 200e9, 3.0e-4, 1000)
else:  # the specimen at the rths site: the first floor's drift (the base is fixed)
    ops.element("genericClient", 1000, "-node", 11, "-dof", 1, "-server", port, "127.0.0.1")

ops.timeSeries("Path", 1, "-dt", dt, "-values", *ag.tolist())
ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
ops.constraints("Transformation")
ops.numberer("RCM")
ops.system("BandGeneral")
if alpha_os:
    ops.algorithm("Linear")
    ops.integrator("AlphaOS", 1.0)
else:
    ops.test("NormDispIncr", 1e-12, 50)
    ops.algorithm("Newton")
    ops.integrator("Newmark", 0.5, 0.25)
ops.analysis("Transient")
x = np.zeros((len(ag), 3))
for k in range(1, len(ag)):
    if ops.analyze(1, dt) != 0:
        sys.exit(f"OpenSees: no convergence at step {k}")
    x[k] = [ops.nodeDisp(n, 1) for n in (11, 21, 31)]
np.save(out, x)
ops.wipe()  # the genericClient's destructor sends DIE: the site ends its test
