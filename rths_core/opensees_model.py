"""An OpenSeesPy script as the numerical substructure: OpenSees is the restoring-force engine.

Scheme (UI-SimCor style; docs/opensees.md). The master integrates the n DOFs named in
``model.opensees.dofs`` (the DOFs with mass) with its explicit integrator. Every step it imposes
their displacements x_{k+1} on the OpenSees domain -- one single-point constraint per DOF in a
pattern of its own whose Constant time series' factor is a parameter, so a step changes no
constraint and renumbers nothing -- and OpenSees solves the static equilibrium of every other
DOF (Newton, ``Transformation`` constraints) and commits. The restoring force is the reaction
at the imposed DOFs, summed over the DOFs ``equalDOF`` ties to each (a rigid diaphragm):

    R(x) = r(x, u_s(x)),   with   r_s(x, u_s) = 0          (state determination, committed)
    R(x) = (K_mm - K_ms K_ss^-1 K_sm) x                    for a linear model

The condensed initial stiffness K is probed column by column, R(delta e_j) / delta, on a first
build of the script that is then thrown away (the probe leaves no trace in the materials). M is
the script's nodal mass at the DOFs (mass on any other DOF is an error: it would be lost);
C follows the script's ``rayleigh(aM, bK, bKinit, bKcomm)`` on the condensed model,
C = aM M + (bK + bKinit + bKcomm) K (the Guyan reduction of Rayleigh damping), or its
``modalDamping(zeta...)`` over the condensed modes; no damping call: C = 0.

OpenSees keeps one domain per process: one OpenSees model at a time (building another, or
re-running the script on :meth:`OpenSeesRestoring.reset` after steps, replaces it).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rths_core.config import ModelConfig
from rths_core.numerics.structure import (
    ModalDamping,
    Structure,
    StructureError,
    action_vector,
    damping_matrix,
)

# tags rths adds to the script's domain (time series, patterns, parameters): kept clear of the
# small numbers scripts use
TAG0 = 1_900_000_000
PROBE_M = 1e-6  # the stiffness probe's displacement [m or rad]: elastic for any real section

INSTALL_HINT = ("model.kind = 'opensees' needs OpenSeesPy: pip install 'rths[opensees]' "
                "(openseespy 3.7 on Python 3.11; on Debian also apt-get install libblas3 "
                "liblapack3)")


class OpenSeesError(StructureError):
    """The script, its DOFs or a step of the OpenSees model failed (the message says which)."""


def opensees() -> Any:
    """The ``openseespy.opensees`` module, or an error that says how to install it."""
    try:
        import openseespy.opensees as ops
    except ImportError as exc:
        raise OpenSeesError(f"{INSTALL_HINT} ({exc})") from None
    return ops


# OpenSees has one domain per process: every script run replaces it (its count, so a model
# knows whether the domain is still its own)
_GENERATION = [0]


@dataclass(frozen=True)
class ScriptDamping:
    """What the script asked for: ``rayleigh`` coefficients or ``modalDamping`` ratios."""

    a_m: float = 0.0
    b_k: float = 0.0  # bK + bKinit + bKcomm: all the initial K on a linear model
    modal: tuple[float, ...] = ()


def run_script(path: Path) -> ScriptDamping:
    """Wipe the domain and run the OpenSeesPy script ``path``; its damping calls are noted
    (and still made)."""
    ops = opensees()
    try:
        code = compile(path.read_text(), str(path), "exec")
    except OSError as exc:
        raise OpenSeesError(f"model.opensees.script: cannot read {path}: {exc}") from None
    except SyntaxError as exc:
        raise OpenSeesError(f"model.opensees.script {path}: {exc}") from None
    seen: dict[str, tuple] = {}
    real = {name: getattr(ops, name) for name in ("rayleigh", "modalDamping")}

    def noted(name: str):
        def call(*args):
            seen[name] = args
            return real[name](*args)
        return call

    ops.wipe()
    _GENERATION[0] += 1
    try:
        for name in real:
            setattr(ops, name, noted(name))
        exec(code, {"__name__": "__rths_opensees__", "__file__": str(path)})
    except Exception as exc:
        where = (" (OpenSees's own message is on stderr)" if "stderr" in str(exc) else "")
        raise OpenSeesError(f"model.opensees.script {path} failed: "
                            f"{type(exc).__name__}: {exc}{where}") from None
    finally:
        for name, fn in real.items():
            setattr(ops, name, fn)
    if "modalDamping" in seen:
        return ScriptDamping(modal=tuple(float(z) for z in seen["modalDamping"]))
    if "rayleigh" in seen:
        a = [float(v) for v in seen["rayleigh"]] + [0.0] * 4
        return ScriptDamping(a_m=a[0], b_k=a[1] + a[2] + a[3])
    return ScriptDamping()


def tied_dofs(node: int, dof: int) -> tuple[tuple[int, int], ...]:
    """(node, dof) and every DOF ``equalDOF`` ties to it, directly or through others: their
    reactions add up to the force at the model DOF."""
    ops = opensees()
    out = [(node, dof)]
    todo = [(node, dof)]
    while todo:
        n, d = todo.pop()
        for c in ops.getConstrainedNodes(n):
            for cd in ops.getConstrainedDOFs(c, n, d):
                if (c, cd) not in out:
                    out.append((c, cd))
                    todo.append((c, cd))
    return tuple(out)


class OpenSeesRestoring:
    """R(x) [N or N m] at the model's DOFs from the OpenSees domain (the interface of
    ``NumericalRestoring``: ``compute`` once a step, ``reset``)."""

    tested_stories = frozenset()

    def __init__(self, model: ModelConfig) -> None:
        self.model = model
        o = model.opensees
        self.path = Path(o.script)
        self.dofs = tuple((int(n), int(d)) for n, d in o.dofs)
        self.steps = 0
        self.damping = ScriptDamping()
        self.mass = np.zeros(len(self.dofs))
        self._params = tuple(TAG0 + i for i in range(len(self.dofs)))
        self._tied: tuple[tuple[tuple[int, int], ...], ...] = ()
        self._gen = -1
        self.build()

    # ------------------------------------------------------------------------- design time
    def build(self) -> None:
        """Run the script, check the DOFs and masses, add the imposed-displacement patterns
        and the static analysis."""
        ops = opensees()
        self.damping = run_script(self.path)
        self._gen = _GENERATION[0]
        nodes = set(ops.getNodeTags())
        for node, dof in self.dofs:
            if node not in nodes:
                raise OpenSeesError(f"model.opensees.dofs: node {node} is not in the script's "
                                    f"model (nodes {sorted(nodes)[:12]}...)")
            ndf = int(ops.getNDF(node)[0])
            if dof > ndf:
                raise OpenSeesError(f"model.opensees.dofs: node {node} has {ndf} DOFs, not "
                                    f"{dof}")
        self._tied = tuple(tied_dofs(node, dof) for node, dof in self.dofs)
        mine = set(self.dofs)
        tied = {nd for group in self._tied for nd in group}
        for node in sorted(nodes):
            for dof in range(1, int(ops.getNDF(node)[0]) + 1):
                m = float(ops.nodeMass(node, dof))
                if (node, dof) in mine:
                    self.mass[self.dofs.index((node, dof))] = m
                elif m != 0.0 and (node, dof) not in tied:
                    raise OpenSeesError(f"model.opensees.dofs: node {node} DOF {dof} has mass "
                                        f"{m:g} but is not one of the model's DOFs (add "
                                        f"[{node}, {dof}], or move the mass)")
        for i, (node, dof) in enumerate(self.dofs):
            if not self.mass[i] > 0.0:
                raise OpenSeesError(f"model.opensees.dofs: node {node} DOF {dof} has no mass "
                                    "(the explicit integrator needs it: ops.mass in the script)")
            tag = self._params[i]
            ops.timeSeries("Constant", tag, "-factor", 0.0)
            ops.pattern("Plain", tag, tag)
            ops.sp(node, dof, 1.0)
            ops.parameter(tag, "loadPattern", tag, "timeSeries", "factor")
        o = self.model.opensees
        ops.wipeAnalysis()
        ops.constraints("Transformation")
        ops.numberer("RCM")
        ops.system("BandGeneral")
        ops.test("NormDispIncr", o.tolerance_m, o.max_iterations)
        ops.algorithm("Newton")
        ops.integrator("LoadControl", 1.0)
        ops.analysis("Static")
        self.steps = 0

    def probe_stiffness(self) -> np.ndarray:
        """K (n, n): column j = R(PROBE_M e_j) / PROBE_M, each from the undeformed state. The
        domain is left deformed: rebuild (:meth:`build`) before a run."""
        n = len(self.dofs)
        K = np.zeros((n, n))
        x = np.zeros(n)
        r = np.zeros(n)
        ops = opensees()
        for j in range(n):
            x[:] = 0.0
            x[j] = PROBE_M
            self.compute(x, r)
            K[:, j] = r / PROBE_M
            x[j] = 0.0
            self.compute(x, r)
            ops.reset()
        return 0.5 * (K + K.T)

    def reset(self) -> None:
        """Back to the undeformed model (the script runs again if any step was taken, or if
        another script replaced the domain since)."""
        if self.steps or self._gen != _GENERATION[0]:
            self.build()

    # ---------------------------------------------------------------------------- per step
    def compute(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out = R(x): x imposed at the DOFs, the rest in equilibrium, committed (once a step)."""
        if self._gen != _GENERATION[0]:
            raise OpenSeesError(f"the OpenSees domain is no longer {self.path.name}'s: another "
                                "script ran since (one OpenSees model per process); reset() "
                                "builds it again")
        ops = opensees()
        for tag, xi in zip(self._params, x, strict=True):
            ops.updateParameter(tag, float(xi))
        if ops.analyze(1) != 0:
            raise OpenSeesError(f"OpenSees: no equilibrium at step {self.steps + 1} for x = "
                                f"{np.array2string(np.asarray(x), precision=4)} (Newton, "
                                f"{self.model.opensees.max_iterations} iterations; see the "
                                "OpenSees messages above)")
        ops.reactions()
        for i, group in enumerate(self._tied):
            r = 0.0
            for node, dof in group:
                r += ops.nodeReaction(node, dof)
            out[i] = r
        self.steps += 1
        return out


