"""The per-tick engine's compiled rows and guards (`esm.engine.tickvm`) give exactly the numpy
path's histories, signals and observer samples, and a MAVLink-sized rig gets them by default."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from esm.control.gains import HAND_TUNED, random_gains
from esm.engine.batch import TICK_VM_MAX_BATCH, BatchEngine
from esm.engine.records import Outcome
from esm.mission.load import load_mission
from esm.rigs.profiles import open_rig
from esm.rigs.scripted import ScriptedRig, Trajectory
from tests.engine_helpers import NOMINAL, tilt_trajectory

ROOT = Path(__file__).parent.parent
TRAJ = ROOT / "missions/trajectories"


class Samples:
    """Observer keeping every signal row of vehicles 0 and 1, every tick."""

    vehicles = np.array([0, 1])

    def __init__(self) -> None:
        self.values: list[np.ndarray] = []

    def on_start(self, engine) -> None: ...

    def on_samples(self, engine, t_s, values, truth) -> None:
        self.values.append(values.copy())

    def on_enter(self, engine, vehicle, path, t_s) -> None: ...

    def on_finish(self, engine) -> None: ...


def _history(records) -> list:
    return [(r.entered, r.events, r.end_s, r.final_state,
             [(a.start_s, a.end_s, a.outcome, a.reason, a.fitness, a.scored, a.components, a.triage)
              for a in r.attempts]) for r in records]


def _sim(mission: str, stage: str | None, tick_vm: bool) -> tuple[list, np.ndarray, np.ndarray]:
    path = ROOT / mission
    loaded = load_mission(path)
    gains = np.vstack([HAND_TUNED, random_gains(np.random.default_rng(5), 2)])
    rig = open_rig(loaded.mission.rig, path)
    rig.connect(len(gains), np.array([21, 22, 23]))
    obs = Samples()
    engine = BatchEngine(loaded, rig, len(gains), stage=stage, observers=[obs], tick_vm=tick_vm)
    assert (engine._vm is not None) is tick_vm
    rig.load(np.arange(len(gains)), gains)
    rig.reset(np.arange(len(gains)))
    records = engine.run(compiled=False)
    return _history(records), np.concatenate(obs.values), engine.values.copy()


@pytest.mark.parametrize(("mission", "stage"), [("missions/ose.yaml", None), ("missions/tse.yaml", "stage2")])
def test_compiled_tick_gives_the_numpy_paths_histories_and_signals(mission: str, stage: str | None) -> None:
    numpy_path, compiled = _sim(mission, stage, False), _sim(mission, stage, True)
    assert numpy_path[0] == compiled[0]
    assert np.array_equal(numpy_path[1], compiled[1], equal_nan=True)  # every row, t_state included
    assert np.array_equal(numpy_path[2], compiled[2], equal_nan=True)


def test_compiled_tick_gives_the_numpy_paths_histories_with_rig_events(tmp_path: Path) -> None:
    # `on:` transitions (tracking_lost: erroneous, retried), criteria from every leg, timeouts,
    # the retry budget, a batch whose vehicles sit in different leaves
    ose = load_mission(ROOT / "missions/ose.yaml")
    more = "".join(f"\n  - {{at: {t} s, event: tracking_lost}}" for t in (12, 16, 20))
    many = tmp_path / "many.yaml"
    many.write_text((TRAJ / "dropout.yaml").read_text().replace(
        "{at: 8 s, event: tracking_lost}", "{at: 8 s, event: tracking_lost}" + more))
    paths = [NOMINAL, TRAJ / "tilt.yaml", TRAJ / "dropout.yaml", tilt_trajectory(tmp_path, 33.0), many]
    out = []
    for tick_vm in (False, True):
        rig = ScriptedRig([Trajectory.load(p) for p in paths])
        rig.connect(len(paths), np.arange(len(paths)))
        obs = Samples()
        engine = BatchEngine(ose, rig, len(paths), observers=[obs], tick_vm=tick_vm)
        out.append((_history(engine.run()), np.concatenate(obs.values)))
    assert out[0][0] == out[1][0]
    assert {a[2] for r in out[1][0] for a in r[4]} >= {Outcome.COMPLETED, Outcome.TERMINATED, Outcome.ERRONEOUS}
    assert np.array_equal(out[0][1], out[1][1], equal_nan=True)
    assert [r[3] for r in out[1][0]] == ["done", "done", "done", "done", "gave_up"]


def test_the_compiled_tick_is_the_default_for_small_batches_on_rigs_without_a_compiled_pipeline() -> None:
    ose = load_mission(ROOT / "missions/ose.yaml")
    rig = ScriptedRig([Trajectory.load(NOMINAL)])
    rig.connect(1, np.zeros(1, np.int64))
    assert BatchEngine(ose, rig, 1)._vm is not None
    big = ScriptedRig([Trajectory.load(NOMINAL)] * (TICK_VM_MAX_BATCH + 1))
    big.connect(TICK_VM_MAX_BATCH + 1, np.arange(TICK_VM_MAX_BATCH + 1))
    assert BatchEngine(ose, big, TICK_VM_MAX_BATCH + 1)._vm is None
    sim = open_rig("sim-hexacopter", ROOT / "missions/ose.yaml")
    sim.connect(1, np.zeros(1, np.int64))
    assert BatchEngine(ose, sim, 1)._vm is None  # the sim's per-tick path stays the numpy reference
