"""Live telemetry of an experiment (`esm run MISSION --viewer | --save FILE.rrd | --serve`, no
`--gains`): `ExperimentRun(..., telemetry=ExperimentTelemetry(...))` calls the hooks below.

Per generation, on the `generation` timeline only (= generations over all stages so far, the
count the summary's convergence generation uses, so a stage's generation 0 shares the number of
the previous stage's last generation):
  experiment/fitness/{best,mean,worst}   population fitness after selection (= summary history)
  experiment/successes                    successful slots out of the population
  experiment/rates/{CR,F}                 mean self-adapted CR and F (jDE; absent for other optimisers)
  experiment/stage                        TextLog: a stage starts; the run ends
  experiment/best_flight                  TextLog: policy best, which trial was re-flown and its fitness

Flights, by policy (`esm.telemetry.policy`), each under its own entity root `flight/<trial id>`
(the store's id: `esm replay RUN_DIR --trial ID` re-flies it) on the `flight_time` timeline (the
flight's own clock from 0, so flights overlay in the plots instead of following each other), with
a static `flight/<id>` record (AnyValues: trial, generation, stage, individual, flight, seed,
stored fitness when known):
  best      after each generation, that generation's best stored flight (highest fitness of its
            first flights and re-evaluations) is re-flown here from its stored gains and seed (the
            sim is deterministic); the replayed fitness is checked against the stored one
            (`mismatches`). Works with every executor.
  best:new  (the default) the same, but only when that flight beats every earlier flight of the
            stage: the current champion and its improvements, at a fraction of the cost.
  sample:K  the first K vehicles of every stage batch, live, as the executor flies them;
  all       every vehicle of every stage batch, live. Both need the local executor (the pool
            executors fly in other processes; they get generation statistics only).
  Bootstrap acceptance flights are not logged.
After each logged batch the viewer layout is re-sent (`send_blueprint`): the 3D scene and the
state band show the newest batch, the plots the newest `SHOWN` flights (every flight stays in the
recording; the blueprint panel shows the others).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from esm.telemetry.blueprint import default_blueprint
from esm.telemetry.policy import LogMode, LogPolicy, LogRate
from esm.telemetry.sink import RerunSink, flight_root

if TYPE_CHECKING:
    from esm.experiment.storeread import FlightRow

SHOWN = 5  # flights in the default plots of an experiment recording (the newest)
LAYOUT_EVERY_S = 10.0  # the viewer layout is re-sent at most this often while the run goes on [s wall]


class ExperimentTelemetry:
    def __init__(self, stream: rr.RecordingStream, policy: LogPolicy, rate: LogRate = LogRate.DISPLAY,
                 **sink_options: Any):
        self.stream = stream
        self.policy = policy
        if policy.mode is LogMode.BEST:
            # one re-flown vehicle at a time, simulated ~1000x faster than real time: buffer a whole
            # 60 s flight rather than sending every 5 s of it, which cost a quarter of the
            # telemetry's time; the 0.5 s wall-clock flush still keeps a live viewer current
            sink_options = {"flush_s": 60.0, **sink_options}
        self.sink = RerunSink(stream, [], rate=rate, **sink_options)
        self.batches: list[list[str]] = []  # entity roots of the logged batches, in order
        self.replayed = 0  # best flights re-flown
        self.mismatches: list[tuple[int, float, float | None]] = []  # (trial, stored, replayed)
        self._stage: str | None = None
        self._records: dict[str, float] = {}  # best:new: best flight fitness logged so far, per stage
        self._styled = False
        self._laid_out, self._laid_out_at = 0, -np.inf  # batches in the last layout sent, and when

    # -- ExperimentRun hooks ---------------------------------------------------------------------
    def flight_observers(self, executor: Any, trial_ids: np.ndarray, generation: int, first: int = 0) -> list[Any]:
        """Observers for a stage batch, or a part of one, about to fly (`trial_ids` (M,): the store
        ids its rows get; `first`: the part's first row in the whole batch, so that `sample:K`
        logs the batch's first K flights when a real vehicle flies them one by one)."""
        if self.policy.mode is LogMode.BEST or not executor.accepts_observers:
            return []
        every = self.policy.vehicles(first + len(trial_ids))
        vehicles = every[every >= first] - first
        if not len(vehicles):
            return []
        trials = [int(t) for t in np.asarray(trial_ids)[vehicles]]
        self.sink.set_vehicles(vehicles, [flight_root(t) for t in trials])
        for t in trials:
            self._flight_record(t, generation=generation)
        return [self.sink]

    def flights_done(self, records: list[Any]) -> None:
        """A logged batch has ended: the layout will show it (and the flights before it)."""
        self.batches.append(list(self.sink.roots))
        self._layout()

    def _layout(self, force: bool = False) -> None:
        """Re-send the viewer layout for the newest flights: at the first logged batch, then at
        most every `LAYOUT_EVERY_S` of wall time, and at the end (a layout is ~170 kB of blueprint
        in a recording, so not one per flight)."""
        now = time.perf_counter()
        if not self.batches or self._laid_out == len(self.batches) or \
                (not force and now - self._laid_out_at < LAYOUT_EVERY_S):
            return
        scene = self.batches[-1]
        plots = scene if len(scene) > 1 else [r for b in self.batches[-SHOWN:] for r in b]
        self.stream.send_blueprint(default_blueprint(plots, scene_roots=scene, experiment=True))
        self._laid_out, self._laid_out_at = len(self.batches), now

    def generation(self, entry: dict[str, Any], generation: int, flights: list[FlightRow],
                   mission_path: Path) -> None:
        """After a generation: (policy best) re-fly its best flight, then log the statistics."""
        if self.policy.mode is LogMode.BEST:
            self._replay_best(flights, generation, mission_path)
        self._style()
        idx = self._idx(generation)
        if entry["stage"] != self._stage:
            self._text("experiment/stage", idx, f"stage {entry['stage']} starts (generation {generation})")
            self._stage = entry["stage"]
        for name in ("best", "mean", "worst"):
            if entry[name] is not None:
                self._scalar(f"experiment/fitness/{name}", idx, entry[name])
        self._scalar("experiment/successes", idx, entry["successes"])
        for name, key in (("CR", "mean_CR"), ("F", "mean_F")):
            if entry.get(key) is not None:
                self._scalar(f"experiment/rates/{name}", idx, entry[key])

    def finish(self, summary: dict[str, Any]) -> None:
        cg = summary["convergence_generation"]
        self._text("experiment/stage", self._idx(summary["generations"]),
                   f"run ended: {summary['status']}, convergence generation {cg if cg is not None else '-'}, "
                   f"best fitness {summary['best_fitness']:.1f}")
        self.sink.flush()
        self._layout(force=True)

    # -- internals -------------------------------------------------------------------------------
    def _replay_best(self, flights: list[FlightRow], generation: int, mission_path: Path) -> None:
        from esm.experiment.replay import refly

        scored = [f for f in flights if f.fitness is not None]
        if not scored:
            return
        best = max(scored, key=lambda f: (f.fitness, -f.id))
        assert best.fitness is not None
        if self.policy.new_only:
            record = self._records.get(best.stage_name)
            if record is not None and best.fitness <= record:
                return
            self._records[best.stage_name] = best.fitness
        root = flight_root(best.id)
        self.sink.set_vehicles([0], [root])
        self._flight_record(int(best.id), generation=generation, stage=best.stage_name, individual=best.individual,
                            flight=best.flight, seed=best.seed, stored_fitness=best.fitness)
        rec = refly(mission_path, [best], [self.sink])[0]
        self.flights_done([rec])
        self.replayed += 1
        again = None if rec.result is None else float(rec.result.fitness)
        same = again == best.fitness
        if not same:
            self.mismatches.append((int(best.id), float(best.fitness), again))
        text = (f"generation {generation}: best flight trial {best.id} (individual {best.individual}, "
                f"flight {best.flight}) at {root}, stored fitness {best.fitness:.3f}, replayed "
                + ("the same" if same else f"{again!r}: MISMATCH (mission or rig changed?)"))
        self._text("experiment/best_flight", self._idx(generation), text, "INFO" if same else "ERROR")

    def _flight_record(self, trial: int, **fields: Any) -> None:
        """Static facts of a logged flight at its root (shown in the viewer's selection panel)."""
        self.stream.log(flight_root(trial), rr.AnyValues(trial=trial, **fields), static=True)

    def _idx(self, generation: int) -> list[rr.TimeColumn]:
        return [rr.TimeColumn("generation", sequence=[int(generation)])]

    def _scalar(self, path: str, idx: list[rr.TimeColumn], x: float) -> None:
        self.stream.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=[float(x)]))

    def _text(self, path: str, idx: list[rr.TimeColumn], text: str, level: str = "INFO") -> None:
        self.stream.send_columns(path, indexes=idx, columns=rr.TextLog.columns(text=[text], level=[level]))

    def _style(self) -> None:
        if self._styled:
            return
        log = self.stream.log
        for name, colour in (("best", (0, 150, 0)), ("mean", (40, 90, 220)), ("worst", (200, 60, 60))):
            log(f"experiment/fitness/{name}", rr.SeriesLines(colors=[colour], names=[name], widths=[2.0]),
                static=True)
        log("experiment/successes", rr.SeriesLines(colors=[(0, 0, 0)], names=["successes"]), static=True)
        log("experiment/rates/CR", rr.SeriesLines(colors=[(220, 120, 0)], names=["mean CR"]), static=True)
        log("experiment/rates/F", rr.SeriesLines(colors=[(120, 60, 200)], names=["mean F"]), static=True)
        self._styled = True
