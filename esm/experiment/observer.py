"""`ExperimentObserver`: what watches an experiment (live telemetry, progress) sees of it.

`ExperimentRun(..., telemetry=observer)` calls, in this order per stage batch and generation:
  flight_observers(executor, trial_ids, generation, first=0)   before a stage batch (or a part
                          of it: a rig that flies fewer at once, a real vehicle one by one,
                          flies and commits the batch in parts) flies: engine observers for it
                          (`trial_ids` (M,): the store ids its rows will get; `generation`:
                          generations over all stages so far; `first`: the part's first row in
                          the batch); [] for none
  flights_done(records)   after a batch (part) that had observers
  generation(entry, generation, flights, mission_path)   after each generation: its progress
                          entry (the summary's `history` item), the generation over all stages,
                          the generation's stored flights (`FlightRow`, first flights and
                          re-evaluations) and the mission file
  finish(summary)         once, when the run has ended (the summary.json dict)
Observers never change the experiment: every flight is stored before they hear of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from esm.engine.observer import Observer
from esm.engine.records import VehicleRecord
from esm.experiment.executors import Executor
from esm.experiment.storeread import FlightRow


class ExperimentObserver(Protocol):
    def flight_observers(self, executor: Executor, trial_ids: np.ndarray, generation: int,
                         first: int = 0) -> Sequence[Observer]: ...

    def flights_done(self, records: list[VehicleRecord]) -> None: ...

    def generation(self, entry: dict[str, Any], generation: int, flights: list[FlightRow],
                   mission_path: Path) -> None: ...

    def finish(self, summary: dict[str, Any]) -> None: ...
