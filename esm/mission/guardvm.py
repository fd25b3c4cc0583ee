"""The guard VM for compiled kernels: evaluates one postfix program (see `esm.mission.program`)
for one vehicle, with the same IEEE/nan semantics as the guard closures (`esm.mission.guards`).

`holds(ops, args, start, end, values, col, stack)` reads signal rows of column `col` of
`values: (N_SIGNALS, N)`; `stack` is caller-provided scratch of at least `end - start` floats.
Compiled with numba (cached on disk); transcendentals may differ from numpy in the last ulp.
"""

from __future__ import annotations

import math

import numpy as np

from esm.jit import hot
from esm.mission.program import Op

_C, _S, _NEG, _ABS, _NOT, _WRAP, _SQRT = (int(o) for o in (Op.CONST, Op.SIGNAL, Op.NEG, Op.ABS, Op.NOT,
                                                            Op.WRAP, Op.SQRT))
_ADD, _SUB, _MUL, _DIV, _MIN, _MAX, _HYP = (int(o) for o in (Op.ADD, Op.SUB, Op.MUL, Op.DIV, Op.MIN,
                                                              Op.MAX, Op.HYPOT))
_LT, _LE, _GT, _GE, _EQ, _NE, _AND, _OR = (int(o) for o in (Op.LT, Op.LE, Op.GT, Op.GE, Op.EQ, Op.NE,
                                                             Op.AND, Op.OR))


@hot(nogil=True)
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


#: at most this many simple terms in a fast program
MAX_TERMS = 4
#: columns of a fast term: signal row, abs 0/1, comparison, constant, second signal row or -1
TERM_WIDTH = 5
_CMP = {int(Op.GT): 0, int(Op.GE): 1, int(Op.LT): 2, int(Op.LE): 3}


def fast_terms(ops: np.ndarray, args: np.ndarray) -> tuple[np.ndarray, int] | None:
    """Recognise the shapes of most criteria and of every `after:` timeout — terms joined all by
    `or` or all by `and`, each term `[abs(]signal[)] <cmp> constant` or `signal <cmp> signal2 +-
    constant` — and return (terms (T, TERM_WIDTH) float64, count) with count > 0 for `or`, < 0
    for `and`; else None. `holds_fast` evaluates them without the stack machine, with the same
    IEEE results (`s2 - c` is computed as `s2 + (-c)`, which is exact)."""
    ops_l, args_l = [int(o) for o in ops], [float(a) for a in args]
    terms: list[tuple[float, float, float, float, float]] = []
    joins: list[int] = []
    k = 0
    while k < len(ops_l):
        if ops_l[k] in (_OR, _AND) and len(terms) >= 2:
            joins.append(ops_l[k])
            k += 1
            continue
        term, k = _term(ops_l, args_l, k)
        if term is None:
            return None
        terms.append(term)
        if len(terms) > 1 and (k >= len(ops_l) or ops_l[k] not in (_OR, _AND)):
            return None
    if not terms or len(terms) > MAX_TERMS or len(joins) != len(terms) - 1 or len(set(joins)) > 1:
        return None
    sign = -1 if joins and joins[0] == _AND else 1
    return np.array(terms, dtype=np.float64), sign * len(terms)


def _term(ops: list[int], args: list[float], k: int) -> tuple[tuple[float, float, float, float, float] | None, int]:
    if k >= len(ops) or ops[k] != _S:
        return None, k
    sig, k = args[k], k + 1
    if k + 3 < len(ops) + 1 and k + 2 < len(ops) and ops[k] == _S and ops[k + 1] == _C \
            and ops[k + 2] in (_ADD, _SUB) and k + 3 < len(ops) and ops[k + 3] in _CMP:
        const = args[k + 1] if ops[k + 2] == _ADD else -args[k + 1]
        return (sig, 0.0, float(_CMP[ops[k + 3]]), const, args[k]), k + 4
    use_abs = k < len(ops) and ops[k] == _ABS
    k += int(use_abs)
    if k + 1 >= len(ops) or ops[k] != _C or ops[k + 1] not in _CMP:
        return None, k
    return (sig, float(use_abs), float(_CMP[ops[k + 1]]), args[k], -1.0), k + 2


@hot(nogil=True, inline="always")
def holds_fast(terms: np.ndarray, count: int, values: np.ndarray, col: int) -> bool:
    """`terms: (MAX_TERMS, TERM_WIDTH)` from `fast_terms`; `count` > 0: any of the first `count`
    terms holds; < 0: all of the first `-count` hold."""
    conj = count < 0
    m = -count if conj else count
    for j in range(m):
        x = values[int(terms[j, 0]), col]
        if terms[j, 1] != 0.0:
            x = abs(x)
        c = terms[j, 3]
        if terms[j, 4] >= 0.0:
            c = values[int(terms[j, 4]), col] + c
        cmp = terms[j, 2]
        if cmp == 0.0:
            ok = x > c
        elif cmp == 1.0:
            ok = x >= c
        elif cmp == 2.0:
            ok = x < c
        else:
            ok = x <= c
        if ok and not conj:
            return True
        if not ok and conj:
            return False
    return conj


@hot(nogil=True, inline="always")
def screen_passes(rows: np.ndarray, bounds: np.ndarray, count: int, values: np.ndarray, col: int) -> bool:
    """True if column `col` lies inside every interval of a screen (`esm.mission.screen`):
    `rows: (MAX_SCREEN, 2)` signal row and relative row (-1: absolute), `bounds: (MAX_SCREEN, 2)`
    open (lo, hi); nan fails. When it passes, every screened guard is false."""
    for j in range(count):
        x = values[rows[j, 0], col]
        lo, hi = bounds[j, 0], bounds[j, 1]
        if rows[j, 1] >= 0:
            y = values[rows[j, 1], col]
            lo, hi = y + lo, y + hi
        if not (lo < x and x < hi):
            return False
    return True


@hot(nogil=True, forceinline=True)
def first_ranked(ranked: np.ndarray, values: np.ndarray, col: int, t_row: int, ev: int, t_eps: float,
                 entered_at: np.ndarray, v: int, ops: np.ndarray, args: np.ndarray, starts: np.ndarray,
                 depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray, fast_n: np.ndarray,
                 stack: np.ndarray) -> int:
    """The first transition of `ranked` (local ids in precedence order, -1 ends it) that holds for
    the vehicle in column `col` of `values`, or -1. An event transition holds when its mask meets
    `ev`; before a guard is evaluated its `t_state` (row `t_row`) is set to `t_eps` (engine time
    + epsilon) [s] minus vehicle `v`'s entry time into the guard's state (`entered_at[v, depth]`).
    Shared by the compiled sim pipeline and the engine's compiled per-tick path."""
    for r in range(len(ranked)):
        p = ranked[r]
        if p < 0:
            break
        if event_mask[p] != 0:
            ok = (ev & event_mask[p]) != 0
        else:
            values[t_row, col] = t_eps - entered_at[v, depth[p]]
            if fast_n[p] != 0:
                ok = holds_fast(fast[p], fast_n[p], values, col)
            else:
                ok = holds(ops, args, starts[p], starts[p + 1], values, col, stack)
        if ok:
            return p
    return -1

