"""Acceptance criteria of an RTHS test (config ``[acceptance]``) and the verdict.

Each criterion compares one monitor's figure (``rths_core.monitors``) with a warn and a fail
threshold (``value >= warn``: warn, ``value >= fail``: fail; every figure is "larger is
worse"): ``pass | warn | fail``. The verdict of the test:

    valid         every criterion passes
    questionable  at least one warns, none fails
    invalid       at least one fails

with the criteria that decided it (those at the worst level). A criterion named in
``abort_on`` stops the test safely the moment it fails (the loop going unstable).

The defaults (docs/monitors.md says why each): a test a lab would sign passes them; the
paper's test with its delay compensation off fails them.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

PASS, WARN, FAIL = 0, 1, 2
STATUS = ("pass", "warn", "fail")
VERDICTS = ("valid", "questionable", "invalid")


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Criterion(_Frozen):
    """warn / fail thresholds of one figure (larger is worse); ``enabled`` false: not judged."""

    warn: float = Field(ge=0, description="at or above: warn")
    fail: float = Field(ge=0, description="at or above: fail")
    enabled: bool = True

    @model_validator(mode="after")
    def _order(self) -> Criterion:
        if self.fail < self.warn:
            raise ValueError(f"fail ({self.fail}) below warn ({self.warn})")
        return self

    def status(self, value: float) -> int:
        if value >= self.fail:
            return FAIL
        return WARN if value >= self.warn else PASS


# the criteria relative to a site's motion (judged above acceptance.min_peak_*)
TRACKING = ("delay", "j2", "energy_error", "tracking_indicator")
# name -> (what it judges, unit, scope: site | run | realtime | link: the delay-tolerant
# coupling's, per site)
CRITERIA: dict[str, tuple[str, str, str]] = {
    "delay": ("delay of measured behind target after compensation, whole run |tau|", "s",
              "site"),
    "j2": ("tracking error J2 = RMS(error) / RMS(target)", "-", "site"),
    "energy_error": ("energy error |E_err| / max(input energy, the site's energy)", "-",
                     "site"),
    "tracking_indicator": ("the lag the tracking indicator's area corresponds to, h TI / "
                           "sum dc^2 (> 0: lag, negative damping)", "s", "site"),
    "saturation": ("saturation and limit events (command, force, stroke, AMD velocity, "
                   "limit sensor, stopper, table acceleration)", "events", "site"),
    "misses": ("deadline misses / steps (feedback held)", "-", "site"),
    "skipped": ("due steps the site's slave skipped behind a stall of its own / steps "
                "(the delay-tolerant coupling: its target jumped)", "-", "link"),
    "held": ("late targets held by the slaves / steps", "-", "run"),
    "stall": ("longest stall: the largest period between two steps' ends", "s", "realtime"),
    "period_deviation": ("largest deviation of the period from dt", "s", "realtime"),
}


class AcceptanceConfig(_Frozen):
    """``[acceptance]``: the criteria a test is judged by, the Quality channel's rate, the
    abort rules."""

    enabled: bool = Field(True, description="judge the test (monitors, verdict, exit code 4)")
    sample_rate_hz: float = Field(10.0, gt=0, le=1000, description="rate of the Quality "
                                  "messages on rths/<run>/master/quality [Hz]")
    window_s: float = Field(1.0, gt=0, le=60, description="the monitors' sliding window "
                            "(on-line delay, indicator growth) [s]")
    abort_on: tuple[str, ...] = Field((), description="criteria whose fail stops the test "
                                      "safely, e.g. [\"energy_error\"] (the loop going "
                                      "unstable); the monitor is named as the reason")
    min_peak_disp_m: float = Field(2e-4, ge=0, description="the tracking criteria (delay, "
                                   "j2, energy_error, tracking_indicator) judge a specimen "
                                   "whose peak target reached this [m]; a smaller motion is "
                                   "at a sensor's resolution: not judged, said so")
    min_peak_accel_mps2: float = Field(0.05, ge=0, description="the same for a table's "
                                       "acceleration [m/s^2]")
    delay: Criterion = Criterion(warn=0.015, fail=0.025)
    j2: Criterion = Criterion(warn=0.20, fail=0.35)
    energy_error: Criterion = Criterion(warn=0.30, fail=0.50)
    tracking_indicator: Criterion = Criterion(warn=0.015, fail=0.025)
    saturation: Criterion = Criterion(warn=1, fail=1)
    misses: Criterion = Criterion(warn=0.001, fail=0.05)
    skipped: Criterion = Criterion(warn=0.01, fail=0.05)
    held: Criterion = Criterion(warn=0.001, fail=0.05)
    stall: Criterion = Criterion(warn=0.010, fail=0.100)
    period_deviation: Criterion = Criterion(warn=0.005, fail=0.100)

    @model_validator(mode="after")
    def _abort_names(self) -> AcceptanceConfig:
        bad = [n for n in self.abort_on if n not in CRITERIA]
        if bad:
            raise ValueError(f"abort_on: unknown criteria {', '.join(bad)} (known: "
                             f"{', '.join(CRITERIA)})")
        return self

    def criterion(self, name: str) -> Criterion:
        return getattr(self, name)


def judge(acc: AcceptanceConfig, name: str, value: float, site: str | None = None) -> dict:
    """One criterion's result: name, site (None: run-wide), value, unit, warn, fail, status."""
    cr = acc.criterion(name)
    what, unit, _scope = CRITERIA[name]
    st = cr.status(value) if cr.enabled else PASS
    return {"criterion": name, "site": site, "value": float(value), "unit": unit,
            "warn": cr.warn, "fail": cr.fail, "status": STATUS[st], "code": st,
            "enabled": cr.enabled}


def verdict(results: list[dict]) -> dict:
    """The verdict of ``results`` (``judge``'s): valid / questionable / invalid, the worst
    code, the deciding criteria (at the worst level) and a one-line reason."""
    worst = max((r["code"] for r in results), default=PASS)
    deciding = [r for r in results if r["code"] == worst and worst > PASS]
    return {"verdict": VERDICTS[worst], "worst": worst,
            "deciding": [label(r) for r in deciding],
            "reason": "; ".join(describe(r) for r in deciding) or "every criterion passes",
            "criteria": results}


def label(r: dict) -> str:
    """e.g. ``energy_error (actuator)``."""
    return r["criterion"] + (f" ({r['site']})" if r.get("site") else "")


def fmt_value(value: float, unit: str) -> str:
    if unit == "s":
        return f"{value * 1e3:.1f} ms"
    if unit == "-":
        return f"{value * 100:.2f} %"
    if unit == "events":
        return f"{int(value)}"
    return f"{value:.3g} {unit}"


def describe(r: dict) -> str:
    """e.g. ``energy_error (actuator) 14.20 % >= fail 10.00 %``."""
    unit = r["unit"]
    if r["code"] == PASS:
        return f"{label(r)} {fmt_value(r['value'], unit)} passes"
    lim = r["fail"] if r["code"] == FAIL else r["warn"]
    return (f"{label(r)} {fmt_value(r['value'], unit)} >= {STATUS[r['code']]} "
            f"{fmt_value(lim, unit)}")

