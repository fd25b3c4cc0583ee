"""The compiled mission pipeline: sim physics + sensing + PID + fitness + the engine's numeric
tick (times, setpoint slew, errors) + the mission's guards, for a whole batch, in one numba call
over many ticks. It returns to Python only when some vehicle's transition holds or the rig raised
an event (about ten times per flight), so `transitions` handles only the rare events.

Semantics are the engine's (`esm.engine.batch`): each tick every running vehicle is stepped, its
engine rows written, then its applicable transitions are tried in precedence order (outermost
state first); the first that holds is reported. Event transitions hold when their event bit was
raised in that tick. The call stops after the first tick in which any vehicle fired or raised an
event, so all vehicles stay in lockstep on one clock.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from esm.jit import hot
from esm.mission.guardvm import holds, holds_fast, screen_passes
from esm.rigs.sim import layout as L
from esm.rigs.sim.kernel import _write_signals, _write_truth, tick_inline
from esm.signals import INDEX

#: numba's disk cache of `run_ticks` is keyed on this file only, not on the kernel functions it
#: compiles in: keep equal to layout.LAYOUT_VERSION (and kernel.LAYOUT_VERSION) so a layout or
#: kernel change recompiles this file too
LAYOUT_VERSION = 13  # pipeline code revision 6

_N, _E, _H, _YAW = INDEX["n"], INDEX["e"], INDEX["h"], INDEX["yaw"]
_NSP, _YSP = INDEX["n_sp"], INDEX["yaw_sp"]
_ERR_N, _ERR_YAW, _ERR_POS = INDEX["err_n"], INDEX["err_yaw"], INDEX["err_pos"]
_T_STATE, _T_ATTEMPT, _T_MISSION = INDEX["t_state"], INDEX["t_attempt"], INDEX["t_mission"]
_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
_EPS_S = 1e-9  # as the Python engine: `after: 10 s` fires on the tick where 10 s have passed


@numba.njit(cache=True, inline="always")
def _wrap(x: float) -> float:
    """As the Python engine's `_wrap`, operation for operation (np.rint rounds half to even like
    np.round; math.floor would convert through an integer)."""
    return x - _TWO_PI * np.rint(x * _INV_TWO_PI)


@hot(nogil=True)
def _advance_vehicle(buf: np.ndarray, i: int, n_ticks: int, vticks: np.ndarray, dt: float, rng: np.ndarray,
                     gains: np.ndarray, params: np.ndarray, motors: np.ndarray, fit_table: np.ndarray,
                     rows: np.ndarray, activity: np.ndarray, scoring: np.ndarray, values: np.ndarray,
                     target: np.ndarray, slew: np.ndarray, entered_at: np.ndarray, attempt_start: np.ndarray,
                     leaf: np.ndarray, order: np.ndarray, ops: np.ndarray, args: np.ndarray, starts: np.ndarray,
                     depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray, fast_n: np.ndarray,
                     screen_rows: np.ndarray, screen_bounds: np.ndarray, screen_n: np.ndarray,
                     rest: np.ndarray, wcmd: np.ndarray, stack: np.ndarray, alpha: float, a_t: float,
                     b_t: float) -> tuple[int, int]:
    """Up to `n_ticks` ticks of vehicle i (state `buf`): physics, engine rows, guards in
    precedence order; stops after the first tick in which a transition holds or an event is
    raised. Advances `vticks[i]`. Returns (local id of the transition that holds or -1, event
    bits of the last tick). On ticks where the leaf's screen passes, only the guards it does not
    cover (`rest`) are evaluated: the others are then known to be false (`esm.mission.screen`).
    The tick loop lives here so that a whole run between two events is one call (a call per tick
    with this many arrays costs as much as the physics)."""
    lf = leaf[i]
    act = activity[i]
    sc = scoring[i]
    g = gains[i]
    s_rows, s_bounds, s_n = screen_rows[lf], screen_bounds[lf], screen_n[lf]
    for _ in range(n_ticks):
        t = (vticks[i] + 1) * dt
        ev = tick_inline(buf, rng, i, g, params, motors, fit_table, act, values[_NSP, i],
                   values[_NSP + 1, i], values[_NSP + 2, i], values[_YSP, i], sc, wcmd, alpha, a_t, b_t)
        vticks[i] += 1
        _write_signals(buf, i, rows, values)
        values[_T_MISSION, i] = t
        values[_T_ATTEMPT, i] = t - attempt_start[i]
        for r in range(4):  # rate-limited setpoint towards the target
            step = target[r, i] - values[_NSP + r, i]
            if r == 3:
                step = _wrap(step)
            step = min(max(step, -slew[r]), slew[r])
            values[_NSP + r, i] += step
        values[_YSP, i] = _wrap(values[_YSP, i])
        for r in range(3):
            values[_ERR_N + r, i] = values[_NSP + r, i] - values[_N + r, i]
        values[_ERR_YAW, i] = _wrap(values[_YSP, i] - values[_YAW, i])
        en, ee = values[_ERR_N, i], values[_ERR_N + 1, i]
        values[_ERR_POS, i] = math.sqrt(en * en + ee * ee)
        quiet = s_n > 0 and screen_passes(s_rows, s_bounds, s_n, values, i)
        ranked = rest[lf] if quiet else order[lf]
        for r in range(len(ranked)):
            p = ranked[r]
            if p < 0:
                break
            if event_mask[p] != 0:
                ok = (ev & event_mask[p]) != 0
            else:
                values[_T_STATE, i] = t + _EPS_S - entered_at[i, depth[p]]
                if fast_n[p] != 0:
                    ok = holds_fast(fast[p], fast_n[p], values, i)
                else:
                    ok = holds(ops, args, starts[p], starts[p + 1], values, i, stack)
            if ok:
                return p, ev
        if ev != 0:
            return -1, ev
    return -1, 0


@numba.njit(cache=True, nogil=True)
def run_ticks(state: np.ndarray, rng: np.ndarray, gains: np.ndarray, params: np.ndarray,
              motors: np.ndarray, fit_table: np.ndarray, rows: np.ndarray, truth: np.ndarray,
              activity: np.ndarray, scoring: np.ndarray, running: np.ndarray, values: np.ndarray,
              target: np.ndarray, slew: np.ndarray, entered_at: np.ndarray, attempt_start: np.ndarray,
              leaf: np.ndarray, order: np.ndarray, ops: np.ndarray, args: np.ndarray,
              starts: np.ndarray, depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray,
              fast_n: np.ndarray, screen_rows: np.ndarray, screen_bounds: np.ndarray, screen_n: np.ndarray,
              rest: np.ndarray, vticks: np.ndarray, limit_ticks: int, lockstep: bool, dt: float,
              fired: np.ndarray, raised: np.ndarray, sample_vehicles: np.ndarray, samples: np.ndarray,
              sample_truth: np.ndarray) -> int:
    """Advance the batch; return the ticks done (lockstep) or the most any vehicle did.

    state: (N_STATE, N); values: (N_SIGNALS, N) engine signal rows (read and written);
    target: (4, N) waypoint target; slew: (4,) max setpoint step per tick; entered_at: (N, D) [s];
    leaf: (N,) current leaf index; order: (n_leaves, P) local program ids in precedence order,
    -1 padded; ops/args/starts: packed programs (P); depth: (P,) owner depth for t_state;
    event_mask: (P,) event bits (non-zero: an `on:` transition); fast: (P, MAX_TERMS, TERM_WIDTH)
    and fast_n: (P,) programs that are plain `or`/`and` of comparisons (`guardvm.fast_terms`;
    fast_n = 0: use the stack machine); screen_rows: (n_leaves, MAX_SCREEN, 2), screen_bounds:
    (n_leaves, MAX_SCREEN, 2), screen_n: (n_leaves,) each leaf's screen (`esm.mission.screen`; count 0:
    no screen), rest: (n_leaves, P) like `order`, the guards it does not cover; vticks: (N,) ticks
    each vehicle has done (updated).

    lockstep: every vehicle advances tick by tick and the call ends after the first tick in which
    any vehicle fired or raised an event (at most `len(samples)` ticks; samples: (T, N_SIGNALS, K)
    and sample_truth: (T, N_TRUTH, K) receive `sample_vehicles` (K,) every tick).
    Otherwise each vehicle runs on its own until its own transition or event, or `limit_ticks`
    (vehicles are independent between events, so the records are the same as in lockstep).
    Out: fired (N,) local id or -1, raised (N,) event bits of each vehicle's last tick."""
    n = state.shape[1]
    bufs = np.ascontiguousarray(state.T)
    wcmd = np.zeros(L.MAX_MOTORS)
    stack = np.empty(max(len(ops), 1))
    alpha = 1.0 - math.exp(-params[L.P_DT] / params[L.P_NSUB] / params[L.P_TAU_MOT])
    a_t = math.exp(-params[L.P_DT] / params[L.P_TURB_TAU])
    b_t = math.sqrt(1.0 - a_t * a_t)
    for i in range(n):
        fired[i] = -1
        raised[i] = 0
    done = 0
    if lockstep:
        for k in range(min(len(samples), limit_ticks - vticks.max())):
            stop = False
            for i in range(n):
                if not running[i]:
                    continue
                hit, ev = _advance_vehicle(bufs[i], i, 1, vticks, dt, rng, gains, params, motors, fit_table, rows,
                                           activity, scoring, values, target, slew, entered_at, attempt_start,
                                           leaf, order, ops, args, starts, depth, event_mask, fast, fast_n, screen_rows,
                                           screen_bounds, screen_n, rest, wcmd,
                                           stack, alpha, a_t, b_t)
                if hit >= 0 or ev != 0:
                    fired[i] = hit
                    raised[i] = ev
                    stop = True
            for j in range(len(sample_vehicles)):
                v = sample_vehicles[j]
                _write_truth(bufs[v], v, truth)
                for s in range(values.shape[0]):
                    samples[k, s, j] = values[s, v]
                for s in range(truth.shape[0]):
                    sample_truth[k, s, j] = truth[s, v]
            done = k + 1
            if stop:
                break
    else:
        for i in range(n):
            if not running[i]:
                continue
            start = vticks[i]
            hit, ev = _advance_vehicle(bufs[i], i, limit_ticks - start, vticks, dt, rng, gains, params, motors,
                                       fit_table, rows, activity, scoring, values, target, slew, entered_at,
                                       attempt_start, leaf, order, ops, args, starts, depth, event_mask, fast,
                                       fast_n, screen_rows, screen_bounds, screen_n, rest, wcmd, stack,
                                       alpha, a_t, b_t)
            fired[i] = hit
            raised[i] = ev
            done = max(done, vticks[i] - start)
    for i in range(n):
        for s in range(bufs.shape[1]):
            state[s, i] = bufs[i, s]
        _write_truth(bufs[i], i, truth)
    return done
