"""Who may command a vehicle (`esm.rigs.mavlink.custody`): a vehicle someone else armed is never
landed, disarmed or written by `esm rig check`, `esm rig restore` or a run whose preflight fails;
a vehicle a dead process left with its candidate's gains is refused to every other run folder
until `esm rig restore` of the folder that holds it. Real `esm sim-vehicle`, real sockets."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from esm.cli import main
from esm.rigs.mavlink import custody
from esm.rigs.mavlink.originals import ORIGINALS
from tests.mavlink.conftest import ROOT, Vehicle, write_profile

os.environ.setdefault("MAVLINK20", "1")


class Pilot:
    """Someone else's ground station (system 250): arms the vehicle and hovers it."""

    def __init__(self, port: int):
        from pymavlink import mavutil

        self.m = mavutil.mavlink
        self.c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250, source_component=190,
                                            retries=0)
        assert self.c.wait_heartbeat(timeout=10) is not None

    def _beat(self) -> None:
        self.c.mav.heartbeat_send(self.m.MAV_TYPE_GCS, self.m.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _ack(self, command: int, *params: float) -> int | None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.c.mav.command_long_send(1, 1, command, 0, *p)
        deadline = time.time() + 5
        while time.time() < deadline:
            self._beat()
            m = self.c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
            if m is not None and m.command == command:
                return int(m.result)
        return None

    def take_off(self, alt_m: float) -> None:
        m = self.m
        assert self._ack(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4) == m.MAV_RESULT_ACCEPTED
        assert self._ack(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        assert self._ack(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == m.MAV_RESULT_ACCEPTED
        deadline = time.time() + 20  # the sim's take-off climbs at ~5 cm/s
        while self.height() < 0.7 * alt_m:
            assert time.time() < deadline, "the vehicle did not climb"

    def height(self) -> float:
        self._beat()
        pos = self.c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2)
        assert pos is not None
        return -float(pos.z)

    def armed(self) -> bool:
        self._beat()
        hb = self.c.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb is not None
        return bool(hb.base_mode & self.m.MAV_MODE_FLAG_SAFETY_ARMED)

    def param(self, name: str) -> float:
        self.c.mav.param_request_read_send(1, 1, name.encode(), -1)
        deadline = time.time() + 5
        while time.time() < deadline:
            m = self.c.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
            if m is not None and m.param_id == name:
                return float(m.param_value)
        raise AssertionError(f"no PARAM_VALUE {name}")

    def close(self) -> None:
        self.c.close()


def test_a_vehicle_someone_else_armed_is_left_as_it_is(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    v = Vehicle(lockstep=False, speedup=1.0)
    try:
        other = Pilot(v.port)
        other.take_off(0.3)
        roll_p = other.param("PID_RLL_P")
        other.close()  # the rig's connection replaces ours (one ground station at a time)
        profile = write_profile(tmp_path / "rigs", v.port, lockstep="false", seed_param="null", termination="kill")
        # esm rig check: the table says why it is not ready, and nothing is commanded
        assert main(["rig", "check", str(profile), "--out", str(tmp_path / "check")]) == 3
        out = capsys.readouterr().out
        assert "disarmed on the floor  FAIL    armed" in out, out
        # esm rig restore: refused before anything is written (termination: kill would stop the motors)
        folder = tmp_path / "restore"
        folder.mkdir()
        (folder / "rig.yaml").write_text(profile.read_text())
        (folder / ORIGINALS).write_text(json.dumps({"params": {"PID_RLL_P": 481.25}}))
        assert main(["rig", "restore", str(folder)]) == 3
        assert "the vehicle is armed: land and disarm it" in capsys.readouterr().err
        # esm run: the preflight fails (a rig failure, exit 3), and the vehicle is not ours to land
        monkeypatch.chdir(tmp_path)
        assert main(["run", str(ROOT / "missions" / "acceptance.yaml"), "--rig", str(profile),
                     "--gains", "hand_tuned"]) == 3
        err = capsys.readouterr().err
        assert "preflight failed" in err and "disarmed on the floor" in err, err
        logs = "".join(p.read_text() for p in tmp_path.rglob("rig.log"))
        assert logs.count("hang up: this process did not take the vehicle") == 3, logs
        for word in ("Mode LAND", "Disarming", "termination", "restored", "loaded", "took the vehicle"):
            assert word not in logs, word
        assert not list(custody.state_dir().glob("vehicles/*"))  # nobody took it
        other = Pilot(v.port)
        assert other.armed() and other.height() > 0.2  # still hovering, on its own gains
        assert other.param("PID_RLL_P") == roll_p
        other.close()
    finally:
        v.stop()


def test_a_vehicle_held_by_another_run_folder_is_refused_until_restored(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    v = Vehicle(seed=5)
    try:
        profile = write_profile(tmp_path / "rigs", v.port)
        held = tmp_path / "crashed"
        held.mkdir()
        (held / "rig.yaml").write_text(profile.read_text())
        (held / ORIGINALS).write_text(json.dumps({"params": {"PID_RLL_P": 481.25}}))
        record = custody.take(f"tcp:127.0.0.1:{v.port}", 1, held, "mavlink-test")  # as a killed run leaves it
        for argv in (["rig", "check", str(profile), "--out", str(tmp_path / "check")],
                     ["rig", "restore", str(tmp_path / "other")]):
            if argv[1] == "restore":
                (tmp_path / "other").mkdir()
                (tmp_path / "other" / "rig.yaml").write_text(profile.read_text())
                (tmp_path / "other" / ORIGINALS).write_text(json.dumps({"params": {"PID_RLL_P": 1.0}}))
            assert main(argv) == 3
            err = capsys.readouterr().err.strip()
            assert f"the vehicle may hold candidate gains from {held.resolve()}" in err and "\n" not in err
            assert f"esm rig restore {held.resolve()}" in err and str(record) in err
        assert not (tmp_path / "check").exists()  # refused before anything was read or saved
        assert main(["rig", "restore", str(held)]) == 0  # the folder that holds it: restored, handed back
        assert not record.exists()
        assert main(["rig", "check", str(profile), "--out", str(tmp_path / "check")]) == 0
        capsys.readouterr()
        other = Pilot(v.port)
        assert other.param("SIM_SEED") == 5  # a check only looks: the sim vehicle was not restarted
        other.close()
        record.write_text("{not json")
        assert main(["rig", "check", str(profile), "--out", str(tmp_path / "check2")]) == 2
        assert "damaged custody record" in capsys.readouterr().err
    finally:
        v.stop()
