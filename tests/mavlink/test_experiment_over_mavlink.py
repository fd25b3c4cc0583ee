"""An experiment over MAVLink (`esm run --rig`): killed and resumed (between flights, and in the air),
it ends with the same flights as an uninterrupted one.
Each flight restarts the simulated vehicle from its derived seed (SIM_SEED) and the vehicle runs
in lockstep, so a flight's numbers depend only on its gains and seed, as on the sim rig."""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from esm.rigs.mavlink import custody
from tests.mavlink.conftest import ROOT, Vehicle, write_profile
from tests.store_helpers import flight_rows

TINY = """extends: library/paper.yaml
name: tiny
doc: Four candidates, generation 0 only, 0.2 s holds (a MAVLink experiment test).
waypoint_sets:
  ose: {hold: 0.2 s}
criteria:
  tether_pull: {when: tether_distance > tether_length + 1 m}
experiment:
  population: 4
  reevaluations: 0
  budget: {generations: 1, evaluations: 4}
  stages:
    - {name: stage1, tether: short, waypoints: ose, until: all_successful}
"""


def _cmd(mission: Path, folder: Path, kill_at: str | None = None) -> tuple[list[str], dict[str, str]]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("ESM_KILL_AT", None)
    if kill_at:
        env["ESM_KILL_AT"] = kill_at
    cmd = [sys.executable, "-m", "esm.cli", "run", str(mission), "--seed", "1", "--quiet"]
    cmd += ["--resume", str(folder)] if (folder / "run.db").exists() else ["--out", str(folder), "--rig",
                                                                          "mavlink-test"]
    return cmd, env


def _run(mission: Path, folder: Path, kill_at: str | None = None) -> subprocess.CompletedProcess:
    cmd, env = _cmd(mission, folder, kill_at)
    return subprocess.run(cmd, cwd=mission.parent.parent, env=env, capture_output=True, text=True, timeout=600)


def _kill_in_the_air(mission: Path, folder: Path) -> int:
    """Resume `folder` and SIGKILL it once the vehicle reports its next take-off (the lockstep
    vehicle then stays armed in the air: it runs only as far as the rig grants)."""
    log = folder / "rig.log"
    before = log.read_text().count("Takeoff to")
    cmd, env = _cmd(mission, folder)
    proc = subprocess.Popen(cmd, cwd=mission.parent.parent, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while log.read_text().count("Takeoff to") == before and proc.poll() is None:
            assert time.monotonic() < deadline, "no take-off"
            time.sleep(0.01)
    finally:
        proc.kill()
    return proc.wait()


def _rows(folder: Path) -> list[tuple]:
    return flight_rows(folder, ("kind", "stage", "generation", "individual", "flight", "gains", "fitness", "outcome",
                                "reason", "attempts", "erroneous", "seed"))


def test_killed_and_resumed_experiment_over_mavlink_equals_uninterrupted(tmp_path: Path) -> None:
    missions = tmp_path / "missions"
    shutil.copytree(ROOT / "missions" / "library", missions / "library")
    shutil.copy(ROOT / "missions" / "acceptance.yaml", missions / "acceptance.yaml")
    (missions / "tiny.yaml").write_text(TINY)
    vehicle = Vehicle()
    try:
        write_profile(tmp_path / "rigs", vehicle.port)
        ref = tmp_path / "ref"
        proc = _run(missions / "tiny.yaml", ref)
        assert proc.returncode == 0, proc.stderr[-3000:]
        killed = tmp_path / "killed"
        proc = _run(missions / "tiny.yaml", killed, kill_at="commit:2")  # between two flights
        assert proc.returncode == -signal.SIGKILL, proc.stderr[-3000:]
        assert _kill_in_the_air(missions / "tiny.yaml", killed) == -signal.SIGKILL  # resumed, killed in flight
        # the vehicle may hold a candidate's gains: another run folder is refused before it saves
        # them as the vehicle's originals (esm.rigs.mavlink.custody)
        other = tmp_path / "other"
        proc = _run(missions / "tiny.yaml", other)
        assert proc.returncode == 3 and f"esm rig restore {killed.resolve()}" in proc.stderr, proc.stderr[-3000:]
        assert not (other / "vehicle-params-original.json").exists()
        # the killed run still owns the vehicle: resumed, it lands it first, then flies on
        proc = _run(missions / "tiny.yaml", killed)  # resumes on the rig it was started with
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert not list(custody.state_dir().glob("vehicles/*"))  # handed back at the end
    finally:
        vehicle.stop()
    got, want = _rows(killed), _rows(ref)
    # nothing lost, nothing duplicated, and every flight the same to the bit: keys, gains, seeds,
    # fitness, outcome, reason, attempts (lockstep: a flight depends only on its gains and seed)
    assert got == want
    assert any(r[7] == "terminated" for r in want)  # in-air terminations (and their resets) are among them
    a, b = (json.loads((f / "summary.json").read_text()) for f in (ref, killed))
    for key in ("status", "generations", "evaluations", "acceptance_flights", "rejects"):
        assert a[key] == b[key], key
    meta = dict(sqlite3.connect(killed / "run.db").execute("SELECT key, value FROM meta").fetchall())
    assert json.loads(meta["rig_profile"]) == "mavlink-test"
    log = (killed / "rig.log").read_text()
    assert (killed / "vehicle-params-original.json").is_file() and "restored" in log
    assert "resuming: this run folder took the vehicle and never handed it back, and it is armed" in log
