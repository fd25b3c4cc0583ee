"""Refine a gain set by local random search on the simulated testbed, through the real mission.

    python tools/tune_hand_gains.py [--mission missions/ose.yaml] [--also missions/tse.yaml:stage2]
                                    [--rounds 8] [--batch 64] [--seeds 0,1,2,3] [--rng 0]

Starting from `esm.control.gains.LINEARISED` (or HAND_TUNED with `--start hand_tuned`), each
round perturbs the best set found so far (log-normal, sigma shrinking per round), flies every
candidate over `--seeds` seeds through the compiled pipeline, and keeps the candidate that
completes the most flights (ties: higher fitness), summed over the mission and every `--also`
MISSION[:STAGE]. Gains stay inside the paper's initialisation bounds. Prints the result.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from esm.control.gains import GAIN_NAMES, HAND_TUNED, LINEARISED, UPPER_BOUNDS  # noqa: E402
from esm.engine.batch import BatchEngine  # noqa: E402
from esm.engine.records import Outcome  # noqa: E402
from esm.mission.load import load_mission  # noqa: E402
from esm.rigs.profiles import open_rig  # noqa: E402


def evaluate(loaded, path: Path, stage: str | None, gains: np.ndarray, seeds: list[int]):  # type: ignore[no-untyped-def]
    """(completed count, mean fitness, reasons) per candidate row of `gains`."""
    m = len(gains)
    reps = np.repeat(gains, len(seeds), axis=0)
    seed_arr = np.tile(np.array(seeds), m)
    rig = open_rig(loaded.mission.rig, path)
    rig.connect(len(reps), seed_arr)
    engine = BatchEngine(loaded, rig, len(reps), stage=stage)
    rig.load(np.arange(len(reps)), reps)
    rig.reset(np.arange(len(reps)))
    records = engine.run()
    done = np.zeros(m)
    fit = np.zeros(m)
    reasons: list[list[str]] = [[] for _ in range(m)]
    for k, rec in enumerate(records):
        c = k // len(seeds)
        res = rec.result
        if res is not None:
            fit[c] += res.fitness / len(seeds)
            done[c] += res.outcome is Outcome.COMPLETED
            if res.reason:
                reasons[c].append(res.reason)
    return done, fit, reasons


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--mission", default="missions/ose.yaml")
    p.add_argument("--stage")
    p.add_argument("--also", action="append", default=[], help="another MISSION[:STAGE] in the objective")
    p.add_argument("--rounds", type=int, default=8)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--seeds", default="0,1,2,3")
    p.add_argument("--rng", type=int, default=0)
    p.add_argument("--start", choices=["linearised", "hand_tuned"], default="linearised")
    args = p.parse_args()
    targets = [(args.mission, args.stage)] + [(a.split(":")[0], a.split(":")[1] if ":" in a else None)
                                              for a in args.also]
    loaded = [(load_mission(ROOT / m), ROOT / m, st) for m, st in targets]
    seeds = [int(s) for s in args.seeds.split(",")]
    rng = np.random.default_rng(args.rng)

    def score(gains: np.ndarray):  # type: ignore[no-untyped-def]
        done, fit, reasons = np.zeros(len(gains)), np.zeros(len(gains)), [[] for _ in gains]
        for mission, path, stage in loaded:
            d, f, r = evaluate(mission, path, stage, gains, seeds)
            done, fit = done + d, fit + f
            reasons = [a + b for a, b in zip(reasons, r, strict=True)]
        return done, fit, reasons

    best = np.array(LINEARISED if args.start == "linearised" else HAND_TUNED, dtype=np.float64)
    done, fit, reasons = score(best[None])
    best_key = (done[0], fit[0])
    total = len(seeds) * len(loaded)
    print(f"start: completed {done[0]:.0f}/{total}, fitness {fit[0]:.0f}, {reasons[0]}")
    for r in range(args.rounds):
        sigma = 0.5 * 0.75**r
        t0 = time.perf_counter()
        cand = best * np.exp(rng.normal(0.0, sigma, (args.batch, len(best))))
        cand = np.minimum(cand, UPPER_BOUNDS)
        done, fit, reasons = score(cand)
        k = max(range(len(cand)), key=lambda i: (done[i], fit[i]))
        if (done[k], fit[k]) > best_key:
            best, best_key = cand[k], (done[k], fit[k])
        print(f"round {r}: sigma {sigma:.2f}, best completed {best_key[0]:.0f}/{total}, "
              f"fitness {best_key[1]:.0f} ({time.perf_counter() - t0:.1f} s); "
              f"round's reasons: {sorted({x for rs in reasons for x in rs})}")
    print("gains = [" + ", ".join(f"{g:.4g}" for g in best) + "]")
    print(dict(zip(GAIN_NAMES, np.round(best, 4).tolist(), strict=True)))


if __name__ == "__main__":
    main()
