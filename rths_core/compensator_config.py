"""A slave controller's reference compensator: one frozen model per kind, each with its own
fields only (``PidConfig.compensator``, a union discriminated by ``kind``), and the map from
the legacy flat form (``tsc_order``, ``tsc_tau_s``, ``ats_*``, ``lead_*``, ``model_coeffs``
beside ``compensator = "ats"`` in the controller) onto it.

The numerics are ``rths_core.numerics.control.Tracker`` and ``...numerics.compensation``.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class _Compensator(BaseModel):
    # frozen and finite like every config model (rths_core.config._Frozen)
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
    LEGACY: ClassVar[dict[str, str]] = {}  # flat key of the legacy controller -> this field


class TscCompensator(_Compensator):
    """Time series compensator (Taylor series lead, Chae et al. 2013): PID on TSC(r) - y_m,
    TSC(r) = r + r' tau (+ r'' tau^2 / 2), the derivatives by backward differences."""

    kind: Literal["tsc"] = "tsc"
    order: Literal[0, 1, 2] = Field(1, description="Taylor series order (0: no lead)")
    tau_s: NonNeg = Field(0.007, description="the lead tau: r(t + tau) ~ r + r' tau [s]")
    LEGACY: ClassVar[dict[str, str]] = {"tsc_order": "order", "tsc_tau_s": "tau_s"}


