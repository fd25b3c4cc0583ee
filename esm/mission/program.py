"""Opcodes of a compiled guard: a postfix (RPN) program that numpy and numba evaluators share.

A program is two arrays of equal length K: `ops: (K,) int32` and `args: (K,) float64`.
Evaluation keeps a stack of values (booleans as 0.0 / 1.0):
- `CONST` pushes `args[k]`; `SIGNAL` pushes signal row `int(args[k])` (see `esm.signals.INDEX`).
- unary ops pop x and push f(x); binary ops pop b then a and push a (op) b.
The final stack holds exactly one value: the guard holds where it is non-zero.
"""

from __future__ import annotations

from enum import IntEnum


class Op(IntEnum):
    CONST = 0
    SIGNAL = 1
    # unary
    NEG = 2
    ABS = 3
    NOT = 4
    WRAP = 5  # atan2(sin x, cos x)
    SQRT = 6
    # binary
    ADD = 10
    SUB = 11
    MUL = 12
    DIV = 13
    MIN = 14
    MAX = 15
    HYPOT = 16
    LT = 20
    LE = 21
    GT = 22
    GE = 23
    EQ = 24
    NE = 25
    AND = 26
    OR = 27


UNARY = frozenset({Op.NEG, Op.ABS, Op.NOT, Op.WRAP, Op.SQRT})
BINARY = frozenset(op for op in Op if op >= Op.ADD)
