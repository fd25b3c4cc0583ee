"""Physical quantities written as text (`60 deg`, `25 cm/s`, `5 s`, `20 A`, `10 %`).

Values are converted to SI (angles to radians) when parsed; a `Dimension` carries the exponents
of the base units so that `h > 5 deg` can be rejected before anything runs.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

_BASES = ("m", "kg", "s", "A", "rad")


@dataclass(frozen=True)
class Dimension:
    """Exponents of (m, kg, s, A, rad); `Dimension()` is dimensionless."""

    m: int = 0
    kg: int = 0
    s: int = 0
    A: int = 0
    rad: int = 0

    def __mul__(self, other: Dimension) -> Dimension:
        return Dimension(*(a + b for a, b in zip(self.exps, other.exps, strict=True)))

    def __truediv__(self, other: Dimension) -> Dimension:
        return Dimension(*(a - b for a, b in zip(self.exps, other.exps, strict=True)))

    def __pow__(self, k: int) -> Dimension:
        return Dimension(*(a * k for a in self.exps))

    @property
    def exps(self) -> tuple[int, int, int, int, int]:
        return (self.m, self.kg, self.s, self.A, self.rad)

    @property
    def dimensionless(self) -> bool:
        return not any(self.exps)

    @property
    def name(self) -> str:
        """A human name such as `length (m)` or `m^2/s (m^2/s)` for unnamed dimensions."""
        if self.dimensionless:
            return "dimensionless number"
        return f"{_NAMES[self]} ({self})" if self in _NAMES else str(self)

    def __str__(self) -> str:
        if self.dimensionless:
            return "dimensionless"
        num = [f"{b}^{e}" if e > 1 else b for b, e in zip(_BASES, self.exps, strict=True) if e > 0]
        den = [f"{b}^{-e}" if e < -1 else b for b, e in zip(_BASES, self.exps, strict=True) if e < 0]
        text = "*".join(num) or "1"
        return text + ("/" + "/".join(den) if den else "")


DIMENSIONLESS = Dimension()
LENGTH = Dimension(m=1)
MASS = Dimension(kg=1)
TIME = Dimension(s=1)
CURRENT = Dimension(A=1)
ANGLE = Dimension(rad=1)
VELOCITY = LENGTH / TIME
ACCELERATION = VELOCITY / TIME
ANGULAR_RATE = ANGLE / TIME
FREQUENCY = DIMENSIONLESS / TIME
FORCE = MASS * ACCELERATION

_NAMES: dict[Dimension, str] = {
    DIMENSIONLESS: "dimensionless",
    LENGTH: "length",
    MASS: "mass",
    TIME: "time",
    CURRENT: "current",
    ANGLE: "angle",
    VELOCITY: "velocity",
    ACCELERATION: "acceleration",
    ANGULAR_RATE: "angular rate",
    FREQUENCY: "frequency",
    FORCE: "force",
}

#: unit symbol -> (factor to SI, dimension)
UNITS: dict[str, tuple[float, Dimension]] = {
    "m": (1.0, LENGTH),
    "cm": (0.01, LENGTH),
    "mm": (0.001, LENGTH),
    "km": (1000.0, LENGTH),
    "s": (1.0, TIME),
    "ms": (1e-3, TIME),
    "us": (1e-6, TIME),
    "min": (60.0, TIME),
    "h": (3600.0, TIME),
    "kg": (1.0, MASS),
    "g": (1e-3, MASS),
    "A": (1.0, CURRENT),
    "mA": (1e-3, CURRENT),
    "rad": (1.0, ANGLE),
    "deg": (math.pi / 180.0, ANGLE),
    "N": (1.0, FORCE),
    "Hz": (1.0, FREQUENCY),
    "%": (0.01, DIMENSIONLESS),
    "1": (1.0, DIMENSIONLESS),
}

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_QUANTITY_RE = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")
_FACTOR_RE = re.compile(r"^([A-Za-z%]+)(?:\^(-?\d+))?$")


class UnitError(ValueError):
    """A unit or quantity that cannot be understood; the message says what was expected."""


@dataclass(frozen=True)
class Quantity:
    """A number in SI units (radians for angles) with its dimension."""

    value: float
    dim: Dimension

    def __str__(self) -> str:
        return f"{self.value:g} [{self.dim}]"


def parse_unit(text: str) -> tuple[float, Dimension]:
    """`'cm/s'` -> (0.01, VELOCITY); products with `*`, quotients with `/`, powers with `^`."""
    text = text.strip()
    if not text:
        return 1.0, DIMENSIONLESS
    factor, dim = 1.0, DIMENSIONLESS
    for i, part in enumerate(text.split("/")):
        for piece in part.split("*"):
            piece = piece.strip()
            match = _FACTOR_RE.match(piece)
            if not match or match.group(1) not in UNITS:
                known = ", ".join(sorted(UNITS))
                raise UnitError(f"unknown unit '{piece or text}' in '{text}'; known units: {known}")
            f, d = UNITS[match.group(1)]
            power = int(match.group(2) or 1)
            if i > 0:
                power = -power
            factor *= f**power
            dim = dim * d**power
    return factor, dim


def parse_quantity(text: str | float | int, expected: Dimension | None = None) -> Quantity:
    """Parse `'25 cm/s'`; a bare number is dimensionless. Raises `UnitError` on bad text or
    when `expected` is given and the dimension differs."""
    if isinstance(text, bool):
        raise UnitError(f"expected a quantity such as '10 s', got {text!r}")
    if isinstance(text, int | float):
        q = Quantity(float(text), DIMENSIONLESS)
    else:
        match = _QUANTITY_RE.match(str(text))
        if not match:
            raise UnitError(f"expected a number with a unit such as '10 s' or '25 cm/s', got {text!r}")
        factor, dim = parse_unit(match.group(2))
        q = Quantity(float(match.group(1)) * factor, dim)
    if expected is not None and q.dim != expected:
        raise UnitError(f"expected {expected.name}, got {text!r}: {q.dim.name}")
    return q
