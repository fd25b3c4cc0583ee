"""Pydantic field types for quantities written with units (`10 s`, `22 cm`, `1.6 kg*m^2`).

`quantity(dim, example)` is an `Annotated[float, ...]` that parses text with `esm.units` into SI
(radians for angles) and rejects the wrong dimension with a message naming both. A bare number
is accepted only for dimensionless quantities, or when it is 0; `positive=True` also rejects
values <= 0. Missions and rig profiles share these types.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BeforeValidator, WithJsonSchema

from esm.units import Dimension, UnitError, parse_quantity

_PATTERN = r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*\S.*$"


def quantity(dim: Dimension, example: str | None = None, *, positive: bool = False) -> Any:
    example = example or f"1 {dim}"

    def parse(value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, str | int | float):
            raise ValueError(f"expected a quantity such as '{example}', got {value!r}")
        if isinstance(value, int | float):
            if value != 0 and not dim.dimensionless:
                raise ValueError(f"{value!r} has no unit; write e.g. '{value} {example.split()[-1]}'")
            number = float(value)
        else:
            try:
                number = parse_quantity(value, dim).value
            except UnitError as exc:
                raise ValueError(str(exc)) from None
        if positive and number <= 0:
            raise ValueError(f"must be greater than zero, got {value!r}")
        return number

    schema: dict[str, Any] = {"type": "string", "pattern": _PATTERN, "examples": [example]}
    if dim.dimensionless:
        schema = {"anyOf": [{"type": "number"}, schema]}
    return Annotated[float, BeforeValidator(parse), WithJsonSchema(schema)]
