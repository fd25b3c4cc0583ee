"""Benchmark: wall time, evaluations/s and convergence generations of the paper's experiments.

    PYTHONPATH=. python tools/bench_experiment.py [--missions missions/ose.yaml missions/tse.yaml]
        [--seeds 1 2 3] [--executor local] [--out /tmp/esm-bench] [--json results.json]

Each (mission, seed) is one `esm run MISSION --seed S --out OUT/<mission>-s<S>` in a subprocess
(so the wall time includes start-up and the numba cache load, as a user sees it). Reports per run:
status, convergence generation (or the generation budget), best fitness, evaluations, wall s,
evaluations/s; and per mission the mean +- sd of the convergence generations that converged
(paper: OSE 45.6 +- 10.13, TSE 32.5 +- 12.32). Not a test: it takes minutes per run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def bench(mission: str, seed: int, out: Path, executor: str) -> dict:
    folder = out / f"{Path(mission).stem}-s{seed}"
    if (folder / "summary.json").is_file():
        folder.rename(folder.with_name(folder.name + f"-old{int(time.time())}"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "esm.cli", "run", mission, "--seed", str(seed), "--out", str(folder),
                           "--executor", executor, "--quiet"], cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{mission} seed {seed}: exit {proc.returncode}\n{proc.stderr}")
    s = json.loads((folder / "summary.json").read_text())
    flights = s["evaluations"] + s["acceptance_flights"]
    return {"mission": Path(mission).stem, "seed": seed, "status": s["status"],
            "convergence_generation": s["convergence_generation"],
            "stages": [(st["name"], st["convergence_generation"]) for st in s["stages"]],
            "generations": s["generations"], "best_fitness": s["best_fitness"], "evaluations": s["evaluations"],
            "flights": flights, "wall_s": wall, "evaluations_per_s": flights / s["wall_s"], "folder": str(folder)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--missions", nargs="+", default=["missions/ose.yaml", "missions/tse.yaml"])
    p.add_argument("--seeds", nargs="+", type=int, default=[1])
    p.add_argument("--executor", default="local")
    p.add_argument("--out", type=Path, default=Path("/tmp/esm-bench"))
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    results = []
    for mission in args.missions:
        for seed in args.seeds:
            r = bench(mission, seed, args.out, args.executor)
            results.append(r)
            print(f"{r['mission']:>4} seed {seed:2d}: {r['status']:9} convergence {r['convergence_generation']} "
                  f"stages {r['stages']} generations {r['generations']} best {r['best_fitness']:.1f} "
                  f"evaluations {r['evaluations']} wall {r['wall_s']:.1f} s {r['evaluations_per_s']:.1f} flights/s",
                  flush=True)
    for mission in args.missions:
        cgs = [r["convergence_generation"] for r in results if r["mission"] == Path(mission).stem]
        done = [c for c in cgs if c is not None]
        stats = f"{np.mean(done):.2f} +- {np.std(done, ddof=1):.2f}" if len(done) > 1 else str(done or "-")
        print(f"{Path(mission).stem}: {len(done)}/{len(cgs)} converged; convergence generations {cgs}; {stats}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
