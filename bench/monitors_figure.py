"""docs/monitors.png: the actuator's integrity monitors over time on the paper's test (El
Centro x 0.2, AMD on), in-process with the real slave loops (PID + TSC against the emulated
plants), compensated (TSC + HPF force correction: the demo) against uncompensated (TSC and
force correction off: the paper's negative-damping case).

    RTHS_RECORDS=<ground motions> .venv/bin/python -m bench.monitors_figure [--out PNG]
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {"compensated (TSC + HPF correction)": (),
         "uncompensated (TSC and correction off)": ("sites.actuator.controller.compensator.order=0",
                                                    'force_correction.kind="none"')}


def history(sets: tuple[str, ...], every: int = 25) -> tuple[dict, dict]:
    """The actuator's monitors every ``every`` steps, and the verdict at the end."""
    from rths_core.config import load_config
    from rths_master.core import StepCore
    from rths_master.ground import prepare_ground
    from rths_slave.site_loops import make_loop

    cfg = load_config(ROOT / "examples/paper/elcentro20_amd.toml", list(sets))
    ag, zg = prepare_ground(cfg)
    core = StepCore(cfg, ag, zg)
    loops = [make_loop(cfg, n) for n in cfg.site_names()]
    outs = [lp.out for lp in loops]
    mon = core.monitors
    act = mon.sites[core.names.index("actuator")]
    h: dict[str, list[float]] = {"t": [], "ti": [], "e": [], "delay": [], "drift": []}
    for _ in range(core.n_steps):
        k = core.predict()
        for lp, t in zip(loops, core.targets, strict=True):
            lp.step(t[0], t[1], t[2], t[3])
        core.correct(outs)
        if core.check() is not None:
            break
        if k % every == 0:
            h["t"].append(k * core.dt)
            h["ti"].append(act.ti * 1e6)
            h["e"].append(100 * act.energy_ratio(mon.e_in_max))
            h["delay"].append(act.delay_s * 1e3)
            h["drift"].append(float(core.x[0]) * 1e3)
    return h, mon.verdict()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "monitors.png")
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rths_core.acceptance import AcceptanceConfig

    acc = AcceptanceConfig()
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for name, sets in CASES.items():
        h, v = history(sets)
        lab = f"{name}: {v['verdict'].upper()}"
        print(lab, "—", v["reason"])
        for ax, key in zip(axes, ("drift", "ti", "e", "delay"), strict=True):
            ax.plot(h["t"], h[key], label=lab, lw=1.0)
    for ax, cr, scale in ((axes[2], acc.energy_error, 100), (axes[3], acc.delay, 1e3)):
        for lim, style in ((cr.warn, ":"), (cr.fail, "--")):
            ax.axhline(scale * lim, color="#cf222e", ls=style, lw=0.8)
    axes[0].set_ylabel("floor drift\n[mm]")
    axes[1].set_ylabel("tracking indicator\n[mm²]")
    axes[2].set_ylabel("energy error\n[% of input]")
    axes[3].set_ylabel("delay (1 s window)\n[ms]")
    axes[3].set_xlabel("t [s] (5 s lead-in)")
    axes[2].set_ylim(-50, 400)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("The paper's test (El Centro x 0.2, AMD on): the actuator's integrity "
                 "monitors\nthresholds: warn dotted, fail dashed", fontsize=11)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
