"""A slave controller's reference compensator: one frozen model per kind, each with its own
fields only (``PidConfig.compensator``, a union discriminated by ``kind``), and the map from
the legacy flat form (``tsc_order``, ``tsc_tau_s``, ``ats_*``, ``lead_*``, ``model_coeffs``
beside ``compensator = "ats"`` in the controller) onto it.

The numerics are ``rths_core.numerics.control.Tracker`` and ``...numerics.compensation``.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class _Compensator(BaseModel):
    # frozen and finite like every config model (rths_core.config.base._Frozen)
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

    ``compensator = "ats"`` (a kind's name) becomes ``compensator = {kind = "ats"}``, and the
    flat keys of that kind move into it under their new names (``tsc_tau_s`` -> ``tau_s``, or
    ``a1_init_s`` for the ATS); beside a compensator table a flat key of its kind overrides the
    field it names (``--set ...controller.tsc_tau_s=0.02``). Flat keys of the other kinds stay
    for ``PidConfig`` to check and drop (``legacy_keys_checked``). A compensator table without
    ``kind`` is the default kind, ``tsc``."""
    if not isinstance(c, dict):
        return c
    comp = c.get("compensator")
    if isinstance(comp, dict):
        new = {"kind": "tsc", **comp}
    elif isinstance(comp, str) or (comp is None and LEGACY_KEYS.intersection(c)):
        new = {"kind": comp or "tsc"}
    else:
        return c  # the new shape's default, or a type pydantic reports
    own = BY_KIND[new["kind"]].LEGACY if new["kind"] in BY_KIND else {}
    out = {k: v for k, v in c.items() if k not in own}
    new.update({own[k]: v for k, v in c.items() if k in own})
    out["compensator"] = new
    return out


def legacy_keys_checked(data: Any) -> Any:
    """A controller's data without the flat keys of compensators other than its own: each is
    checked as that kind's field (a bad value is an error naming the key), then dropped, as
    that kind always ignored them (a JSON dump of an old recording carries them all). A flat
    key of its own kind (``upgrade_controller`` moves those; left only in code) is an error
    that names the field it belongs to."""
    if not isinstance(data, dict) or not LEGACY_KEYS.intersection(data):
        return data
    comp = data.get("compensator", "tsc")
    kind = comp.get("kind", "tsc") if isinstance(comp, dict) else getattr(comp, "kind", comp)
    for k in sorted(LEGACY_KEYS.intersection(data)):  # one order: the same first error
        owners = [c for c in COMPENSATORS if k in c.LEGACY]
        mine = next((c for c in owners if c is BY_KIND.get(kind)), None)
        if mine is not None:
            raise ValueError(f"{k} is the legacy flat form of compensator.{mine.LEGACY[k]} "
                             f"(kind {kind!r}): set that field")
        field = owners[0].LEGACY[k]
        try:
            owners[0].model_validate({field: data[k]})
        except ValidationError as exc:
            msg = exc.errors()[0]["msg"].removeprefix("Value error, ").removeprefix(f"{field}: ")
            raise ValueError(f"{k}: {msg} (got {data[k]!r})") from None
    return {k: v for k, v in data.items() if k not in LEGACY_KEYS}
