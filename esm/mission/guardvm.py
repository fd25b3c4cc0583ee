"""The guard VM for compiled kernels: evaluates one postfix program (see `esm.mission.program`)
for one vehicle, with the same IEEE/nan semantics as `guards.evaluate_program`.

`holds(ops, args, start, end, values, col, stack)` reads signal rows of column `col` of
`values: (N_SIGNALS, N)`; `stack` is caller-provided scratch of at least `end - start` floats.
Compiled with numba (cached on disk); transcendentals may differ from numpy in the last ulp.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from esm.mission.program import Op

_C, _S, _NEG, _ABS, _NOT, _WRAP, _SQRT = (int(o) for o in (Op.CONST, Op.SIGNAL, Op.NEG, Op.ABS, Op.NOT,
                                                            Op.WRAP, Op.SQRT))
_ADD, _SUB, _MUL, _DIV, _MIN, _MAX, _HYP = (int(o) for o in (Op.ADD, Op.SUB, Op.MUL, Op.DIV, Op.MIN,
                                                              Op.MAX, Op.HYPOT))
_LT, _LE, _GT, _GE, _EQ, _NE, _AND, _OR = (int(o) for o in (Op.LT, Op.LE, Op.GT, Op.GE, Op.EQ, Op.NE,
                                                             Op.AND, Op.OR))


@numba.njit(cache=True, nogil=True)
def holds(ops: np.ndarray, args: np.ndarray, start: int, end: int, values: np.ndarray, col: int,
          stack: np.ndarray) -> bool:
    top = 0
    for k in range(start, end):
        op = ops[k]
        if op == _C:
            stack[top] = args[k]
            top += 1
            continue
        if op == _S:
            stack[top] = values[int(args[k]), col]
            top += 1
            continue
        x = stack[top - 1]
        if op <= _SQRT:
            if op == _NEG:
                r = -x
            elif op == _ABS:
                r = abs(x)
            elif op == _NOT:
                r = 1.0 if x == 0 else 0.0
            elif op == _WRAP:
                r = math.atan2(math.sin(x), math.cos(x))
            else:
                r = math.sqrt(x) if x >= 0 else (x if x != x else np.nan)
            stack[top - 1] = r
            continue
        a = stack[top - 2]
        b = x
        top -= 1
        if op == _GT:
            r = 1.0 if a > b else 0.0
        elif op == _LT:
            r = 1.0 if a < b else 0.0
        elif op == _GE:
            r = 1.0 if a >= b else 0.0
        elif op == _LE:
            r = 1.0 if a <= b else 0.0
        elif op == _OR:
            r = 1.0 if (a != 0 or b != 0) else 0.0
        elif op == _AND:
            r = 1.0 if (a != 0 and b != 0) else 0.0
        elif op == _SUB:
            r = a - b
        elif op == _ADD:
            r = a + b
        elif op == _MUL:
            r = a * b
        elif op == _DIV:
            if b != 0:
                r = a / b
            elif a == 0 or a != a:
                r = np.nan
            else:
                r = math.copysign(np.inf, a) * math.copysign(1.0, b)
        elif op == _MIN:
            r = a if (a < b or a != a) else b
        elif op == _MAX:
            r = a if (a > b or a != a) else b
        elif op == _HYP:
            r = math.hypot(a, b)
        elif op == _EQ:
            r = 1.0 if a == b else 0.0
        else:  # NE
            r = 1.0 if a != b else 0.0
        stack[top - 1] = r
    return stack[0] != 0


@numba.njit(cache=True, nogil=True)
def holds_all(ops: np.ndarray, args: np.ndarray, starts: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(P, N) bool: every packed program for every vehicle."""
    p_count, n_count = len(starts) - 1, values.shape[1]
    out = np.zeros((p_count, n_count), np.bool_)
    stack = np.empty(max(len(ops), 1), np.float64)
    for p in range(p_count):
        for n in range(n_count):
            out[p, n] = holds(ops, args, starts[p], starts[p + 1], values, n, stack)
    return out


#: at most this many simple terms in a fast program
MAX_TERMS = 4
_CMP = {int(Op.GT): 0, int(Op.GE): 1, int(Op.LT): 2, int(Op.LE): 3}


def fast_terms(ops: np.ndarray, args: np.ndarray) -> np.ndarray | None:
    """Recognise `term or term or ...` with each term `[abs(]signal[)] <cmp> constant` — the shape
    of most termination criteria and of every `after:` timeout — and return its terms as
    (T, 4) float64 rows (signal row, abs 0/1, comparison 0..3 for > >= < <=, constant), else None.
    `holds_fast` evaluates them with no stack machine."""
    ops_l, args_l = [int(o) for o in ops], [float(a) for a in args]
    terms: list[tuple[float, float, float, float]] = []
    k = 0
    while k < len(ops_l):
        if ops_l[k] == _OR and len(terms) >= 2:
            k += 1
            continue
        if ops_l[k] != _S:
            return None
        sig, k = args_l[k], k + 1
        use_abs = k < len(ops_l) and ops_l[k] == _ABS
        k += int(use_abs)
        if k + 1 >= len(ops_l) or ops_l[k] != _C or ops_l[k + 1] not in _CMP:
            return None
        terms.append((sig, float(use_abs), float(_CMP[ops_l[k + 1]]), args_l[k]))
        k += 2
        if len(terms) > 1 and (k >= len(ops_l) or ops_l[k] != _OR):
            return None
    if not terms or len(terms) > MAX_TERMS or ops_l.count(_OR) != len(terms) - 1:
        return None
    return np.array(terms, dtype=np.float64)


@numba.njit(cache=True, nogil=True, inline="always")
def holds_fast(terms: np.ndarray, count: int, values: np.ndarray, col: int) -> bool:
    """`terms: (MAX_TERMS, 4)` from `fast_terms`; true when any of the first `count` holds."""
    for j in range(count):
        x = values[int(terms[j, 0]), col]
        if terms[j, 1] != 0.0:
            x = abs(x)
        c = terms[j, 3]
        cmp = terms[j, 2]
        if cmp == 0.0:
            ok = x > c
        elif cmp == 1.0:
            ok = x >= c
        elif cmp == 2.0:
            ok = x < c
        else:
            ok = x <= c
        if ok:
            return True
    return False
