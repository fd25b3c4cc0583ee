"""Running a study (`esm study FILE`): every experiment run, generalisation controller and
sensitivity grid is one task, flown into its own run folder inside the study folder:

  STUDY/study.json                  the study's name, file, hash; STUDY/study.yaml: its text
  STUDY/experiment1/<arm>/rNN/      ordinary run folders (`esm show`, `esm replay`, `--resume`)
  STUDY/generalisation/<arm>-rNN/   the best controller of that run, flown `flights` times
  STUDY/sensitivity/<gainA>-<gainB>/  every grid cell, flown `flights` times

Order: every experiment-1 run is submitted at once; when a run ends its generalisation task is
submitted; when every run of the sensitivity arm has ended, the grids are. A study started again
with `--resume STUDY` skips folders that hold a `summary.json`, continues the others from their
stores (an experiment run from its checkpoint, fixed flights from the flights already stored) and
ends with the same folders as an uninterrupted study: every seed is derived from the spec.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from esm.analysis.fixed import FixedSpec, fly_fixed
from esm.analysis.load import LoadedStudy
from esm.analysis.pool import Pool, make_pool
from esm.errors import EsmError, known_list
from esm.experiment.runner import derive_seed
from esm.experiment.store import write_atomic


@dataclass(frozen=True)
class RunSpec:
    """One experiment-1 run: arm, repeat index, seed, mission file (absolute), its folder."""

    arm: str
    repeat: int
    seed: int
    mission: str
    folder: str
    budget: dict[str, int] | None

    @property
    def label(self) -> str:
        return f"{self.arm}/r{self.repeat:02d}"


def run_experiment(spec: RunSpec, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """A task: run (or resume, or read back) one experiment run; returns its summary."""
    folder = Path(spec.folder)
    if (folder / "summary.json").is_file():
        return json.loads((folder / "summary.json").read_text())
    from esm.experiment.runner import ExperimentRun
    from esm.mission.schema import Budget

    overrides = {"budget": Budget(**spec.budget)} if spec.budget else None
    return ExperimentRun(Path(spec.mission), folder, seed=spec.seed, progress=progress, overrides=overrides).run()


def run_fixed(spec: FixedSpec, folder: str) -> dict[str, Any]:
    """A task: fly one fixed-gains run folder (generalisation controller or sensitivity grid)."""
    return fly_fixed(spec, Path(folder))


def read_study_meta(folder: Path) -> dict[str, Any] | None:
    """`FOLDER/study.json` (the study's name, file and hash), None when the folder has none; a
    damaged one is a one-line error naming the file and what to do."""
    path = Path(folder) / "study.json"
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        meta, why = None, f"not readable JSON ({e.__class__.__name__}: {e})"
    else:
        missing = [k for k in ("file", "sha256") if not isinstance(meta, dict) or not isinstance(meta.get(k), str)]
        why = f"expected a mapping with 'file' and 'sha256' strings, missing {missing}" if missing else ""
    if why:
        raise EsmError(f"{path}: damaged study metadata: {why}; hint: restore it from a backup, or start the "
                       f"study again in a new folder (its finished run folders can be copied over)")
    return meta


def study_layout(loaded: LoadedStudy, folder: Path) -> list[RunSpec]:
    """The experiment-1 runs of a study, in submission order (arms interleaved by repeat)."""
    s = loaded.study
    if s.experiment1 is None:
        return []
    budget = s.experiment1.budget.model_dump() if s.experiment1.budget else None
    per_arm = [[RunSpec(a.name, k, seed, str(loaded.resolve(a.mission)),
                        str(folder / "experiment1" / a.name / f"r{k:02d}"), budget)
                for k, seed in enumerate(a.seed_list())] for a in s.experiment1.arms]
    out: list[RunSpec] = []
    for k in range(max(len(a) for a in per_arm)):
        out += [a[k] for a in per_arm if k < len(a)]
    return out


def generalisation_spec(loaded: LoadedStudy, run: RunSpec, summary: dict[str, Any]) -> tuple[FixedSpec, Path]:
    g = loaded.study.generalisation
    assert g is not None
    mission = loaded.resolve(g.mission)
    stage = g.stage or _stages(mission)[0]
    from esm.control.gains import gains_from_dict

    seeds = [derive_seed(loaded.study.seed, "generalisation", k) for k in range(g.flights)]
    gains = gains_from_dict(summary["best_gains"]).tolist()
    info = {"arm": run.arm, "repeat": run.repeat, "run": run.folder, "run_seed": run.seed,
            "evolved_fitness": summary["best_fitness"], "run_status": summary["status"]}
    spec = FixedSpec("generalisation", f"{run.arm}-r{run.repeat:02d}", str(mission), stage, [gains], [run.label],
                     seeds, info)
    return spec, Path(run.folder).parent.parent.parent / "generalisation" / spec.name


def sensitivity_specs(loaded: LoadedStudy, folder: Path, best: tuple[RunSpec, dict[str, Any]]) -> list[
        tuple[FixedSpec, Path]]:
    """One spec per grid: cell (i, j) = x gain at steps[i], y gain at steps[j] times the best's
    values (row-major: cell index i * steps + j); every other gain the best's."""
    sens = loaded.study.sensitivity
    assert sens is not None
    from esm.experiment.storeread import RunReader

    run, summary = best
    mission = loaded.resolve(sens.mission)
    stage = sens.stage or _stages(mission)[-1]
    with RunReader(Path(run.folder)) as reader:  # the gain space the best run tuned
        space = reader.gain_space()
    unknown = [g for grid in sens.grids for g in grid.vary if g not in space.names]
    if unknown:
        raise EsmError(f"sensitivity: the best run {run.folder} tuned no gain '{unknown[0]}'; "
                       f"{known_list(space.names, limit=len(space))}")
    base = space.from_dict(summary["best_gains"])
    steps = [round(v, 12) for v in sens.steps.values()]
    seeds = [derive_seed(loaded.study.seed, "sensitivity", k) for k in range(sens.flights)]
    out = []
    for grid in sens.grids:
        x, y = grid.vary
        cells, labels = [], []
        for a in steps:
            for b in steps:
                g = base.copy()
                g[space.index(x)] *= a
                g[space.index(y)] *= b
                cells.append(g.tolist())
                labels.append(f"{x}={a:g}x,{y}={b:g}x")
        info = {"x": x, "y": y, "steps": steps, "best_run": run.folder, "best_label": run.label,
                "best_gains": summary["best_gains"], "best_fitness": summary["best_fitness"]}
        spec = FixedSpec("sensitivity", grid.name, str(mission), stage, cells, labels, seeds, info,
                         chunk=len(steps))
        out.append((spec, folder / "sensitivity" / grid.name))
    return out


def _stages(mission: Path) -> list[str]:
    from esm.mission.load import load_mission

    return [s.name for s in load_mission(mission).mission.experiment.stages]


def pick_best(runs: list[tuple[RunSpec, dict[str, Any]]]) -> tuple[RunSpec, dict[str, Any]]:
    """The run whose final population holds the highest fitness (ties: the lower repeat)."""
    return max(runs, key=lambda rs: (rs[1]["best_fitness"], -rs[0].repeat))


class StudyRun:
    """`run()` flies every task of the study not yet finished in `folder`; returns the list of
    failed tasks (label, message). `progress`: an `esm.analysis.progress.StudyProgress` or None."""

    def __init__(self, loaded: LoadedStudy, folder: Path, executor: str = "local", *, resume: bool = False,
                 progress: Any = None):
        self.loaded, self.folder, self.progress = loaded, Path(folder), progress
        self._refuse_pool_for_one_vehicle(executor)
        self._init_folder(resume)
        self.pool: Pool = make_pool(executor)
        self.runs = study_layout(loaded, self.folder)
        s = loaded.study
        sens_runs = [r for r in self.runs if s.sensitivity and r.arm == s.sensitivity.arm]
        self.total = len(self.runs) * (2 if s.generalisation else 1) + (len(s.sensitivity.grids) if s.sensitivity
                                                                         and sens_runs else 0)
        self.failed: list[tuple[str, str]] = []

    def _refuse_pool_for_one_vehicle(self, executor: str) -> None:
        """A pool runs several of the study's tasks at once: refused when a task's mission flies on
        an exclusive rig (one vehicle, real time: `RigCapabilities.exclusive`)."""
        if executor == "local":
            return
        from esm.mission.load import load_mission
        from esm.rigs.profiles import refuse_pool_for_exclusive

        for m in self.loaded.mission_paths():
            refuse_pool_for_exclusive(load_mission(m).mission.rig, m, executor)

    def _init_folder(self, resume: bool) -> None:
        meta_path = self.folder / "study.json"
        meta = {"study": self.loaded.study.name, "file": str(self.loaded.path.resolve()),
                "sha256": self.loaded.sha256}
        old = read_study_meta(self.folder)
        if old is not None:
            if not resume:
                raise EsmError(f"--out: {self.folder} already holds a study; use --resume {self.folder} to continue it")
            if old.get("sha256") != meta["sha256"]:
                raise EsmError(f"--resume: {self.folder} was started from another study or its missions changed "
                               f"since (study {old.get('study')!r}, file {old.get('file')})")
            return
        if resume:
            raise EsmError(f"--resume: {self.folder} is not a study folder (no study.json)")
        self.folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(self.loaded.path, self.folder / "study.yaml")
        write_atomic(meta_path, json.dumps({**meta, "created": time.strftime("%Y-%m-%dT%H:%M:%S")}, indent=1) + "\n")

    def run(self) -> list[tuple[str, str]]:
        s = self.loaded.study
        done: dict[str, list[tuple[RunSpec, dict[str, Any]]]] = {}
        sens_arm = s.sensitivity.arm if s.sensitivity else None
        n_sens_runs = sum(r.arm == sens_arm for r in self.runs)
        if self.progress:
            self.progress.start(self.total, self.pool.workers)
        running: dict[str, RunSpec] = {}

        def submit_run(r: RunSpec) -> None:
            running[r.label] = r
            local = {"progress": self.progress.run_callback(r.label)} if self.progress else {}
            self.pool.submit(("run", r), run_experiment, r, **local)

        def submit_fixed(spec: FixedSpec, where: Path) -> None:
            self.pool.submit(("fixed", spec.part, spec.name), run_fixed, spec, str(where))

        def ended(r: RunSpec, summary: dict[str, Any]) -> None:
            running.pop(r.label, None)
            done.setdefault(r.arm, []).append((r, summary))
            if s.generalisation:
                submit_fixed(*generalisation_spec(self.loaded, r, summary))
            if sens_arm == r.arm and len(done[r.arm]) == n_sens_runs:
                for spec, where in sensitivity_specs(self.loaded, self.folder, pick_best(done[r.arm])):
                    submit_fixed(spec, where)

        try:
            for r in self.runs:
                submit_run(r)
            while self.pool.pending():
                for h in self.pool.wait(0.5):
                    try:
                        result = h.result()
                    except EsmError as exc:
                        result, error = None, str(exc)
                    except Exception as exc:
                        result, error = None, f"{type(exc).__name__}: {exc}"
                    label = h.tag[1].label if h.tag[0] == "run" else f"{h.tag[1]}/{h.tag[2]}"
                    if result is None:
                        self.failed.append((label, error))
                        if h.tag[0] == "run":
                            running.pop(label, None)
                    elif h.tag[0] == "run":
                        ended(h.tag[1], result)
                    if self.progress:
                        self.progress.task_done(label, result, error if result is None else None)
                if self.progress and self.pool.name != "local":
                    self.progress.poll({label: Path(r.folder) for label, r in running.items()})
        finally:
            self.pool.close()
            if self.progress:
                self.progress.finish(self.folder)
        return self.failed
