"""The run (``[run]``: name, pace, step dt_s, duration) and its input (``[ground_motion]``:
the record, its scale and processing windows in s).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from rths_core.config.base import NonNeg, Positive, _Frozen


class RunConfig(_Frozen):
    name: str = Field("rths", description="run name; used in key expressions and file names")
    pace: Literal["afap", "realtime"] = Field(
        "afap", description="afap: lockstep, deterministic; realtime: absolute clock t0 + k*dt"
    )
    dt_s: float = Field(0.002, ge=1e-6, le=1.0,
                        description="integration and communication step [s], 1 us .. 1 s")
    duration_s: NonNeg = Field(0.0, description="simulated duration [s] from the start of the "
                               "lead-in (ground_motion.pad_s at rest before the record: 20 s "
                               "with the default 5 s lead-in is 15 s of the record); 0 = the "
                               "whole record + tail")
    tail_s: NonNeg = Field(2.0, description="free vibration after the record ends [s]")
    seed: int = Field(0, description="seed for sensor noise")
    out_dir: str = Field("runs", description="folder for recordings and summaries")

    @field_validator("name")
    @classmethod
    def _key_safe(cls, v: str) -> str:
        bad = set(v) & set("/*$#?@ \t")
        if not v or bad:
            raise ValueError(f"must be non-empty and free of {sorted(bad) or 'key characters'}")
        return v


MIN_RETURN_S = 1.0  # ground_motion.return_s minimum [s]
MIN_TAPER_S = 0.1  # ground_motion.taper_s minimum when not 0 [s]


class GroundMotionConfig(_Frozen):
    record: str = Field("elcentro", description="built-in name, file path, or name in records_dir")
    scale: float = Field(0.2, gt=0, le=10.0,
                         description="amplitude scale factor on the acceleration [-], <= 10")
    records_dir: str = Field("", description="where named records are looked up (or RTHS_RECORDS)")
    processing: Literal["baseline", "legacy", "none"] = Field(
        "baseline", description="baseline: the record as recorded (zero-line offset removed, "
        "ground at rest before it, return to rest after it); legacy: the first processing "
        "(detrend, taper, zero-phase high-pass), kept to reproduce earlier runs; none: the "
        "samples as given (resampled linearly), for records that start and end at rest")
    taper_s: NonNeg | None = Field(
        None, description="half-cosine taper at each end of the record [s]; unset = 0 for "
        "baseline, 1 for legacy")
    return_s: Positive = Field(
        5.0, description="baseline: the ground returns to rest within return_s after the "
        "record; the run's tail lasts at least this long [s]")
    highpass_hz: Positive = Field(
        0.1, description="legacy: baseline-correction high-pass corner [Hz]")
    pad_s: Positive = Field(
        5.0, description="lead-in at rest before the record (legacy: also the zero padding of "
        "the high-pass filter) [s]")

    @model_validator(mode="after")
    def _windows(self) -> GroundMotionConfig:
        # the return to rest over P moves the record's end displacement d back with an
        # acceleration ~ 2 pi d / P^2: at P = 0.49 ms it was a 6.45e6 m/s^2 pulse, blamed on the
        # specimen as an unstable test; a structure's periods are ~0.05..5 s
        if self.return_s < MIN_RETURN_S:
            raise ValueError(f"return_s = {self.return_s:g} s: the ground's return to rest needs "
                             f"at least {MIN_RETURN_S:g} s (over P it takes an acceleration ~ "
                             f"2 pi d / P^2 to bring the record's end displacement d back; a "
                             f"shorter window is a pulse that shakes the structure)")
        if self.taper_s is not None and 0 < self.taper_s < MIN_TAPER_S:
            raise ValueError(f"taper_s = {self.taper_s:g} s: a taper is 0 (none) or at least "
                             f"{MIN_TAPER_S:g} s (a shorter half-cosine is a step in the record's "
                             f"first and last samples, not a taper)")
        return self
