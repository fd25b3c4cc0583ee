"""The paper's per-cycle compound fitness (Appendix A), as a numba scalar and a numpy twin.

f_cycle = f_p + f_h + f_psi + f_a + f_vh + f_vv + f_omega + f_l, each term in [0, 1] per
component (f_a and f_omega have two components each), so f_cycle is in [0, 10]; accumulated at
250 Hz over a 60 s trial the maximum is 150,000.

Piecewise score of an error magnitude `e` against range `l` and core range `l_c`:
    f(e, l, l_c) = max((l - e) / (4 (l - l_c)), 0)   if e > l_c
                 = 3 (l_c - e) / (4 l_c) + 1/4        otherwise
so f(0) = 1, f(l_c) = 1/4 (continuous), f(l) = 0.

Limits array `limits: (14,) float64` in SI (m, rad, m/s, rad/s), order `LIMIT_NAMES`. The
defaults `DEFAULT_LIMITS` are the paper's values; missions pass their own. The compiled
`components` take `fitness_table(limits)`: (2, 14), the limits and, per (l, l_c) pair, the two
slopes 1/(4 (l - l_c)) and 3/(4 l_c), so that a cycle costs multiplications, not nine divisions.
"""

from __future__ import annotations

import math

import numpy as np

from esm.angles import wrap_atan2_np, wrap_up
from esm.jit import hot

LIMIT_NAMES: tuple[str, ...] = (
    "l_p", "l_pc", "l_h", "l_hc", "l_psi", "l_psic", "l_a", "l_ac",
    "l_vh", "l_vhc", "l_vv", "l_vvc", "l_omega", "l_omegac",
)
L_P, L_PC, L_H, L_HC, L_PSI, L_PSIC, L_A, L_AC, L_VH, L_VHC, L_VV, L_VVC, L_W, L_WC = range(14)
N_LIMITS = len(LIMIT_NAMES)

_D = math.pi / 180.0
_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI
DEFAULT_LIMITS: np.ndarray = np.array([
    0.2, 0.07, 0.2, 0.03, 30 * _D, 10 * _D, 15 * _D, 3 * _D,
    1.0, 0.2, 1.0, 0.1, 250 * _D, 30 * _D,
])
DEFAULT_LIMITS.setflags(write=False)

#: number of controller outputs whose saturation is counted by f_l
N_OUTPUTS = 4
#: the eight terms of f_cycle (Appendix A), in the order `components` returns them
COMPONENT_NAMES: tuple[str, ...] = ("f_p", "f_h", "f_psi", "f_a", "f_vh", "f_vv", "f_omega", "f_l")


@hot(fastmath=False, error_model="numpy")
def score(e: float, lim: float, core: float) -> float:
    """f(e, l, l_c) of Appendix A for an error magnitude `e >= 0`."""
    if e > core:
        v = (lim - e) / (4.0 * (lim - core))
        return v if v > 0.0 else 0.0
    return 3.0 * (core - e) / (4.0 * core) + 0.25


@hot(fastmath=False, error_model="numpy", forceinline=True)
def score_scaled(e: float, lim: float, core: float, k_out: float, k_in: float) -> float:
    """`score` with its slopes k_out = 1/(4 (l - l_c)), k_in = 3/(4 l_c) precomputed (equal up
    to rounding)."""
    if e > core:
        v = (lim - e) * k_out
        return v if v > 0.0 else 0.0
    return (core - e) * k_in + 0.25


def fitness_table(limits: np.ndarray) -> np.ndarray:
    """(2, N_LIMITS) float64: row 0 the limits; row 1 at each pair (2j, 2j + 1) the slopes
    1/(4 (l - l_c)) and 3/(4 l_c) of `score_scaled`."""
    lm = np.asarray(limits, dtype=np.float64)
    table = np.zeros((2, N_LIMITS))
    table[0] = lm
    lim, core = lm[0::2], lm[1::2]
    table[1, 0::2] = 1.0 / (4.0 * (lim - core))
    table[1, 1::2] = 3.0 / (4.0 * core)
    return table


@hot(fastmath=False, error_model="numpy", forceinline=True)
def _term(e: float, table: np.ndarray, j: int) -> float:
    """score_scaled of `e` against limit pair (j, j + 1) of `table`."""
    return score_scaled(e, table[0, j], table[0, j + 1], table[1, j], table[1, j + 1])


