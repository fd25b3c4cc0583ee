"""Kernel-only throughput of the simulated testbed: vehicle-steps/s (one step = one 250 Hz tick
incl. substeps, sensing, PID and fitness) for batches of 1, 20 and 200, on one core.

Usage: `PYTHONPATH=. python tools/bench_sim.py [--ticks 2500] [--repeats 5]`; prints JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from esm.control.gains import HAND_TUNED
from esm.rigs.base import Activity, Commands
from esm.rigs.sim import lanes
from esm.rigs.sim.profile import load_profile
from esm.rigs.sim.rig import SimRig
from esm.signals import N_SIGNALS


def bench(batch: int, ticks: int, repeats: int, profile_path: str) -> dict[str, float]:
    rig = SimRig(load_profile(profile_path))
    rig.connect(batch, np.arange(batch))
    rig.load(np.arange(batch), np.repeat(HAND_TUNED[None], batch, axis=0))
    sp = np.zeros((4, batch))
    sp[2] = 0.2
    cmd = Commands(np.full(batch, Activity.TRACK, dtype=np.int64), sp,
                   np.ones(batch, dtype=bool), np.ones(batch, dtype=bool))
    sig = np.zeros((N_SIGNALS, batch))
    args = (rig.state, rig.rng, rig.gains, rig.params, rig.motors, rig.fitness_table,
            cmd.activity, cmd.setpoint, cmd.scoring, cmd.running)
    lanes.step_batch(*args, 10, rig.rows, sig, rig.truth, rig.events)  # warm-up / compile
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        lanes.step_batch(*args, ticks, rig.rows, sig, rig.truth, rig.events)
        rates.append(batch * ticks / (time.perf_counter() - t0))
    return {"batch": batch, "ticks": ticks, "median_vehicle_steps_per_s": statistics.median(rates),
            "min": min(rates), "max": max(rates)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--ticks", type=int, default=2500)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", default="rigs/sim-hexacopter.yaml")
    a = ap.parse_args()
    out = []
    for batch in (1, 20, 200):
        ticks = max(a.ticks // max(batch // 20, 1), 50)
        out.append(bench(batch, ticks, a.repeats, a.profile))
    print(json.dumps({"profile": a.profile, "results": out}, indent=2))


if __name__ == "__main__":
    main()