class AtsCompensator(_Compensator):
    """Adaptive time series compensator (Chae et al. 2013): u = a0 r + a1 r' + a2 r'' fitted
    by least squares on a moving window (+ PID on r - y_m if the PID is enabled)."""

    kind: Literal["ats"] = "ats"
    a1_init_s: NonNeg = Field(0.007, description="a1 at the start (the lead's first guess) [s]")
    window_s: Positive = Field(1.0, description="least-squares moving window [s]")
    a0_bounds: tuple[float, float] = Field((0.5, 2.0), description="a0 range [-]")
    a1_bounds_s: tuple[float, float] = Field((0.0, 0.1), description="a1 range [s]")
    a2_bounds_s2: tuple[float, float] = Field((0.0, 0.002), description="a2 range [s^2]")
    rate_per_s: tuple[float, float, float] = Field(
        (0.5, 0.05, 0.002), description="max |da0/dt| [1/s], |da1/dt| [-], |da2/dt| [s]")
    min_rms_m: NonNeg = Field(
        1e-4, description="coefficients update only while RMS(x_m) over the window exceeds "
        "this [m]")
    LEGACY: ClassVar[dict[str, str]] = {
        "tsc_tau_s": "a1_init_s", "ats_window_s": "window_s", "ats_a0_bounds": "a0_bounds",
        "ats_a1_bounds_s": "a1_bounds_s", "ats_a2_bounds_s2": "a2_bounds_s2",
        "ats_rate_per_s": "rate_per_s", "ats_min_rms_m": "min_rms_m"}

    @model_validator(mode="after")
    def _ranges(self):
        for name in ("a0_bounds", "a1_bounds_s", "a2_bounds_s2"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: lower bound {lo} exceeds upper bound {hi}")
        if min(self.rate_per_s) < 0:
            raise ValueError("rate_per_s: rates must be >= 0")
        return self


class FilteredAtsCompensator(AtsCompensator):
    """The ATS fitted on the low-passed command and measurement: robust to sensor noise,
    where the plain ATS's lead collapses."""

    kind: Literal["ats_filtered"] = "ats_filtered"
    filter_hz: Positive = Field(20.0, description="corner of the low-pass on both sides of "
                                "the fit [Hz]")
    filter_order: int = Field(3, ge=1, le=8, description="first-order sections of that "
                              "low-pass")
    LEGACY: ClassVar[dict[str, str]] = {**AtsCompensator.LEGACY, "ats_filter_hz": "filter_hz",
                                        "ats_filter_order": "filter_order"}


class LeadPiCompensator(_Compensator):
    """The vRTHS benchmark's sample controller u = PI(Gt r - y_m), Gt(s) = (gain s + w) /
    (s + w) a phase lead of DC gain 1, PI = p_gain (1 + 1 / (ti_s s)) (the controller's), both
    Tustin."""

    kind: Literal["lead_pi"] = "lead_pi"
    gain: float = Field(50.8316, gt=1.0, description="the lead's high-frequency gain [-]")
    pole_rad_s: Positive = Field(8570.397, description="the lead's pole w [rad/s]")
    LEGACY: ClassVar[dict[str, str]] = {"lead_gain": "gain", "lead_pole_rad_s": "pole_rad_s"}


class ModelFfCompensator(_Compensator):
    """Model-based feedforward (Phillips & Spencer): u = sum c_i r^(i) + PI(r - y_m), the PI
    the controller's p_gain, ti_s."""

    kind: Literal["model_ff"] = "model_ff"
    coeffs: tuple[float, ...] = Field(
        (), description="c0 [-], c1 [s], c2 [s^2], c3 [s^3] of the inverse plant model "
        "1 / G(s) = c0 + c1 s + ... (`rths identify` proposes them)")
    LEGACY: ClassVar[dict[str, str]] = {"model_coeffs": "coeffs"}

    @model_validator(mode="after")
    def _coeffs(self):
        if not 2 <= len(self.coeffs) <= 4:
            raise ValueError(f"compensator 'model_ff' needs coeffs: 2 to 4 coefficients c0, "
                             f"c1 [s], ... of 1 / G(s) (got {len(self.coeffs)}; `rths identify` "
                             f"proposes them)")
        return self


COMPENSATORS = (TscCompensator, AtsCompensator, FilteredAtsCompensator, LeadPiCompensator,
                ModelFfCompensator)
Compensator = Annotated[
    TscCompensator | AtsCompensator | FilteredAtsCompensator | LeadPiCompensator
    | ModelFfCompensator, Field(discriminator="kind")]
BY_KIND: dict[str, type[_Compensator]] = {c.model_fields["kind"].default: c for c in COMPENSATORS}
LEGACY_KEYS = frozenset(k for c in COMPENSATORS for k in c.LEGACY)


def upgrade_controller(c: Any) -> Any:
    """A controller section (dict) of the legacy flat form in the new shape; the new shape
    unchanged (idempotent, so it runs again after ``--set`` overrides).

    ``compensator = "ats"`` (a kind's name) becomes ``compensator = {kind = "ats"}``; the flat
    keys of that kind move into it under their new names (``tsc_tau_s`` -> ``tau_s``, or
    ``a1_init_s`` for the ATS); flat keys of the other kinds are dropped, as that kind always
    ignored them (a JSON dump of an old recording carries them all). Beside a compensator of
    the new shape a flat key overrides the field it names (``--set ...controller.tsc_tau_s``);
    one of another kind is left for ``PidConfig`` to reject. A compensator table without
    ``kind`` is the default kind, ``tsc``."""
    if not isinstance(c, dict):
        return c
    comp = c.get("compensator")
    flat = {k: v for k, v in c.items() if k in LEGACY_KEYS}
    if isinstance(comp, dict):
        new, legacy = dict(comp), False
    elif comp is None or isinstance(comp, str):
        if not flat and comp is None:
            return c
        new, legacy = {"kind": comp or "tsc"}, True
    else:
        return c  # pydantic reports the type
    new.setdefault("kind", "tsc")
    cls = BY_KIND.get(new["kind"])
    if cls is None:
        return {**c, "compensator": new}  # pydantic names the kinds
    out = {k: v for k, v in c.items() if k not in flat}
    for k, v in flat.items():
        if k in cls.LEGACY:
            new[cls.LEGACY[k]] = v
        elif not legacy:
            out[k] = v
    out["compensator"] = new
    return out


def check_no_legacy_keys(data: Any) -> None:
    """A flat compensator key left in a controller (one of another kind than its compensator,
    or set in code) is an error that names where the value belongs."""
    if not isinstance(data, dict):
        return
    for k in data:
        if k in LEGACY_KEYS:
            owners = [c for c in COMPENSATORS if k in c.LEGACY]
            where = ", ".join(f"compensator.{c.LEGACY[k]} of kind {c.model_fields['kind'].default!r}"
                              for c in owners)
            comp = data.get("compensator")
            kind = getattr(comp, "kind", None) or (comp.get("kind") if isinstance(comp, dict)
                                                   else comp)
            raise ValueError(f"{k} is the legacy flat form of {where}; this controller's "
                             f"compensator is {kind or 'tsc'!r}: set compensator.<field>")
