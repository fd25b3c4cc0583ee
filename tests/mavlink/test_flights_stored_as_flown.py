"""A real vehicle's flights are stored one by one as they land, not when the whole generation has
flown: `esm run --rig` against `esm sim-vehicle`, SIGKILLed from outside in the air during the 3rd
flight of generation 0, has every flight it finished in run.db (the bootstrap's and the first two of
generation 0); `--resume` (on a vehicle restarted on the same port: the killed run left its vehicle
in the air) flies only the 2 missing ones and ends with the uninterrupted run's rows."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from tests.mavlink.conftest import ROOT, Vehicle, write_profile
from tests.mavlink.test_experiment_over_mavlink import TINY, _rows

#: the killed run's vehicle is capped at 2 x real time: a lockstep flight is never faster than that
#: (a loaded host only slows it), so the flight that is killed is in the air for seconds of wall
#: time -- take-off to the end of its landing and reset -- and the kill lands while it flies
KILL_SPEEDUP = 2.0


def _cmd(mission: Path, folder: Path) -> list[str]:
    cmd = [sys.executable, "-m", "esm.cli", "run", str(mission), "--seed", "1", "--quiet"]
    return cmd + (["--resume", str(folder)] if (folder / "run.db").exists() else
                  ["--out", str(folder), "--rig", "mavlink-test"])


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("ESM_KILL_AT", None)
    return env


def _flights(folder: Path) -> list[str]:
    """The rig.log of each flight the rig began (it connects once per flight)."""
    log = folder / "rig.log"
    return log.read_text().split(" connect tcp:")[1:] if log.is_file() else []


def _in_air(folder: Path, n: int) -> bool:
    """The n-th flight has taken off."""
    flights = _flights(folder)
    return len(flights) >= n and "Takeoff to" in flights[n - 1]


def _stored(folder: Path, kind: str = "%") -> int:
    with sqlite3.connect(folder / "run.db") as db:
        return int(db.execute("SELECT COUNT(*) FROM evaluations WHERE kind LIKE ?", (kind,)).fetchone()[0])


def test_a_kill_in_the_air_loses_only_the_flight_in_the_air(tmp_path: Path) -> None:
    missions = tmp_path / "missions"
    shutil.copytree(ROOT / "missions" / "library", missions / "library")
    shutil.copy(ROOT / "missions" / "acceptance.yaml", missions / "acceptance.yaml")
    mission = missions / "tiny.yaml"
    mission.write_text(TINY)
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    vehicle = Vehicle()
    try:
        write_profile(tmp_path / "rigs", vehicle.port)
        proc = subprocess.run(_cmd(mission, ref), cwd=tmp_path, env=_env(), capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        accepts = _stored(ref, "accept")  # the bootstrap's batches of 4 acceptance flights
        assert _stored(ref, "eval") == 4 and len(_flights(ref)) == accepts + 4
        kill_in = accepts + 3  # the 3rd flight of generation 0
        vehicle.stop()
        vehicle = Vehicle(port=vehicle.port, speedup=KILL_SPEEDUP)
        with open(tmp_path / "killed.err", "w") as err:
            run = subprocess.Popen(_cmd(mission, killed), cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL,
                                   stderr=err)
            try:
                deadline = time.monotonic() + 300
                while not _in_air(killed, kill_in) and run.poll() is None and time.monotonic() < deadline:
                    time.sleep(0.01)
                run.kill()
            finally:
                run.wait(30)
        flights = _flights(killed)
        assert len(flights) == kill_in, (tmp_path / "killed.err").read_text()[-3000:]
        ended = ["restored the original parameters" in f for f in flights]
        assert ended == [True] * (kill_in - 1) + [False]  # the last one was in the air
        # every finished flight is in run.db (before: only the bootstrap's, the generation's 2 were lost)
        assert _stored(killed) == kill_in - 1
        vehicle.stop()  # the killed run left it armed in the air: start a fresh one on the same port
        vehicle = Vehicle(port=vehicle.port)
        proc = subprocess.run(_cmd(mission, killed), cwd=tmp_path, env=_env(), capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
    finally:
        vehicle.stop()
    assert len(_flights(killed)) == kill_in + 2  # the resumed run flew only the 2 flights not stored
    assert _rows(killed) == _rows(ref)  # and ends as the uninterrupted run
