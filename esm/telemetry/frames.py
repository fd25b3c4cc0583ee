"""Frames for drawing: esm's north-east-up signals -> the viewer's right-handed east-north-up world.

esm's signals are n, e, h (north, east, up) and ZYX Euler angles of a body FRD frame in NED
(`esm.signals`). (n, e, h) is left-handed, so the viewer's world is ENU: x east, y north, z up
(`rr.ViewCoordinates.RIGHT_HAND_Z_UP`), and the body is drawn in FLU (x forward, y left, z up).
Pure numpy; no Rerun import.
"""

from __future__ import annotations

import math

import numpy as np

_H = math.sqrt(0.5)
#: NED -> ENU: rotation by pi about (1, 1, 0) / sqrt 2, as (x, y, z, w)
_Q_ENU_NED = np.array([_H, _H, 0.0, 0.0])
#: FLU -> FRD: rotation by pi about x
_Q_FRD_FLU = np.array([1.0, 0.0, 0.0, 0.0])


def enu(n: np.ndarray, e: np.ndarray, h: np.ndarray) -> np.ndarray:
    """World points `(T, 3)` (x east, y north, z up) from n, e, h `(T,)` [m]."""
    return np.stack([np.asarray(e, float), np.asarray(n, float), np.asarray(h, float)], axis=-1)


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions `(..., 4)` stored (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def quat_ned(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Body FRD -> NED quaternions `(T, 4)` (x, y, z, w) from ZYX Euler angles `(T,)` [rad]."""
    cr, sr = np.cos(0.5 * np.asarray(roll)), np.sin(0.5 * np.asarray(roll))
    cp, sp = np.cos(0.5 * np.asarray(pitch)), np.sin(0.5 * np.asarray(pitch))
    cy, sy = np.cos(0.5 * np.asarray(yaw)), np.sin(0.5 * np.asarray(yaw))
    return np.stack([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ], axis=-1)


def quat_enu(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Body FLU -> world ENU quaternions `(T, 4)` (x, y, z, w) from esm's roll, pitch, yaw [rad]."""
    return qmul(qmul(_Q_ENU_NED, quat_ned(roll, pitch, yaw)), _Q_FRD_FLU)


def body_z(q: np.ndarray) -> np.ndarray:
    """The body z axis (up in FLU) in the world, `(T, 3)`, for quaternions `(T, 4)` (x, y, z, w)."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], axis=-1)


def hemisphere(radius_m: float, meridians: int = 12, parallels: int = 4, points: int = 33) -> list[np.ndarray]:
    """Wireframe of the upper hemisphere of `radius_m` around the origin: line strips `(P, 3)`."""
    strips = []
    up = np.linspace(0.0, math.pi / 2, points)
    for k in range(meridians):
        az = 2 * math.pi * k / meridians
        strips.append(np.stack([radius_m * np.cos(up) * math.cos(az), radius_m * np.cos(up) * math.sin(az),
                                radius_m * np.sin(up)], axis=-1))
    around = np.linspace(0.0, 2 * math.pi, 4 * points)
    for k in range(parallels):
        el = (math.pi / 2) * k / parallels
        r, z = radius_m * math.cos(el), radius_m * math.sin(el)
        strips.append(np.stack([r * np.cos(around), r * np.sin(around), np.full_like(around, z)], axis=-1))
    return strips


def circle(centre: np.ndarray, radius_m: float, points: int = 25) -> np.ndarray:
    """A horizontal circle `(points, 3)` around `centre (3,)`."""
    a = np.linspace(0.0, 2 * math.pi, points)
    return np.stack([centre[0] + radius_m * np.cos(a), centre[1] + radius_m * np.sin(a),
                     np.full_like(a, centre[2])], axis=-1)
