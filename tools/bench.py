"""Benchmarks. `python tools/bench.py engine --json` prints per-tick engine cost.

tracking: the LED tracker (`esm.tracking.tracker.Tracker.process`: threshold + contours over the
whole frame, gating, sub-pixel centroid, undistortion of the one point, floor position with the
parallax correction) on rendered frames of the LED flying over the arena at the OSE/TSE heights,
one OpenCV thread; ms per frame (median of repeats), frames per second it could sustain, and the
position error against the rendered truth.

engine: N vehicles hover in leg 1 of missions/ose.yaml with every paper criterion active; the
rig is a constant-signal stand-in whose step costs nothing, so the figure is the engine's own
work per tick (signals -> guards -> events), on the numpy path and, for small batches, on the
compiled per-tick path (`esm.engine.tickvm`). Median of repeats, one process, this machine.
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

from esm.control.gains import PAPER_GAIN_SPACE  # noqa: E402
from esm.engine.batch import BatchEngine  # noqa: E402
from esm.mission.load import load_mission  # noqa: E402
from esm.rigs.base import RigCapabilities  # noqa: E402
from esm.signals import INDEX  # noqa: E402


class HoverSignals:
    """Bench fixture: every vehicle tracks its setpoint perfectly (one numpy copy per tick)."""

    capabilities = RigCapabilities(max_batch=10**6, realtime=False)
    gain_space = PAPER_GAIN_SPACE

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
        signals[INDEX["landed"]] = commands.setpoint[2] <= 0.0  # off the floor once it climbs (no_takeoff)
        return []

    def close(self) -> None: ...


def bench_engine(batches: list[int], ticks: int, repeats: int) -> list[dict]:
    """Per batch: the numpy path, and for batches up to TICK_VM_MAX_BATCH also the compiled
    per-tick path (`esm.engine.tickvm`, what a rig without a compiled pipeline gets)."""
    from esm.engine.batch import TICK_VM_MAX_BATCH

    loaded = load_mission(ROOT / "missions/ose.yaml")
    out = []
    for n in batches:
        for tick_vm in (False, True) if n <= TICK_VM_MAX_BATCH else (False,):
            rig = HoverSignals()
            rig.connect(n, np.arange(n))
            engine = BatchEngine(loaded, rig, n, tick_vm=tick_vm)
            engine.start()
            while not any("leg1" in p for _, p in engine.records[0].entered):
                engine.tick()
            samples = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                for _ in range(ticks):
                    engine.tick()
                samples.append((time.perf_counter() - t0) / ticks * 1e6)
            assert all("flight/legs/leg" in engine.records[v].entered[-1][1] for v in range(n)), "left the legs"
            plan = engine._plan()
            out.append({"batch": n, "path": "compiled" if tick_vm else "numpy",
                        "us_per_tick": round(statistics.median(samples), 2),
                        "us_per_vehicle_tick": round(statistics.median(samples) / n, 4),
                        "transitions_evaluated": len(plan.ids), "repeats": repeats, "ticks": ticks})
    return out


def _sim_engine(loaded, n: int, mission_path: Path, stage: str | None):  # type: ignore[no-untyped-def]
    """A SimRig + BatchEngine with HAND_TUNED loaded into every vehicle (seeds 0..n-1)."""
    from esm.control.gains import HAND_TUNED
    from esm.rigs.profiles import open_rig

    rig = open_rig(loaded.mission.rig, mission_path)
    rig.connect(n, np.arange(n))
    engine = BatchEngine(loaded, rig, n, stage=stage)
    rig.load(np.arange(n), np.tile(HAND_TUNED, (n, 1)))
    rig.reset(np.arange(n))
    return rig, engine


def bench_sim(batches: list[int], repeats: int, python_path: bool) -> list[dict]:
    """Whole evaluations of missions/tse.yaml stage2 (long tether, TSE waypoints; HAND_TUNED
    completes it): preflight, arm, 60 s of legs, land, reset, through the engine with the
    compiled pipeline. vehicle-steps counts every tick each vehicle was simulated until its
    final state. Kernel only: one `SimRig.advance` call (constant commands, no engine, no guards)
    for the same number of ticks. Python path: the per-tick engine (`compiled=False`)."""
    mission_path = ROOT / "missions/tse.yaml"
    loaded = load_mission(mission_path)
    dt = 1.0 / loaded.mission.control_rate
    _sim_engine(loaded, 1, mission_path, "stage2")[1].run()  # compile / load the numba caches
    out = []
    for n in batches:
        full, kern, slow, steps = [], [], [], 0
        for _ in range(repeats):
            rig, engine = _sim_engine(loaded, n, mission_path, "stage2")
            t0 = time.perf_counter()
            records = engine.run()
            full.append(time.perf_counter() - t0)
            steps = sum(round(r.end_s / dt) for r in records)
            ticks = steps // n
            rig, engine = _sim_engine(loaded, n, mission_path, "stage2")
            engine.commands.activity[:] = 3  # TRACK
            engine.values[INDEX["h_sp"]] = 0.2
            t0 = time.perf_counter()
            rig.advance(engine.commands, engine.values, ticks)
            kern.append(time.perf_counter() - t0)
            if python_path:
                rig, engine = _sim_engine(loaded, n, mission_path, "stage2")
                t0 = time.perf_counter()
                engine.run(compiled=False)
                slow.append(time.perf_counter() - t0)
        f, k = statistics.median(full), statistics.median(kern)
        row = {"batch": n, "repeats": repeats, "vehicle_steps": steps,
               "vehicle_steps_per_s": round(steps / f),
               "kernel_only_vehicle_steps_per_s": round(n * ticks / k),
               "pipeline_vs_kernel": round((steps / f) / (n * ticks / k), 3),
               "realtime_factor": round(steps * dt / f, 1),
               "ms_per_60s_evaluation": round(f / steps * (60.0 / dt) * 1e3, 3),
               "completed": sum(1 for r in records if r.result and r.result.outcome.value == "completed")}
        if slow:
            row["python_path_vehicle_steps_per_s"] = round(steps / statistics.median(slow))
        out.append(row)
    return out


def bench_tracking(resolutions: list[tuple[int, int]], frames: int, repeats: int) -> list[dict]:
    import cv2

    from esm.tracking.calibration import CameraCalibration
    from esm.tracking.render import Renderer
    from esm.tracking.sources import Frame
    from esm.tracking.tracker import Tracker

    cv2.setNumThreads(1)
    out = []
    for w, h in resolutions:
        # the same vertical field of view (73.7 deg) at every resolution: 640x480 is the 90 deg lens
        cal = CameraCalibration.overhead(w, h, 2.0 * np.degrees(np.arctan((w / 2) / (h * 2 / 3))))
        ren = Renderer(cal)
        rng = np.random.default_rng(1)
        truth, imgs = [], []
        for i in range(frames):  # a sweep over the arena (+-1.1 m), first half at 20 cm, then 40 cm (+ 4 cm LED)
            a = 2 * np.pi * i / frames
            led = np.array([1.1 * np.sin(a), 1.1 * np.sin(2 * a), 0.24 + 0.2 * (2 * i >= frames)])
            w_a = 2 * np.pi * 60.0 / frames  # da/dt [rad/s] at 60 frames per second
            vel = np.array([1.1 * np.cos(a) * w_a, 2.2 * np.cos(2 * a) * w_a, 0.0])  # up to 2.8 m/s: motion blur
            truth.append(led)
            imgs.append(Frame(i, i / 60.0, ren.render(led, rng, vel)))
        times: list[float] = []
        errs: list[float] = []
        missed = 0
        for _ in range(repeats):
            tracker = Tracker(cal)
            t0 = time.perf_counter()
            recs = [tracker.process(f, truth[f.index][2]) for f in imgs]
            times.append((time.perf_counter() - t0) / frames)
            errs = [np.hypot(r.n_m - p[0], r.e_m - p[1]) for r, p in zip(recs, truth, strict=True)]
            missed = sum(not r.ok for r in recs)
        ms = 1000.0 * statistics.median(times)
        out.append({"resolution": f"{w}x{h}", "ms_per_frame": round(ms, 3), "fps_capacity": round(1000.0 / ms, 1),
                    "position_rms_mm": round(1000.0 * float(np.sqrt(np.mean(np.square(errs)))), 3),
                    "frames": frames, "missed": missed, "repeats": repeats})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    sub = p.add_subparsers(dest="what", required=True)
    e = sub.add_parser("engine")
    e.add_argument("--json", action="store_true")
    e.add_argument("--batches", default="1,20,200,2000")
    e.add_argument("--ticks", type=int, default=2000)
    e.add_argument("--repeats", type=int, default=7)
    sm = sub.add_parser("sim", help="whole evaluations through the compiled pipeline vs kernel only")
    sm.add_argument("--json", action="store_true")
    sm.add_argument("--python-path", action="store_true", help="also time the per-tick Python engine")
    sm.add_argument("--batches", default="1,20,200")
    sm.add_argument("--repeats", type=int, default=3)
    tr = sub.add_parser("tracking", help="LED tracker cost per frame and position error on rendered frames")
    tr.add_argument("--json", action="store_true")
    tr.add_argument("--resolutions", default="640x480,1280x720")
    tr.add_argument("--frames", type=int, default=300)
    tr.add_argument("--repeats", type=int, default=5)
    st = sub.add_parser("study", help="wall time of the paper study, parallel efficiency of a reduced one")
    st.add_argument("--json", action="store_true")
    st.add_argument("--only", choices=("all", "paper", "efficiency"), default="all")
    st.add_argument("--executor", default="process:2", help="executor of the paper study")
    st.add_argument("--keep", type=Path, default=None, help="keep the study folders here")
    mv = sub.add_parser("mavlink", help="one 60 s OSE evaluation through the MAVLink rig and esm sim-vehicle")
    mv.add_argument("--json", action="store_true")
    mv.add_argument("--speedups", default="1,20", help="comma-separated vehicle speedups (1: real time)")
    mv.add_argument("--seed", type=int, default=1)
    mv.add_argument("--sched", default="", metavar="LIST",
                    help="speedup 1 once per scheduling, in this order, in the same run: e.g. other,fifo:50,"
                         "fifo:50+poll (+poll: idle CPUs poll, +mlock: memory locked; rig, vehicle and host "
                         "baseline alike; esm.scheduling; default: as started)")
    args = p.parse_args()
    if args.what == "mavlink":
        from tools.bench_mavlink import bench_mavlink

        results = bench_mavlink([float(k) for k in args.speedups.split(",")], args.seed,
                                [x for x in args.sched.split(",") if x])
        print(json.dumps({"results": results}, indent=2 if args.json else None))
        return
    if args.what == "tracking":
        res = [tuple(int(v) for v in r.split("x")) for r in args.resolutions.split(",")]
        results = bench_tracking(res, args.frames, args.repeats)  # type: ignore[arg-type]
        if args.json:
            print(json.dumps({"results": results}, indent=2))
        else:
            for x in results:
                print(f"{x['resolution']:>9}  {x['ms_per_frame']:.3f} ms/frame  {x['fps_capacity']:.0f} fps capacity  "
                      f"position RMS {x['position_rms_mm']:.2f} mm")
        return
    if args.what == "study":
        sys.path.insert(0, str(ROOT / "tools"))
        from bench_study import bench_study

        out = bench_study(args.only, args.executor, args.keep)
        print(json.dumps(out, indent=2) if args.json else out)
        return
    if args.what == "sim":
        results = bench_sim([int(b) for b in args.batches.split(",")], args.repeats, args.python_path)
        if args.json:
            print(json.dumps({"results": results}, indent=2))
        else:
            for x in results:
                print(f"N={x['batch']:4d}  {x['vehicle_steps_per_s']:>10} veh-steps/s (kernel only "
                      f"{x['kernel_only_vehicle_steps_per_s']}), x{x['realtime_factor']} realtime, "
                      f"{x['ms_per_60s_evaluation']} ms per 60 s evaluation")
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
