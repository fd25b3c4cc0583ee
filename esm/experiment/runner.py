"""One experiment run: bootstrap, stages of generations, handover, reseed, budgets, resume.

Lifecycle (`ExperimentRun.run()`), one *unit* at a time, each followed by an atomic checkpoint:
  bootstrap   draw random gain sets in the initialisation box, batch by batch (N per batch), fly
              each on the acceptance mission; the first N accepted form the population; every
              rejected set is stored (kind `accept`) and counted.
  stage_init  generation 0 of a stage: fly the stage's initial population (the bootstrap, the
              reseeded copies of the previous stage's best, or the previous population) and
              start a fresh optimiser (`experiment.optimiser`) from it.
  generation  ask one child per parent, fly them in one batch; every child that completed the
              waypoint set flies `reevaluations` more times (a second batch) and gets the mean
              fitness of its flights; it is a *success* if it completed every flight. Greedy
              one-to-one selection (the optimiser's `tell`) decides which slots it replaces.
After stage_init and every generation the stage's handover rule is checked (`first_success`: a
success is in the population; `all_successful`: every slot is a success). The next stage starts
from `reseed` (copies of the best successful controller, each gain + U(-noise, +noise) x its
initialisation range, reflected back into [0, upper] at a bound), or from the population as it
is when no reseed is given; the optimiser's per-slot rates (SaDE's CR, F) are carried into the
next stage unless the stage says `rates: fresh`. The run ends when the last stage hands over
(status `converged`) or the budget is spent
(`budget`: total generations over all stages, or total stage flights, checked between generations).

Seeds: every flight's rig seed is a hash of (run seed, kind, stage, generation, individual,
flight); the optimiser's seed is a hash of (run seed, stage). So a run is fixed by its seed and a
resumed run reproduces an uninterrupted one exactly: evaluations already in the store are read
back instead of flown, and the optimiser continues from its checkpointed state.

A flight whose every attempt was erroneous (the mission's retry budget spent) has no fitness: a
child without any scored flight is told as NaN (it replaces nothing); a re-evaluation without a
scored attempt is left out of the mean and makes the candidate unsuccessful.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from esm.errors import EsmError, RigError
from esm.experiment.executors import Executor, LocalExecutor
from esm.experiment.observer import ExperimentObserver
from esm.experiment.state import Checkpoint, GenerationEntry, GenerationResult, Phase, RunStatus, StageResult
from esm.experiment.store import Flight, RunStore, attempt_rows, flight_end, flight_row, sha256_file, write_atomic
from esm.experiment.storeread import Key
from esm.mission.load import LoadedMission, load_mission
from esm.mission.schema import HandoverRule, RateHandover
from esm.optimisers import make_optimiser, restore_optimiser
from esm.optimisers.base import RateAdaptive
from esm.rigs.base import RunContext

MAX_BOOTSTRAP_BATCHES = 100
_PHASES = ("bootstrap", "stage_init", "generation", "done")


def derive_seed(*parts: Any) -> int:
    """A 63-bit seed from any JSON-able parts (stable across processes and platforms)."""
    digest = hashlib.blake2b(json.dumps(parts).encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


def check_optimiser(loaded: LoadedMission) -> None:
    """The mission's `experiment.optimiser` names an installed optimiser and only settings it
    takes; else EsmError with each problem at its file:line:column."""
    from esm.errors import Problem
    from esm.optimisers import setting_problems

    opt = loaded.mission.experiment.optimiser
    found = setting_problems(opt.name, opt.settings)
    if found:
        raise EsmError([Problem(loaded.source.where(("experiment", "optimiser", *path)),
                                ".".join(("experiment", "optimiser", *path)), msg) for path, msg in found])


def find_acceptance(mission_path: Path) -> Path:
    """`acceptance.yaml` beside the mission, else `missions/acceptance.yaml` in a parent folder."""
    here = Path(mission_path).resolve().parent
    for d in (here, *here.parents[:3]):
        for candidate in (d / "acceptance.yaml", d / "missions" / "acceptance.yaml"):
            if candidate.is_file():
                return candidate
    raise EsmError(f"{mission_path}: no acceptance mission found "
                   "(acceptance.yaml beside it or missions/acceptance.yaml)")


class ExperimentRun:
    def __init__(self, mission_path: Path, folder: Path, *, seed: int = 0, executor: Executor | None = None,
                 acceptance: Path | None = None, progress: Callable[[dict[str, Any]], None] | None = None,
                 overrides: dict[str, Any] | None = None, telemetry: ExperimentObserver | None = None,
                 rig: str | None = None, rig_file: Path | None = None):
        """`overrides`: `Experiment` fields replaced for this run (tests: small budgets).
        `telemetry`: an `ExperimentObserver` (`esm.experiment.observer`; the Rerun one is
        `esm.telemetry.experiment.ExperimentTelemetry`), None: no telemetry. `rig`: the rig
        profile's name (or path) as given, replacing the mission's (`esm run --rig`); `rig_file`:
        the profile file itself, which the run then flies whatever the name resolves to from here
        (a resumed run: the absolute path stored when it started; the executor must fly the same
        file: `LocalExecutor(str(rig_file))`)."""
        self.mission_path = Path(mission_path).resolve()
        self.loaded: LoadedMission = load_mission(self.mission_path)
        if overrides:
            exp = self.loaded.mission.experiment.model_copy(update=overrides)
            self.loaded.mission = self.loaded.mission.model_copy(update={"experiment": exp})
        self.exp = self.loaded.mission.experiment
        self.acceptance_path = Path(acceptance).resolve() if acceptance else find_acceptance(self.mission_path)
        self.acceptance = load_mission(self.acceptance_path)
        self.seed = int(seed)
        if executor is None:
            executor = LocalExecutor(rig)
        elif rig is not None and getattr(executor, "rig", None) not in (rig, str(rig_file)):
            # the store records the run's rig: flying another one would be a wrong result
            raise EsmError(f"rig '{rig}': the executor given flies rig {getattr(executor, 'rig', None)!r}; "
                           f"pass LocalExecutor('{rig}') (a rig override flies from this process)")
        self.executor = executor
        self.progress = progress
        self.telemetry = telemetry
        self._cum_gen = 0  # generations over all stages so far (the `generation` timeline of telemetry)
        from esm.rigs.profiles import check_rig, open_rig, refuse_pool_for_exclusive

        self.rig_name = rig or self.loaded.mission.rig
        if rig is not None:  # `esm run --rig NAME`: the mission's rig is replaced for this run
            self.loaded.mission = self.loaded.mission.model_copy(update={"rig": rig})
        # every input is validated before the run folder is created
        locate = str(rig_file) if rig_file is not None else self.loaded.mission.rig
        self.rig_profile = check_rig(locate, self.mission_path,
                                     None if rig is not None or rig_file is not None
                                     else self.loaded.source.where(("rig",)))
        #: the genome the optimiser tunes (names, units, initialisation box): the rig's
        rig_spec = open_rig(locate, self.mission_path)
        self.gain_space = rig_spec.gain_space
        refuse_pool_for_exclusive(self.loaded.mission.rig, self.mission_path, getattr(executor, "name", "local"),
                                  rig_spec.capabilities)  # one vehicle: never flown from a pool
        #: flights flown and committed together: at most what the rig flies at once (a real vehicle:
        #: 1, so every flight is stored before the next one flies)
        self.part = max(1, int(rig_spec.capabilities.max_batch))
        self.store = RunStore(folder)
        self.folder = self.store.folder
        # real-vehicle rigs keep what they change (original parameters, their log) in the run folder
        self.context = RunContext(self.folder)
        self.rig_sha = sha256_file(self.rig_profile)
        self.n = self.exp.population
        self.flown = 0  # flights flown (not read back) in this session
        self._live: tuple[Any, Any] | None = None  # (state written, the optimiser that wrote it)
        self._wall0 = time.perf_counter()
        self._init_store()
        try:
            self._ck = self._resume_point()  # a damaged checkpoint is refused before anything runs
        except BaseException:
            self.store.close()
            raise

    # -- store setup -----------------------------------------------------------------------------
    def _init_store(self) -> None:
        meta = {"mission": self.loaded.mission.name, "mission_path": str(self.mission_path),
                "mission_sha256": self.loaded.sha256, "acceptance_sha256": self.acceptance.sha256,
                "rig_profile": self.loaded.mission.rig, "rig_sha256": self.rig_sha, "seed": self.seed,
                "experiment": self.exp.model_dump(mode="json", by_alias=True),
                # where the profile was found (absolute): a resume flies that file from any folder
                "rig_path": str(self.rig_profile.resolve())}
        old = {k: self.store.get_meta(k) for k in meta}
        if old["mission_sha256"] is not None:
            changed = [k for k, v in meta.items() if k not in ("mission_path", "rig_path") and old[k] != v]
            if changed:
                self.store.close()
                raise EsmError(f"{self.folder}: cannot resume, changed since the run started: {', '.join(changed)}")
            return
        # the copies first, the meta last: a run counts as started once its meta is committed
        dump = json.dumps(self.loaded.mission.model_dump(mode="json", by_alias=True), indent=1)
        write_atomic(self.folder / "mission.yaml", "# resolved mission (JSON is YAML)\n" + dump + "\n")
        write_atomic(self.folder / "acceptance.yaml", json.dumps(
            self.acceptance.mission.model_dump(mode="json", by_alias=True), indent=1) + "\n")
        write_atomic(self.folder / "rig.yaml", self.rig_profile.read_text())
        self.store.set_meta(**meta, status="running", created=time.strftime("%Y-%m-%dT%H:%M:%S"),
                            gain_space=self.gain_space.describe())

    # -- flying with the store -------------------------------------------------------------------
    def _fly(self, keys: list[Key], gains: np.ndarray, meta: dict[str, np.ndarray], stage_name: str,
             acceptance: bool = False) -> list[Flight]:
        """Flights for `keys` (row j flies `gains[j]`): read back from the store, or flown and
        committed there first. The missing ones fly in parts of the rig's `max_batch` (a real
        vehicle: one flight), each part committed as soon as it has flown, before the next part
        flies: a crash, a kill or a RigError at flight 19 of a generation loses at most the
        flight in the air, and `--resume` flies only what is not stored."""
        stored = self.store.lookup(keys)
        missing = [j for j, k in enumerate(keys) if k not in stored]
        for a in range(0, len(missing), self.part):
            self._fly_part(keys, missing[a:a + self.part], a, gains, meta, stage_name, acceptance, stored)
        return [stored[k] for k in keys]

    def _fly_part(self, keys: list[Key], part: list[int], first: int, gains: np.ndarray,
                  meta: dict[str, np.ndarray], stage_name: str, acceptance: bool, stored: dict[Key, Flight]) -> None:
        """Fly rows `part` of `keys` (the missing rows `first`.. of the batch) and commit them."""
        loaded = self.acceptance if acceptance else self.loaded
        path = self.acceptance_path if acceptance else self.mission_path
        stage = loaded.mission.experiment.stages[0].name if acceptance else stage_name
        seeds = np.array([derive_seed(self.seed, *keys[j]) for j in part], dtype=np.int64)
        ids = self.store.next_id() + np.arange(len(part))  # the trial ids `add_flights` assigns
        telemetry = None if acceptance else self.telemetry
        observers = telemetry.flight_observers(self.executor, ids, self._cum_gen, first=first) if telemetry else []
        t0 = time.perf_counter()
        if telemetry is not None and observers:
            records = self.executor.evaluate(  # type: ignore[call-arg]
                path, stage, gains[part], seeds, observers=observers, context=self.context)
            telemetry.flights_done(records)
        else:
            # acceptance flights fly on the experiment's rig, whatever the acceptance file names
            records = self.executor.evaluate(path, stage, gains[part], seeds,
                                             rig_of=self.mission_path if acceptance else None,
                                             context=self.context)
        wall = (time.perf_counter() - t0) / len(part)
        rows, tries = [], []
        for j, trial, seed, rec in zip(part, ids.tolist(), seeds.tolist(), records, strict=True):
            row, fl = flight_row(trial, self.folder.name, keys[j], stage, gains[j], rec, seed=seed,
                                 rig_sha256=self.rig_sha, mission_sha256=loaded.sha256, wall_s=wall,
                                 cr=_num(meta.get("CR"), j), f=_num(meta.get("F"), j))
            rows.append(row)
            tries.append(attempt_rows(trial, rec))
            stored[keys[j]] = fl
        self.store.add_flights(rows, tries)
        self.flown += len(part)

    def _evaluate(self, si: int, gen: int, gains: np.ndarray, meta: dict[str, np.ndarray]) -> GenerationResult:
        """Fly a generation (first flights, then re-evaluations of the completers)."""
        name = self.exp.stages[si].name
        m = len(gains)
        first = self._fly([("eval", si, gen, i, 0) for i in range(m)], gains, meta, name)
        done = [i for i in range(m) if first[i].completed]
        r = self.exp.reevaluations
        keys = [("eval", si, gen, i, k) for i in done for k in range(1, r + 1)]
        again = self._fly(keys, gains[np.repeat(done, r)] if done else gains[:0],
                          {k: v[np.repeat(done, r)] for k, v in meta.items()} if done else {}, name) if keys else []
        fitness = np.full(m, np.nan)
        success = np.zeros(m, bool)
        for i in range(m):
            flights = [first[i]] + ([again[done.index(i) * r + k] for k in range(r)] if i in done else [])
            scored = [f.fitness for f in flights if f.fitness is not None]
            fitness[i] = float(np.mean(scored)) if scored else np.nan
            success[i] = all(f.completed for f in flights) and first[i].completed
        reasons = Counter(flight_end(f) for f in first)
        erroneous = sum(f.erroneous for f in first) + sum(f.erroneous for f in again)
        return GenerationResult(fitness, success, dict(sorted(reasons.items())), erroneous)

    # -- units -----------------------------------------------------------------------------------
    def _bootstrap(self, ck: Checkpoint) -> None:
        accepted: list[np.ndarray] = []
        rejects = 0
        name = self.acceptance.mission.experiment.stages[0].name
        for b in range(MAX_BOOTSTRAP_BATCHES):
            gains = self.gain_space.random(np.random.default_rng(derive_seed(self.seed, "bootstrap", b)), self.n)
            flights = self._fly([("accept", 0, b, i, 0) for i in range(self.n)], gains, {}, name, acceptance=True)
            for i, f in enumerate(flights):  # every flown flight counts: accepted (until full) or rejected
                if not f.completed:
                    rejects += 1
                elif len(accepted) < self.n:
                    accepted.append(gains[i])
            ck.erroneous += sum(f.erroneous for f in flights)
            if all(f.fitness is None for f in flights):  # nothing scored: the rig cannot fly this mission
                why = Counter(f.reason or "?" for f in flights).most_common(2)
                raise RigError(f"every one of the {len(flights)} acceptance flights of bootstrap batch {b} was "
                               f"erroneous ({'; '.join(f'{r}: {n}' for r, n in why)}); no gain set can be judged",
                               rig=self.loaded.mission.rig, hint="check the rig profile and the acceptance mission "
                               f"({self.acceptance_path.name}) with esm run FILE --gains hand_tuned")
            if len(accepted) == self.n:
                break
        else:
            raise EsmError(f"bootstrap: only {len(accepted)} of {self.n} random gain sets passed the acceptance "
                           f"flight in {MAX_BOOTSTRAP_BATCHES} batches ({self.acceptance_path})")
        ck.phase, ck.stage, ck.pending, ck.rejects = Phase.STAGE_INIT, 0, np.array(accepted).tolist(), rejects
        ck.bootstrap_batches = b + 1

    def _stage_init(self, ck: Checkpoint) -> None:
        si = ck.stage
        gains = np.array(ck.pending, dtype=np.float64)
        opt = make_optimiser(self.exp.optimiser.name, self.n, derive_seed(self.seed, "optimiser", si),
                             dict(self.exp.optimiser.settings), self.gain_space)
        self._cum_gen = ck.generations_total
        res = self._evaluate(si, 0, gains, {})
        opt.initialise(gains, res.fitness)
        carried = ck.handover_rates
        if carried and self.exp.stages[si].rates is RateHandover.CARRY and isinstance(opt, RateAdaptive):
            opt.set_rates({k: np.asarray(v, dtype=np.float64) for k, v in carried.items()})
        ck.phase, ck.generation, ck.pending = Phase.GENERATION, 0, None
        ck.optimiser, ck.success = opt.state(), res.success.tolist()
        self._live = (ck.optimiser, opt)
        ck.erroneous += res.erroneous
        self._record(ck, opt, res)

    def _generation(self, ck: Checkpoint) -> None:
        si, gen = ck.stage, ck.generation + 1
        assert ck.optimiser is not None and ck.success is not None
        opt = self._optimiser(ck)
        ask = opt.ask(self.n)
        self._cum_gen = ck.generations_total + 1
        res = self._evaluate(si, gen, ask.gains, ask.meta)
        replaced = opt.tell(res.fitness)
        success = np.array(ck.success, bool)
        success[replaced] = res.success[replaced]
        ck.generation, ck.optimiser, ck.success = gen, opt.state(), success.tolist()
        self._live = (ck.optimiser, opt)
        ck.erroneous += res.erroneous
        ck.generations_total += 1
        self._record(ck, opt, res)

    def _record(self, ck: Checkpoint, opt: Any, res: GenerationResult) -> None:
        gains, fit, meta = opt.population()
        success = np.array(ck.success, bool)
        finite = fit[np.isfinite(fit)]
        entry = GenerationEntry(
            stage=self.exp.stages[ck.stage].name, generation=ck.generation,
            best=float(finite.max()) if len(finite) else None,
            mean=float(finite.mean()) if len(finite) else None,
            worst=float(finite.min()) if len(finite) else None,
            successes=int(success.sum()), population=self.n,
            mean_CR=_mean(meta.get("CR")), mean_F=_mean(meta.get("F")), reasons=res.reasons,
            evaluations=self.store.count("eval"))
        ck.history.append(entry)
        if self.telemetry is not None:
            self.telemetry.generation(entry.as_dict(), ck.generations_total,
                                      self.store.read.flights(kind="eval", stage=ck.stage, generation=ck.generation),
                                      self.mission_path)
        if self.progress:
            wall = time.perf_counter() - self._wall0
            self.progress({**entry.as_dict(), "evals_per_s": self.flown / wall if wall > 0 else 0.0})
        self._handover(ck, gains, fit, success, meta)

    def _handover(self, ck: Checkpoint, gains: np.ndarray, fit: np.ndarray, success: np.ndarray,
                  rates: dict[str, np.ndarray]) -> None:
        si = ck.stage
        stage = self.exp.stages[si]
        rule_met = success.any() if stage.until is HandoverRule.FIRST_SUCCESS else success.all()
        if rule_met:
            ck.stages.append(StageResult(stage.name, ck.generation, stage.until.value, _nanmax(fit)))
            if si + 1 == len(self.exp.stages):
                ck.phase, ck.status = Phase.DONE, RunStatus.CONVERGED
                return
            pool = np.flatnonzero(success) if success.any() else np.arange(self.n)
            best = gains[pool[np.nanargmax(np.where(np.isnan(fit[pool]), -np.inf, fit[pool]))]]
            nxt = self.exp.stages[si + 1]
            if nxt.reseed is not None:
                rng = np.random.default_rng(derive_seed(self.seed, "reseed", si + 1))
                pending = reseed(best, nxt.reseed.noise, self.n, rng, self.gain_space.lower_array,
                                 self.gain_space.upper_array)
            else:
                pending = gains
            ck.phase, ck.stage, ck.pending, ck.handover_best = Phase.STAGE_INIT, si + 1, pending.tolist(), best.tolist()
            ck.handover_rates = {k: np.asarray(v).tolist() for k, v in rates.items()}
            return
        b = self.exp.budget
        if ck.generations_total >= b.generations or self.store.count("eval") >= b.evaluations:
            ck.stages.append(StageResult(stage.name, None, stage.until.value, _nanmax(fit)))
            ck.phase, ck.status = Phase.DONE, RunStatus.BUDGET

    # -- the run ---------------------------------------------------------------------------------
    def _resume_point(self) -> Checkpoint:
        """The checkpoint to continue from, or a fresh start. A damaged checkpoint is refused
        (`EsmError` naming it); a store holding fewer flights than the checkpoint counts (a lost
        run.db-wal) is reconciled: the run is replayed from its seed, every flight still in the
        store is read back and the missing ones are flown again (seeds are derived from the keys,
        so they come out identical)."""
        fresh = {"phase": "bootstrap", "stage": 0, "generation": 0, "generations_total": 0, "erroneous": 0,
                 "rejects": 0, "history": [], "stages": [], "wall_s": 0.0, "status": "running"}
        ck = self.store.load_checkpoint(required=tuple(fresh))
        if ck is None:
            return Checkpoint()
        path = self.store.checkpoint_path
        wrong = [k for k, v in fresh.items() if not isinstance(ck[k], type(v) if not isinstance(v, float) else
                                                               (int, float)) or isinstance(ck[k], bool)]
        if ck["phase"] not in _PHASES:
            wrong.append("phase")
        if not wrong and ck["phase"] in ("generation", "done") and not isinstance(ck.get("optimiser"), dict):
            wrong.append("optimiser")
        if not wrong and ck["phase"] == "stage_init" and not isinstance(ck.get("pending"), list):
            wrong.append("pending")
        if wrong:
            raise EsmError(f"{path}: damaged checkpoint (wrong {', '.join(sorted(set(wrong)))}); hint: move it away "
                           "and --resume again — the run is then replayed from its seed, reading back the flights "
                           "stored in run.db (same result)")
        if ck.get("seed", self.seed) != self.seed or ck.get("mission_sha256", self.loaded.sha256) != self.loaded.sha256:
            raise EsmError(f"{path}: the checkpoint belongs to another run (seed {ck.get('seed')}, or another "
                           f"mission); hint: resume with --seed {ck.get('seed')} and the mission the run was started "
                           "from, or start a new run with --out NEW_DIR")
        expected, have = ck.get("stored_flights"), self.store.count()
        if isinstance(expected, int) and have < expected:
            print(f"{self.folder / 'run.db'}: holds {have} of the {expected} flights {path.name} counts (a lost or "
                  "damaged run.db-wal?); replaying the run from its seed to fly the missing ones again",
                  file=sys.stderr)
            return Checkpoint()
        return Checkpoint.from_json(ck)

    def run(self) -> dict[str, Any]:
        ck = self._ck
        wall_before = ck.wall_s
        units = {Phase.BOOTSTRAP: self._bootstrap, Phase.STAGE_INIT: self._stage_init,
                 Phase.GENERATION: self._generation}
        try:
            while ck.phase is not Phase.DONE:
                units[ck.phase](ck)
                ck.wall_s = wall_before + time.perf_counter() - self._wall0
                ck.seed, ck.mission_sha256, ck.mission_path = self.seed, self.loaded.sha256, str(self.mission_path)
                self.store.save_checkpoint(ck.to_json())
            summary = self._summary(ck, wall_before)
            write_atomic(self.folder / "summary.json", json.dumps(summary, indent=1) + "\n")
            if self.telemetry is not None:
                self.telemetry.finish(summary)
            self.store.set_meta(status=ck.status.value)
            return summary
        finally:
            self.store.close()

    def _optimiser(self, ck: Checkpoint) -> Any:
        """The optimiser of the checkpoint: the live one when `ck.optimiser` is the state it
        wrote this session, else restored from the state (a resume). Restoring is exact
        (`tests/experiment/test_optimisers.py`), so both give the same run; the live one saves
        CMA-ES its replay every generation."""
        live, self._live = self._live, None  # taken once: an interrupted use never reuses it
        if live is not None and live[0] is ck.optimiser:
            return live[1]
        assert ck.optimiser is not None
        return restore_optimiser(ck.optimiser)

    def _summary(self, ck: Checkpoint, wall_before: float) -> dict[str, Any]:
        assert ck.optimiser is not None
        opt = self._optimiser(ck)
        gains, fit, _ = opt.population()
        best = int(np.nanargmax(np.where(np.isnan(fit), -np.inf, fit)))
        if not any(f.fitness is not None for f in self.store.read.flights(kind="eval")):
            ck.status = RunStatus.ERRONEOUS  # no stage flight was scored: nothing converged, whatever the rule said
        converged = ck.status is RunStatus.CONVERGED
        return {
            "mission": self.loaded.mission.name, "seed": self.seed, "status": ck.status.value,
            "convergence_generation": sum(s.convergence_generation or 0 for s in ck.stages) if converged else None,
            "stages": [asdict(s) for s in ck.stages], "best_fitness": _none(float(fit[best])),
            "best_gains": self.gain_space.to_dict(gains[best]),
            "final_population": {"gains": gains.tolist(), "fitness": [_none(x) for x in fit.tolist()],
                                 "success": ck.success, "gain_names": list(self.gain_space.names)},
            "generations": ck.generations_total, "evaluations": self.store.count("eval"),
            "acceptance_flights": self.store.count("accept"), "rejects": ck.rejects,
            "erroneous_trials": ck.erroneous, "wall_s": wall_before + time.perf_counter() - self._wall0,
            "optimiser": self.exp.optimiser.name, "population": self.n,
            "mission_sha256": self.loaded.sha256, "rig_sha256": self.rig_sha,
            "rates": [{"stage": h.stage, "generation": h.generation, "mean_CR": h.mean_CR, "mean_F": h.mean_F}
                      for h in ck.history],
            "history": [h.as_dict() for h in ck.history],
        }


def reseed(best: np.ndarray, noise: float, n: int, rng: np.random.Generator, lower: np.ndarray,
           upper: np.ndarray) -> np.ndarray:
    """`(n, D)` copies of `best: (D,)`, each gain plus uniform noise of +-`noise` of its range
    `upper - lower`; a value beyond a bound is reflected back (`2 lower - x` below, `2 upper - x`
    above), so the reseeded population keeps the noise's spread instead of piling on the bound."""
    lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    x = best + rng.uniform(-noise, noise, (n, len(lo))) * (hi - lo)
    x = np.where(x < lo, 2.0 * lo - x, x)
    x = np.where(x > hi, 2.0 * hi - x, x)
    return np.clip(x, lo, hi)  # only noise wider than the whole range reflects twice


def _num(a: np.ndarray | None, j: int) -> float | None:
    if a is None:
        return None
    x = float(a[j])
    return None if np.isnan(x) else x


def _mean(a: np.ndarray | None) -> float | None:
    if a is None or np.isnan(a).all():
        return None
    return float(np.nanmean(a))


def _nanmax(a: np.ndarray) -> float | None:
    return float(np.nanmax(a)) if np.isfinite(a).any() else None


def _none(x: float) -> float | None:
    return None if np.isnan(x) else x
