"""A sweep's spec (``rths sweep SPEC.toml``): a base config and the axes that vary it, validated
by pydantic, expanded into cases.

    [sweep]                       # name, runner, base config, engine, output folder
    name = "ida"
    runner = "simulate"           # simulate (ideal sites) | inprocess (real slave loops) | vrths
    base = "../examples/paper/elcentro20_amd.toml"   # relative to the spec; unset: defaults
    set = ["run.tail_s=1.0"]      # --set overrides of every case
    seeds = 3                     # run.seed = seed, seed + 1, ...: an axis of its own
    workers = 2                   # local processes (0: the machine's cores)
    scheduler = ""                # tcp://HOST:8786: a running Dask scheduler instead

    [[axes]]                      # a grid: the product of every axis, the first outermost
    key = "ground_motion.scale"   # any --set path (runner vrths: controller, case)
    values = [0.1, 0.2, 0.4]      # a list, or start/stop/num (log = true: geometric)

    [sample]                      # random or Latin-hypercube points (scipy.stats.qmc) x grid
    method = "lhs"
    n = 16
    ranges = { "amd_control.gain_n_s_per_m" = [5e4, 2e5] }

    [plants]                      # perturbed plants x grid: the vRTHS benchmark's distributions
    generator = "vrths"
    n = 20                        # perturbed beside the nominal one (plant 0)

Each case is a dict: ``index``, ``params`` (the axes' values: its row's leading columns),
``sets`` (the overrides, in order) and, once resolved (``rths.sweep_api``), the runner's
payload and the ``case_hash`` that keys its row.
"""

from __future__ import annotations

import itertools
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

RUNNERS = ("simulate", "inprocess", "vrths")
VRTHS_KEYS = ("controller", "case")  # the vrths runner's axes (plants: [plants])


