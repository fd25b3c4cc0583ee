"""The per-tick engine's numeric work in one compiled call: for a small batch on a rig that steps
tick by tick (the MAVLink rig, hardware, test rigs), numpy's per-call overhead on (N,)-sized rows
is most of the engine's cost (~45 us of a MAVLink tick at N = 1, for work of well under 1 us).

`rows(...)` writes the engine's rows of one tick -- `t_mission`, `t_attempt`, the rate-limited
setpoints and the tracking errors -- operation for operation as `esm.engine.batch.BatchEngine`'s
numpy code (`np.minimum`/`np.maximum` with their NaN propagation, `wrap_nearest` = numpy's
`wrap_nearest_np`, sqrt(x^2 + y^2)). `first_holding(...)` then tries each running vehicle's
transitions in its leaf's precedence order on the packed program (`esm.engine.pack`, the guard
VM of `esm.mission.guardvm`, the same IEEE semantics as the numpy guard closures) and writes the
local id of the first that holds, or -1; an `on:` transition holds when its event bit was raised
this tick. Afterwards the `t_state` row is what the numpy path leaves there (`last_depth` >= 0:
now + 1 ns - entered_at[:, last_depth], the deepest clock the occupied leaves' guards read), so
that what an observer samples next tick does not depend on the path.

Arrays: values (N_SIGNALS, N) float64, target (4, N), slew (4,) the largest step per tick,
attempt_start (N,) [s], entered_at (N, D) [s], leaf (N,) int64, running (N,) bool, events (N,)
int64 bit masks, fired (N,) int64 (out); the program's arrays as `CompiledProgram` names them;
stack: scratch of at least len(ops) floats.
"""

from __future__ import annotations

import math

import numpy as np

from esm.angles import wrap_nearest
from esm.jit import hot
from esm.mission.guardvm import first_ranked
from esm.signals import INDEX

_T_MISSION, _T_ATTEMPT, _T_STATE = INDEX["t_mission"], INDEX["t_attempt"], INDEX["t_state"]
_N, _E, _H, _YAW = INDEX["n"], INDEX["e"], INDEX["h"], INDEX["yaw"]
_NSP, _ESP, _HSP, _YSP = INDEX["n_sp"], INDEX["e_sp"], INDEX["h_sp"], INDEX["yaw_sp"]
_ERR_N, _ERR_E, _ERR_H = INDEX["err_n"], INDEX["err_e"], INDEX["err_h"]
_ERR_YAW, _ERR_POS = INDEX["err_yaw"], INDEX["err_pos"]
_EPS_S = 1e-9  # as the numpy path: `after: 10 s` fires on the tick where 10 s have passed


@hot(forceinline=True)
def _minimum(a: float, b: float) -> float:
    """np.minimum of two floats (NaN if either is)."""
    return a if (a < b or a != a) else b


@hot(forceinline=True)
def _maximum(a: float, b: float) -> float:
    """np.maximum of two floats (NaN if either is)."""
    return a if (a > b or a != a) else b


@hot(nogil=True)
def rows(values: np.ndarray, target: np.ndarray, slew: np.ndarray, attempt_start: np.ndarray,
         now: float) -> None:
    """The engine rows of one tick for every vehicle (module docstring)."""
    for v in range(values.shape[1]):
        values[_T_MISSION, v] = now
        values[_T_ATTEMPT, v] = now - attempt_start[v]
        for r in range(4):
            sp = values[_NSP + r, v]
            step = target[r, v] - sp
            if r == 3:
                step = wrap_nearest(step)
            step = _maximum(_minimum(step, slew[r]), -slew[r])
            sp = sp + step
            if r == 3:
                sp = wrap_nearest(sp)
            values[_NSP + r, v] = sp
        en = values[_NSP, v] - values[_N, v]
        ee = values[_ESP, v] - values[_E, v]
        values[_ERR_N, v] = en
        values[_ERR_E, v] = ee
        values[_ERR_H, v] = values[_HSP, v] - values[_H, v]
        values[_ERR_YAW, v] = wrap_nearest(values[_YSP, v] - values[_YAW, v])
        values[_ERR_POS, v] = math.sqrt(en * en + ee * ee)


@hot(nogil=True)
def first_holding(values: np.ndarray, entered_at: np.ndarray, leaf: np.ndarray, running: np.ndarray,
                  events: np.ndarray, now: float, last_depth: int, order: np.ndarray, ops: np.ndarray,
                  args: np.ndarray, starts: np.ndarray, depth: np.ndarray, event_mask: np.ndarray,
                  fast: np.ndarray, fast_n: np.ndarray, stack: np.ndarray, fired: np.ndarray) -> int:
    """Each running vehicle's first holding transition (local id) into `fired`, -1 where none
    holds; returns how many fired (module docstring)."""
    count = 0
    for v in range(values.shape[1]):
        fired[v] = -1
        t_state = values[_T_STATE, v]
        if running[v]:
            lf = leaf[v] if leaf[v] >= 0 else 0
            p = first_ranked(order[lf], values, v, _T_STATE, events[v], now + _EPS_S, entered_at, v, ops,
                             args, starts, depth, event_mask, fast, fast_n, stack)
            if p >= 0:
                fired[v] = p
                count += 1
        values[_T_STATE, v] = now + _EPS_S - entered_at[v, last_depth] if last_depth >= 0 else t_state
    return count
