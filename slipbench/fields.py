"""Building blocks of the config models: strict numbers, pairs, matrices and the frozen base.

Kept outside :mod:`slipbench.config` so that the modules that *register* a config
section (controllers, trajectory kinds, slip processes) can define their parameter models
without importing the whole schema.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

__all__ = [
    "Duration",
    "Matrix2",
    "Matrix3",
    "NonNegative",
    "Number",
    "Pair",
    "Period",
    "Positive",
    "StrictModel",
    "Triple",
]

# A number: int or float, never a string or a bool, never NaN or infinity.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]
NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
Duration = Positive
Period = Positive
Pair = tuple[Number, Number]
Triple = tuple[Number, Number, Number]


def _square_matrix(n: int):
    """Accept a diagonal (n numbers) or a full n×n nested list; return an n×n tuple."""

    def convert(value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) == n:
            if all(isinstance(v, list | tuple) for v in value):
                if all(len(v) == n for v in value):
                    return tuple(tuple(row) for row in value)
                return value  # wrong row length: let the tuple type report it
            if not any(isinstance(v, list | tuple) for v in value):
                return tuple(tuple(value[i] if i == j else 0.0 for j in range(n)) for i in range(n))
        msg = f"{n} numbers (the diagonal) or a full {n}x{n} list"
        raise ValueError(msg)

    return BeforeValidator(convert)


Matrix3 = Annotated[tuple[Triple, Triple, Triple], _square_matrix(3)]
Matrix2 = Annotated[tuple[Pair, Pair], _square_matrix(2)]


class StrictModel(BaseModel):
    """Frozen, and an unknown key is an error (``extra="forbid"``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
