"""Re-flying stored trials (the sim is deterministic: the same mission, rig profile, gains, seed
and stage give the same flight). The experiment layer's half of `esm replay` and of the
experiment telemetry's best-flight policy; the sinks that log the flights are the caller's
(`esm.telemetry.replay` wires Rerun sinks to these).

- `fly(mission, gains, seeds, stage, observers)`: one batch of given gains on the mission's rig.
- `select_trials(folder, trial= | best= | generation=, stage=)`: stored flights to re-fly.
- `replay_run(folder, selected, observers_for)`: re-fly them, checked against the mission and rig
  hashes stored with them; `Replayed.same` tells whether each reproduced its stored fitness.
- `refly(mission_path, rows, observers)`: re-fly stored rows of the running experiment's mission.

A run flown with `esm run --rig NAME` is re-flown on that rig: the stored `rig_profile` replaces
the mission's rig (the stored mission hash is of the mission as flown, override included), and the
profile is the file the run recorded (`rig_path`) when it is still there. A run on a rig without a
compiled pipeline (a vehicle over MAVLink: a real flight does not repeat from gains and seed) is
refused with an EsmError that points at what was stored of its flights.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from esm.engine.batch import run_batch
from esm.engine.records import VehicleRecord
from esm.errors import EsmError
from esm.experiment.storeread import FlightRow, RunReader
from esm.mission.load import LoadedMission, load_mission

#: observers for one re-flown batch: (trial ids (M,), generation) -> engine observers
ObserversFor = Callable[[list[int], int], Sequence[Any]]


def fly(mission: LoadedMission | str | Path, gains: np.ndarray, seeds: Sequence[int], stage: str | None,
        observers: Sequence[Any] = (), *, rig: Any = None, max_s: float | None = None) -> list[VehicleRecord]:
    """Fly `gains: (M, G)` with `seeds: (M,)` as one batch on the mission's rig (or `rig`) in
    `stage` (None: the first); `max_s` stops the flights early (s of engine time)."""
    loaded = mission if isinstance(mission, LoadedMission) else load_mission(mission)
    if rig is None:
        from esm.rigs.profiles import open_rig

        rig = open_rig(loaded.mission.rig, loaded.path)
    gains = np.asarray(gains, dtype=np.float64).reshape(len(seeds), -1)
    return run_batch(loaded, rig, len(seeds), stage=stage, seeds=[int(s) for s in seeds], gains=gains, max_s=max_s,
                     observers=list(observers))


@dataclass
class Replayed:
    row: FlightRow  # the stored flight
    fitness: float | None  # the replayed one (None: no scored attempt)
    generation: int  # on the `generation` timeline (generations over all stages, as the live stream)

    @property
    def same(self) -> bool:
        return self.fitness == self.row.fitness


@dataclass(frozen=True)
class Selected:
    """Stored flights chosen for replay, each with its generation over all stages."""

    rows: list[FlightRow]
    generations: list[int]
    meta: dict[str, Any]


def select_trials(folder: Path, *, trial: int | None = None, best: bool = False, generation: int | None = None,
                  stage: str | None = None) -> Selected:
    """The stored flights to re-fly and the run's meta. `trial`: that trial id; `generation`:
    every flight (first flights and re-evaluations) of generation G of `stage` (default: the only
    stage that has a generation G); `best` (also the default): the highest-fitness flight of the
    last stage the run reached."""
    folder = Path(folder)
    if not (folder / "run.db").is_file():
        raise EsmError(f"esm replay: {folder} is not a run folder (no run.db)")
    with RunReader(folder) as reader:
        meta = reader.meta()
        if trial is not None:
            rows = reader.flights(trial=trial)
            if not rows:
                last = reader.last_trial()
                raise EsmError(f"esm replay: {folder} has no trial {trial} "
                               + (f"(trial ids are 1..{last}; see the `trial` timeline or run.db)" if last
                                  else "(the run has no evaluations yet)"))
        elif generation is not None:
            stages = {s.name: s for s in reader.stages()}
            ranges = ", ".join(f"{n} 0..{s.last}" for n, s in stages.items()) or "none"
            if stage is not None and stage not in stages:
                raise EsmError(f"esm replay: --stage: the run has no stage '{stage}' with flights "
                               f"(stages and generations: {ranges})")
            have = [n for n, s in stages.items() if s.first <= generation <= s.last and (stage in (None, n))]
            if not have:
                raise EsmError(f"esm replay: --generation {generation}: no such generation "
                               f"{'in stage ' + stage + ' ' if stage else ''}(stages and generations: {ranges})")
            if len(have) > 1:
                raise EsmError(f"esm replay: --generation {generation} exists in stages {', '.join(have)}; "
                               "choose one with --stage NAME")
            rows = reader.flights(kind="eval", stage=stages[have[0]].stage, generation=generation)
        else:
            top = reader.best()
            if top is None:
                raise EsmError(f"esm replay --best: {folder} has no scored stage flight yet")
            rows = [top.flight]
        generations = [reader.cumulative_generation(r) for r in rows]
    return Selected(rows, generations, meta)


def mission_for(folder: Path, meta: dict[str, Any], row: FlightRow) -> tuple[LoadedMission, Any]:
    """The mission and rig the row flew, checked against the hashes stored with it."""
    from esm.experiment.runner import find_acceptance
    from esm.experiment.store import sha256_file
    from esm.rigs.base import CompiledRig
    from esm.rigs.profiles import find_profile, open_rig

    mission_path = Path(meta["mission_path"])
    if not mission_path.is_file():
        raise EsmError(f"esm replay: the run's mission {mission_path} is gone; replay needs the mission and rig "
                       "profile the run flew")
    path = find_acceptance(mission_path) if row.kind == "accept" else mission_path
    loaded = load_mission(path)
    # the experiment's rig (every flight flew on it, acceptance flights too): `esm run --rig NAME`
    # stored NAME, and the mission hash of its stage flights is of the mission with that rig
    rig_name = str(meta.get("rig_profile") or load_mission(mission_path).mission.rig)
    if row.kind != "accept" and rig_name != loaded.mission.rig:
        loaded.mission = loaded.mission.model_copy(update={"rig": rig_name})
    if loaded.sha256 != row.mission_sha256:
        raise EsmError(f"esm replay: {path} changed since trial {row.id} was flown (sha256 {loaded.sha256[:12]} "
                       f"!= stored {row.mission_sha256[:12]}); the flight would not be the same")
    stored_path = meta.get("rig_path")
    profile = Path(stored_path) if isinstance(stored_path, str) and Path(stored_path).is_file() else \
        find_profile(rig_name, mission_path)
    if sha256_file(profile) != row.rig_sha256:
        raise EsmError(f"esm replay: rig profile {profile} changed since trial {row.id} was flown; "
                       "the flight would not be the same")
    rig = open_rig(str(profile), mission_path)
    if not isinstance(rig, CompiledRig):
        raise EsmError(f"esm replay: rig '{rig_name}' ({profile}) is not simulated: its flights are not re-flown "
                       "(a real flight does not repeat from its gains and seed); what was stored of them is in "
                       f"{folder / 'run.db'} (esm show {folder}; esm export {folder} --flights) and the rig's "
                       f"messages in {folder / 'rig.log'}")
    return loaded, rig


def replay_run(folder: Path, selected: Selected, observers_for: ObserversFor | None = None) -> list[Replayed]:
    """Re-fly the `selected` flights of one run, grouped by stage into batches; each batch gets
    the observers `observers_for(trial ids, generation)` returns (None: fly without observers)."""
    out: list[Replayed] = []
    groups: dict[tuple[str, str, int], list[FlightRow]] = {}
    for r, gen in zip(selected.rows, selected.generations, strict=True):
        groups.setdefault((r.kind, r.stage_name, gen), []).append(r)
    for (_, stage_name, gen), group in groups.items():
        loaded, rig = mission_for(Path(folder), selected.meta, group[0])
        trials = [r.id for r in group]
        records = fly(loaded, np.array([r.gains for r in group], dtype=np.float64), [r.seed for r in group],
                      stage_name, observers_for(trials, gen) if observers_for else (), rig=rig)
        for r, rec in zip(group, records, strict=True):
            out.append(Replayed(r, None if rec.result is None else float(rec.result.fitness), gen))
    return out


def refly(mission_path: Path, rows: Sequence[FlightRow], observers: Sequence[Any] = ()) -> list[VehicleRecord]:
    """Re-fly stored `rows` of one stage of the mission at `mission_path` (the running
    experiment's: its loaded mission and rig are cached per process) as one batch."""
    from esm.experiment.executors import mission_and_rig

    if not rows:
        return []
    loaded, rig = mission_and_rig(mission_path)
    return fly(loaded, np.array([r.gains for r in rows], dtype=np.float64), [r.seed for r in rows],
               rows[0].stage_name, observers, rig=rig)