class SpecError(ValueError):
    """A spec that cannot run: the message names the file and the key."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class SweepSection(_Frozen):
    name: str = Field("sweep", min_length=1, description="the sweep's name (its folder)")
    runner: Literal["simulate", "inprocess", "vrths"] = Field(
        "simulate", description="simulate: rths.simulate (ideal sites); inprocess: the real "
        "slave loops in this process; vrths: the vRTHS benchmark's pure-numerics loop")
    base: str | None = Field(None, description="base config (TOML/JSON), relative to the spec")
    set: list[str] = Field(default_factory=list, description="overrides of every case")
    seeds: int = Field(0, ge=0, description="an axis run.seed = seed .. seed + seeds - 1")
    seed: int = Field(0, description="first run.seed of the seeds axis, the samples' seed")
    workers: int = Field(0, ge=0, description="local worker processes; 0: the machine's cores")
    scheduler: str = Field("", description="tcp://HOST:8786 of a running Dask scheduler")
    out: str = Field("", description="output folder (relative to the spec); "
                                     "default runs/sweeps/<name>")
    retries: int = Field(2, ge=0, description="re-runs of a case whose worker died")


class Axis(_Frozen):
    key: str = Field(min_length=1)
    values: list[Any] | None = None
    start: float | None = None
    stop: float | None = None
    num: int | None = Field(None, ge=1)
    log: bool = False

    @model_validator(mode="after")
    def _one_form(self) -> Axis:
        span = (self.start, self.stop, self.num)
        if self.values is not None:
            if any(v is not None for v in span):
                raise ValueError(f"axis {self.key}: values, or start/stop/num, not both")
            if not self.values:
                raise ValueError(f"axis {self.key}: values is empty")
        elif any(v is None for v in span):
            raise ValueError(f"axis {self.key}: give values = [...] or start, stop and num")
        elif self.log and (self.start <= 0 or self.stop <= 0):
            raise ValueError(f"axis {self.key}: log needs start and stop > 0")
        return self

    def points(self) -> list[Any]:
        if self.values is not None:
            return list(self.values)
        f = np.geomspace if self.log else np.linspace
        return [float(f"{v:.12g}") for v in f(self.start, self.stop, self.num)]  # 0.15, not
        # 0.15000000000000002: the values are the row's columns and the case's hash


class SampleSection(_Frozen):
    method: Literal["random", "lhs"] = "lhs"
    n: int = Field(ge=1)
    seed: int | None = Field(None, description="default: [sweep] seed")
    ranges: dict[str, tuple[float, float]] = Field(min_length=1)
    log: list[str] = Field(default_factory=list, description="keys sampled log-uniformly")

    @model_validator(mode="after")
    def _ranges(self) -> SampleSection:
        for k, (lo, hi) in self.ranges.items():
            if not lo < hi:
                raise ValueError(f"sample range {k}: low < high needed, got [{lo}, {hi}]")
            if k in self.log and lo <= 0:
                raise ValueError(f"sample range {k}: log needs low > 0")
        bad = [k for k in self.log if k not in self.ranges]
        if bad:
            raise ValueError(f"sample log: {bad} not in ranges")
        return self

    def points(self, seed: int) -> list[dict[str, float]]:
        """n points in the box (uniform, or log-uniform for ``log`` keys)."""
        keys = list(self.ranges)
        s = self.seed if self.seed is not None else seed
        if self.method == "lhs":
            from scipy.stats import qmc

            u = qmc.LatinHypercube(d=len(keys), seed=s).random(self.n)
        else:
            u = np.random.default_rng(s).random((self.n, len(keys)))
        out = []
        for row in u:
            p = {}
            for k, x in zip(keys, row, strict=True):
                lo, hi = self.ranges[k]
                p[k] = (float(math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))))
                        if k in self.log else float(lo + x * (hi - lo)))
            out.append(p)
        return out


class PlantsSection(_Frozen):
    generator: Literal["vrths"] = Field(
        "vrths", description="vrths: the benchmark's perturbed actuator + specimen "
        "(plant_emulators.vrths_plant.perturbed_plants)")
    n: int = Field(20, ge=0, description="perturbed plants beside the nominal one")
    seed: int | None = Field(None, description="the draws' seed; default: [sweep] seed "
                                               "(runner vrths: seed + case, as the benchmark)")
    nominal: bool = Field(True, description="include the nominal plant (plant 0)")

    def indices(self) -> list[int]:
        return ([0] if self.nominal else []) + list(range(1, self.n + 1))


class VrthsSection(_Frozen):
    data: str = Field("", description="folder of the benchmark's .mat files (or $RTHS_VRTHS)")
    runtime: bool = Field(False, description="each plant through the case's config, the step "
                                             "core and the servo loop (rths benchmark --runtime)")
    configs: str = Field("", description="with runtime: folder of case1.toml .. case4.toml")


class SweepSpec(_Frozen):
    sweep: SweepSection = Field(default_factory=SweepSection)
    axes: list[Axis] = Field(default_factory=list)
    sample: SampleSection | None = None
    plants: PlantsSection | None = None
    vrths: VrthsSection = Field(default_factory=VrthsSection)

    @model_validator(mode="after")
    def _keys(self) -> SweepSpec:
        keys = [a.key for a in self.axes] + list(self.sample.ranges if self.sample else [])
        if self.sweep.seeds:
            keys.append("run.seed")
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise ValueError(f"a key varied twice: {', '.join(dup)}")
        if self.sweep.runner == "vrths":
            bad = [k for k in keys if k not in VRTHS_KEYS and k != "run.seed"]
            if bad:
                raise ValueError(f"runner vrths varies {', '.join(VRTHS_KEYS)} (and plants); "
                                 f"not {', '.join(bad)}")
        return self


def _format(err: ValidationError, source: str) -> str:
    lines = [f"{source}: invalid sweep spec"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        lines.append(f"  {loc}: {msg}" if loc else f"  {msg}")
    return "\n".join(lines)


def parse_spec(data: dict[str, Any], source: str = "<spec>") -> SweepSpec:
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(_format(exc, source)) from None


def load_spec(path: str | Path) -> tuple[SweepSpec, Path]:
    """(spec, the folder its relative paths start from) of a TOML/JSON file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise SpecError(f"{p}: cannot read the sweep spec: {exc.strerror}") from None
    try:
        data = json.loads(raw) if p.suffix == ".json" else tomllib.loads(raw.decode())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        kind = 'JSON' if p.suffix == '.json' else 'TOML'
        raise SpecError(f"{p}: not valid {kind}: {exc}") from None
    return parse_spec(data, str(p)), p.resolve().parent


def set_item(key: str, value: Any) -> str:
    """A ``--set`` item for ``value`` (TOML-encoded: numbers, strings, booleans, arrays)."""
    return f"{key}={json.dumps(value)}"


def expand(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every case of ``spec``: the grid (axes, then the seeds axis) x the sample points x the
    plants, in that order (the last varies fastest)."""
    s = spec.sweep
    axes = [(a.key, a.points()) for a in spec.axes]
    if s.seeds:
        axes.append(("run.seed", list(range(s.seed, s.seed + s.seeds))))
    grid = [dict(zip([k for k, _ in axes], combo, strict=True))
            for combo in itertools.product(*(v for _, v in axes))]
    samples = spec.sample.points(s.seed) if spec.sample else [{}]
    plants: list[int | None] = spec.plants.indices() if spec.plants else [None]
    cases = []
    for g, smp, plant in itertools.product(grid, samples, plants):
        params = {**g, **smp}
        if plant is not None:
            params["plant"] = plant
        cases.append({"index": len(cases), "params": params,
                      "sets": [set_item(k, v) for k, v in {**g, **smp}.items()]})
    return cases
