"""The `esm` command line. This is the only place where errors become exit codes:
0 success, 1 a check or run found a failure, 2 bad input (every problem listed, no traceback),
3 the rig failed (`RigError`), 130 interrupted (see `esm.errors.ExitCode`)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from esm.errors import EsmError, ExitCode

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = ExitCode.OK, ExitCode.FAILED, ExitCode.BAD_INPUT


def main(argv: Sequence[str] | None = None) -> int:
    """Exit codes and the one-line failures: `esm.cli_checks` (0 ok, 1 failed, 2 bad input,
    3 rig failure, 130 interrupted; 143/129 on SIGTERM/SIGHUP after the same clean-up)."""
    from esm.cli_checks import guarded, terminate_on_signals

    parser = _parser()
    args = parser.parse_args(argv)
    with terminate_on_signals():
        return guarded(args.func, args)


def _parser() -> argparse.ArgumentParser:
    from esm.cli_checks import OneLineParser, positive_int, seed

    p = OneLineParser(prog="esm", description=__doc__.split("\n")[0] if __doc__ else None)
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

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
    r.add_argument("--rig", default=None, metavar="NAME",
                   help="fly on this rig profile (rigs/NAME.yaml, or a .yaml path) instead of the mission's rig")
    r.add_argument("--batch", type=positive_int, default=None,
                   help="vehicles in lockstep (default: one per trajectory; on a rig: 1); N copies of --gains")
    r.add_argument("--gains", default=None, metavar="NAME_OR_FILE",
                   help="fly one evaluation of these gains instead of running the experiment: 'hand_tuned' "
                        "(esm.control.gains.HAND_TUNED), a YAML file mapping every gain of the rig's gain space "
                        "by name (the sim: roll_P: 300, ...), a gains file of esm export, or a run folder / its "
                        "summary.json (the run's best)")
    r.add_argument("--seed", type=seed, default=None,
                   help="experiment seed (default 0; repeat k uses S+k); with --gains: vehicle v gets seed S+v")
    r.add_argument("--out", type=Path, help="run folder (default runs/<mission>-<timestamp>; with --repeats: "
                                            "its parent, one sub-folder per repeat)")
    r.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue a killed run from its folder")
    r.add_argument("--repeats", type=int, default=1, help="independent repeats with seeds S, S+1, ...")
    r.add_argument("--executor", default="local",
                   help="where batches fly: local (default), process[:K] (K worker processes), dask://HOST:PORT")
    r.add_argument("--acceptance", type=Path, help="acceptance mission of the bootstrap (default: "
                                                   "acceptance.yaml beside the mission or missions/acceptance.yaml)")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--realtime", action="store_true", help="pace ticks at the control rate (wall clock)")
    r.add_argument("--sched", default=None, metavar="POLICY[:PRIORITY]",
                   help="with --gains: the control loop's scheduling -- other, fifo[:PRIORITY] or rr[:PRIORITY] "
                        "(1..99, default 50; needs CAP_SYS_NICE), reported in the clock's stats; replaces a "
                        "MAVLink profile's scheduling: key (esm.scheduling, docs/real-vehicles.md)")
    r.add_argument("--cpus", default=None, metavar="LIST", help="with --sched: the CPUs the control loop may run "
                                                                 "on (0, 0,1, 2-3)")
    r.add_argument("--lock-memory", action="store_true",
                   help="with --sched: lock the process's memory (mlockall; no page fault stalls a tick)")
    r.add_argument("--cpu-latency", type=int, default=None, metavar="US",
                   help="with --sched: hold a PM QoS CPU latency request (/dev/cpu_dma_latency, root); 0 keeps "
                        "idle CPUs polling instead of halting, as cyclictest does"),
    r.add_argument("--json", action="store_true", help="print the records as JSON")
    r.add_argument("--viewer", action="store_true", help="stream the run live to a spawned Rerun viewer")
    r.add_argument("--save", type=Path, metavar="FILE.rrd", help="write a Rerun recording of the run")
    r.add_argument("--serve", action="store_true",
                   help="serve the Rerun web viewer on 127.0.0.1, print its URL, keep serving until Ctrl-C")
    r.add_argument("--log", default=None, metavar="POLICY",
                   help="what --viewer/--save/--serve log: all | best | best:new | sample:K. Experiment "
                        "(default best:new): re-fly a generation's best flight when it is a new stage record "
                        "(best: after every generation), or stream the first K / all vehicles of each batch; "
                        "with --gains (default sample:1): the first K / all vehicles")
    r.add_argument("--log-rate", choices=("display", "full"), default=None,
                   help="how densely --viewer/--save/--serve log a flight: display (default: 50 Hz, about a "
                        "fifth of the size) or full (every control tick)")
    r.set_defaults(func=_run)

    rp = sub.add_parser("replay", help="re-fly stored trials of a run from their gains and seeds and log them")
    rp.add_argument("folder", type=Path, metavar="RUN_DIR")
    which = rp.add_mutually_exclusive_group()
    which.add_argument("--trial", type=int, metavar="ID", help="the trial with this id (entity path flight/ID)")
    which.add_argument("--best", action="store_true",
                       help="the highest-fitness flight of the last stage the run reached (the default)")
    which.add_argument("--generation", type=int, metavar="G",
                       help="every flight of generation G (per stage, as in the progress lines), as one batch")
    rp.add_argument("--stage", help="with --generation: the stage (default: the only one that has generation G)")
    rp.add_argument("--viewer", action="store_true", help="stream to a spawned Rerun viewer")
    rp.add_argument("--save", type=Path, metavar="FILE.rrd", help="write a Rerun recording")
    rp.add_argument("--serve", action="store_true",
                    help="serve the Rerun web viewer on 127.0.0.1, print its URL, keep serving until Ctrl-C")
    rp.add_argument("--log-rate", choices=("display", "full"), default=None,
                    help="display (default: 50 Hz) or full (every control tick)")
    rp.set_defaults(func=_replay, log=None)

    ls = sub.add_parser("runs", help="list stored runs (folders with a run.db) and their status")
    ls.add_argument("folder", nargs="?", type=Path, default=Path("runs"))
    ls.set_defaults(func=_runs)

    sh = sub.add_parser("show", help="print the summary of a run folder")
    sh.add_argument("folder", type=Path)
    sh.add_argument("--json", action="store_true", help="print summary.json as it is")
    sh.set_defaults(func=_show)

    from esm.tracking.cli import register as register_camera

    register_camera(sub, open_stream=_open_rerun_stream)  # tracking sits below telemetry: passed in

    from esm.analysis.cli import register as register_analysis

    register_analysis(sub)

    from esm.rigs.mavlink.cli import add_parsers as add_mavlink_parsers

    add_mavlink_parsers(sub)
    return p


def _open_rerun_stream(**kwargs: Any) -> Any:
    from esm.telemetry.viewer import open_stream

    return open_stream(**kwargs)


def _check(args: argparse.Namespace) -> int:
    """Each mission, the rig profile it names and its bootstrap's acceptance mission (and that
    one's rig) are loaded and validated; `ok` names the files used."""
    from esm.mission.load import load_mission

    failed = False
    for path in args.files:
        try:
            loaded = load_mission(path)
            m = loaded.mission
            tree = loaded.tree()
            rig_line = _check_rigs(loaded, path)
        except EsmError as exc:
            print(str(exc), file=sys.stderr)
            failed = True
            continue
        stages = ", ".join(f"{s.name} ({s.tether} tether, {s.waypoints} waypoints)" for s in m.experiment.stages)
        print(f"ok {path}: mission '{m.name}', {len(tree.states)} states, "
              f"{sum(len(s.transitions) for s in tree.states.values())} transitions, stages: {stages}; {rig_line}")
    return EXIT_BAD_INPUT if failed else EXIT_OK


