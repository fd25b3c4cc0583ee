"""A saved flight reads back with rerun.chunk.RrdReader: paths, numbers, determinism."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from esm.signals import INDEX
from tests.telemetry.conftest import Capture, fly_to_rrd, read_recording, scalar_series


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("rrd") / "flight.rrd"
    capture = Capture([0])
    record = fly_to_rrd(path, capture=capture)
    return path, read_recording(path), capture, record


def test_entity_paths_exist(flight) -> None:
    _, rec, _, _ = flight
    expected = {
        "/world/arena", "/world/floor", "/world/camera", "/world/fan", "/world/tether/anchor",
        "/world/tether/envelope", "/world/waypoints", "/world/path",
        "/vehicle/0/body", "/vehicle/0/body/arms", "/vehicle/0/body/rotors",
        "/vehicle/0/position/true", "/vehicle/0/position/estimate", "/vehicle/0/setpoint", "/vehicle/0/target",
        "/vehicle/0/trail", "/vehicle/0/tether/line", "/vehicle/0/tether/tension", "/vehicle/0/wind",
        *[f"/vehicle/0/error/{d}" for d in ("n", "e", "h", "roll", "pitch", "yaw")],
        "/vehicle/0/pid", "/vehicle/0/pwm", "/vehicle/0/fitness/total", "/vehicle/0/fitness/terms",
        "/vehicle/0/state", "/vehicle/0/attempt",
    }
    assert expected <= set(rec), sorted(expected - set(rec))


def test_error_scalars_equal_engine_signals(flight) -> None:
    _, rec, capture, _ = flight
    t_engine = np.array(capture.t)
    values = np.array(capture.values)[:, :, 0]  # (T, N_SIGNALS)
    checks = {"n": values[:, INDEX["err_n"]], "e": values[:, INDEX["err_e"]], "h": values[:, INDEX["err_h"]],
              "yaw": values[:, INDEX["err_yaw"]],
              "roll": values[:, INDEX["roll_sp"]] - values[:, INDEX["roll"]],
              "pitch": values[:, INDEX["pitch_sp"]] - values[:, INDEX["pitch"]]}
    for dof, expected in checks.items():
        t, x = scalar_series(rec, f"/vehicle/0/error/{dof}")
        assert len(t) == len(t_engine), dof  # every tick is logged
        np.testing.assert_allclose(t, t_engine, atol=1e-9)
        ticks = [10, len(t) // 2, len(t) - 1]
        assert np.array_equal(x[ticks], expected[ticks]), dof
        assert np.array_equal(x, expected), dof
    assert np.abs(checks["h"]).max() > 0.01  # the flight did something


def test_fitness_total_and_terms(flight) -> None:
    _, rec, _, record = flight
    t, total = scalar_series(rec, "/vehicle/0/fitness/total")
    assert total[-1] == pytest.approx(record.attempts[-1].fitness)
    tt, terms = scalar_series(rec, "/vehicle/0/fitness/terms")
    assert terms.shape[1] == 9 and len(tt) > 100
    np.testing.assert_allclose(terms[:, :8].sum(axis=1), terms[:, 8])
    # the recomputed f_cycle equals the rig's per-tick increment (except on a setpoint jump)
    at = {round(x, 6): i for i, x in enumerate(t)}
    inc = np.array([total[at[round(x, 6)]] - total[at[round(x, 6)] - 1] for x in tt[1:]])
    match = np.isclose(inc, terms[1:, 8], rtol=0, atol=1e-9)
    assert match.mean() > 0.99, match.mean()


def test_state_log_and_timelines(flight) -> None:
    _, rec, _, _ = flight
    texts = [s for cols in rec["/vehicle/0/state"] for s in cols["TextLog:text"]]
    flat = [x for row in texts for x in row]
    assert flat[:3] == ["preflight", "arm", "flight"]
    cols = next(c for c in rec["/vehicle/0/error/h"] if "Scalars:scalars" in c)
    assert set(cols["trial"]) == {7} and set(cols["generation"]) == {2}
    attempts = [x for cols in rec["/vehicle/0/attempt"] for row in cols["TextLog:text"] for x in row]
    assert any("unfinished" in a for a in attempts)


def test_two_replays_give_identical_recordings(tmp_path: Path) -> None:
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    fly_to_rrd(a)
    fly_to_rrd(b)
    ra, rb = read_recording(a), read_recording(b)
    assert set(ra) == set(rb)
    for entity in ra:  # chunk boundaries may differ (batching); the rows may not
        def rows(chunks):
            out = []
            for cols in chunks:
                n = len(next(iter(cols.values())))
                out.extend(repr(sorted((k, v[i]) for k, v in cols.items())) for i in range(n))
            return sorted(out)
        assert rows(ra[entity]) == rows(rb[entity]), entity
