"""`esm run` (experiment path), `esm runs`, `esm show`: progress lines and summaries."""

from __future__ import annotations

import argparse
import json
import sqlite3
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from esm.errors import EsmError


def summary_text(s: dict[str, Any]) -> str:
    lines = [f"run {s['mission']} seed {s['seed']}: {s['status']}, convergence generation "
             f"{s['convergence_generation'] if s['convergence_generation'] is not None else '- (not converged)'}"]
    for st in s["stages"]:
        cg = st["convergence_generation"]
        lines.append(f"  stage {st['name']} ({st['until']}): "
                     + (f"handed over at generation {cg}" if cg is not None else "budget spent before its rule held")
                     + (f", best fitness {st['best_fitness']:.1f}" if st["best_fitness"] is not None else ""))
    best = "-" if s["best_fitness"] is None else f"{s['best_fitness']:.1f}"
    lines.append(f"  best fitness {best}; {s['generations']} generations, {s['evaluations']} "
                 f"evaluations, {s['acceptance_flights']} acceptance flights ({s['rejects']} rejects), "
                 f"{s['erroneous_trials']} erroneous trials, {s['wall_s']:.1f} s wall")
    lines.append("  best gains: " + ", ".join(f"{k} {v:.4g}" for k, v in s["best_gains"].items()))
    return "\n".join(lines)


def run_experiments(args: argparse.Namespace, open_telemetry: Callable[..., Any] | None = None) -> int:
    """`esm run MISSION` (no --gains): one run folder, or `--repeats K`. `open_telemetry(args,
    loaded, executor)` opens the --viewer/--save/--serve telemetry (wired by `esm.cli`; it has
    `.experiment`, the experiment observer, and `.close()`)."""
    from esm.experiment.executors import make_executor
    from esm.experiment.runner import ExperimentRun, check_optimiser
    from esm.mission.load import load_mission

    loaded = load_mission(args.file)
    check_optimiser(loaded)  # before any run folder is made
    if args.repeats < 1:
        raise EsmError(f"--repeats: expected at least 1, got {args.repeats}")
    if args.resume and args.repeats != 1:
        raise EsmError("--resume continues one run folder; it cannot be combined with --repeats")
    seed = 0 if args.seed is None else args.seed
    rig_file: Path | None = None
    if args.resume:
        if not (args.resume / "run.db").is_file():
            raise EsmError(f"--resume: {args.resume} is not a run folder (no run.db)")
        meta = _stored_meta(args.resume)
        if meta.get("seed") is None:  # the store lost its meta (a lost run.db-wal): the checkpoint names the seed
            meta = {**meta, **_checkpoint_run(args.resume)}
        stored_rig, stored_file = meta.get("rig_profile"), meta.get("rig_path")
        if getattr(args, "rig", None) is None and args.executor == "local" and isinstance(stored_file, str) \
                and Path(stored_file).is_file():
            rig_file = Path(stored_file)  # the profile file it flew, whatever the name resolves to from here
        if getattr(args, "rig", None) is None and stored_rig is not None and \
                stored_rig != loaded.mission.rig:
            args.rig = stored_rig  # the run was started with --rig: resume on the same rig
        folders = [args.resume]
        if meta.get("seed") is not None:  # the run started: continue it as it was started
            stored_seed, stored_path = meta.get("seed"), str(meta.get("mission_path", ""))
            if args.seed is not None and args.seed != stored_seed:
                raise EsmError(f"--resume: the run was started with --seed {stored_seed}, not {args.seed}")
            seed = stored_seed
            if Path(stored_path).resolve() != args.file.resolve():
                raise EsmError(f"--resume: the run was started from {stored_path}, not {args.file}")
    else:
        name = loaded.mission.name
        stamp = time.strftime("%Y%m%d-%H%M%S")
        base = args.out or Path("runs") / f"{name}-{stamp}"
        folders = [base] if args.repeats == 1 else [base / f"r{k:02d}" for k in range(args.repeats)]
        for folder in folders:
            if folder.exists() and not folder.is_dir():
                raise EsmError(f"--out: {folder} is a file; expected a new or empty folder")
            if (folder / "run.db").exists() and _stored_meta(folder).get("mission_sha256") is not None:
                raise EsmError(f"--out: {folder} already holds a run; use --resume {folder} to continue it")
    wants_telemetry = bool(getattr(args, "viewer", False) or getattr(args, "save", None)
                           or getattr(args, "serve", False))
    if wants_telemetry and len(folders) > 1:
        raise EsmError("--viewer/--save/--serve stream one run; with --repeats, look at each run afterwards "
                       "with esm replay RUN_DIR")
    if getattr(args, "log", None) is not None and not wants_telemetry:
        raise EsmError("--log chooses what --viewer/--save/--serve log; give one of them")
    from esm.experiment.progress import NoticeExecutor, RunProgress

    rig = getattr(args, "rig", None)
    if rig is None and args.executor != "local":  # before a pool or a Dask client is started
        from esm.rigs.profiles import refuse_pool_for_exclusive

        refuse_pool_for_exclusive(loaded.mission.rig, args.file.resolve(), args.executor)
    executor = NoticeExecutor(make_executor(args.executor, rig=str(rig_file) if rig_file else rig), quiet=args.quiet)
    telemetry = None
    summaries = []
    try:
        if wants_telemetry:
            if open_telemetry is None:
                raise EsmError("--viewer/--save/--serve: telemetry is not available here")
            telemetry = open_telemetry(args, loaded, executor)
        for k, folder in enumerate(folders):
            run = ExperimentRun(args.file, folder, seed=seed + k, executor=executor, acceptance=args.acceptance,
                                telemetry=telemetry.experiment if telemetry else None, rig=rig, rig_file=rig_file)
            label = run.loaded.mission.name + (f" r{k:02d}" if len(folders) > 1 else "")
            bar = None if args.quiet else RunProgress(label, run.exp.budget.generations, notice_s=0)
            run.progress = bar
            print(f"run folder {folder} (seed {seed + k}, executor {args.executor})", file=sys.stderr)
            summary = run.run()
            if bar is not None:
                bar.close(folder, summary)
            summaries.append(summary)
            print(summary_text(summary))
    finally:
        executor.close()
    if telemetry is not None:
        telemetry.close()
    if len(summaries) > 1:
        import numpy as np

        cgs = [s["convergence_generation"] for s in summaries]
        done = [c for c in cgs if c is not None]
        ms = (f"{np.mean(done):.2f}" + (f" ± {np.std(done, ddof=1):.2f}" if len(done) > 1 else "")) if done else "-"
        shown = ", ".join("censored" if c is None else str(c) for c in cgs)
        print(f"{len(summaries)} repeats: convergence generations {shown} ({len(done)} converged, "
              f"{cgs.count(None)} censored at the budget; mean ± sd of the converged: {ms}; esm study for "
              "statistics and figures)")
    bad = [s for s in summaries if s["status"] == "erroneous"]
    if bad:
        print(f"{len(bad)} of {len(summaries)} runs had no scored flight (every flight erroneous)", file=sys.stderr)
        return 1
    return 0


