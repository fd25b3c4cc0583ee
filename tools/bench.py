"""Benchmarks. `python tools/bench.py engine --json` prints per-tick engine cost.

engine: N vehicles hover in leg 1 of missions/ose.yaml with every paper criterion active; the
rig is a constant-signal stand-in whose step costs nothing, so the figure is the engine's own
work per tick (signals -> guards -> events). Median of repeats, one process, this machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from esm.engine.batch import BatchEngine  # noqa: E402
from esm.mission.load import load_mission  # noqa: E402
from esm.rigs.base import RigCapabilities  # noqa: E402
from esm.signals import INDEX  # noqa: E402


class HoverSignals:
    """Bench fixture: every vehicle tracks its setpoint perfectly (one numpy copy per tick)."""

    capabilities = RigCapabilities(max_batch=10**6, realtime=False)

    def connect(self, batch: int, seeds: np.ndarray) -> None:
        self.n = batch

    def preflight(self) -> list[str]:
        return []

    def configure_stage(self, tether_length_m: float, attach_below_centre_m: float, limits: np.ndarray) -> None:
        self.attach = attach_below_centre_m

    def load(self, vehicles: np.ndarray, gains: np.ndarray) -> None: ...

    def reset(self, vehicles: np.ndarray) -> None: ...

    def step(self, commands, signals: np.ndarray, dt_s: float) -> list:
        if not getattr(self, "_done", False):
            signals[INDEX["h"]] = 0.0
            signals[INDEX["yaw"]] = np.deg2rad(40)
            signals[INDEX["tracking"]] = signals[INDEX["link"]] = signals[INDEX["landed"]] = 1.0
            signals[INDEX["current"]] = 9.0
            self._done = True
        signals[INDEX["n"] : INDEX["h"] + 1] = commands.setpoint[:3]
        signals[INDEX["yaw"]] = commands.setpoint[3]
        return []

    def close(self) -> None: ...


def bench_engine(batches: list[int], ticks: int, repeats: int) -> list[dict]:
    loaded = load_mission(ROOT / "missions/ose.yaml")
    out = []
    for n in batches:
        rig = HoverSignals()
        rig.connect(n, np.arange(n))
        engine = BatchEngine(loaded, rig, n)
        engine.start()
        while not any("leg1" in p for _, p in engine.records[0].entered):
            engine.tick()
        engine.values[INDEX["landed"]] = 0.0
        samples = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(ticks):
                engine.tick()
            samples.append((time.perf_counter() - t0) / ticks * 1e6)
        assert all("flight/legs/leg" in engine.records[v].entered[-1][1] for v in range(n)), "left the legs"
        plan = engine._plan()
        out.append({"batch": n, "us_per_tick": round(statistics.median(samples), 2),
                    "us_per_vehicle_tick": round(statistics.median(samples) / n, 4),
                    "transitions_evaluated": len(plan.ids), "repeats": repeats, "ticks": ticks})
    return out


def _sim_engine(loaded, n: int):  # type: ignore[no-untyped-def]
    """A SimRig + BatchEngine on OSE with HAND_TUNED, ticked through preflight and arm to leg1."""
    from esm.control.gains import HAND_TUNED
    from esm.rigs.profiles import open_rig

    rig = open_rig(loaded.mission.rig, ROOT / "missions/ose.yaml")
    rig.connect(n, np.arange(n))
    engine = BatchEngine(loaded, rig, n)
    rig.load(np.arange(n), np.tile(HAND_TUNED, (n, 1)))
    rig.reset(np.arange(n))
    engine.start()
    while not any("leg1" in p for _, p in engine.records[0].entered):
        engine.tick()
    return rig, engine


def bench_sim(batches: list[int], repeats: int) -> list[dict]:
    """Full pipeline (BatchEngine ticking SimRig.step per tick) vs kernel only (one
    SimRig.advance call for the same ticks), from leg1 of OSE; fresh rig per repeat."""
    loaded = load_mission(ROOT / "missions/ose.yaml")
    dt = 1.0 / loaded.mission.control_rate
    out = []
    for n in batches:
        ticks = round((10.0 if n <= 1 else 5.0) / dt)
        full, kern = [], []
        for _ in range(repeats):
            rig, engine = _sim_engine(loaded, n)
            t0 = time.perf_counter()
            for _ in range(ticks):
                engine.tick()
            full.append(time.perf_counter() - t0)
            still = int(engine.running.sum())
            rig, engine = _sim_engine(loaded, n)
            t0 = time.perf_counter()
            rig.advance(engine.commands, engine.values, ticks)
            kern.append(time.perf_counter() - t0)
        f, k = statistics.median(full), statistics.median(kern)
        out.append({"batch": n, "ticks": ticks, "repeats": repeats,
                    "vehicle_steps_per_s": round(n * ticks / f),
                    "kernel_only_vehicle_steps_per_s": round(n * ticks / k),
                    "realtime_factor": round(ticks * dt / f, 2),
                    "ms_per_60s_evaluation": round(f / (n * ticks) * (60.0 / dt) * 1e3, 2),
                    "vehicles_running_at_end": still})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    sub = p.add_subparsers(dest="what", required=True)
    e = sub.add_parser("engine")
    e.add_argument("--json", action="store_true")
    e.add_argument("--batches", default="1,20,200,2000")
    e.add_argument("--ticks", type=int, default=2000)
    e.add_argument("--repeats", type=int, default=7)
    sm = sub.add_parser("sim", help="engine + SimRig pipeline vs kernel only, OSE, HAND_TUNED")
    sm.add_argument("--json", action="store_true")
    sm.add_argument("--batches", default="1,20,200")
    sm.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    if args.what == "sim":
        results = bench_sim([int(b) for b in args.batches.split(",")], args.repeats)
        if args.json:
            print(json.dumps({"results": results}, indent=2))
        else:
            for x in results:
                print(f"N={x['batch']:4d}  {x['vehicle_steps_per_s']:>10} veh-steps/s (kernel "
                      f"{x['kernel_only_vehicle_steps_per_s']}), x{x['realtime_factor']} realtime")
        return
    if args.what == "engine":
        results = bench_engine([int(b) for b in args.batches.split(",")], args.ticks, args.repeats)
        r = {x["batch"]: x["us_per_tick"] for x in results}
        summary = {"results": results}
        if 20 in r and 2000 in r:
            summary["ratio_2000_vs_20"] = round(r[2000] / r[20], 2)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            for x in results:
                print(f"N={x['batch']:5d}  {x['us_per_tick']:8.1f} us/tick  ({x['transitions_evaluated']} transitions)")


if __name__ == "__main__":
    main()
