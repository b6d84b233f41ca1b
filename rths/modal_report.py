"""``rths modal CONFIG``: periods, frequencies, damping ratios, effective masses, mode shapes."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the parser is built on every `rths` call: heavy imports stay lazy
    from rich.table import Table

    from rths_core.config import ModelConfig


def modal_table(model: ModelConfig, base_dir: str | None = None) -> tuple[Table, dict[str, Any]]:
    """A rich Table and a JSON-ready dict of the modes of ``model``.

    A relative ``matrices_file`` is looked up in ``base_dir`` (the config file's folder).
    """
    from rich.markup import escape
    from rich.table import Table

    from rths_core.config import ConfigError
    from rths_core.numerics.structure import StructureError, modal
    from rths_core.structure_model import build_structure

    try:
        md = modal(build_structure(model, base_dir))
    except StructureError as exc:
        raise ConfigError(f"model: {exc}") from None
    n = md.omega_rad_s.size
    data = {
        "kind": model.kind,
        "n_dof": n,
        "integrator": model.integrator,
        "period_s": md.period_s.tolist(),
        "freq_hz": md.freq_hz.tolist(),
        "omega_rad_s": md.omega_rad_s.tolist(),
        "damping_ratio": md.damping_ratio.tolist(),
        "participation": md.participation.tolist(),
        "effective_mass_ratio": md.effective_mass_ratio.tolist(),
        "shapes_mass_normalised": md.shapes.T.tolist(),  # one row per mode
    }
    t = Table(title=f"modes of the {model.kind} model ({n} DOF)")
    for col in ("mode", "T [s]", "f [Hz]", "ζ [%]", "eff. mass [%]", "shape (max = 1)"):
        t.add_column(escape(col), justify="right")  # "[s]" would be a style tag
    for i in range(n):
        phi = md.shapes[:, i] / md.shapes[:, i].max()
        t.add_row(str(i + 1), f"{md.period_s[i]:.4f}", f"{md.freq_hz[i]:.3f}",
                  f"{100 * md.damping_ratio[i]:.2f}", f"{100 * md.effective_mass_ratio[i]:.1f}",
                  " ".join(f"{p:+.3f}" for p in phi))
    return t, data


def cmd_modal(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from rich.console import Console

    from rths_core.config import load_config

    model = load_config(args.config, list(args.sets)).model
    table, data = modal_table(model)
    Console().print(table)
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=2))
    return 0


def add_modal_parser(sub: Any) -> None:
    p = sub.add_parser("modal", help="periods, mode shapes and damping ratios of the model")
    p.add_argument("config", nargs="?", help="TOML/JSON config (default: built-in defaults)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set model.damping.ratios=[0.02,0.02]")
    p.add_argument("--json", metavar="F", help="also write the modes as JSON to F")
    p.set_defaults(fn=cmd_modal)
