"""``rths.sweep(spec)``: a parameter study, every case one deterministic in-process run, on
Dask; rows into a Parquet table (and a CSV copy) as they arrive, figures beside it.

Each case is resolved here first (its config validated: a bad value stops the sweep before
anything runs, naming the case), then keyed by the hash of what decides its row. A rerun in
the same folder runs only the cases without a row (and those whose row is an error).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rths.sweep_engine import SweepInterrupted, case_hash, execute
from rths.sweep_spec import SpecError, SweepSpec, expand, load_spec, parse_spec
from rths.sweep_table import ResultTable


@dataclass
class SweepResult:
    folder: Path
    table: Path
    csv: Path
    cases: int
    ran: int  # cases run this time (the others had their row already)
    failed: int
    figures: list[Path] = field(default_factory=list)
    dashboard: str = ""
    rows: Any = None  # the whole table (pyarrow.Table)


def _fail(case: dict, exc: Exception) -> SpecError:
    params = ", ".join(f"{k}={v!r}" for k, v in case["params"].items())
    return SpecError(f"case {case['index']} ({params}): {exc}")


def _config_payloads(spec: SweepSpec, root: Path, cases: list[dict]) -> None:
    from rths.benchmark import plant_overrides
    from rths_core.config import ConfigError, load_config

    base = None
    if spec.sweep.base:
        base = Path(spec.sweep.base)
        base = base if base.is_absolute() else root / base
        if not base.is_file():
            raise SpecError(f"[sweep] base: {base} is not a file")
    plants = {}
    if spec.plants is not None:
        from plant_emulators.vrths_plant import VrthsPlantParams, perturbed_plants

        drawn = perturbed_plants(spec.plants.n, seed=spec.plants.seed if spec.plants.seed
                                 is not None else spec.sweep.seed)
        plants = {0: VrthsPlantParams(), **{i + 1: p for i, p in enumerate(drawn)}}
    for c in cases:
        sets = [*spec.sweep.set, *c["sets"]]
        if "plant" in c["params"]:
            sets += plant_overrides(plants[c["params"]["plant"]])
        try:
            cfg = load_config(base, sets)
        except ConfigError as exc:
            raise _fail(c, exc) from None
        c["payload"] = {"runner": spec.sweep.runner, "config": cfg.model_dump(mode="json")}


def _vrths_payloads(spec: SweepSpec, cases: list[dict], log) -> None:
    from rths import vrths_model

    try:
        data = str(vrths_model.data_dir(spec.vrths.data or None))
    except (ValueError, FileNotFoundError) as exc:
        raise SpecError(f"[vrths] data: {exc}") from None
    configs = ""
    if spec.vrths.runtime:
        configs = spec.vrths.configs or str(Path(__file__).resolve().parent.parent
                                            / "examples" / "benchmarks" / "vrths")
    coeffs: tuple[float, ...] = ()
    for c in cases:
        p = c["params"]
        ctrl, case = p.get("controller", "sample"), p.get("case", 1)
        if ctrl not in vrths_model.CONTROLLERS or case not in vrths_model.CASES:
            raise _fail(c, ValueError(f"controller one of {vrths_model.CONTROLLERS}, case one of "
                                      f"{vrths_model.CASES}"))
        if ctrl == "model_ff" and not coeffs:
            from rths.benchmark import model_ff_coeffs

            coeffs = model_ff_coeffs(log)
        c["payload"] = {"controller": ctrl, "case": case, "plant": p.get("plant", 0),
                        "seed": p.get("run.seed", spec.sweep.seed), "data": data,
                        "configs": configs,
                        "model_coeffs": list(coeffs) if ctrl == "model_ff" else []}


def resolve(spec: SweepSpec, root: Path, log=None) -> list[dict]:
    """Every case of ``spec`` with its payload and ``case_hash`` (configs validated)."""
    cases = expand(spec)
    if spec.sweep.runner == "vrths":
        _vrths_payloads(spec, cases, log)
    else:
        _config_payloads(spec, root, cases)
    seen: dict[str, int] = {}
    for c in cases:
        c["case_hash"] = h = case_hash(spec.sweep.runner, c["payload"])
        if h in seen:
            raise SpecError(f"cases {seen[h]} and {c['index']} are the same run "
                            f"({c['params']}): an axis repeats a value")
        seen[h] = c["index"]
    return cases


def case_fn(runner: str):
    """The worker function of a runner: payload -> the row's outputs."""
    if runner == "vrths":
        from rths.benchmark import plant_row

        return plant_row
    from rths.sweep_case import config_row

    return config_row


def sweep(spec: SweepSpec | dict | str | Path, *, root: str | Path | None = None,
          scheduler: str | None = None, workers: int | None = None,
          out: str | Path | None = None, fresh: bool = False, figures: bool = True,
          bar: bool = True, log: Callable[[str], None] | None = None,
          on_row: Callable[[dict, int, int], None] | None = None) -> SweepResult:
    """Run a sweep: ``spec`` a ``SweepSpec``, its dict or a TOML/JSON path (``root``: where
    its relative paths start; a path's folder by default). ``scheduler``/``workers``/``out``
    override the spec's; ``fresh`` forgets earlier rows; ``on_row(row, done, total)`` is
    called as each row arrives. Ctrl-C raises ``SweepInterrupted``
    after writing the rows so far (rerun to finish)."""
    log = log or (lambda m: print(m, file=sys.stderr, flush=True))
    if isinstance(spec, str | Path):
        spec, spec_root = load_spec(spec)
        root = root or spec_root
    elif isinstance(spec, dict):
        spec = parse_spec(spec)
    root = Path(root or ".").resolve()
    s = spec.sweep
    if out is not None:
        folder = Path(out).resolve()
    elif s.out:
        folder = Path(s.out) if Path(s.out).is_absolute() else root / s.out
    else:
        folder = Path.cwd() / "runs" / "sweeps" / s.name
    cases = resolve(spec, root, log)
    table = ResultTable(folder)
    if fresh:
        table.clear()
    done = table.done()
    todo = [c for c in cases if c["case_hash"] not in done]
    log(f"sweep {s.name}: {len(cases)} cases, {len(cases) - len(todo)} with a row already, "
        f"{len(todo)} to run -> {folder}")
    run = execute(todo, case_fn(s.runner), scheduler=scheduler if scheduler is not None
                  else s.scheduler, workers=workers if workers is not None else s.workers,
                  retries=s.retries, table=table, bar=bar, title=s.name, log=log,
                  on_row=on_row)
    rows = table.compact()
    hashes = {c["case_hash"] for c in cases}
    failed = sum(h in hashes and s == "error" for h, s in zip(
        rows.column("case_hash").to_pylist(), rows.column("status").to_pylist(), strict=True))
    res = SweepResult(folder, table.path, table.csv, len(cases), len(todo), failed,
                      dashboard=run.dashboard, rows=rows)
    if figures and rows.num_rows:
        from rths.sweep_plots import report

        res.figures = report(rows, folder)
    return res


__all__ = ["SweepInterrupted", "SweepResult", "SpecError", "sweep"]