def _check_rigs(loaded, path: Path) -> str:  # type: ignore[no-untyped-def]
    """Validate the mission's rig, and its acceptance mission as the bootstrap flies it: on the
    mission's rig (whatever rig the acceptance file names) at the acceptance mission's rate; a
    summary."""
    from esm.experiment.runner import check_optimiser, find_acceptance
    from esm.mission.load import load_mission
    from esm.rigs.profiles import check_rig

    check_optimiser(loaded)
    rig_path = check_rig(loaded.mission.rig, path, loaded.source.where(("rig",)))
    _check_control_rate(loaded, rig_path, loaded.mission.rig, Path(path))
    acc_path = find_acceptance(path)
    text = f"rig {loaded.mission.rig} ({_shown(rig_path)})"
    if acc_path.resolve() == Path(path).resolve():
        return text
    acc = load_mission(acc_path)
    _check_control_rate(acc, rig_path, loaded.mission.rig, Path(path))
    return f"{text}; acceptance {_shown(acc_path)} (flown on rig {loaded.mission.rig})"


def _check_control_rate(loaded, rig_path: Path, rig_name: str, rig_of: Path) -> None:  # type: ignore[no-untyped-def]
    """A rig that steps at a fixed control rate must step at the mission's `control_rate`, which
    the engine's clock, slews and guards use: a `RateRig` (the sim) is set to it (physics
    substeps as needed) and a rate it cannot step at is an error; another fixed-rate rig must
    already match. `rig_name` is found from `rig_of` (the mission that names it)."""
    from esm.errors import Problem
    from esm.rigs.base import RateRig
    from esm.rigs.profiles import open_rig

    rig = open_rig(rig_name, rig_of)
    rig_dt = getattr(rig, "dt_s", None)  # a fixed-rate rig declares its tick
    want = loaded.mission.control_rate
    if isinstance(rig, RateRig) and abs(rig.dt_s * want - 1.0) > 1e-9:  # the sim: substeps as needed
        try:
            rig.set_control_rate(want)
        except ValueError as e:
            raise EsmError(Problem(loaded.source.where(("control_rate",)), "control_rate",
                                   f"{want:g} Hz: rig '{rig_name}' ({_shown(rig_path)}): {e}")) from None
    elif isinstance(rig_dt, float) and abs(rig_dt * want - 1.0) > 1e-9:
        raise EsmError(Problem(loaded.source.where(("control_rate",)), "control_rate",
                               f"{want:g} Hz, but rig '{rig_name}' ({_shown(rig_path)}) steps at "
                               f"{1.0 / rig_dt:g} Hz; set them equal"))


