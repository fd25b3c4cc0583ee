"""Overhead of Rerun telemetry: `esm run MISSION --batch N` with and without `--save`.

    PYTHONPATH=. python tools/bench_telemetry.py missions/ose.yaml --batch 20 --repeat 3

Prints the median over `--repeat` runs of the process wall time (start-up, import of rerun and the
final flush included) and of the engine's own wall time (the `... s wall` line of `esm run`).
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
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    m = re.search(r"ticks, ([0-9.]+) s wall", proc.stderr)
    return wall, float(m.group(1)) if m else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mission", type=Path)
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--policies", default="sample:1,all")
    args = ap.parse_args()
    base = [sys.executable, "-m", "esm.cli", "run", str(args.mission), "--batch", str(args.batch)]
    with tempfile.TemporaryDirectory() as tmp:
        rrd = str(Path(tmp) / "bench.rrd")
        configs = [("no telemetry", base)] + [(f"--save --log {p}", [*base, "--save", rrd, "--log", p])
                                              for p in args.policies.split(",")]
        results = {}
        for _ in range(args.repeat):  # interleaved, so load changes hit every configuration
            for name, cmd in configs:
                results.setdefault(name, []).append(_once(cmd))
        size = Path(rrd).stat().st_size if Path(rrd).exists() else 0
    ref = statistics.median(w for w, _ in results["no telemetry"])
    ref_run = statistics.median(r for _, r in results["no telemetry"])
    print(f"{args.mission} --batch {args.batch}, median of {args.repeat}")
    for name, rows in results.items():
        wall = statistics.median(w for w, _ in rows)
        run = statistics.median(r for _, r in rows)
        print(f"  {name:22s} process {wall:6.2f} s ({100 * (wall / ref - 1):+5.0f} %)   "
              f"engine {run:6.2f} s ({100 * (run / ref_run - 1):+5.0f} %)")
    print(f"  last recording: {size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