@dataclass
class OpenSeesModel:
    """The script's model: its condensed ``structure`` (the numerical substructure), the
    ``whole`` (plus each partition's specimen stiffness, ke b b^T: what the integrator and
    ``rths modal`` see) and the engine."""

    structure: Structure
    whole: Structure
    restoring: OpenSeesRestoring
    key: str = field(default="")


_CURRENT: list[OpenSeesModel] = []  # OpenSees has one domain per process: its one owner


def _key(model: ModelConfig) -> str:
    text = model.model_dump_json()
    try:
        text += hashlib.sha256(Path(model.opensees.script).read_bytes()).hexdigest()
    except OSError:
        pass
    return text


def condensed_damping(d: ScriptDamping, M: np.ndarray, K: np.ndarray) -> np.ndarray:
    """C (n, n) of the script's damping on the condensed M, K (see the module docstring)."""
    if d.modal:
        return damping_matrix(M, K, ModalDamping(d.modal))
    return d.a_m * M + d.b_k * K


def load_opensees(model: ModelConfig) -> OpenSeesModel:
    """The OpenSees model of ``model`` (built once per config and script content; a model
    already built is returned as it is, its engine in whatever state it is)."""
    key = _key(model)
    if _CURRENT and _CURRENT[0].key == key:
        return _CURRENT[0]
    _CURRENT.clear()
    eng = OpenSeesRestoring(model)
    K = eng.probe_stiffness()
    eng.build()  # a fresh domain: the probe's trace gone
    M = np.diag(eng.mass)
    C = condensed_damping(eng.damping, M, K)
    if model.ground_influence:
        iota = np.asarray(model.ground_influence, dtype=float)
        if iota.shape != (len(eng.dofs),):
            raise OpenSeesError(f"model.ground_influence: {iota.size} values for the model's "
                                f"{len(eng.dofs)} DOFs")
    else:  # the ground moves along global X: DOF 1 of each node
        iota = np.array([1.0 if dof == 1 else 0.0 for _, dof in eng.dofs])
    s = Structure(M=M, C=C, K=K, iota=iota)
    Kw = K.copy()
    for name, part in model.partitions.items():
        try:
            b = action_vector(s, dofs=[d - 1 for d in part.dofs], weights=part.weights)
        except StructureError as exc:
            raise OpenSeesError(f"model.partitions.{name}: {exc}") from None
        Kw += part.stiffness_n_per_m * np.outer(b, b)
    om = OpenSeesModel(structure=s, whole=Structure(M=M, C=C, K=Kw, iota=iota),
                       restoring=eng, key=key)
    _CURRENT.append(om)
    return om
