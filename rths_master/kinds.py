"""The master's site-kind registry: per kind its setup (``rths_master.setup``), its own
safety checks (``StepCore.check`` calls them per site) and its summary sections. Adding a
kind means one entry here, its setup class and its spec in ``rths_core.site_kinds``; no
other master module switches on a site's kind."""

from __future__ import annotations

import numpy as np

from protocol.messages import (
    FEEDBACK_VALUES,
    FLAG_ACCEL,
    FLAG_FORCE,
    FLAG_JUMP,
    FLAG_LIMIT_SWITCH,
    FLAG_REFUSED,
    FLAG_STOPPER,
    FLAG_STROKE,
    FLAG_VELOCITY,
    FLAGS_LIMIT,
)
from rths_core.site_kinds import spec
from rths_master.setup import ActuatorSetup, PartitionSetup, TableSetup

# limit flags that always stop the test (the AMD limit sensor / stopper: per config)
ABORT_FLAGS = FLAGS_LIMIT & ~(FLAG_LIMIT_SWITCH | FLAG_STOPPER)
AMD_LIMIT_FLAGS = FLAG_LIMIT_SWITCH | FLAG_STOPPER
_DISP = FEEDBACK_VALUES.index("disp_m")
_STROKE = FEEDBACK_VALUES.index("amd_stroke_m")
_FLAG_NAMES = ((FLAG_STROKE, "stroke"), (FLAG_REFUSED, "target refused"),
               (FLAG_VELOCITY, "velocity"), (FLAG_JUMP, "per-step jump"),
               (FLAG_ACCEL, "acceleration"), (FLAG_FORCE, "force"))


def limit_names(flags: int) -> str:
    """The limits a feedback's flags name, e.g. 'target refused, velocity'."""
    return ", ".join(n for f, n in _FLAG_NAMES if flags & f)


def abs_peak(a: np.ndarray) -> float:
    return float(np.abs(a).max()) if a.size else 0.0


class MasterKind:
    """A site kind on the master. ``peak_key``: the summary's peak over this kind's sites of
    feedback field ``peak_field``."""

    name = ""
    peak_key = ""
    peak_field = ""
    link_input = 0  # the target value a delayed feedback's force is compensated over
    has_amd = False  # an AMD on the site: its stroke against the limit sensor and stoppers

    def make_setup(self, name: str, site, cfg, *, force_correction: bool = True):
        raise NotImplementedError

    def check(self, core, i: int, fl: int) -> str | None:
        """Why site ``i`` (flags ``fl`` of its latest feedback) stops the test, or None."""
        return at_limits(core.setups[i].name, fl, core.k)

    def limit_trips(self, name: str, site, fl: np.ndarray, rec, n: int, dt: float) -> list:
        """This kind's own entries of the summary's ``limit_trips`` (steps 1..n-1)."""
        return []

    def link_stiffness(self, site) -> tuple[float, float]:
        """The delayed-feedback compensator's start: (stiffness k0 [force per input unit],
        the smallest input change a stiffness is estimated over)."""
        return 1.0, 1e-3  # the AMD's force per command


def at_limits(name: str, fl: int, seq: int) -> str | None:
    """The stop reason for a site's limit flags that always stop the test (None: none)."""
    return f"{name} at its limits ({limit_names(fl)}) at step {seq}" if fl & ABORT_FLAGS else None


