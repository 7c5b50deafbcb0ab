"""The base of every validated settings model: unknown keys, NaN, infinities and bools where a
number belongs are refused."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Strict(BaseModel):
    """Unknown fields, non-finite numbers and type coercions (``true`` for a number, ``1.5``
    for a count) are refused; assignments are validated too."""

    model_config = ConfigDict(
        extra="forbid", allow_inf_nan=False, validate_assignment=True, strict=True
    )
