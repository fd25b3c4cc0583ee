"""The compiled mission pipeline: sim physics + sensing + PID + fitness + the engine's numeric
tick (times, setpoint slew, errors) + the mission's guards, for a whole batch, in one numba call
over many ticks. It returns to Python only when some vehicle's transition holds or the rig raised
an event (about ten times per flight), so `transitions` handles only the rare events.

Semantics are the engine's (`esm.engine.batch`): each tick every running vehicle is stepped, its
engine rows written, then its applicable transitions are tried in precedence order (outermost
state first); the first that holds is reported. Event transitions hold when their event bit was
raised in that tick.

The running vehicles are packed into the kernel's lane blocks (`esm.rigs.sim.kernel`), together
with their column of the engine's `values` and their target, attempt start and tick count
(`layout.B_VALUES` ...). Each tick runs the physics of every block, then the engine's numeric rows
of every lane as one more vectorised phase (signals, times, setpoint slew, errors), then each
vehicle's guards in scalar code, reading the block's values rows. A vehicle's `values` column is
written back when it leaves its lane.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from esm.angles import wrap_nearest
from esm.jit import hot
from esm.mission.guardvm import first_ranked, screen_passes
from esm.mission.program import CompiledProgram
from esm.rigs.sim import layout as L
from esm.rigs.sim.kernel import W, tick_blocks
from esm.rigs.sim.lanes import SIGNAL_NAMES, SIGNAL_STATE, copy_lane, load_lane, motor_lag, store_lane, write_truth
from esm.signals import INDEX, N_SIGNALS

_NSP = INDEX["n_sp"]
_ERR_N, _ERR_YAW, _ERR_POS = INDEX["err_n"], INDEX["err_yaw"], INDEX["err_pos"]
_T_STATE, _T_ATTEMPT, _T_MISSION = INDEX["t_state"], INDEX["t_attempt"], INDEX["t_mission"]
_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
_EPS_S = 1e-9  # as the Python engine: `after: 10 s` fires on the tick where 10 s have passed
#: the block row that holds each `values` row: a rig signal is read where the kernel keeps it
#: (its state row), an engine signal from the lane's values rows (B_VALUES + row)
BLOCK_ROW = L.B_VALUES + np.arange(N_SIGNALS, dtype=np.int64)
BLOCK_ROW[[INDEX[name] for name in SIGNAL_NAMES]] = SIGNAL_STATE
_T_STATE_ROW = L.B_VALUES + _T_STATE
_CONSECUTIVE = (INDEX["e_sp"], INDEX["h_sp"], INDEX["yaw_sp"], INDEX["err_e"], INDEX["err_h"])
if _CONSECUTIVE != (_NSP + 1, _NSP + 2, _NSP + 3, _ERR_N + 1, _ERR_N + 2):
    raise RuntimeError("esm.signals: setpoint rows must be consecutive n, e, h, yaw and error rows n, e, h")


def block_program(program: CompiledProgram) -> CompiledProgram:
    """The engine's packed program with every signal row replaced by its block row (`BLOCK_ROW`),
    so that the guards read a lane block (`(N_BLOCK, W)`) directly."""
    return program.with_rows(BLOCK_ROW)


@hot(nogil=True, forceinline=True)
def _engine_rows(X: np.ndarray, nl: int, dt: float, slew_n: float, slew_e: float, slew_h: float,
                 slew_yaw: float) -> None:
    """Vector phase after the physics: each lane's tick count, times, the rate-limited setpoint
    towards the target (also the kernel's setpoint for the next tick) and the errors, in the
    lane's values rows; operation for operation as the Python engine. (Inner loops are written
    out: LLVM vectorises only innermost loops.) The rig signals stay in the state rows, where
    the guards read them (`BLOCK_ROW`)."""
    for i in range(nl):
        vt = X[L.B_VTICKS * W + i] + 1.0
        X[L.B_VTICKS * W + i] = vt
        t = vt * dt
        val = L.B_VALUES * W + i
        X[val + _T_MISSION * W] = t
        X[val + _T_ATTEMPT * W] = t - X[L.B_ATTEMPT_T0 * W + i]
        tg, sp = L.B_TARGET * W + i, val + _NSP * W
        sp_n = X[sp] + min(max(X[tg] - X[sp], -slew_n), slew_n)
        sp_e = X[sp + W] + min(max(X[tg + W] - X[sp + W], -slew_e), slew_e)
        sp_h = X[sp + 2 * W] + min(max(X[tg + 2 * W] - X[sp + 2 * W], -slew_h), slew_h)
        sp_y = wrap_nearest(X[sp + 3 * W] + min(max(wrap_nearest(X[tg + 3 * W] - X[sp + 3 * W]), -slew_yaw), slew_yaw))
        X[sp], X[sp + W], X[sp + 2 * W], X[sp + 3 * W] = sp_n, sp_e, sp_h, sp_y
        X[L.B_SP * W + i], X[(L.B_SP + 1) * W + i] = sp_n, sp_e
        X[(L.B_SP + 2) * W + i], X[(L.B_SP + 3) * W + i] = sp_h, sp_y
        en, ee = sp_n - X[L.S_N_EST * W + i], sp_e - X[L.S_E_EST * W + i]
        X[val + _ERR_N * W], X[val + (_ERR_N + 1) * W] = en, ee
        X[val + (_ERR_N + 2) * W] = sp_h - X[L.S_HF * W + i]
        X[val + _ERR_YAW * W] = wrap_nearest(sp_y - X[L.S_YAW * W + i])
        X[val + _ERR_POS * W] = math.sqrt(en * en + ee * ee)


@hot(nogil=True, forceinline=True)
def _screen_block(values: np.ndarray, nl: int, rows: np.ndarray, bounds: np.ndarray, count: int,
                  quiet: np.ndarray) -> None:
    """`guardvm.screen_passes` for the nl lanes of one block's values rows at once (they share
    the leaf whose screen this is): quiet[i] = 1 where lane i lies inside every interval."""
    for i in range(nl):
        quiet[i] = 1
    for j in range(count):
        r, rel = rows[j, 0], rows[j, 1]
        lo, hi = bounds[j, 0], bounds[j, 1]
        if rel >= 0:
            for i in range(nl):
                x, y = values[r, i], values[rel, i]
                quiet[i] &= (y + lo < x) & (x < y + hi)
        else:
            for i in range(nl):
                x = values[r, i]
                quiet[i] &= (lo < x) & (x < hi)


@hot(nogil=True, forceinline=True)
def _first_holding(values: np.ndarray, i: int, v: int, ev: int, t: float, lf: int, quiet: bool,
                   entered_at: np.ndarray, order: np.ndarray, ops: np.ndarray, args: np.ndarray,
                   starts: np.ndarray, depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray,
                   fast_n: np.ndarray, rest: np.ndarray, stack: np.ndarray) -> int:
    """Vehicle v's guards in precedence order, on its values column i (of a block's values rows)
    at engine time t [s] in leaf lf; returns the local id of the first transition that holds, or
    -1. When the leaf's screen passed (`quiet`), only the guards it does not cover (`rest`) are
    evaluated: the others are then known to be false (`esm.mission.screen`)."""
    return first_ranked(rest[lf] if quiet else order[lf], values, i, _T_STATE_ROW, ev, t + _EPS_S, entered_at,
                        v, ops, args, starts, depth, event_mask, fast, fast_n, stack)


@hot(nogil=True)
def _load(blocks: np.ndarray, rngs: np.ndarray, p: int, v: int, state: np.ndarray, rng: np.ndarray,
          gains: np.ndarray, motors: np.ndarray, activity: np.ndarray, scoring: np.ndarray, values: np.ndarray,
          target: np.ndarray, attempt_start: np.ndarray, vticks: np.ndarray) -> None:
    """Lane p (block p // W) := vehicle v: kernel rows (`lanes.load_lane`) and engine rows."""
    X, i = blocks[p // W], p % W
    load_lane(X, rngs[p // W], i, state, rng, v, gains, motors, activity[v], values[_NSP:_NSP + 4], scoring[v])
    for s in range(N_SIGNALS):
        X[(L.B_VALUES + s) * W + i] = values[s, v]
    for r in range(4):
        X[(L.B_TARGET + r) * W + i] = target[r, v]
    X[L.B_ATTEMPT_T0 * W + i] = attempt_start[v]
    X[L.B_VTICKS * W + i] = vticks[v]


@hot(nogil=True)
def _store(blocks: np.ndarray, rngs: np.ndarray, p: int, v: int, state: np.ndarray, rng: np.ndarray,
           values: np.ndarray, vticks: np.ndarray) -> None:
    """Vehicle v := lane p: state, RNG, values column and tick count."""
    X, i = blocks[p // W], p % W
    store_lane(X, rngs[p // W], i, state, rng, v)
    for s in range(N_SIGNALS):
        values[s, v] = X[BLOCK_ROW[s] * W + i]
    vticks[v] = int(X[L.B_VTICKS * W + i])


@hot(nogil=True)
def _fly(blocks: np.ndarray, rngs: np.ndarray, evs: np.ndarray, grid: np.ndarray, lane_v: np.ndarray,
         lane_of: np.ndarray, n_live: int, state: np.ndarray, rng: np.ndarray, params: np.ndarray,
         fit_table: np.ndarray, alpha: float, a_t: float, b_t: float, slew: np.ndarray, vticks: np.ndarray,
         start: np.ndarray, limit_ticks: int, lock_ticks: int, lockstep: bool, dt: float, truth: np.ndarray,
         values: np.ndarray, entered_at: np.ndarray, leaf: np.ndarray, order: np.ndarray, ops: np.ndarray,
         args: np.ndarray, starts: np.ndarray, depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray,
         fast_n: np.ndarray, screen_rows: np.ndarray, screen_bounds: np.ndarray, screen_n: np.ndarray,
         rest: np.ndarray, stack: np.ndarray, quiet: np.ndarray, fired: np.ndarray, raised: np.ndarray,
         sample_vehicles: np.ndarray, samples: np.ndarray, sample_truth: np.ndarray) -> int:
    """The tick loop of `run_ticks` over the loaded lane blocks (`lane_v`: vehicle per lane or -1,
    `lane_of`: lane per vehicle or -1, the first `n_live` lanes live; `grid`: the blocks as
    (blocks, N_BLOCK, W)), without reference counting (`esm.jit`): a view per tick and lane would
    otherwise cost two atomic operations. Lockstep runs at most `lock_ticks`. Returns the ticks
    done (lockstep) or the most any vehicle that left did."""
    done = 0
    k = 0
    nl = blocks.shape[1] // L.N_BLOCK  # = W, read from the array (see `kernel.tick_blocks`)
    while n_live > 0:
        if lockstep and k >= lock_ticks:
            break
        nb = (n_live + W - 1) // W
        tick_blocks(blocks, rngs, evs, n_live, params, fit_table, alpha, a_t, b_t)
        for b in range(nb):
            _engine_rows(blocks[b], nl, dt, slew[0], slew[1], slew[2], slew[3])
        stop = False
        left = False
        screened = -1
        for p in range(nb * W):
            v = lane_v[p]
            if v < 0:
                continue
            b, i = p // W, p % W
            vals = grid[b]
            if b != screened:  # screen the block's lanes together when they share the leaf
                screened = b
                lf0, same = leaf[v], True
                for q in range(b * W, b * W + W):
                    same = same and (lane_v[q] < 0 or leaf[lane_v[q]] == lf0)
                if same and screen_n[lf0] > 0:
                    _screen_block(vals, nl, screen_rows[lf0], screen_bounds[lf0], screen_n[lf0], quiet)
                else:
                    for q in range(W):
                        u = lane_v[b * W + q]
                        lq = leaf[u] if u >= 0 else lf0
                        quiet[q] = screen_n[lq] > 0 and screen_passes(screen_rows[lq], screen_bounds[lq],
                                                                        screen_n[lq], vals, q)
            ev = evs[b, i]
            t = blocks[b, L.B_VTICKS * W + i] * dt
            hit = _first_holding(vals, i, v, ev, t, leaf[v], quiet[i] != 0, entered_at, order, ops, args, starts,
                                 depth, event_mask, fast, fast_n, rest, stack)
            if hit >= 0 or ev != 0:
                fired[v] = hit
                raised[v] = ev
                stop = True
            if not lockstep and (hit >= 0 or ev != 0 or blocks[b, L.B_VTICKS * W + i] >= limit_ticks):
                _store(blocks, rngs, p, v, state, rng, values, vticks)
                write_truth(blocks[b], i, truth, v)
                done = max(done, vticks[v] - start[v])
                lane_v[p] = -1
                lane_of[v] = -1
                left = True
        if lockstep:
            for j in range(len(sample_vehicles)):
                v = sample_vehicles[j]
                p = lane_of[v]
                b, i = p // W, p % W
                for s in range(N_SIGNALS):  # a vehicle that is not running keeps its values
                    samples[k, s, j] = blocks[b, BLOCK_ROW[s] * W + i] if p >= 0 else values[s, v]
                if p >= 0:
                    write_truth(blocks[b], i, truth, v)
                for s in range(truth.shape[0]):
                    sample_truth[k, s, j] = truth[s, v]
            k += 1
            done = k
            if stop:
                break
        elif left:
            n_live = _compact(blocks, rngs, lane_v, lane_of)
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


@numba.njit(cache=True, nogil=True)
def run_ticks(state: np.ndarray, rng: np.ndarray, gains: np.ndarray, params: np.ndarray,
              motors: np.ndarray, fit_table: np.ndarray, truth: np.ndarray,
              activity: np.ndarray, scoring: np.ndarray, running: np.ndarray, values: np.ndarray,
              target: np.ndarray, slew: np.ndarray, entered_at: np.ndarray, attempt_start: np.ndarray,
              leaf: np.ndarray, order: np.ndarray, ops: np.ndarray, args: np.ndarray,
              starts: np.ndarray, depth: np.ndarray, event_mask: np.ndarray, fast: np.ndarray,
              fast_n: np.ndarray, screen_rows: np.ndarray, screen_bounds: np.ndarray, screen_n: np.ndarray,
              rest: np.ndarray, vticks: np.ndarray, limit_ticks: int, lockstep: bool, dt: float,
              fired: np.ndarray, raised: np.ndarray, sample_vehicles: np.ndarray, samples: np.ndarray,
              sample_truth: np.ndarray) -> int:
    """Advance the batch; return the ticks done (lockstep) or the most any vehicle did.

    state: (N_STATE, N); values: (N_SIGNALS, N) engine signal rows (read and written; the rig
    rows at `esm.signals.INDEX`); target: (4, N) waypoint target; slew: (4,) max setpoint step
    per tick; entered_at: (N, D) [s];
    leaf: (N,) current leaf index; order: (n_leaves, P) local program ids in precedence order,
    -1 padded; ops/args/starts: packed programs (P); depth: (P,) owner depth for t_state;
    event_mask: (P,) event bits (non-zero: an `on:` transition); fast: (P, MAX_TERMS, TERM_WIDTH)
    and fast_n: (P,) programs that are plain `or`/`and` of comparisons (`guardvm.fast_terms`;
    fast_n = 0: use the stack machine); screen_rows: (n_leaves, MAX_SCREEN, 2), screen_bounds:
    (n_leaves, MAX_SCREEN, 2), screen_n: (n_leaves,) each leaf's screen (`esm.mission.screen`; count 0:
    no screen), rest: (n_leaves, P) like `order`, the guards it does not cover; vticks: (N,) ticks
    each vehicle has done (updated).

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
    nb = max((n_live + W - 1) // W, 1)
    blocks = np.zeros((nb, L.N_BLOCK * W))  # scratch rows start as numbers (garbage could be subnormal)
    rngs = np.empty((nb, W), np.uint64)
    evs = np.zeros((nb, W), np.int64)
    lane_v = np.full(nb * W, -1, np.int64)  # vehicle in each lane (block * W + lane), -1 unused
    lane_of = np.full(n, -1, np.int64)
    start = vticks.copy()
    for p in range(nb * W):  # unused lanes fly a copy of their block's first vehicle
        if n_live == 0:
            break
        v = live[p] if p < n_live else live[(p // W) * W]
        _load(blocks, rngs, p, v, state, rng, gains, motors, activity, scoring, values, target, attempt_start,
              vticks)
        if p < n_live:
            lane_v[p] = v
            lane_of[v] = p
    spare = np.zeros((1, L.N_BLOCK * W))
    spare_rng = np.empty((1, W), np.uint64)
    for v in range(n):  # truth of the vehicles that do not fly this call, from their state (the
        if lane_of[v] < 0:  # others' is written when they leave their lane)
            _load(spare, spare_rng, 0, v, state, rng, gains, motors, activity, scoring, values, target,
                  attempt_start, vticks)
            write_truth(spare[0], 0, truth, v)
    lock_ticks = min(len(samples), limit_ticks - start.max())
    done = _fly(blocks, rngs, evs, blocks.reshape(nb, L.N_BLOCK, W), lane_v, lane_of, n_live, state, rng,
                params, fit_table, alpha, a_t, b_t, slew, vticks, start, limit_ticks, lock_ticks, lockstep, dt,
                truth, values, entered_at, leaf, order, ops, args, starts, depth, event_mask, fast, fast_n,
                screen_rows, screen_bounds, screen_n, rest, stack, np.zeros(W, np.uint8), fired, raised,
                sample_vehicles, samples, sample_truth)
    for p in range(len(lane_v)):
        v = lane_v[p]
        if v >= 0:
            _store(blocks, rngs, p, v, state, rng, values, vticks)
            write_truth(blocks[p // W], p % W, truth, v)
            done = max(done, vticks[v] - start[v])
    return done
