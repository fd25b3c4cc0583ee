"""Overhead of Rerun telemetry, measured on whole `esm` processes (start-up, rerun import and the
final flush included), median of `--repeat` runs, configurations interleaved in one session:

1. the experiment: `esm run MISSION --seed S` against `esm run MISSION --seed S --save F.rrd`
   (the default experiment policy, `best:new`; `--policies` adds others, e.g. default,best,sample:1);
2. one evaluation: `esm run MISSION --gains hand_tuned --batch N` with and without `--save`.

    PYTHONPATH=. python tools/bench_telemetry.py missions/tse.yaml --seed 1 --repeat 3
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _once(cmd: list[str]) -> tuple[float, float]:
    """(process wall [s], the run's own wall [s] from its output; NaN if absent)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    m = re.search(r"ticks, ([0-9.]+) s wall", proc.stderr) or re.search(r"trials, ([0-9.]+) s wall", proc.stdout)
    return wall, float(m.group(1)) if m else float("nan")


def _table(title: str, results: dict[str, list[tuple[float, float]]], ref: str) -> None:
    w0 = statistics.median(w for w, _ in results[ref])
    r0 = statistics.median(r for _, r in results[ref])
    print(title)
    for name, rows in results.items():
        w = statistics.median(w for w, _ in rows)
        r = statistics.median(r for _, r in rows)
        print(f"  {name:34s} process {w:7.2f} s ({100 * (w / w0 - 1):+5.1f} %, ratio {w / w0:.3f})   "
              f"run {r:7.2f} s ({100 * (r / r0 - 1):+5.1f} %)   runs: {', '.join(f'{x:.2f}' for x, _ in rows)}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mission", type=Path)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--policies", default="default", help="experiment policies, comma separated ('default': no --log)")
    ap.add_argument("--batch", type=int, default=20, help="vehicles of the --gains case")
    ap.add_argument("--skip-experiment", action="store_true")
    ap.add_argument("--skip-gains", action="store_true")
    args = ap.parse_args()
    esm = [sys.executable, "-m", "esm.cli", "run", str(args.mission)]
    with tempfile.TemporaryDirectory() as tmp:
        rrd = str(Path(tmp) / "bench.rrd")
        n = iter(range(10**6))
        if not args.skip_experiment:
            def exp(extra: list[str]) -> list[str]:
                return [*esm, "--seed", str(args.seed), "--quiet", "--out", str(Path(tmp) / f"run{next(n)}"), *extra]

            configs = {"no telemetry": []}
            for p in args.policies.split(","):
                configs[f"--save ({p})" if p == "default" else f"--save --log {p}"] = (
                    ["--save", rrd] if p == "default" else ["--save", rrd, "--log", p])
            results: dict[str, list[tuple[float, float]]] = {}
            for _ in range(args.repeat):  # interleaved, so load changes hit every configuration
                for name, extra in configs.items():
                    results.setdefault(name, []).append(_once(exp(extra)))
            size = Path(rrd).stat().st_size / 1e6 if Path(rrd).exists() else 0.0
            _table(f"experiment {args.mission} --seed {args.seed}, median of {args.repeat} "
                   f"(run = the summary's wall time); last recording {size:.1f} MB", results, "no telemetry")
        if not args.skip_gains:
            base = [*esm, "--gains", "hand_tuned", "--batch", str(args.batch)]
            configs2 = {"no telemetry": base, "--save (sample:1)": [*base, "--save", rrd],
                        "--save --log all": [*base, "--save", rrd, "--log", "all"]}
            results2: dict[str, list[tuple[float, float]]] = {}
            for _ in range(args.repeat):
                for name, cmd in configs2.items():
                    results2.setdefault(name, []).append(_once(cmd))
            _table(f"one evaluation {args.mission} --gains hand_tuned --batch {args.batch}, median of "
                   f"{args.repeat} (run = the engine loop)", results2, "no telemetry")
    return 0


if __name__ == "__main__":
    sys.exit(main())
