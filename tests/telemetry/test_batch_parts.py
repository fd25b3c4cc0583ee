"""A batch flown in parts (a real vehicle: one flight per part, each committed before the next flies)
is logged as the whole batch would be: `--log sample:K` logs the batch's first K flights, each under
its own trial's entity root."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from esm.telemetry.experiment import ExperimentTelemetry
from esm.telemetry.policy import LogPolicy
from esm.telemetry.sink import flight_root
from tests.telemetry.conftest import rr


def test_sample_k_logs_the_first_k_flights_of_a_batch_flown_one_by_one(tmp_path: Path) -> None:
    stream = rr.RecordingStream("esm-test", recording_id="parts", send_properties=False)
    stream.save(str(tmp_path / "parts.rrd"))
    tele = ExperimentTelemetry(stream, LogPolicy.parse("sample:2"))
    executor = SimpleNamespace(accepts_observers=True)
    logged = []
    for row in range(4):  # trial ids 11..14, one part each
        observers = tele.flight_observers(executor, np.array([11 + row]), 0, first=row)
        if observers:
            logged.append((tele.sink.vehicles.tolist(), list(tele.sink.roots)))
    assert logged == [([0], [flight_root(11)]), ([0], [flight_root(12)])]
    both = tele.flight_observers(executor, np.array([21, 22, 23]), 1)  # one part: the whole batch
    assert both and tele.sink.vehicles.tolist() == [0, 1] and tele.sink.roots == [flight_root(21), flight_root(22)]
    stream.flush()
    stream.disconnect()
