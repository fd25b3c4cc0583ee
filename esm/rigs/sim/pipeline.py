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
from esm.rigs.sim.kernel import W, copy_lane, load_lane, motor_lag, store_lane, tick_block, write_signals, write_truth
from esm.signals import INDEX

#: numba's disk cache of `run_ticks` is keyed on this file only, not on the kernel functions it
#: compiles in: keep equal to layout.LAYOUT_VERSION (and kernel.LAYOUT_VERSION) so a layout or
#: kernel change recompiles this file too
LAYOUT_VERSION = 14  # pipeline code revision 7

_N, _E, _H, _YAW = INDEX["n"], INDEX["e"], INDEX["h"], INDEX["yaw"]
_NSP, _YSP = INDEX["n_sp"], INDEX["yaw_sp"]
_ERR_N, _ERR_YAW, _ERR_POS = INDEX["err_n"], INDEX["err_yaw"], INDEX["err_pos"]
_T_STATE, _T_ATTEMPT, _T_MISSION = INDEX["t_state"], INDEX["t_attempt"], INDEX["t_mission"]
_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
_EPS_S = 1e-9
KEEP_NUM, KEEP_DEN = 1, 2  # as the Python engine: `after: 10 s` fires on the tick where 10 s have passed


@numba.njit(cache=True, inline="always")
def _wrap(x: float) -> float:
    """As the Python engine's `_wrap`, operation for operation (np.rint rounds half to even like
    np.round; math.floor would convert through an integer)."""
    return x - _TWO_PI * np.rint(x * _INV_TWO_PI)


@hot(nogil=True, forceinline=True)
def _engine_tick(X: np.ndarray, i: int, v: int, ev: int, vticks: np.ndarray, dt: float, rows: np.ndarray,
                 values: np.ndarray, target: np.ndarray, slew: np.ndarray, entered_at: np.ndarray,
                 attempt_start: np.ndarray, leaf: np.ndarray, order: np.ndarray, ops: np.ndarray,
                 args: np.ndarray, starts: np.ndarray, depth: np.ndarray, event_mask: np.ndarray,
                 fast: np.ndarray, fast_n: np.ndarray, screen_rows: np.ndarray, screen_bounds: np.ndarray,
                 screen_n: np.ndarray, rest: np.ndarray, stack: np.ndarray) -> int:
    """The engine's part of one tick of vehicle v, after the physics of lane i of block X: its
    tick count, signal rows, times, the rate-limited setpoint (also written to the lane for the
    next tick), errors, then its guards in precedence order. Returns the local id of the first
    transition that holds, or -1. On ticks where the leaf's screen passes, only the guards it
    does not cover (`rest`) are evaluated: the others are then known to be false
    (`esm.mission.screen`)."""
    lf = leaf[v]
    vticks[v] += 1
    t = vticks[v] * dt
    write_signals(X, i, rows, values, v)
    values[_T_MISSION, v] = t
    values[_T_ATTEMPT, v] = t - attempt_start[v]
    for r in range(4):  # rate-limited setpoint towards the target
        step = target[r, v] - values[_NSP + r, v]
        if r == 3:
            step = _wrap(step)
        step = min(max(step, -slew[r]), slew[r])
        values[_NSP + r, v] += step
    values[_YSP, v] = _wrap(values[_YSP, v])
    for r in range(4):
        X[(L.B_SP + r) * W + i] = values[_NSP + r, v]
    for r in range(3):
        values[_ERR_N + r, v] = values[_NSP + r, v] - values[_N + r, v]
    values[_ERR_YAW, v] = _wrap(values[_YSP, v] - values[_YAW, v])
    en, ee = values[_ERR_N, v], values[_ERR_N + 1, v]
    values[_ERR_POS, v] = math.sqrt(en * en + ee * ee)
    s_n = screen_n[lf]
    quiet = s_n > 0 and screen_passes(screen_rows[lf], screen_bounds[lf], s_n, values, v)
    ranked = rest[lf] if quiet else order[lf]
    for r in range(len(ranked)):
        p = ranked[r]
        if p < 0:
            break
        if event_mask[p] != 0:
            ok = (ev & event_mask[p]) != 0
        else:
            values[_T_STATE, v] = t + _EPS_S - entered_at[v, depth[p]]
            if fast_n[p] != 0:
                ok = holds_fast(fast[p], fast_n[p], values, v)
            else:
                ok = holds(ops, args, starts[p], starts[p + 1], values, v, stack)
        if ok:
            return p
    return -1