class ActuatorKind(MasterKind):
    """A specimen on a story: a target beyond the actuator's stroke is an unstable test."""

    name = "actuator"
    peak_key = "peak_specimen_force_n"
    peak_field = "force_n"
    link_input = 0  # the specimen deformation

    def link_stiffness(self, site) -> tuple[float, float]:
        return site.specimen.k0_n_per_m, 1e-7  # the specimen's initial stiffness [N/m]

    def make_setup(self, name: str, site, cfg, *, force_correction: bool = True):
        part = cfg.model.partitions.get(name)
        if part is not None:  # the specimen is a partition of the model: it acts along b
            from rths_core.structure_model import build_structure, site_action_vector
            b = site_action_vector(build_structure(cfg.model), part)
            return PartitionSetup(name, site, cfg.force_correction, cfg.run.dt_s, b,
                                  force_correction=force_correction)
        return ActuatorSetup(name, site, cfg.force_correction, cfg.run.dt_s,
                             force_correction=force_correction)

    def check(self, core, i: int, fl: int) -> str | None:
        setup = core.setups[i]
        seq = core.k
        d = core.targets[i][0]
        stroke = setup.stroke_m
        if not fl & ABORT_FLAGS and abs(d) > stroke:
            fl |= FLAG_STROKE  # the target alone is beyond the stroke: unstable test
        if fl & ABORT_FLAGS and fl & FLAG_STROKE and not fl & FLAG_REFUSED:
            y = float(core.last[i][_DISP])
            if abs(y) >= stroke and abs(y) > abs(d):  # the reading, not the target
                return (f"{setup.name}: measured deformation {y * 1e3:+.1f} mm at the actuator "
                        f"stroke ({stroke * 1e3:.0f} mm; target {d * 1e3:+.1f} mm) at step "
                        f"{seq}")
            return (f"{setup.name}: specimen deformation {d * 1e3:+.1f} mm (story drift "
                    f"{d / setup.s_d * 1e3:+.1f} mm) at what the actuator stroke allows "
                    f"({stroke * 1e3:.0f} mm) at step {seq}: unstable test stopped")
        return at_limits(setup.name, fl, seq)


class TableKind(MasterKind):
    """A table reproducing a floor, an AMD on it: its limit sensor / stopper is recorded and
    stops the test only with ``amd_control.abort_on_limit_sensor``."""

    name = "table"
    peak_key = "peak_amd_stroke_m"
    peak_field = "amd_stroke_m"
    link_input = 3  # the commanded AMD force
    has_amd = True

    def make_setup(self, name: str, site, cfg, *, force_correction: bool = True):
        return TableSetup(name, site, cfg.amd_control)

    def check(self, core, i: int, fl: int) -> str | None:
        why = at_limits(core.setups[i].name, fl, core.k)
        if why is not None or not fl & AMD_LIMIT_FLAGS:
            return why
        if core.amd_limit_tripped_step is None:
            core.amd_limit_tripped_step = core.k
        if core.abort_on_limit:
            return (f"AMD limit sensor of {core.setups[i].name} tripped (stroke "
                    f"{core.last[i][_STROKE]:+.3f} m) at step {core.k}")
        return None

    def limit_trips(self, name: str, site, fl: np.ndarray, rec, n: int, dt: float) -> list:
        hit = np.flatnonzero(fl & AMD_LIMIT_FLAGS)
        if not hit.size:
            return []
        amd = site.amd
        k = int(hit[0]) + 1
        peak = abs_peak(rec.fb(name, "amd_stroke_m")[1:n])
        what = "stopper" if (fl & FLAG_STOPPER).any() else "limit sensor"
        return [{"site": name, "what": f"AMD {what}", "step": k, "t_s": k * dt,
                 "peak_stroke_m": peak, "text": (
                     f"AMD limit sensor of {name} tripped at step {k} (t = {k * dt:.3f} s, "
                     f"stroke {peak * 1e3:.1f} mm > {amd.limit_sensor_m * 1e3:.0f} mm"
                     + (f", on the {amd.stopper_m * 1e3:.0f} mm stoppers"
                        if what == "stopper" else "") + ")")}]


KINDS: dict[str, MasterKind] = {k.name: k for k in (ActuatorKind(), TableKind())}



def kind_of(site) -> MasterKind:
    """The master's entry for a site config's kind; an unknown kind is an error."""
    spec(site.kind)  # a kind the config does not know fails with the known ones
    try:
        return KINDS[site.kind]
    except KeyError:
        raise ValueError(f"site kind {site.kind!r} has no master entry "
                         f"(known: {', '.join(KINDS)})") from None


def make_setup(name: str, site, cfg, *, force_correction: bool = True):
    """The setup of site ``name`` (its kind's)."""
    return kind_of(site).make_setup(name, site, cfg, force_correction=force_correction)