def _checkpoint_run(folder: Path) -> dict[str, Any]:
    """`seed` and `mission_path` as checkpoint.json records them ({} when it is absent or
    damaged: the run itself reports a damaged checkpoint)."""
    try:
        state = json.loads((folder / "checkpoint.json").read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(state, dict) or not isinstance(state.get("seed"), int):
        return {}
    return {k: state[k] for k in ("seed", "mission_path") if k in state}


def _stored_meta(folder: Path) -> dict[str, Any]:
    """The meta of a run folder's store ({} when the run never started); a damaged store is an
    `EsmError` naming run.db."""
    from esm.experiment.store import check_database, damaged
    from esm.experiment.storeread import RunReader

    db = folder / "run.db"
    if db.stat().st_size == 0:
        return {}
    check_database(db)
    try:
        with RunReader(folder) as reader:
            return reader.meta()
    except sqlite3.Error as exc:
        if "no such table" in str(exc):
            return {}
        raise damaged(db, exc) from None


def list_runs(folder: Path) -> int:
    """Print the runs under `folder` (the default `runs` may not exist yet: no runs; another
    folder that does not exist, or a file, is bad input)."""
    from esm.experiment.storeread import runs

    if not folder.is_dir() and (folder.exists() or folder != Path("runs")):
        what = "not a folder" if folder.exists() else "no such folder"
        raise EsmError(f"esm runs {folder}: {what}; give a folder that holds run folders (default: runs)")
    unreadable: list[tuple[Path, str]] = []
    found = runs(folder, unreadable)
    if not found and not unreadable:
        print(f"no runs under {folder}")
        return 0
    for where, reason in unreadable:
        print(f"{where}: unreadable ({reason})", file=sys.stderr)
    for run in found:
        if run.mission is None:
            print(f"{run.folder}: a run that never started (no flights; --out {run.folder} reuses the folder)")
            continue
        status = run.status
        if status == "running":
            status = "incomplete (running, or killed: esm run FILE --resume DIR)"
        extra = ""
        if run.summary is not None:
            s = run.summary
            best = s.get("best_fitness")
            extra = (f", convergence generation {s.get('convergence_generation')}, best "
                     + ("-" if not isinstance(best, int | float) else f"{best:.1f}"))
        print(f"{run.folder}: {run.mission} seed {run.seed}, {run.evaluations} evaluations, {status}{extra}")
    return 1 if unreadable else 0


def show_run(folder: Path, as_json: bool = False) -> int:
    from esm.experiment.storeread import RunReader

    summary = folder / "summary.json"
    if not summary.is_file():
        if (folder / "run.db").is_file():
            try:
                with RunReader(folder) as reader:
                    meta, evaluations = reader.meta(), reader.count("eval")
            except sqlite3.Error as exc:
                from esm.experiment.store import damaged

                raise damaged(folder / "run.db", exc) from None
            print(f"{folder}: {meta.get('mission')} seed {meta.get('seed')}, {evaluations} evaluations so "
                  f"far, no summary yet (status {meta.get('status')})")
            return 1
        raise EsmError(f"{folder}: not a run folder (no run.db)")
    try:
        s = json.loads(summary.read_text())
        text = summary_text(s)
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise EsmError(f"{summary}: damaged summary ({type(exc).__name__}: {exc}); hint: esm run FILE --resume "
                       f"{folder} writes it again from the checkpoint") from None
    try:
        with RunReader(folder) as reader:
            counts = reader.triage_counts()
    except sqlite3.Error as exc:
        from esm.experiment.store import damaged

        raise damaged(folder / "run.db", exc) from None
    if as_json:
        s = {**s, "terminations": {c.criterion: {"terminations": c.terminations, "real": c.real,
                                                 "false_alarms": c.false_alarms, "unknown": c.unknown}
                                   for c in counts}}
        print(json.dumps(s, indent=1))
        return 0
    print(text)
    if counts:
        print("  terminations (scored stage flights): " + ", ".join(
            f"{c.criterion} {c.terminations} ({c.false_alarms} false alarm{'s' if c.false_alarms != 1 else ''}"
            + (f", {c.unknown} without truth" if c.unknown else "") + ")" for c in counts))
    return 0