@hot(nogil=True)
def _fly(blocks: np.ndarray, rngs: np.ndarray, evs: np.ndarray, lane_v: np.ndarray, lane_of: np.ndarray,
         n_live: int, state: np.ndarray, rng: np.ndarray, params: np.ndarray, fit_table: np.ndarray,
         alpha: float, a_t: float, b_t: float, vticks: np.ndarray, start: np.ndarray, limit_ticks: int,
         lock_ticks: int, lockstep: bool, dt: float, rows: np.ndarray, truth: np.ndarray, values: np.ndarray,
         target: np.ndarray, slew: np.ndarray, entered_at: np.ndarray, attempt_start: np.ndarray,
         leaf: np.ndarray, order: np.ndarray, ops: np.ndarray, args: np.ndarray, starts: np.ndarray,
         depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray, fast_n: np.ndarray,
         screen_rows: np.ndarray, screen_bounds: np.ndarray, screen_n: np.ndarray, rest: np.ndarray,
         stack: np.ndarray, fired: np.ndarray, raised: np.ndarray, sample_vehicles: np.ndarray,
         samples: np.ndarray, sample_truth: np.ndarray) -> int:
    """The tick loop of `run_ticks` over the loaded lane blocks (`lane_v`: vehicle per lane or -1,
    `lane_of`: lane per vehicle or -1, the first `n_live` lanes live), without reference counting
    (`esm.jit`): a view of a block per tick and lane would otherwise cost two atomic operations.
    Lockstep runs at most `lock_ticks`. Returns the ticks done (lockstep) or the most any vehicle
    that left did."""
    n_start = n_live
    done = 0
    k = 0
    while n_live > 0:
        if lockstep and k >= lock_ticks:
            break
        for b in range((n_live + W - 1) // W):
            tick_block(blocks[b], rngs[b], evs[b], params, fit_table, alpha, a_t, b_t)
        stop = False
        left = False
        for p in range(((n_live + W - 1) // W) * W):
            v = lane_v[p]
            if v < 0:
                continue
            b, i = p // W, p % W
            ev = evs[b, i]
            hit = _engine_tick(blocks[b], i, v, ev, vticks, dt, rows, values, target, slew, entered_at,
                               attempt_start, leaf, order, ops, args, starts, depth, event_mask, fast,
                               fast_n, screen_rows, screen_bounds, screen_n, rest, stack)
            if hit >= 0 or ev != 0:
                fired[v] = hit
                raised[v] = ev
                stop = True
            if not lockstep and (hit >= 0 or ev != 0 or vticks[v] >= limit_ticks):
                store_lane(blocks[b], rngs[b], i, state, rng, v)
                done = max(done, vticks[v] - start[v])
                lane_v[p] = -1
                lane_of[v] = -1
                left = True
        if lockstep:
            for j in range(len(sample_vehicles)):
                v = sample_vehicles[j]
                p = lane_of[v]
                write_truth(blocks[p // W], p % W, truth, v)
                for s in range(values.shape[0]):
                    samples[k, s, j] = values[s, v]
                for s in range(truth.shape[0]):
                    sample_truth[k, s, j] = truth[s, v]
            k += 1
            done = k
            if stop:
                break
        elif left:
            n_live = _compact(blocks, rngs, lane_v, lane_of)
            if n_live * KEEP_DEN < n_start * KEEP_NUM:
                break
    return done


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

    The running vehicles are packed into lane blocks (`esm.rigs.sim.kernel`) and advanced tick by
    tick, block after block; after each tick the engine part runs for each vehicle.
    lockstep: the call ends after the first tick in which any vehicle fired or raised an event
    (at most `len(samples)` ticks; samples: (T, N_SIGNALS, K) and sample_truth: (T, N_TRUTH, K)
    receive `sample_vehicles` (K,) every tick).
    Otherwise a vehicle leaves its lane at its own transition or event, or at `limit_ticks`, and
    the last live lane moves into the gap, so the blocks stay full (vehicles are independent
    between events, so the records are the same as in lockstep).
    Out: fired (N,) local id or -1, raised (N,) event bits of each vehicle's last tick."""
    n = state.shape[1]
    stack = np.empty(max(len(ops), 1))
    alpha, a_t, b_t = motor_lag(params)
    live = np.flatnonzero(running & ((vticks < limit_ticks) | lockstep))
    for v in range(n):
        fired[v] = -1
        raised[v] = 0
    n_live = len(live)
    nb = (n_live + W - 1) // W
    blocks = np.empty((max(nb, 1), L.N_BLOCK * W))
    rngs = np.empty((max(nb, 1), W), np.uint64)
    evs = np.zeros((max(nb, 1), W), np.int64)
    lane_v = np.full(nb * W, -1, np.int64)  # vehicle in each lane (block * W + lane), -1 unused
    lane_of = np.full(n, -1, np.int64)
    start = vticks.copy()
    sp = values[_NSP:_NSP + 4]
    for p in range(nb * W):
        v = live[p] if p < n_live else live[(p // W) * W]
        load_lane(blocks[p // W], rngs[p // W], p % W, state, rng, v, gains, motors, activity[v], sp,
                  scoring[v])
        if p < n_live:
            lane_v[p] = v
            lane_of[v] = p
    done = _fly(blocks, rngs, evs, lane_v, lane_of, n_live, state, rng, params, fit_table, alpha, a_t, b_t,
                vticks, start, limit_ticks, min(len(samples), limit_ticks - start.max()), lockstep, dt, rows, truth, values, target, slew, entered_at,
                attempt_start, leaf, order, ops, args, starts, depth, event_mask, fast, fast_n, screen_rows,
                screen_bounds, screen_n, rest, stack, fired, raised, sample_vehicles, samples, sample_truth)
    for p in range(len(lane_v)):
        v = lane_v[p]
        if v >= 0:
            store_lane(blocks[p // W], rngs[p // W], p % W, state, rng, v)
            done = max(done, vticks[v] - start[v])
    for v in range(n):  # truth of every vehicle, as `SimRig.advance` leaves it
        load_lane(blocks[0], rngs[0], 0, state, rng, v, gains, motors, activity[v], sp, scoring[v])
        write_truth(blocks[0], 0, truth, v)
    return done


@hot(nogil=True)
def _compact(blocks: np.ndarray, rngs: np.ndarray, lane_v: np.ndarray, lane_of: np.ndarray) -> int:
    """Move the last live lanes into the gaps before them; return the number of live lanes (now
    lanes 0 .. count - 1)."""
    lo, hi = 0, len(lane_v) - 1
    while True:
        while lo < len(lane_v) and lane_v[lo] >= 0:
            lo += 1
        while hi >= 0 and lane_v[hi] < 0:
            hi -= 1
        if hi < lo:
            return lo
        copy_lane(blocks[hi // W], rngs[hi // W], hi % W, blocks[lo // W], rngs[lo // W], lo % W)
        v = lane_v[hi]
        lane_v[lo], lane_of[v] = v, lo
        lane_v[hi] = -1
