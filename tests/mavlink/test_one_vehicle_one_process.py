"""A rig that flies one vehicle (`RigCapabilities.exclusive`: max_batch 1 or real time) is never
flown from a pool: `esm run --executor process:K` / `dask://` and `esm study --executor ...` are
refused before any folder is made, whatever the rig profile is called (the mission names it, no
`--rig` override needed). No vehicle is needed: the refusal comes before anything connects."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from esm.cli import main
from esm.rigs.base import RigCapabilities
from tests.mavlink.conftest import ROOT, write_profile

MISSION = """extends: library/paper.yaml
name: on_my_drone
doc: The paper's OSE mission on a MAVLink vehicle named in the mission.
rig: {rig}
"""


def test_pool_executors_refused_for_a_one_vehicle_rig(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missions = tmp_path / "missions"
    shutil.copytree(ROOT / "missions" / "library", missions / "library")
    shutil.copy(ROOT / "missions" / "acceptance.yaml", missions / "acceptance.yaml")
    write_profile(tmp_path / "rigs", 5760, name="my-drone")  # not "mavlink-..." : the capabilities decide
    (missions / "drone.yaml").write_text(MISSION.format(rig="my-drone"))
    (missions / "sim.yaml").write_text(MISSION.format(rig="sim-hexacopter"))
    study = missions / "study.yaml"
    study.write_text("name: s\nseed: 1\nexperiment1:\n  arms:\n    - {name: a, mission: sim.yaml, seeds: [1]}\n"
                     "    - {name: b, mission: drone.yaml, seeds: [2]}\n  budget: {generations: 1}\n")
    for argv in (["run", str(missions / "drone.yaml"), "--out", str(tmp_path / "r1"), "--executor", "process:2"],
                 ["run", str(missions / "drone.yaml"), "--out", str(tmp_path / "r2"), "--executor",
                  "dask://127.0.0.1:1"],
                 ["study", str(study), "--out", str(tmp_path / "s1"), "--executor", "process:2"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert "flies on rig 'my-drone', which flies one vehicle (max_batch 1, real time)" in err, err
        assert "use --executor local" in err and "\n" not in err
        assert not Path(argv[3]).exists()  # refused before the run or study folder is made
    from esm.errors import EsmError
    from esm.experiment.executors import ProcessExecutor
    from esm.experiment.runner import ExperimentRun

    pool = ProcessExecutor(2)  # the API refuses it too (no worker process starts before a task is submitted)
    try:
        with pytest.raises(EsmError, match="which flies one vehicle"):
            ExperimentRun(missions / "drone.yaml", tmp_path / "r3", seed=1, executor=pool)
    finally:
        pool.close()
    assert not (tmp_path / "r3").exists()
    assert RigCapabilities(max_batch=1, realtime=False).exclusive
    assert RigCapabilities(max_batch=8, realtime=True).exclusive
    assert not RigCapabilities(max_batch=8, realtime=False).exclusive
