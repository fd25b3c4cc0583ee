"""Batched numba kernel of the simulated testbed: N tethered multirotors stepped in lockstep.

Conventions
- Internally the rigid body lives in NED (x north, y east, z down) with a body FRD frame and a
  unit quaternion (w, x, y, z) body->world; Euler angles are ZYX (roll phi, pitch theta, yaw psi,
  yaw clockwise from north seen from above). Everything the kernel *outputs* follows
  `esm.signals`: n, e, h with h = -z (height above the floor, up positive), vv = -vz (up
  positive), angles in radians.
- The tether anchor is the floor centre (0, 0, 0); the attachment point is `tether_offset`
  below the centre along body z.

Array layouts (see `esm.rigs.sim.layout`): `state: (N_STATE, N) float64` struct-of-arrays,
`rng: (N,) uint64` one xorshift64* stream per vehicle, `gains: (N, 18)` (esm.control.gains order),
`params: (N_PARAMS,)`, `motors: (MAX_MOTORS, N_MCOLS)`, `fit_table: (2, 14)`
(`esm.fitness.appendix_a.fitness_table`), `activity: (N,) int64` (esm.rigs.base.Activity),
`setpoint: (4, N)` n, e, h [m], yaw [rad],
`scoring, running: (N,) bool`, `rows: (22,) int64` signal rows in `esm.signals.RIG_SIGNALS`
order, `signals: (N_SIGNALS, N)`, `truth: (N_TRUTH, N)`, `events: (N,) int64` bitmask (OR-ed).

One control tick (1/250 s) per vehicle: PID from the previous tick's estimates -> mixer -> PWM
clamp -> `substeps` rigid-body steps (motor lag, ground effect, drag on airspeed incl. fan wind,
semi-implicit Euler, floor contact, tether constraint) -> sensors and estimators -> Appendix-A
fitness (while scoring). A vehicle only touches its own column and its own RNG, so its trajectory
is bit-identical alone or in any batch (fastmath off).

Model choices (documented here, numbers in the rig profile)
- Motors: u in [pwm_min, pwm_max] maps linearly to a commanded speed in [omega_idle, omega_max]
  (0 when disarmed); first-order lag; T = k_T w^2 * GE(z), Q = k_Q w^2 (reaction yaw torque).
- Ground effect: T/T_inf = 1 / (1 - (R / 4z)^2) with z the rotor-plane height, capped at
  `ground_effect_cap` (the equation diverges at z = R/4); one factor for all rotors (tilt
  ignored).
- Floor: the centre cannot go below `rest_height`; in contact, if the vertical thrust is below
  the weight the vehicle is *landed*: velocity and body rates are zeroed and the attitude is
  levelled (yaw kept), so it rests without sinking or jitter and lifts off once thrust exceeds
  weight.
- Tether: inextensible; when the attachment is beyond the length its position is projected
  back (moving the body towards the anchor) and an inelastic impulse at the attachment removes
  the outward radial velocity (with the rotational effective mass); both only remove energy.
  Tension = impulse / tick.
- Fan: azimuth = azimuth0 + sweep/2 * sin(2 pi phase), phase advances dt/period per tick and is
  never reset; the wind at the vehicle blows radially away from the fan with speed
  speed * exp(-dev^2 / (2 beam^2)) (dev: angle between the fan axis and the fan->vehicle
  bearing), plus first-order Gauss-Markov turbulence scaled by the local speed.
- PID (paper, Controllers & State Estimation): errors limited before the PID; D acts on the
  measured rate (derivative on measurement, no setpoint kick); anti-windup by conditional
  integration (no integration while the output is saturated in the error's direction) and a
  clamp |K_i * integral| <= output limit; integrals are zeroed whenever the loop is not flying.
  An output beyond its limit (+-delta_limit PWM) is clamped and counted for f_l.
- Fitness accumulates on ticks whose `scoring` flag is set, except during RESET (which clears
  it).
- Height loop output delta_T is added to `collective_trim_pwm`. LAND drives the height error to
  -limit until the vehicle is landed, then idles.
- Noise: approximately Gaussian (sum of 4 16-bit uniforms from one xorshift64* draw, tails at
  3.46 sigma), cheap and portable.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from esm.fitness.appendix_a import components
from esm.jit import hot
from esm.rigs.sim import layout as L

# numba caches on disk keyed on this file only: after editing layout.py or
# esm/fitness/appendix_a.py, bump this number (it also refreshes the cache).
LAYOUT_VERSION = 13  # keep equal to layout.LAYOUT_VERSION

IDLE, ARM, CLIMB, TRACK, LAND, MOTORS_OFF, RESET = range(7)
_U53 = 1.0 / 9007199254740992.0
_SQRT3 = math.sqrt(3.0)
_TWO_PI = 2.0 * math.pi

# per-tick functions: no reference counting (esm.jit); the batch entry points allocate scratch
_jit_nrt = numba.njit(cache=True, fastmath=False, error_model="numpy")
_jit = hot(fastmath=False, error_model="numpy")
_jit_inline = hot(fastmath=False, error_model="numpy", inline="always")


@_jit
def _rand(rng: np.ndarray, i: int) -> float:
    """Uniform [0, 1) from vehicle i's xorshift64* stream."""
    x = rng[i]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    rng[i] = x
    return float((x * np.uint64(0x2545F4914F6CDD1D)) >> np.uint64(11)) * _U53


