"""The `esm` command line. This is the only place where errors become exit codes:
0 success, 1 a check or run found a failure, 2 bad input (every problem listed, no traceback)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from esm.errors import EsmError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or EXIT_OK)
    except EsmError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="esm", description=__doc__.split("\n")[0] if __doc__ else None)
    sub = p.add_subparsers(dest="command", required=True)

    c = sub.add_parser("check", help="validate mission files; list every problem with file:line:column")
    c.add_argument("files", nargs="+", type=Path)
    c.set_defaults(func=_check)

    g = sub.add_parser("graph", help="print a mission stage as a mermaid stateDiagram-v2")
    g.add_argument("file", type=Path)
    g.add_argument("--stage", help="stage name (default: the first)")
    g.set_defaults(func=_graph)

    s = sub.add_parser("schema", help="print the JSON Schema of the mission format")
    s.set_defaults(func=_schema)

    r = sub.add_parser("run", help="run a mission (use --dry-run with a trajectory to replay a flight)")
    r.add_argument("file", type=Path)
    r.add_argument("--dry-run", action="store_true",
                   help="replay --trajectory files on the scripted rig; print states entered and outcomes")
    r.add_argument("--trajectory", type=Path, action="append", default=[],
                   help="trajectory YAML for the scripted rig (repeat for several vehicles)")
    r.add_argument("--stage", help="stage name (default: the first)")
    r.add_argument("--batch", type=int, default=None, help="vehicles in lockstep (default: one per trajectory)")
    r.add_argument("--realtime", action="store_true", help="pace ticks at the control rate (wall clock)")
    r.add_argument("--json", action="store_true", help="print the records as JSON")
    r.set_defaults(func=_run)
    return p


def _check(args: argparse.Namespace) -> int:
    from esm.mission.load import load_mission

    failed = False
    for path in args.files:
        try:
            loaded = load_mission(path)
        except EsmError as exc:
            print(str(exc), file=sys.stderr)
            failed = True
            continue
        m = loaded.mission
        tree = loaded.tree()
        stages = ", ".join(f"{s.name} ({s.tether} tether, {s.waypoints} waypoints)" for s in m.experiment.stages)
        print(f"ok {path}: mission '{m.name}', {len(tree.states)} states, "
              f"{sum(len(s.transitions) for s in tree.states.values())} transitions, stages: {stages}")
    return EXIT_BAD_INPUT if failed else EXIT_OK


def _graph(args: argparse.Namespace) -> int:
    from esm.mission.graph import to_mermaid
    from esm.mission.load import load_mission

    loaded = load_mission(args.file)
    _stage_name(loaded, args.stage)
    sys.stdout.write(to_mermaid(loaded.tree(args.stage)))
    return EXIT_OK


def _schema(args: argparse.Namespace) -> int:
    from esm.mission.jsonschema import mission_schema

    print(json.dumps(mission_schema(), indent=2))
    return EXIT_OK


def _stage_name(loaded, stage: str | None) -> str:  # type: ignore[no-untyped-def]
    from esm.errors import known_list

    if stage is not None and stage not in loaded.trees:
        raise EsmError(f"--stage: unknown stage '{stage}'; {known_list(loaded.trees)}")
    return stage or next(iter(loaded.trees))


def _run(args: argparse.Namespace) -> int:
    from esm.engine.batch import run_batch
    from esm.engine.clock import RealTimeClock, SimClock
    from esm.mission.load import load_mission

    loaded = load_mission(args.file)
    stage = _stage_name(loaded, args.stage)
    if not args.dry_run:
        from esm.rigs.profiles import open_rig

        rig = open_rig(loaded.mission.rig, args.file)
    else:
        from esm.rigs.scripted import ScriptedRig, Trajectory

        if not args.trajectory:
            raise EsmError("--dry-run needs at least one --trajectory FILE (see missions/trajectories/)")
        rig = ScriptedRig([Trajectory.load(t) for t in args.trajectory])
    batch = args.batch or max(len(args.trajectory), 1)
    dt_s = 1.0 / loaded.mission.control_rate
    clock = RealTimeClock(dt_s) if args.realtime else SimClock(dt_s)
    wall0 = time.perf_counter()
    records = run_batch(loaded, rig, batch, stage=stage, clock=clock)
    wall_s = time.perf_counter() - wall0
    if args.json:
        print(json.dumps([_record_json(r) for r in records], indent=2))
    else:
        for rec in records:
            print(f"vehicle {rec.vehicle} (stage {stage})")
            for t_s, path in rec.entered:
                print(f"  {t_s:9.3f} s  {path}")
            for k, attempt in enumerate(rec.attempts, 1):
                scored = "" if attempt.scored else " (not scored)"
                print(f"  attempt {k}: {attempt.describe()} at {attempt.end_s or 0:.3f} s{scored}")
            print(f"  ended in {rec.final_state} at {rec.end_s or 0:.3f} s")
        print(f"{len(records)} vehicle(s), {clock.ticks} ticks, {wall_s:.2f} s wall", file=sys.stderr)
    if isinstance(clock, RealTimeClock):
        print(json.dumps(clock.stats()), file=sys.stderr)
    return EXIT_OK


def _record_json(rec) -> dict:  # type: ignore[no-untyped-def]
    return {
        "vehicle": rec.vehicle,
        "entered": [{"t_s": round(t, 6), "state": p} for t, p in rec.entered],
        "attempts": [{"start_s": a.start_s, "end_s": a.end_s, "outcome": (a.outcome.value if a.outcome else None),
                      "reason": a.reason, "fitness": a.fitness, "scored": a.scored} for a in rec.attempts],
        "final_state": rec.final_state,
        "end_s": rec.end_s,
    }


if __name__ == "__main__":
    sys.exit(main())
