"""Measured accuracy of the MDOF integrators (the table in docs/integrators.md).

    python -m bench.integrator_order

3-story shear building (1.6e5 kg floors, story k 25, 20, 15 MN/m, Rayleigh 5 % at modes 1, 2),
R = K x at the targets, against the exact first-order-hold solution (matrix exponential).
Relative error = ||x - x_exact|| / ||x_exact|| over the run; order = slope of log error vs
log dt over dt = 4, 2, 1, 0.5 ms.
"""

from __future__ import annotations

import math

import numpy as np

from rths_core.ground.named import elcentro
from rths_core.numerics.linear_response import exact_response, integrate_response
from rths_core.numerics.structure import RayleighDamping, shear_building

KINDS = ("chen-ricles", "newmark-explicit", "newmark-implicit")
DTS = (0.004, 0.002, 0.001, 0.0005)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def main() -> None:
    s = shear_building([1.6e5] * 3, [25e6, 20e6, 15e6], RayleighDamping((0.05, 0.05)))
    x_static = np.linalg.solve(s.K, np.full(3, 1e5))
    gm = elcentro()
    cases = {
        "smooth from rest, x": (lambda t: 2.0 * np.sin(math.pi * 1.5 * t) ** 2, None, "x", 4.0),
        "smooth from rest, v": (lambda t: 2.0 * np.sin(math.pi * 1.5 * t) ** 2, None, "v", 4.0),
        "free vibration from static deflection, x": (np.zeros_like, x_static, "x", 4.0),
        "El Centro x 0.2, x": (
            lambda t: 0.2 * np.interp(t, np.arange(gm.n) * gm.dt_s, gm.accel_mps2, right=0.0),
            None, "x", gm.duration_s + 5.0),
    }
    print("| case | integrator | " + " | ".join(f"err @ {dt * 1e3:g} ms" for dt in DTS)
          + " | order |")
    print("|---|---|" + "---|" * (len(DTS) + 1))
    for name, (ag_of_t, x0, what, t_end) in cases.items():
        for kind in KINDS:
            errs = []
            for dt in DTS:
                t = np.arange(int(round(t_end / dt)) + 1) * dt
                ag = ag_of_t(t)
                xe, ve = exact_response(s, dt, ag, x0)
                out = integrate_response(kind, s, dt, ag, x0)
                errs.append(rel(out[what], xe if what == "x" else ve))
            order = float(np.polyfit(np.log(DTS), np.log(errs), 1)[0])
            print(f"| {name} | {kind} | " + " | ".join(f"{e:.2e}" for e in errs)
                  + f" | {order:.2f} |")


if __name__ == "__main__":
    main()
