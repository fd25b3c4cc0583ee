"""Test driver: flies waypoint sets on a SimRig the way the engine will (rate-limited setpoints,
termination checks on the estimated signals), vectorised over the batch."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from esm.rigs.base import Activity, Commands
from esm.rigs.sim.rig import SimRig
from esm.signals import INDEX, N_SIGNALS

D = math.pi / 180.0
#: OSE waypoints (paper, Table "Waypoints"): t [s], N [m], E [m], h [m], yaw [deg]
OSE = ((0, 0.0, 0.0, 0.2, 40), (10, 0.06, -0.06, 0.2, -5), (20, -0.06, 0.06, 0.2, 40),
       (30, 0.06, 0.06, 0.2, 85), (40, 0.06, 0.06, 0.2, 40), (50, 0.0, 0.0, 0.2, 40))
HOVER = ((0, 0.0, 0.0, 0.2, 0),)
RATES = np.array([0.1, 0.1, 0.2, 30 * D])  # N/E m/s, h m/s, yaw rad/s (paper: Experimental)

#: paper's termination thresholds (Evolutionary Algorithm), on estimates
TERMINATIONS = {
    "roll": lambda s: np.abs(s[INDEX["roll"]]) > 60 * D,
    "pitch": lambda s: np.abs(s[INDEX["pitch"]]) > 15 * D,
    "rate": lambda s: np.max(np.abs(s[[INDEX["p"], INDEX["q"], INDEX["r"]]]), axis=0) > 250 * D,
    "vh": lambda s: np.maximum(np.abs(s[INDEX["vn"]]), np.abs(s[INDEX["ve"]])) > 0.5,
    "vv": lambda s: np.abs(s[INDEX["vv"]]) > 0.25,
    "current": lambda s: s[INDEX["current"]] > 20.0,
}


@dataclass
class FlightResult:
    fitness: np.ndarray  # (N,)
    reason: list[str]  # "" when completed
    t_end: np.ndarray  # (N,) s
    max_tether: np.ndarray  # (N,) m, truth of the signal


def fly(rig: SimRig, waypoints=OSE, duration_s: float = 60.0) -> FlightResult:
    n = rig.batch
    dt = rig.dt_s
    sig = np.zeros((N_SIGNALS, n))
    rig.reset(np.arange(n))
    running = np.ones(n, dtype=bool)
    reason = [""] * n
    t_end = np.full(n, duration_s)
    sp = np.zeros((4, n))
    cmd = Commands(np.full(n, Activity.ARM, dtype=np.int64), sp, np.zeros(n, bool), running)
    rig.advance(cmd, sig, 1)  # first signals: start pose
    sp[2] = sig[INDEX["h"]]
    sp[3] = sig[INDEX["yaw"]]
    cmd.activity[:] = Activity.TRACK
    cmd.scoring[:] = True
    fitness = np.zeros(n)
    max_tether = np.zeros(n)
    ticks = round(duration_s / dt)
    for k in range(ticks):
        t = k * dt
        wp = [w for w in waypoints if w[0] <= t + 1e-9][-1]
        target = np.array([wp[1], wp[2], wp[3], wp[4] * D])
        step = np.clip(target[:3, None] - sp[:3], -RATES[:3, None] * dt, RATES[:3, None] * dt)
        sp[:3] += step
        dy = np.arctan2(np.sin(target[3] - sp[3]), np.cos(target[3] - sp[3]))
        sp[3] += np.clip(dy, -RATES[3] * dt, RATES[3] * dt)
        rig.advance(cmd, sig, 1)
        fitness = np.where(running, sig[INDEX["fitness"]], fitness)
        max_tether = np.where(running, np.maximum(max_tether, sig[INDEX["tether_distance"]]),
                              max_tether)
        for name, test in TERMINATIONS.items():
            hit = running & test(sig)
            for v in np.flatnonzero(hit):
                reason[v] = name
                t_end[v] = t + dt
                running[v] = False
        if not running.any():
            break
    return FlightResult(fitness, reason, t_end, max_tether)