def _shown(path: Path) -> str:
    """`path` relative to the working directory when it is inside it."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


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


def _scheduling(args: argparse.Namespace) -> Any:
    """`--sched`, `--cpus`, `--lock-memory` as an `esm.scheduling.Scheduling` (None: not given)."""
    if args.sched is None:
        return None
    from esm.scheduling import Scheduling

    try:
        return Scheduling.parse(args.sched, args.cpus, args.lock_memory, args.cpu_latency)
    except ValueError as exc:
        raise EsmError(f"--sched {args.sched}{f' --cpus {args.cpus}' if args.cpus else ''}: {exc}") from None


def _fly(args: argparse.Namespace, loaded: Any, rig: Any, batch: int, stage: str, clock: Any,
         observers: Any) -> Any:
    """One evaluation: the dry run's trajectories, or `--gains` on every vehicle of the batch."""
    from esm.engine.batch import run_batch

    if args.dry_run:
        return run_batch(loaded, rig, batch, stage=stage, clock=clock, observers=observers)
    import numpy as np

    if batch < 1:
        raise EsmError(f"--batch: expected at least 1, got {batch}")
    gains = np.tile(_gains(args.gains, rig.gain_space), (batch, 1))
    return run_batch(loaded, rig, batch, stage=stage, clock=clock, gains=gains,
                     seeds=[args.seed + v for v in range(batch)], observers=observers)


def _stage_name(loaded, stage: str | None) -> str:  # type: ignore[no-untyped-def]
    from esm.errors import known_list

    if stage is not None and stage not in loaded.trees:
        raise EsmError(f"--stage: unknown stage '{stage}'; {known_list(loaded.trees)}")
    return stage or next(iter(loaded.trees))


