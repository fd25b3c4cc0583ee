"""Memoised trigger routes (`esm.engine.machine.fire`) do exactly what `transitions` does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from esm.control.gains import HAND_TUNED, random_gains
from esm.engine import batch as batch_module
from esm.engine.batch import BatchEngine
from esm.engine.machine import BOOT, Hooks, VehicleModel, build_machine, fire
from esm.mission.load import load_mission
from esm.rigs.profiles import open_rig

ROOT = Path(__file__).parent.parent
MISSIONS = [("missions/ose.yaml", None), ("missions/tse.yaml", "stage1"), ("missions/tse.yaml", "stage2"),
            ("missions/acceptance.yaml", None), ("tests/missions/valid_precedence.yaml", None)]


def _pairs(tree, transitions) -> list[tuple[str, str]]:
    """Every (state, trigger) the engine can fire: `start` from BOOT and each leaf's transitions."""
    index = {id(t): g for g, t in enumerate(transitions)}
    pairs = [(BOOT, "start")]
    for leaf in tree.leaves:
        pairs += [(leaf, f"t{index[id(t)]}") for t in tree.transitions_for(leaf)]
    return pairs


@pytest.mark.parametrize(("mission", "stage"), MISSIONS)
def test_replayed_route_calls_the_same_hooks_in_order_and_ends_in_the_same_state(mission, stage) -> None:
    tree = load_mission(ROOT / mission).tree(stage)
    transitions = [t for s in tree.states.values() for t in s.transitions]
    calls: list[tuple[str, int, str]] = []
    hooks = Hooks(lambda v, p: calls.append(("enter", v, p)), lambda v, p: calls.append(("exit", v, p)))
    models = [VehicleModel(0), VehicleModel(1)]
    machine = build_machine(tree, transitions, models, hooks)
    pairs = _pairs(tree, transitions)
    assert len(pairs) > 5
    for state, trigger in pairs:
        real, memo = models
        real.state = state
        calls.clear()
        real.trigger(trigger)
        expected = [(kind, path) for kind, _, path in calls]
        assert expected, (state, trigger)
        for attempt in ("records", "replays"):
            memo.state = state
            calls.clear()
            fire(machine, memo, trigger, hooks)
            assert [(kind, path) for kind, _, path in calls] == expected, (state, trigger, attempt)
            assert {v for _, v, _ in calls} == {1}
            assert memo.state == real.state, (state, trigger, attempt)
    assert set(machine.routes) == set(pairs)


@pytest.mark.parametrize(("mission", "stage"), [("missions/ose.yaml", None), ("missions/tse.yaml", "stage2")])
def test_sim_records_are_identical_with_and_without_memoised_routes(mission, stage, monkeypatch) -> None:
    path = ROOT / mission
    loaded = load_mission(path)
    gains = np.vstack([HAND_TUNED, random_gains(np.random.default_rng(5), 5)])

    def run():
        rig = open_rig(loaded.mission.rig, path)
        rig.connect(len(gains), np.arange(len(gains)))
        engine = BatchEngine(loaded, rig, len(gains), stage=stage)
        rig.load(np.arange(len(gains)), gains)
        rig.reset(np.arange(len(gains)))
        return engine.run(), engine.transitions_fired

    memoised, fired = run()
    monkeypatch.setattr(batch_module, "fire", lambda machine, model, trigger, hooks: model.trigger(trigger))
    plain, fired_plain = run()
    assert fired == fired_plain > 2 * len(gains)
    assert memoised == plain