@_jit
def _gauss(rng: np.ndarray, i: int) -> float:
    """Approximately standard normal: Irwin-Hall sum of the four 16-bit fields of one draw,
    rescaled to unit variance (tails at 3.46 sigma)."""
    x = rng[i]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    rng[i] = x
    y = x * np.uint64(0x2545F4914F6CDD1D)
    m16 = np.uint64(0xFFFF)
    tot = (y & m16) + ((y >> np.uint64(16)) & m16) + ((y >> np.uint64(32)) & m16) \
        + (y >> np.uint64(48))
    return (float(tot) + 2.0) * (1.0 / 65536.0) * _SQRT3 - 2.0 * _SQRT3


@_jit
def wrap_fast(a: float) -> float:
    """Same as wrap() (atan2(sin, cos)) up to rounding, without transcendental calls."""
    while a > math.pi:
        a -= _TWO_PI
    while a <= -math.pi:
        a += _TWO_PI
    return a


@_jit
def _clamp(x: float, lim: float) -> float:
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@_jit
def _pid(e: float, de: float, integ: float, kp: float, ki: float, kd: float,
         lim: float, dt: float) -> tuple[float, float, int]:
    """One PID update: returns (clamped output, new integral, 1 if saturated)."""
    o = kp * e + ki * integ + kd * de
    sat = 0
    if o > lim:
        o, sat = lim, 1
    elif o < -lim:
        o, sat = -lim, 1
    if not (sat == 1 and o * e > 0.0):
        integ += e * dt
    if ki > 0.0:
        integ = _clamp(integ, lim / ki)
    return o, integ, sat


@_jit
def ground_effect(rotor_r: float, z: float, cap: float) -> float:
    """T/T_inf = 1/(1 - (R/4z)^2), capped at `cap` (and = cap for z <= R/4)."""
    z2 = z * z
    d = z2 - 0.0625 * rotor_r * rotor_r  # z^2 - (R/4)^2: 1/(1 - (R/4z)^2) = z^2 / d
    if z <= 0.0 or d <= 0.0:
        return cap
    ge = z2 / d
    return cap if ge >= cap else ge


@_jit_inline
def _fault_starts(s: np.ndarray, rng: np.ndarray, i: int, timer: int, flag: int, rate_hz: float,
                  duration_s: float, dt: float) -> bool:
    """One intermittent fault: while state row `timer` [s] runs down, row `flag` is 0 (back to 1
    when it expires); otherwise a fault starts with probability rate_hz * dt this tick (True)."""
    if s[timer] > 0.0:
        s[timer] -= dt
        if s[timer] <= 0.0:
            s[timer] = 0.0
            s[flag] = 1.0
    elif rate_hz > 0.0 and _rand(rng, i) < rate_hz * dt:
        s[timer] = duration_s
        s[flag] = 0.0
        return True
    return False


@_jit
def reset_vehicle(s: np.ndarray, rng: np.ndarray, i: int, prm: np.ndarray) -> None:
    """Start pose: centre of the floor, landed, disarmed, yaw uniform in +-reset_yaw; estimators,
    controller and fitness cleared. Fan phase, turbulence, tether length and RNG are kept."""
    yaw = (2.0 * _rand(rng, i) - 1.0) * prm[L.P_RESET_YAW]
    h0 = prm[L.P_H_REST]
    for k in range(L.S_PN, L.S_FAN_PHASE):
        s[k] = 0.0
    s[L.S_PD] = -h0
    s[L.S_QW] = math.cos(0.5 * yaw)
    s[L.S_QZ] = math.sin(0.5 * yaw)
    for k in range(L.S_TENSION, L.N_STATE):
        if k != L.S_TETHER_L:
            s[k] = 0.0
    s[L.S_LANDED] = 1.0
    s[L.S_YAW] = yaw
    s[L.S_PREV_YAW] = yaw
    s[L.S_HF] = h0
    s[L.S_HIST_COUNT] = 5.0
    for k in range(5):
        s[L.S_HIST_H + k] = h0
    s[L.S_TRACKING] = 1.0
    s[L.S_LINK] = 1.0