def _run(args: argparse.Namespace) -> int:
    from esm.cli_checks import check_run_options

    check_run_options(args)
    _check_log_rate(args)
    if not args.dry_run and args.gains is None:
        from esm.experiment.cli import run_experiments

        def open_telemetry(args: argparse.Namespace, loaded: Any, executor: Any) -> Any:
            from esm.telemetry.cli import Telemetry

            return Telemetry.open_experiment(args, loaded, executor)

        return run_experiments(args, open_telemetry)
    if args.gains is None:
        args.gains = "hand_tuned"
    if args.seed is None:
        args.seed = 0
    from esm.engine.clock import RealTimeClock, SimClock
    from esm.mission.load import load_mission

    sched = _scheduling(args)
    loaded = load_mission(args.file)
    stage = _stage_name(loaded, args.stage)
    if not args.dry_run:
        from esm.rigs.profiles import open_rig

        rig = open_rig(args.rig or loaded.mission.rig, args.file, None if args.rig else loaded.source.where(("rig",)))
    else:
        from esm.rigs.scripted import ScriptedRig, Trajectory

        if not args.trajectory:
            raise EsmError("--dry-run needs at least one --trajectory FILE (see missions/trajectories/)")
        rig = ScriptedRig([Trajectory.load(t) for t in args.trajectory])
    if args.dry_run and args.rig:
        raise EsmError("--rig: a dry run replays trajectories on the scripted rig; drop --rig or --dry-run")
    batch = args.batch or max(len(args.trajectory), 1)
    if args.realtime and rig.capabilities.self_paced:
        raise EsmError(f"--realtime: rig {getattr(rig, 'name', args.rig)} paces itself (its profile's clock: key, "
                       "realtime or vehicle); drop --realtime")
    dt_s = 1.0 / loaded.mission.control_rate
    clock = RealTimeClock(dt_s) if args.realtime else SimClock(dt_s)
    if sched is not None and not (args.realtime or rig.capabilities.self_paced):  # never an unpaced loop at a
        raise EsmError("--sched: schedules a paced control loop; add --realtime (or fly a rig that paces "  # real-
                       "itself, e.g. --rig mavlink-sim)")  # time priority: it would hold a CPU for the whole run
    if sched is not None and hasattr(rig, "scheduling"):  # a rig that schedules its own loop (MAVLink) is told
        rig.scheduling, rig.scheduling_keys, sched = sched, (), None  # its refusal then names --sched
    telemetry = None
    if args.viewer or args.save or args.serve:
        from esm.telemetry.cli import Telemetry

        telemetry = Telemetry.open(args, batch, loaded)
    observers = telemetry.observers if telemetry else ()
    wall0 = time.perf_counter()
    from esm.scheduling import scheduled

    with scheduled(sched, "--sched", "--cpus", "--lock-memory", "--cpu-latency"):
        records = _fly(args, loaded, rig, batch, stage, clock, observers)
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
                fitness = "" if args.dry_run else f", fitness {attempt.fitness or 0.0:.1f}"
                print(f"  attempt {k}: {attempt.describe()} at {attempt.end_s or 0:.3f} s{scored}{fitness}")
            if rec.final_state is None:  # still running when the engine stopped it (esm.engine.batch.finish)
                print(f"  unfinished: stopped by max_duration at {rec.end_s or 0:.3f} s, before a final state")
            else:
                print(f"  ended in {rec.final_state} at {rec.end_s or 0:.3f} s")
        print(f"{len(records)} vehicle(s), {clock.ticks} ticks, {wall_s:.2f} s wall", file=sys.stderr)
    if isinstance(clock, RealTimeClock):
        print(json.dumps(clock.stats()), file=sys.stderr)
    rig_clock = getattr(rig, "clock_stats", None)  # a real-time rig paces itself (esm.rigs.mavlink.pacing)
    if rig_clock is not None:
        print(json.dumps(rig_clock()), file=sys.stderr)
    if telemetry:
        telemetry.close()
    return EXIT_OK


def _check_log_rate(args: argparse.Namespace) -> None:
    """`--log` and `--log-rate` say what a recording holds: without one they are errors."""
    recording = args.viewer or args.save or args.serve
    if args.log_rate is not None and not recording:
        raise EsmError(f"--log-rate {args.log_rate}: only with --viewer, --save or --serve (it sets how densely "
                       "the recording logs a flight)")
    if getattr(args, "log", None) is not None and not recording:
        raise EsmError(f"--log {args.log}: only with --viewer, --save or --serve (it sets which flights the "
                       "recording logs)")


def _replay(args: argparse.Namespace) -> int:
    """Exit 0: every re-flown trial reproduced its stored fitness; 1: some did not."""
    _check_log_rate(args)
    if args.stage is not None and args.generation is None:
        raise EsmError("--stage selects the stage of --generation G")
    from esm.experiment.replay import replay_run, select_trials

    selected = select_trials(args.folder, trial=args.trial, generation=args.generation, stage=args.stage,
                             best=args.best or (args.trial is None and args.generation is None))
    telemetry = None
    if args.viewer or args.save or args.serve:
        from esm.telemetry.blueprint import default_blueprint
        from esm.telemetry.cli import Telemetry, _stream
        from esm.telemetry.sink import flight_root

        roots = [flight_root(r.id) for r in selected.rows]
        stream, server = _stream(args, default_blueprint(roots), f"esm:{selected.meta.get('mission')}:replay")
        telemetry = Telemetry(stream, [], server, args.save, roots)
    if telemetry is not None:
        from esm.telemetry.policy import LogRate
        from esm.telemetry.replay import replay_run as replay_logged

        done = replay_logged(args.folder, selected, telemetry.stream, rate=LogRate.parse(args.log_rate))
    else:
        done = replay_run(args.folder, selected)
    for r in done:
        row = r.row
        stored = "-" if row.fitness is None else f"{row.fitness:.6f}"
        again = "-" if r.fitness is None else f"{r.fitness:.6f}"
        print(f"trial {row.id}: {row.kind} {row.stage_name} generation {row.generation} individual "
              f"{row.individual} flight {row.flight} seed {row.seed}: stored fitness {stored}, replayed "
              f"{again} ({'same' if r.same else 'DIFFERENT'})")
    if telemetry:
        telemetry.close()
    bad = sum(not r.same for r in done)
    if bad:
        print(f"{bad} of {len(done)} replayed trials did not reproduce their stored fitness", file=sys.stderr)
    return EXIT_FAILED if bad else EXIT_OK


