"""The compiled mission pipeline gives exactly the per-tick Python engine's histories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esm.control.gains import HAND_TUNED, random_gains
from esm.engine.batch import BatchEngine
from esm.mission.guards import compile_guard
from esm.mission.guardvm import MAX_TERMS, TERM_WIDTH, fast_terms, holds_fast
from esm.mission.load import load_mission
from esm.rigs.profiles import open_rig
from esm.signals import INDEX, N_SIGNALS

ROOT = Path(__file__).parent.parent.parent


class Collect:
    """Observer that keeps the samples of vehicle 1 (asking for samples forces lockstep)."""

    vehicles = np.array([1])

    def __init__(self) -> None:
        self.t_s: list[np.ndarray] = []
        self.h: list[np.ndarray] = []

    def on_start(self, engine) -> None: ...

    def on_samples(self, engine, t_s, values, truth) -> None:
        self.t_s.append(t_s.copy())
        self.h.append(values[:, INDEX["h"], 0].copy())

    def on_enter(self, engine, vehicle, path, t_s) -> None: ...

    def on_finish(self, engine) -> None: ...


def _engine(mission: str, stage: str | None, gains: np.ndarray, seeds: np.ndarray, observers=()):
    path = ROOT / mission
    loaded = load_mission(path)
    rig = open_rig(loaded.mission.rig, path)
    rig.connect(len(gains), seeds)
    engine = BatchEngine(loaded, rig, len(gains), stage=stage, observers=observers)
    rig.load(np.arange(len(gains)), gains)
    rig.reset(np.arange(len(gains)))
    return engine


@pytest.mark.parametrize(("mission", "stage"), [("missions/ose.yaml", None), ("missions/tse.yaml", "stage2")])
def test_compiled_pipeline_matches_the_python_engine(mission: str, stage: str | None) -> None:
    gains = np.vstack([HAND_TUNED, random_gains(np.random.default_rng(3), 2)])
    seeds = np.array([11, 12, 13])
    slow_obs, lock_obs = Collect(), Collect()
    slow = _engine(mission, stage, gains, seeds, [slow_obs]).run(compiled=False)
    independent = _engine(mission, stage, gains, seeds).run(compiled=True)
    lockstep = _engine(mission, stage, gains, seeds, [lock_obs]).run(compiled=True)
    for fast in (independent, lockstep):
        for a, b in zip(slow, fast, strict=True):
            assert a.entered == b.entered
            assert a.events == b.events
            assert a.end_s == b.end_s
            assert [(x.outcome, x.reason, x.fitness, x.end_s) for x in a.attempts] == [
                (x.outcome, x.reason, x.fitness, x.end_s) for x in b.attempts]
    assert np.array_equal(np.concatenate(slow_obs.t_s), np.concatenate(lock_obs.t_s))
    assert np.array_equal(np.concatenate(slow_obs.h), np.concatenate(lock_obs.h))


def test_compiled_pipeline_packs_vehicles_that_leave_at_different_times() -> None:
    # nine vehicles: three lane blocks, the last part-used; random gains end early and at
    # different times, so lanes empty and the last live ones move into the gaps
    gains = np.vstack([HAND_TUNED, random_gains(np.random.default_rng(8), 4), HAND_TUNED * 0.95,
                       random_gains(np.random.default_rng(9), 3)])
    seeds = np.arange(30, 39)
    slow = _engine("missions/ose.yaml", None, gains, seeds).run(compiled=False)
    fast = _engine("missions/ose.yaml", None, gains, seeds).run(compiled=True)
    assert len({r.attempts[0].end_s for r in slow}) > 4
    for a, b in zip(slow, fast, strict=True):
        assert a.entered == b.entered
        assert a.events == b.events
        assert [(x.outcome, x.reason, x.fitness, x.end_s, x.components) for x in a.attempts] == [
            (x.outcome, x.reason, x.fitness, x.end_s, x.components) for x in b.attempts]


_SIGNALS = ["h", "roll", "vn", "current", "t_state", "tether_length"]
_UNITS = {"h": "m", "roll": "rad", "vn": "m/s", "current": "A", "t_state": "s", "tether_length": "m"}
_SIMPLE = st.tuples(st.sampled_from(_SIGNALS[:5]), st.sampled_from(["", "abs", "rel"]),
                    st.sampled_from([">", ">=", "<", "<="]), st.floats(-5, 5, allow_nan=False))


def _term(sig: str, form: str, op: str, c: float) -> str:
    if form == "abs":
        return f"abs({sig}) {op} {c!r} {_UNITS[sig]}"
    if form == "rel" and _UNITS[sig] == "m":  # signal against another signal of its dimension
        return f"{sig} {op} tether_length {'+' if c >= 0 else '-'} {abs(c)!r} m"
    return f"{sig} {op} {c!r} {_UNITS[sig]}"


@settings(max_examples=200, deadline=None)
@given(terms=st.lists(_SIMPLE, min_size=1, max_size=MAX_TERMS), join=st.sampled_from([" or ", " and "]),
       values=st.lists(st.floats(-6, 6, allow_nan=False), min_size=6, max_size=6))
def test_fast_terms_agree_with_the_guard(terms, join, values) -> None:
    guard = compile_guard(join.join(_term(*t) for t in terms))
    found = fast_terms(guard.ops, guard.args)
    table = np.zeros((N_SIGNALS, 1))
    for name, value in zip(_SIGNALS, values, strict=True):
        table[INDEX[name], 0] = value
    expected = bool(guard.evaluate(table)[0])
    if found is None:  # folded to a constant or another shape: the stack machine handles it
        return
    rows, count = found
    padded = np.zeros((MAX_TERMS, TERM_WIDTH))
    padded[: len(rows)] = rows
    assert holds_fast(padded, count, table, 0) == expected


def test_paper_criteria_and_timeouts_take_the_fast_path() -> None:
    for text in ("abs(roll) > 60 deg", "t_state >= 10.0 s", "abs(vn) > 50 cm/s or abs(ve) > 50 cm/s",
                 "tether_distance > tether_length - 1 cm", "t_state > 5 s and h < 3 cm", "current > 20 A"):
        guard = compile_guard(text)
        assert fast_terms(guard.ops, guard.args) is not None, text