def _tick_impl(s: np.ndarray, rng: np.ndarray, i: int, g: np.ndarray, prm: np.ndarray,
          mot: np.ndarray, lim: np.ndarray, act: int, nsp: float, esp: float, hsp: float,
          ysp: float, scoring: bool, wcmd: np.ndarray, alpha: float, a_t: float,
          b_t: float) -> int:
    ev = 0
    dt = prm[L.P_DT]
    nmot = int(prm[L.P_NMOT])
    if act == RESET:
        reset_vehicle(s, rng, i, prm)
        ev |= L.EV_RESET_DONE
    armed = ARM <= act <= LAND  # ARM, CLIMB, TRACK, LAND
    s[L.S_ARMED] = 1.0 if armed else 0.0
    flying = CLIMB <= act <= TRACK or (act == LAND and s[L.S_LANDED] == 0.0)

    # ------------------------------------------------------------ controller (nested PID)
    lo, hi = prm[L.P_PWM_MIN], prm[L.P_PWM_MAX]
    widle, wmax = prm[L.P_WIDLE], prm[L.P_WMAX]
    w_per_pwm = (wmax - widle) / (hi - lo)
    nsat = 0
    if flying:
        dlim = prm[L.P_DELTA_LIM]
        ea, ep = prm[L.P_ERR_ATT], prm[L.P_ERR_POS]
        roll, pitch, yaw = s[L.S_ROLL], s[L.S_PITCH], s[L.S_YAW]
        en = _clamp(nsp - s[L.S_N_EST], ep)
        ee = _clamp(esp - s[L.S_E_EST], ep)
        cy, sy = math.cos(yaw), math.sin(yaw)
        ex, ey = cy * en + sy * ee, -sy * en + cy * ee
        vx = cy * s[L.S_VN_EST] + sy * s[L.S_VE_EST]
        vy = -sy * s[L.S_VN_EST] + cy * s[L.S_VE_EST]
        tilt = prm[L.P_TILT_SP]
        ox, s[L.S_I_N], _ = _pid(ex, -vx, s[L.S_I_N], g[12], g[13], g[14], tilt, dt)
        oy, s[L.S_I_E], _ = _pid(ey, -vy, s[L.S_I_E], g[15], g[16], g[17], tilt, dt)
        pitch_sp, roll_sp = -ox, oy
        s[L.S_ROLL_SP], s[L.S_PITCH_SP] = roll_sp, pitch_sp
        d_roll, s[L.S_I_ROLL], sr = _pid(_clamp(roll_sp - roll, ea), -s[L.S_P], s[L.S_I_ROLL],
                                         g[0], g[1], g[2], dlim, dt)
        d_pitch, s[L.S_I_PITCH], sp = _pid(_clamp(pitch_sp - pitch, ea), -s[L.S_Q],
                                           s[L.S_I_PITCH], g[3], g[4], g[5], dlim, dt)
        d_yaw, s[L.S_I_YAW], sw = _pid(_clamp(wrap_fast(ysp - yaw), ea), -s[L.S_R], s[L.S_I_YAW],
                                       g[6], g[7], g[8], dlim, dt)
        eh = -prm[L.P_ERR_H] if act == LAND else _clamp(hsp - s[L.S_HF], prm[L.P_ERR_H])
        d_t, s[L.S_I_H], sh = _pid(eh, -s[L.S_VV_EST], s[L.S_I_H], g[9], g[10], g[11], dlim, dt)
        nsat = sr + sp + sw + sh
        s[L.S_D_ROLL], s[L.S_D_PITCH], s[L.S_D_YAW], s[L.S_D_T] = d_roll, d_pitch, d_yaw, d_t
        base = prm[L.P_PWM_TRIM] + d_t
        for k in range(nmot):
            u = base + mot[k, L.M_ROLL] * d_roll + mot[k, L.M_PITCH] * d_pitch \
                + mot[k, L.M_YAW] * d_yaw
            u = min(max(u, lo), hi)
            s[L.S_PWM + k] = u
            wcmd[k] = widle + w_per_pwm * (u - lo)
    else:
        for k in range(L.S_I_ROLL, L.S_PITCH_SP + 1):
            s[k] = 0.0
        for k in range(L.S_D_ROLL, L.S_D_T + 1):
            s[k] = 0.0
        for k in range(nmot):
            wcmd[k] = widle if armed else 0.0
            s[L.S_PWM + k] = lo if armed else 0.0
    s[L.S_NSAT] = nsat

    # ------------------------------------------------------------ wind (fan + turbulence)
    ph = s[L.S_FAN_PHASE] + dt / prm[L.P_FAN_PERIOD]
    s[L.S_FAN_PHASE] = ph - math.floor(ph)
    # (cos, sin) of 2 pi phase rotated by the per-tick advance and renormalised (one Newton step),
    # equal to cos/sin(2 pi phase) to rounding, without a sin() call per tick
    fc, fs, rc, rs = s[L.S_FAN_COS], s[L.S_FAN_SIN], prm[L.P_FAN_ROT_C], prm[L.P_FAN_ROT_S]
    fc, fs = fc * rc - fs * rs, fs * rc + fc * rs
    norm = 1.5 - 0.5 * (fc * fc + fs * fs)
    s[L.S_FAN_COS], s[L.S_FAN_SIN] = fc * norm, fs * norm
    az = prm[L.P_FAN_AZ0] + 0.5 * prm[L.P_FAN_SWEEP] * s[L.S_FAN_SIN]
    dn, de_ = s[L.S_PN] - prm[L.P_FAN_N], s[L.S_PE] - prm[L.P_FAN_E]
    dist_fan = math.sqrt(dn * dn + de_ * de_)
    un, ue = (dn / dist_fan, de_ / dist_fan) if dist_fan > 0.0 else (1.0, 0.0)
    bearing = math.atan2(de_, dn)
    dev = wrap_fast(bearing - az) / prm[L.P_FAN_BEAM]
    wmag = prm[L.P_FAN_SPEED] * math.exp(-0.5 * dev * dev)
    s[L.S_TURB_N] = a_t * s[L.S_TURB_N] + b_t * _gauss(rng, i)
    s[L.S_TURB_E] = a_t * s[L.S_TURB_E] + b_t * _gauss(rng, i)
    s[L.S_TURB_D] = a_t * s[L.S_TURB_D] + b_t * _gauss(rng, i)
    ts = prm[L.P_TURB_SIGMA] * wmag
    wind_n = wmag * un + ts * s[L.S_TURB_N]
    wind_e = wmag * ue + ts * s[L.S_TURB_E]
    wind_d = ts * s[L.S_TURB_D]

    # ------------------------------------------------------------ rigid body substeps
    m, grav = prm[L.P_MASS], prm[L.P_G]
    ixx, iyy, izz = prm[L.P_IXX], prm[L.P_IYY], prm[L.P_IZZ]
    inv_m, inv_ixx, inv_iyy, inv_izz = 1.0 / m, 1.0 / ixx, 1.0 / iyy, 1.0 / izz
    kt, kq = prm[L.P_KT], prm[L.P_KQ]
    nsub = int(prm[L.P_NSUB])
    h = dt / nsub
    c_lin, c_quad, c_rot = prm[L.P_DRAG_LIN], prm[L.P_DRAG_QUAD], prm[L.P_DRAG_ROT]
    h_rest, td = prm[L.P_H_REST], prm[L.P_TETHER_DZ]
    tl = s[L.S_TETHER_L]
    pn, pe, pd = s[L.S_PN], s[L.S_PE], s[L.S_PD]
    vn, ve, vd = s[L.S_VN], s[L.S_VE], s[L.S_VD]
    qw, qx, qy, qz = s[L.S_QW], s[L.S_QX], s[L.S_QY], s[L.S_QZ]
    wx, wy, wz = s[L.S_WX], s[L.S_WY], s[L.S_WZ]
    vd0 = vd
    tension = 0.0
    thrust = 0.0
    landed = s[L.S_LANDED]
    for _sub in range(nsub):
        r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
        r10 = 2.0 * (qx * qy + qw * qz)
        r02 = 2.0 * (qx * qz + qw * qy)
        r12 = 2.0 * (qy * qz - qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        ge = ground_effect(prm[L.P_ROTOR_R], -pd + prm[L.P_ROTOR_DZ], prm[L.P_GE_CAP])
        thrust, tx, ty, tz = 0.0, 0.0, 0.0, 0.0
        for k in range(nmot):
            w = s[L.S_OMEGA + k]
            w += (wcmd[k] - w) * alpha
            s[L.S_OMEGA + k] = w
            w2 = w * w
            tk = kt * w2 * ge
            thrust += tk
            tx -= mot[k, L.M_Y] * tk
            ty += mot[k, L.M_X] * tk
            tz -= mot[k, L.M_SPIN] * kq * w2
        pn0, pe0 = pn, pe
        rvn, rve, rvd = vn - wind_n, ve - wind_e, vd - wind_d
        c = c_lin + c_quad * math.sqrt(rvn * rvn + rve * rve + rvd * rvd)
        vn += h * (-thrust * r02 - c * rvn) * inv_m
        ve += h * (-thrust * r12 - c * rve) * inv_m
        vd += h * ((-thrust * r22 - c * rvd) * inv_m + grav)
        pn += h * vn
        pe += h * ve
        pd += h * vd
        dwx = (tx - (izz - iyy) * wy * wz - c_rot * wx) * inv_ixx
        dwy = (ty - (ixx - izz) * wz * wx - c_rot * wy) * inv_iyy
        dwz = (tz - (iyy - ixx) * wx * wy - c_rot * wz) * inv_izz
        wx += h * dwx
        wy += h * dwy
        wz += h * dwz
        hw = 0.5 * h
        nqw = qw + hw * (-qx * wx - qy * wy - qz * wz)
        nqx = qx + hw * (qw * wx + qy * wz - qz * wy)
        nqy = qy + hw * (qw * wy - qx * wz + qz * wx)
        nqz = qz + hw * (qw * wz + qx * wy - qy * wx)
        # renormalise with one Newton step of 1/sqrt(n2) from 1: error O((n2 - 1)^2), and
        # n2 - 1 = O((h |w|)^2) after one step, so |q| stays 1 to ~1e-12 at any flyable rate
        inv = 1.5 - 0.5 * (nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        qw, qx, qy, qz = nqw * inv, nqx * inv, nqy * inv, nqz * inv
        # floor contact
        landed = 0.0
        if pd > -h_rest:
            pd = -h_rest
            if vd > 0.0:
                vd = 0.0
            if thrust * (1.0 - 2.0 * (qx * qx + qy * qy)) < m * grav:
                landed = 1.0
                pn, pe = pn0, pe0  # static friction: no sliding
                vn, ve, vd, wx, wy, wz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
                yaw_c = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
                qw, qx, qy, qz = math.cos(0.5 * yaw_c), 0.0, 0.0, math.sin(0.5 * yaw_c)
        # tether (unilateral, inextensible)
        r02 = 2.0 * (qx * qz + qw * qy)
        r12 = 2.0 * (qy * qz - qw * qx)
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        ran, rae, rad = td * r02, td * r12, td * r22
        an, ae, ad = pn + ran, pe + rae, pd + rad
        dist2 = an * an + ae * ae + ad * ad
        if dist2 > tl * tl:
            dist = math.sqrt(dist2)
            nn, ne, nd = an / dist, ae / dist, ad / dist
            ex_ = dist - tl
            pn -= ex_ * nn
            pe -= ex_ * ne
            pd -= ex_ * nd
            r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
            r01 = 2.0 * (qx * qy - qw * qz)
            r10 = 2.0 * (qx * qy + qw * qz)
            r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
            r20 = 2.0 * (qx * qz - qw * qy)
            r21 = 2.0 * (qy * qz + qw * qx)
            own = r00 * wx + r01 * wy + r02 * wz
            owe = r10 * wx + r11 * wy + r12 * wz
            owd = r20 * wx + r21 * wy + r22 * wz
            van = vn + owe * rad - owd * rae
            vae = ve + owd * ran - own * rad
            vad = vd + own * rae - owe * ran
            vr = van * nn + vae * ne + vad * nd
            if vr > 0.0:
                cn = rae * nd - rad * ne
                ce = rad * nn - ran * nd
                cd = ran * ne - rae * nn
                cbx = r00 * cn + r10 * ce + r20 * cd
                cby = r01 * cn + r11 * ce + r21 * cd
                cbz = r02 * cn + r12 * ce + r22 * cd
                keff = 1.0 / m + cbx * cbx / ixx + cby * cby / iyy + cbz * cbz / izz
                jimp = vr / keff
                vn -= jimp / m * nn
                ve -= jimp / m * ne
                vd -= jimp / m * nd
                wx -= jimp * cbx / ixx
                wy -= jimp * cby / iyy
                wz -= jimp * cbz / izz
                tension += jimp / h
    s[L.S_PN], s[L.S_PE], s[L.S_PD] = pn, pe, pd
    s[L.S_VN], s[L.S_VE], s[L.S_VD] = vn, ve, vd
    s[L.S_QW], s[L.S_QX], s[L.S_QY], s[L.S_QZ] = qw, qx, qy, qz
    s[L.S_WX], s[L.S_WY], s[L.S_WZ] = wx, wy, wz
    s[L.S_TENSION] = tension / nsub
    s[L.S_LANDED] = landed
    s[L.S_THRUST] = thrust
    s[L.S_ACC_UP] = (vd0 - vd) / dt
    # current ~ thrust^1.5 per motor, calibrated at hover, + idle current per armed motor
    # (T/T_hover)^1.5 = (kt w^2 / T_hover)^1.5 = (kt / T_hover)^1.5 w^3 for w >= 0
    cur = 0.0
    for k in range(nmot):
        w = s[L.S_OMEGA + k]
        cur += w * w * w
    tr = kt / prm[L.P_T_HOVER]
    cur *= tr * math.sqrt(tr) * prm[L.P_I_HOVER] / nmot
    if armed:
        cur += nmot * prm[L.P_I_IDLE]
    s[L.S_CURRENT] = cur
    s[L.S_WIND_N], s[L.S_WIND_E] = wind_n, wind_e
    r02 = 2.0 * (qx * qz + qw * qy)
    r12 = 2.0 * (qy * qz - qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    an, ae, ad = pn + td * r02, pe + td * r12, pd + td * r22
    s[L.S_TDIST] = math.sqrt(an * an + ae * ae + ad * ad)

    # ------------------------------------------------------------ sensing and estimation
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r10 = 2.0 * (qx * qy + qw * qz)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    roll_t = math.atan2(r21, r22)
    pitch_t = -math.asin(min(max(r20, -1.0), 1.0))
    yaw_t = math.atan2(r10, r00)
    sig = prm[L.P_IMU_SIGMA]
    mr = roll_t + sig * _gauss(rng, i)
    mp = pitch_t + sig * _gauss(rng, i)
    my = wrap_fast(yaw_t + sig * _gauss(rng, i))
    s[L.S_P] = (mr - s[L.S_PREV_ROLL]) / dt
    s[L.S_Q] = (mp - s[L.S_PREV_PITCH]) / dt
    s[L.S_R] = wrap_fast(my - s[L.S_PREV_YAW]) / dt
    s[L.S_PREV_ROLL], s[L.S_PREV_PITCH], s[L.S_PREV_YAW] = mr, mp, my
    s[L.S_ROLL], s[L.S_PITCH], s[L.S_YAW] = mr, mp, my
    # height: complementary filter of vertical acceleration and the 20 Hz rangefinder
    a_up = s[L.S_ACC_UP] + prm[L.P_ACC_SIGMA] * _gauss(rng, i)
    hf = s[L.S_HF] + s[L.S_VF] * dt + 0.5 * a_up * dt * dt
    vf = s[L.S_VF] + a_up * dt
    acc = s[L.S_RF_ACC] + prm[L.P_RF_RATE] * dt
    if acc >= 1.0:
        acc -= 1.0
        rf = -pd / max(math.cos(roll_t) * math.cos(pitch_t), 0.1)
        rf += prm[L.P_RF_SIGMA] * _gauss(rng, i)
        if prm[L.P_SPIKE_PROB] > 0.0 and _rand(rng, i) < prm[L.P_SPIKE_PROB]:
            rf += prm[L.P_SPIKE_MAG]
        innov = rf * math.cos(mr) * math.cos(mp) - hf
        if abs(innov) > prm[L.P_SPIKE_REJECT]:
            ev |= L.EV_INVALID_SENSOR
        else:
            hf += prm[L.P_CF_K1] * innov
            vf += prm[L.P_CF_K2] * innov
    s[L.S_RF_ACC], s[L.S_HF], s[L.S_VF] = acc, hf, vf
    # faults: camera dropout (LED obscured) and link drops
    if _fault_starts(s, rng, i, L.S_DROP_T, L.S_TRACKING, prm[L.P_DROP_RATE], prm[L.P_DROP_DUR], dt):
        ev |= L.EV_TRACKING_LOST
    if _fault_starts(s, rng, i, L.S_LINK_T, L.S_LINK, prm[L.P_LINK_RATE], prm[L.P_LINK_DUR], dt):
        ev |= L.EV_LINK_LOST
    # camera: truth delayed through a ring buffer, 60 Hz frames, noise
    idx = int(s[L.S_RING_IDX])
    s[L.S_RING_N + idx] = pn
    s[L.S_RING_E + idx] = pe
    s[L.S_RING_IDX] = (idx + 1) % L.RING
    cacc = s[L.S_CAM_ACC] + prm[L.P_CAM_RATE] * dt
    if cacc >= 1.0:
        cacc -= 1.0
        if s[L.S_TRACKING] == 1.0:
            j = (idx - int(prm[L.P_CAM_LAT]) + L.RING) % L.RING
            s[L.S_N_EST] = s[L.S_RING_N + j] + prm[L.P_CAM_SIGMA] * _gauss(rng, i)
            s[L.S_E_EST] = s[L.S_RING_E + j] + prm[L.P_CAM_SIGMA] * _gauss(rng, i)
        # velocities: least-squares slope of the last 5 samples at the camera rate
        slope_n, slope_e, slope_h = 0.0, 0.0, 0.0
        for k in range(4):
            s[L.S_HIST_N + k] = s[L.S_HIST_N + k + 1]
            s[L.S_HIST_E + k] = s[L.S_HIST_E + k + 1]
            s[L.S_HIST_H + k] = s[L.S_HIST_H + k + 1]
        s[L.S_HIST_N + 4], s[L.S_HIST_E + 4], s[L.S_HIST_H + 4] = s[L.S_N_EST], s[L.S_E_EST], hf
        for k in range(5):
            wk = k - 2.0
            slope_n += wk * s[L.S_HIST_N + k]
            slope_e += wk * s[L.S_HIST_E + k]
            slope_h += wk * s[L.S_HIST_H + k]
        scale = prm[L.P_CAM_RATE] / 10.0
        s[L.S_VN_EST], s[L.S_VE_EST], s[L.S_VV_EST] = slope_n * scale, slope_e * scale, slope_h * scale
    s[L.S_CAM_ACC] = cacc

    # ------------------------------------------------------------ fitness (Appendix A)
    if scoring and act != RESET:
        terms = components(
            nsp - s[L.S_N_EST], esp - s[L.S_E_EST], hsp - hf, ysp - my,
            s[L.S_ROLL_SP] - mr, s[L.S_PITCH_SP] - mp,
            s[L.S_VN_EST], s[L.S_VE_EST], s[L.S_VV_EST], s[L.S_P], s[L.S_Q], float(nsat), lim)
        f = 0.0
        for k in range(8):
            s[L.S_FC + k] += terms[k]
            f += terms[k]
        s[L.S_FITNESS] += f
    s[L.S_TICKS] += 1.0
    return ev


#: one control tick of one vehicle (module docstring). Two dispatchers of one function: the
#: compiled pipeline has LLVM inline its body (`forceinline`: an array is passed as seven words,
#: so a call with eight of them cost ~4 % of the pipeline's throughput), while `step_batch` runs
#: faster calling it. numba's own IR inlining (`inline="always"`) is as fast but doubled the
#: one-time compilation (~20 s instead of ~10 s)
_tick = _jit(_tick_impl)
tick_inline = hot(fastmath=False, error_model="numpy", forceinline=True)(_tick_impl)


#: the state row of each rig signal, in `esm.signals.RIG_SIGNALS` order (see `_write_signals`)
_SIGNAL_STATE = np.array([
    L.S_N_EST, L.S_E_EST, L.S_HF, L.S_ROLL, L.S_PITCH, L.S_YAW,
    L.S_VN_EST, L.S_VE_EST, L.S_VV_EST, L.S_P, L.S_Q, L.S_R,
    L.S_CURRENT, L.S_TDIST, L.S_TENSION, L.S_TRACKING, L.S_LINK,
    L.S_LANDED, L.S_ARMED, L.S_ROLL_SP, L.S_PITCH_SP, L.S_FITNESS,
], dtype=np.int64)


@_jit_inline
def _write_signals(s: np.ndarray, i: int, rows: np.ndarray, signals: np.ndarray) -> None:
    """The rig rows of `signals` (column i) from vehicle state `s`."""
    for k in range(22):  # a loop over a tuple of values would compile to a jump table per element
        signals[rows[k], i] = s[_SIGNAL_STATE[k]]


@_jit
def _write_truth(s: np.ndarray, i: int, truth: np.ndarray) -> None:
    """Ground truth (column i) for logging: position, velocity, attitude, rates, tension, wind,
    thrust; this tick's PID outputs, saturated-output count and motor commands (layout T_*)."""
    qw, qx, qy, qz = s[L.S_QW], s[L.S_QX], s[L.S_QY], s[L.S_QZ]
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r10 = 2.0 * (qx * qy + qw * qz)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    truth[L.T_N, i] = s[L.S_PN]
    truth[L.T_E, i] = s[L.S_PE]
    truth[L.T_H, i] = -s[L.S_PD]
    truth[L.T_VN, i] = s[L.S_VN]
    truth[L.T_VE, i] = s[L.S_VE]
    truth[L.T_VV, i] = -s[L.S_VD]
    truth[L.T_ROLL, i] = math.atan2(r21, r22)
    truth[L.T_PITCH, i] = -math.asin(min(max(r20, -1.0), 1.0))
    truth[L.T_YAW, i] = math.atan2(r10, r00)
    truth[L.T_P, i] = s[L.S_WX]
    truth[L.T_Q, i] = s[L.S_WY]
    truth[L.T_R, i] = s[L.S_WZ]
    truth[L.T_TENSION, i] = s[L.S_TENSION]
    truth[L.T_WIND_N, i] = s[L.S_WIND_N]
    truth[L.T_WIND_E, i] = s[L.S_WIND_E]
    truth[L.T_THRUST, i] = s[L.S_THRUST]
    truth[L.T_D_ROLL, i] = s[L.S_D_ROLL]
    truth[L.T_D_PITCH, i] = s[L.S_D_PITCH]
    truth[L.T_D_YAW, i] = s[L.S_D_YAW]
    truth[L.T_D_T, i] = s[L.S_D_T]
    truth[L.T_NSAT, i] = s[L.S_NSAT]
    for m in range(L.MAX_MOTORS):
        truth[L.T_PWM + m, i] = s[L.S_PWM + m]




@_jit
def _write_outputs(s: np.ndarray, i: int, rows: np.ndarray, signals: np.ndarray,
                   truth: np.ndarray) -> None:
    _write_signals(s, i, rows, signals)
    _write_truth(s, i, truth)


@_jit_nrt
def step_batch(state: np.ndarray, rng: np.ndarray, gains: np.ndarray, params: np.ndarray,
               motors: np.ndarray, fit_table: np.ndarray, activity: np.ndarray,
               setpoint: np.ndarray, scoring: np.ndarray, running: np.ndarray, n_ticks: int,
               rows: np.ndarray, signals: np.ndarray, truth: np.ndarray,
               events: np.ndarray) -> None:
    """Advance every running vehicle `n_ticks` control ticks with constant commands; write the
    last tick's rig signals and truth, OR event bits into `events` (layouts: module docstring)."""
    n = state.shape[1]
    buf = np.empty(L.N_STATE)
    wcmd = np.zeros(L.MAX_MOTORS)
    dt = params[L.P_DT]
    alpha = 1.0 - math.exp(-dt / params[L.P_NSUB] / params[L.P_TAU_MOT])
    a_t = math.exp(-dt / params[L.P_TURB_TAU])
    b_t = math.sqrt(1.0 - a_t * a_t)
    for i in range(n):
        if not running[i]:
            continue
        for k in range(L.N_STATE):
            buf[k] = state[k, i]
        act = activity[i]
        nsp, esp, hsp, ysp = setpoint[0, i], setpoint[1, i], setpoint[2, i], setpoint[3, i]
        sc = scoring[i]
        g = gains[i]
        ev = 0
        for _t in range(n_ticks):
            ev |= _tick(buf, rng, i, g, params, motors, fit_table, act, nsp, esp, hsp, ysp, sc, wcmd,
                        alpha, a_t, b_t)
        for k in range(L.N_STATE):
            state[k, i] = buf[k]
        events[i] |= ev
        _write_outputs(buf, i, rows, signals, truth)


@_jit_nrt
def reset_batch(state: np.ndarray, rng: np.ndarray, params: np.ndarray,
                vehicles: np.ndarray) -> None:
    """`reset_vehicle` for each index in `vehicles`."""
    buf = np.empty(L.N_STATE)
    for v in vehicles:
        for k in range(L.N_STATE):
            buf[k] = state[k, v]
        reset_vehicle(buf, rng, v, params)
        for k in range(L.N_STATE):
            state[k, v] = buf[k]
