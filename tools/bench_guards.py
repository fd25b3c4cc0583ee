"""Micro-benchmark: median microseconds to evaluate the paper's termination criteria (all of them,
one tick) with `Guard.evaluate` for batches of N = 1, 20, 200, 2000 vehicles.

Run: PYTHONPATH=. python tools/bench_guards.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from esm.mission.guards import compile_guard
from esm.signals import N_SIGNALS

#: Howard & Elfes, termination criteria (+ tracking loss), as written in a mission file
CRITERIA = [
    "abs(roll) > 60 deg",
    "abs(pitch) > 15 deg",
    "abs(wrap(yaw_sp - yaw)) > 15 deg",
    "max(abs(p), abs(q), abs(r)) > 250 deg/s",
    "abs(vn) > 50 cm/s or abs(ve) > 50 cm/s",
    "abs(vv) > 25 cm/s",
    "current > 20 A",
    "t_attempt >= 5 s and h < 5 cm",
    "tether_distance > tether_length - 4 cm",
    "not tracking",
]


def bench(n: int, repeats: int = 2000) -> float:
    guards = [compile_guard(t) for t in CRITERIA]
    values = np.random.default_rng(0).normal(size=(N_SIGNALS, n))
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for g in guards:
            g.evaluate(values)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples) * 1e6


if __name__ == "__main__":
    print(f"{len(CRITERIA)} criteria per tick")
    for n in (1, 20, 200, 2000):
        print(f"N={n:5d}: {bench(n):7.1f} us per tick (median)")
