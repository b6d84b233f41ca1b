"""The OpenSees part of a step (``model.kind = "opensees"``): what the master pays per step
for the restoring force (imposed displacements, Newton on the condensed DOFs, commit).

    .venv/bin/python -m bench.opensees_bench [--quick]

1. examples/opensees/frame3_nonlinear.toml through the step core with its ideal site, El Centro
   x 1.0 (beyond yield): p50 / p99 / max of ``OpenSeesRestoring.compute`` per step, and of the
   whole step;
2. generated RC frames (the example's sections, ``frame3_nodes.rc_sections``, fiber
   force-based elements, N stories x B bays, driven by a first-mode drift history into yield):
   p50 / p99 per step; the largest whose p99 fits the 2 ms step with a 0.5 ms margin for the
   rest of the step is the largest that holds 500 Hz here. The VM is shared: a loaded
   machine's figures; ``make bench`` re-measures them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BUDGET_MS = 1.5  # of the 2 ms step: the rest (exchange, core) measured at ~0.5 ms (make bench)

FRAME = '''
import sys
import openseespy.opensees as ops
sys.path.insert(0, {examples!r})
from frame3_nodes import rc_sections
S, B, H, L = {stories}, {bays}, 3.5, 6.0
ops.wipe(); ops.model("basic", "-ndm", 2, "-ndf", 3)
for j in range(B + 1):
    ops.node(j + 1, j * L, 0.0); ops.fix(j + 1, 1, 1, 1)
for f in range(1, S + 1):
    for j in range(B + 1):
        ops.node(100 * f + j + 1, j * L, f * H)
        if j:
            ops.equalDOF(100 * f + 1, 100 * f + j + 1, 1)
    ops.mass(100 * f + 1, 60000.0 * B, 0.0, 0.0)
rc_sections()
ops.beamIntegration("Lobatto", 1, 1, 5); ops.beamIntegration("Lobatto", 2, 2, 5)
ops.geomTransf("Linear", 1)
t = 1000
for f in range(1, S + 1):
    for j in range(B + 1):
        t += 1; ops.element("forceBeamColumn", t, (100 * (f - 1) + j + 1) if f > 1 else j + 1,
                            100 * f + j + 1, 1, 1)
    for j in range(B):
        t += 1; ops.element("forceBeamColumn", t, 100 * f + j + 1, 100 * f + j + 2, 1, 2)
ops.rayleigh(0.3, 0.0, 0.0, 0.0)
'''


def _stats_ms(t: np.ndarray) -> dict:
    return {"p50_ms": float(np.percentile(t, 50) * 1e3), "p99_ms": float(np.percentile(t, 99)
            * 1e3), "max_ms": float(t.max() * 1e3), "steps": int(t.size)}


def frame_example(seconds: float) -> dict:
    """The example's nonlinear frame through the step core: OpenSees's part and the step."""
    from rths.ideal_sites import ideal_loop
    from rths_core.config import load_config
    from rths_core.ground.named import elcentro
    from rths_master.core import StepCore

    cfg = load_config(ROOT / "examples" / "opensees" / "frame3_nonlinear.toml")
    dt = cfg.run.dt_s
    gm = elcentro()
    t = np.arange(0.0, seconds, dt)
    ag = np.interp(t, np.arange(len(gm.accel_mps2)) * gm.dt_s, gm.accel_mps2)
    core = StepCore(cfg, ag, np.zeros_like(ag), force_correction=False)
    loops = [ideal_loop(cfg.sites[n], dt) for n in cfg.site_names()]
    eng = core.numerical
    compute = eng.compute
    t_os = np.zeros(core.n_steps)
    t_step = np.zeros(core.n_steps)

    def timed(x, out, _k=[0]):  # noqa: B006 - the step counter of this run
        t0 = time.perf_counter()
        r = compute(x, out)
        t_os[_k[0]] = time.perf_counter() - t0
        _k[0] += 1
        return r

    eng.compute = timed
    for k in range(core.n_steps):
        t0 = time.perf_counter()
        core.predict()
        for lp, tg in zip(loops, core.targets, strict=True):
            lp.step(*tg)
        core.correct([lp.out for lp in loops])
        t_step[k] = time.perf_counter() - t0
    eng.compute = compute
    return {"model": "examples/opensees/frame3_nonlinear.toml (8 force-based fiber elements, "
                     "3 DOFs)", "opensees": _stats_ms(t_os), "step": _stats_ms(t_step),
            "peak_drift_m": float(np.max(np.abs(core.rec.x[:, 0])))}


def frame_size(stories: int, bays: int, steps: int) -> dict:
    """p50 / p99 of the OpenSees part for a generated S x B frame under a yielding drift."""
    from rths_core.config import ModelConfig, OpenSeesConfig
    from rths_core.opensees_model import load_opensees

    with tempfile.TemporaryDirectory() as d:
        script = Path(d) / "frame.py"
        script.write_text(FRAME.format(stories=stories, bays=bays,
                                        examples=str(ROOT / "examples" / "opensees")))
        dofs = [[100 * f + 1, 1] for f in range(1, stories + 1)]
        model = ModelConfig(kind="opensees",
                            opensees=OpenSeesConfig(script=str(script), dofs=dofs))
        eng = load_opensees(model).restoring
        shape = np.arange(1, stories + 1) / stories
        r = np.zeros(stories)
        t = np.zeros(steps)
        for k in range(steps):
            x = 0.012 * stories * shape * np.sin(2 * np.pi * k / 500) * min(1.0, k / 500)
            t0 = time.perf_counter()
            eng.compute(x, r)
            t[k] = time.perf_counter() - t0
    n_el = stories * (2 * bays + 1)
    return {"stories": stories, "bays": bays, "elements": n_el, **_stats_ms(t),
            "holds_500hz": bool(np.percentile(t, 99) * 1e3 <= BUDGET_MS)}


def opensees_cost(quick: bool = False) -> dict:
    ex = frame_example(1.5 if quick else 4.0)
    sizes = [(1, 1), (3, 1), (3, 2), (6, 2)] if quick else [(1, 1), (2, 1), (3, 1), (3, 2),
                                                            (4, 2), (6, 2), (8, 3)]
    rows = [frame_size(s, b, 400 if quick else 1500) for s, b in sizes]
    held = [r for r in rows if r["holds_500hz"]]
    return {"example": ex, "sizes": rows, "budget_ms": BUDGET_MS,
            "largest_at_500hz": max(held, key=lambda r: r["elements"]) if held else None,
            "note": "measured on a shared, loaded 2-core VM"}


def print_table(r: dict, console=None) -> None:
    from rich.console import Console
    from rich.table import Table

    c = console or Console()
    e = r["example"]
    c.print(f"OpenSees step (frame3_nonlinear, beyond yield, peak drift "
            f"{e['peak_drift_m'] * 1e3:.1f} mm): OpenSees p50 {e['opensees']['p50_ms']:.2f} ms, "
            f"p99 {e['opensees']['p99_ms']:.2f} ms; whole step p50 {e['step']['p50_ms']:.2f} ms,"
            f" p99 {e['step']['p99_ms']:.2f} ms")
    t = Table(title=f"OpenSees part per step by frame size (500 Hz: p99 <= {r['budget_ms']} ms)")
    for col in ("stories x bays", "elements", "p50 [ms]", "p99 [ms]", "500 Hz"):
        t.add_column(col, justify="right")
    for row in r["sizes"]:
        t.add_row(f"{row['stories']} x {row['bays']}", str(row["elements"]),
                  f"{row['p50_ms']:.2f}", f"{row['p99_ms']:.2f}",
                  "yes" if row["holds_500hz"] else "no")
    c.print(t)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench.opensees_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    r = opensees_cost(args.quick)
    if args.out:
        args.out.write_text(json.dumps(r, indent=2))
    print_table(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