@hot(fastmath=False, error_model="numpy", forceinline=True)
def components(
    err_n: float, err_e: float, err_h: float, err_yaw: float,
    err_roll: float, err_pitch: float,
    vn: float, ve: float, vv: float, p: float, q: float,
    n_saturated: float, table: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float]:
    """The eight terms of one control cycle, in `COMPONENT_NAMES` order. Errors are
    `setpoint - estimate` (yaw not yet wrapped); `err_roll/err_pitch` against the position loop's
    attitude setpoints; `n_saturated` is how many of the 4 PID outputs exceeded their limit;
    `table` is `fitness_table(limits)`."""
    fp = _term(math.sqrt(err_n * err_n + err_e * err_e), table, L_P)
    fh = _term(abs(err_h), table, L_H)
    fpsi = _term(abs(wrap_up(err_yaw)), table, L_PSI)  # wrap(gamma), as whole turns: no atan2
    fa = _term(abs(err_roll), table, L_A) + _term(abs(err_pitch), table, L_A)
    fvh = _term(math.sqrt(vn * vn + ve * ve), table, L_VH)
    fvv = _term(abs(vv), table, L_VV)
    fw = _term(abs(p), table, L_W) + _term(abs(q), table, L_W)
    fl = 1.0 - n_saturated / N_OUTPUTS
    return fp, fh, fpsi, fa, fvh, fvv, fw, fl


@hot(fastmath=False, error_model="numpy")
def f_cycle(
    err_n: float, err_e: float, err_h: float, err_yaw: float,
    err_roll: float, err_pitch: float,
    vn: float, ve: float, vv: float, p: float, q: float,
    n_saturated: float, table: np.ndarray,
) -> float:
    """Fitness of one control cycle (max 10): the sum of `components` (`table`:
    `fitness_table(limits)`)."""
    fp, fh, fpsi, fa, fvh, fvv, fw, fl = components(err_n, err_e, err_h, err_yaw, err_roll, err_pitch,
                                                    vn, ve, vv, p, q, n_saturated, table)
    return fp + fh + fpsi + fa + fvh + fvv + fw + fl


@hot(fastmath=False, error_model="numpy")
def accumulate(
    parts: np.ndarray,
    err_n: float, err_e: float, err_h: float, err_yaw: float,
    err_roll: float, err_pitch: float,
    vn: float, ve: float, vv: float, p: float, q: float,
    n_saturated: float, table: np.ndarray,
) -> float:
    """Add one cycle's `components` to the running totals `parts: (8,)` (in place, `parts +=
    terms` as numpy adds) and return their sum as numpy's `parts.sum()` sums eight floats
    (pairwise: ((p0 + p1) + (p2 + p3)) + ((p4 + p5) + (p6 + p7))): a rig that scores on the host
    tick by tick (the MAVLink rig) in one call."""
    terms = components(err_n, err_e, err_h, err_yaw, err_roll, err_pitch, vn, ve, vv, p, q, n_saturated, table)
    for k in range(8):
        parts[k] = parts[k] + terms[k]
    return ((parts[0] + parts[1]) + (parts[2] + parts[3])) + ((parts[4] + parts[5]) + (parts[6] + parts[7]))


# ---------------------------------------------------------------- numpy twin (vectorised)

def score_np(e: np.ndarray, lim: float, core: float) -> np.ndarray:
    """Vectorised f(e, l, l_c)."""
    e = np.asarray(e, dtype=np.float64)
    outer = np.maximum((lim - e) / (4.0 * (lim - core)), 0.0)
    inner = 3.0 * (core - e) / (4.0 * core) + 0.25
    return np.where(e > core, outer, inner)


def components_np(
    err_n: np.ndarray, err_e: np.ndarray, err_h: np.ndarray, err_yaw: np.ndarray,
    err_roll: np.ndarray, err_pitch: np.ndarray,
    vn: np.ndarray, ve: np.ndarray, vv: np.ndarray, p: np.ndarray, q: np.ndarray,
    n_saturated: np.ndarray, limits: np.ndarray = DEFAULT_LIMITS,
) -> dict[str, np.ndarray]:
    """Each Appendix-A term for arrays of any (broadcastable) shape: keys f_p, f_h, f_psi, f_a,
    f_vh, f_vv, f_omega, f_l."""
    lm = np.asarray(limits, dtype=np.float64)
    return {
        "f_p": score_np(np.hypot(err_n, err_e), lm[L_P], lm[L_PC]),
        "f_h": score_np(np.abs(err_h), lm[L_H], lm[L_HC]),
        "f_psi": score_np(np.abs(wrap_atan2_np(err_yaw)), lm[L_PSI], lm[L_PSIC]),
        "f_a": score_np(np.abs(err_roll), lm[L_A], lm[L_AC])
        + score_np(np.abs(err_pitch), lm[L_A], lm[L_AC]),
        "f_vh": score_np(np.hypot(vn, ve), lm[L_VH], lm[L_VHC]),
        "f_vv": score_np(np.abs(vv), lm[L_VV], lm[L_VVC]),
        "f_omega": score_np(np.abs(p), lm[L_W], lm[L_WC]) + score_np(np.abs(q), lm[L_W], lm[L_WC]),
        "f_l": 1.0 - np.asarray(n_saturated, dtype=np.float64) / N_OUTPUTS,
    }


def f_cycle_np(*args: np.ndarray, limits: np.ndarray = DEFAULT_LIMITS) -> np.ndarray:
    """Vectorised `f_cycle` (same positional arguments, arrays)."""
    parts = components_np(*args, limits=limits)  # type: ignore[misc]
    return sum(parts.values())  # type: ignore[return-value]
