"""Re-fly one trial on the simulated rig and log it (the sim is deterministic: same mission, gains,
seed and stage give the same flight). `esm replay RUN_DIR` will wrap `replay_flight`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from esm.engine.batch import run_batch
from esm.engine.records import VehicleRecord
from esm.mission.load import LoadedMission, load_mission
from esm.telemetry.sink import RerunSink


def replay_flight(mission: LoadedMission | str | Path, gains: np.ndarray, seed: int, stage: str | None,
                  stream: rr.RecordingStream, *, trial: int = 0, generation: int = 0, rig: Any = None,
                  max_s: float | None = None, **sink_options: Any) -> VehicleRecord:
    """Fly `gains: (18,)` once (a batch of one, noise seed `seed`) on the mission's rig (or `rig`)
    in `stage` (None: the first), logging to `stream` as vehicle 0 on the `trial`/`generation`
    timelines. Returns the vehicle's record (attempts with outcome and fitness)."""
    loaded = mission if isinstance(mission, LoadedMission) else load_mission(mission)
    if rig is None:
        from esm.rigs.profiles import open_rig

        rig = open_rig(loaded.mission.rig, loaded.path)
    gains = np.asarray(gains, dtype=np.float64).reshape(1, 18)
    sink = RerunSink(stream, [0], **sink_options)
    sink.set_trial(trial, generation)
    records = run_batch(loaded, rig, 1, stage=stage, seeds=[seed], gains=gains, max_s=max_s, observers=[sink])
    return records[0]
