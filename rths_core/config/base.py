"""The base of every config section: frozen, no unknown keys, finite floats; the float
aliases ``Positive`` (> 0) and ``NonNeg`` (>= 0).
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class _Frozen(BaseModel):
    # allow_inf_nan=False: every float field (tuples included) must be finite; an inf mass or
    # timeout once hung the master while the table held its position (issue 7)
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class _FrozenFinite(_Frozen):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