def _runs(args: argparse.Namespace) -> int:
    from esm.experiment.cli import list_runs

    return list_runs(args.folder)


def _show(args: argparse.Namespace) -> int:
    from esm.experiment.cli import show_run

    return show_run(args.folder, as_json=args.json)


def _gains(spec: str, space: Any = None):  # type: ignore[no-untyped-def]
    """`hand_tuned` or a YAML file of every gain of the rig's gain `space` (None: the paper's) by
    name -> `(len(space),)`; problems are located."""
    import math

    import numpy as np

    from esm.control.gains import HAND_TUNED, PAPER_GAIN_SPACE

    space = PAPER_GAIN_SPACE if space is None else space
    from esm.errors import Problem, did_you_mean
    from esm.mission.yamlsrc import load_yaml

    if spec == "hand_tuned":
        if not space.paper_genes:
            raise EsmError("--gains hand_tuned: the hand-tuned set is for the paper's controller; this rig takes "
                           f"{', '.join(space.names)}, not the paper's gains unscaled (give a gains file)")
        return np.array(HAND_TUNED)
    path = Path(spec)
    if path.is_dir() or (path.is_file() and path.suffix == ".json"):
        from esm.analysis.export import gains_from_run  # a run folder or its summary.json: the run's best

        return gains_from_run(path, space)
    if not path.is_file():
        raise EsmError(f"--gains: '{spec}' is neither 'hand_tuned', a gains file nor a run folder")
    source = load_yaml(path)
    data = source.data
    at: tuple[str, ...] = ()
    if isinstance(data, dict) and isinstance(data.get("gains"), dict):  # an `esm export` file: source + gains
        data, at = data["gains"], ("gains",)
    if not isinstance(data, dict):
        raise EsmError(Problem(source.where(()), "",
                               f"a gains file maps gain names to numbers ({space.names[0]}: 300)"))
    if len(space) == len(PAPER_GAIN_SPACE) and set(data) == set(PAPER_GAIN_SPACE.names) \
            and set(data) != set(space.names):
        space = PAPER_GAIN_SPACE  # the paper's names for a genome in the paper's order (a MAVLink rig's tunables)
    problems = []
    for key, value in data.items():
        if key not in space.names:
            problems.append(Problem(source.where((*at, key), key=True), "",
                                    f"unknown gain '{key}'{did_you_mean(str(key), space.names)}"))
        elif isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
                or value < 0:
            problems.append(Problem(source.where((*at, key)), str(key),
                                    f"expected a non-negative number, got {value!r}"))
    missing = [n for n in space.names if n not in data]
    if missing:
        problems.append(Problem(source.where(at), "", f"missing gains: {', '.join(missing)}"))
    if problems:
        raise EsmError(problems)
    return np.array([float(data[n]) for n in space.names])


def _record_json(rec) -> dict:  # type: ignore[no-untyped-def]
    return {
        "vehicle": rec.vehicle,
        "entered": [{"t_s": round(t, 6), "state": p} for t, p in rec.entered],
        "attempts": [{"start_s": a.start_s, "end_s": a.end_s, "outcome": (a.outcome.value if a.outcome else None),
                      "reason": a.reason, "fitness": a.fitness, "scored": a.scored,
                      **({"triage": {k: a.triage[k] for k in ("signal", "estimate", "truth", "limit", "false_alarm")}}
                         if a.triage is not None else {})} for a in rec.attempts],
        "final_state": rec.final_state,
        "end_s": rec.end_s,
    }


if __name__ == "__main__":
    sys.exit(main())
