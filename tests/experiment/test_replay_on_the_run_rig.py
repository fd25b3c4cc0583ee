"""`esm replay` of a run flown with `esm run --rig NAME` re-flies its trials on that rig (before:
refused, "small.yaml changed since trial N was flown": the stored mission hash includes the rig
override), from any working directory (the profile file the run recorded)."""

from __future__ import annotations

from pathlib import Path

import pytest

from esm.experiment.replay import replay_run, select_trials
from esm.experiment.storeread import RunReader
from tests.experiment.conftest import make_mission_folder


def test_a_run_on_another_rig_replays_on_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from esm.experiment import ExperimentRun

    small = make_mission_folder(tmp_path / "work")
    folder = tmp_path / "quad"
    mission = small.parent / "one_generation.yaml"
    mission.write_text(small.read_text().replace("budget: {generations: 10,", "budget: {generations: 1,"))
    monkeypatch.chdir(tmp_path / "work")
    ExperimentRun(mission, folder, seed=3, rig="rigs/sim-quadrotor.yaml").run()
    monkeypatch.chdir(tmp_path)  # the relative --rig path no longer resolves from here
    with RunReader(folder) as reader:
        assert reader.meta()["rig_profile"] == "rigs/sim-quadrotor.yaml"
        accept = reader.flights(kind="accept")[0]
    selected = select_trials(folder, generation=0, stage="stage1")
    chosen = [*selected.rows, accept]
    done = replay_run(folder, type(selected)(chosen, [*selected.generations, 0], selected.meta), None)
    assert [r.fitness for r in done] == [r.fitness for r in chosen]  # exactly, on the quadrotor
