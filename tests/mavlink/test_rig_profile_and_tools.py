"""MAVLink rig profiles (validation, per-firmware names, what each key changes), the setpoint
fence (a property test), `esm rig check` and `esm rig restore` against a real `esm sim-vehicle`."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esm.cli import main
from esm.errors import EsmError, RigError
from esm.mission.yamlsrc import load_yaml
from esm.rigs.base import RunContext
from esm.rigs.mavlink.geofence import Fence
from esm.rigs.mavlink.originals import ORIGINALS
from esm.rigs.mavlink.profile import load_profile
from esm.rigs.mavlink.rig import MavlinkRig
from esm.rigs.mavlink.wire import FirmwareVersion
from tests.mavlink.conftest import ROOT, Vehicle, write_profile

finite = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=400, deadline=None)
@given(n=st.one_of(finite, st.sampled_from([math.inf, -math.inf, math.nan])), e=finite, h=finite,
       tether=st.floats(0.05, 3.0), attach=st.floats(0.0, 0.2), margin=st.floats(0.0, 0.04),
       half=st.floats(0.05, 2.0), top=st.floats(0.25, 3.0))
def test_no_setpoint_leaves_the_fence(n: float, e: float, h: float, tether: float, attach: float, margin: float,
                                      half: float, top: float) -> None:
    fence = Fence((-half, half), (-half * 0.8, half * 1.2), (0.0, top), tether, attach, margin)
    got = fence.clamp(n, e, h)
    assert all(math.isfinite(x) for x in got)
    assert fence.contains(*got), (got, fence)
    if all(math.isfinite(x) for x in (n, e, h)) and fence.contains(n, e, h, tol=0.0):
        assert got == (n, e, h)  # a setpoint inside is sent as it is


ARDUCOPTER = load_profile(ROOT / "rigs" / "mavlink-arducopter.yaml")


@settings(max_examples=60, deadline=None)
@given(gains=st.lists(st.floats(0.0, 1.0), min_size=18, max_size=18),
       waypoint=st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(-1, 4)))
def test_random_gains_and_waypoints_map_into_the_boxes(gains: list[float],
                                                       waypoint: tuple[float, float, float]) -> None:
    """Every genome of the box becomes parameters inside the ArduCopter bounds (for each firmware
    the profile maps), and any waypoint becomes a fenced target."""
    profile = ARDUCOPTER
    for version in (FirmwareVersion(4, 5, 7), FirmwareVersion(4, 7, 0)):
        space = profile.gain_space(version)
        genome = np.array(space.lower) + np.array(gains) * (np.array(space.upper) - np.array(space.lower))
        for g, (param, lo, hi, scale, offset) in zip(genome, profile.resolved(version), strict=True):
            assert lo - 1e-9 <= offset + scale * g <= hi + 1e-9, param
    fence = Fence(profile.geofence.n, profile.geofence.e, profile.geofence.h, 0.22, 0.08, profile.tether_margin)
    assert fence.contains(*fence.clamp(*waypoint))


def test_arducopter_names_follow_the_firmware_version() -> None:
    profile = load_profile(ROOT / "rigs" / "mavlink-arducopter.yaml")
    old = [p for p, *_ in profile.resolved(FirmwareVersion(4, 6, 2))]
    new = [p for p, *_ in profile.resolved(FirmwareVersion(4, 7, 0))]
    assert old[:9] == new[:9] == ["ATC_RAT_RLL_P", "ATC_RAT_RLL_I", "ATC_RAT_RLL_D", "ATC_RAT_PIT_P",
                                  "ATC_RAT_PIT_I", "ATC_RAT_PIT_D", "ATC_RAT_YAW_P", "ATC_RAT_YAW_I", "ATC_RAT_YAW_D"]
    assert old[9:] == ["PSC_ACCZ_P", "PSC_ACCZ_I", "PSC_ACCZ_D", "PSC_VELXY_P", "PSC_VELXY_I", "PSC_VELXY_D",
                       "PSC_POSZ_P", "PSC_VELZ_P", "PSC_POSXY_P"]
    assert new[9:] == ["PSC_D_ACC_P", "PSC_D_ACC_I", "PSC_D_ACC_D", "PSC_NE_VEL_P", "PSC_NE_VEL_I", "PSC_NE_VEL_D",
                       "PSC_D_POS_P", "PSC_D_VEL_P", "PSC_NE_POS_P"]
    with pytest.raises(EsmError, match=r"firmware 3\.5\.0 is older than any version the profile maps"):
        profile.resolved(FirmwareVersion(3, 5, 0))


def test_the_gain_space_is_named_for_the_firmware_flown(shared_vehicle: Vehicle, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    """`firmware:` names the gain space a run stores before any vehicle is connected; without it a
    profile that names parameters per version has no gain space (never the newest by default),
    and connect refuses a vehicle whose version maps to other parameters."""
    text = (ROOT / "rigs" / "mavlink-arducopter.yaml").read_text()
    names = {}
    for version in ("4.6", "4.7"):
        path = tmp_path / f"ac{version}.yaml"
        path.write_text(text.replace("firmware: null", f'firmware: "{version}"'))
        names[version] = MavlinkRig.from_profile(load_yaml(path)).gain_space.names[9:12]
    assert names == {"4.6": ("PSC_ACCZ_P", "PSC_ACCZ_I", "PSC_ACCZ_D"),
                     "4.7": ("PSC_D_ACC_P", "PSC_D_ACC_I", "PSC_D_ACC_D")}
    with pytest.raises(EsmError, match=r"name parameters per firmware version.*set `firmware:`"):
        _ = MavlinkRig.from_profile(load_yaml(ROOT / "rigs" / "mavlink-arducopter.yaml")).gain_space
    out = tmp_path / "run"
    assert main(["run", str(ROOT / "missions" / "ose.yaml"), "--rig", str(ROOT / "rigs" / "mavlink-arducopter.yaml"),
                 "--out", str(out)]) == 2
    assert "set `firmware:`" in capsys.readouterr().err and not out.exists()
    (tmp_path / "bad.yaml").write_text(text.replace("firmware: null", "firmware: 4.10"))
    with pytest.raises(EsmError, match=r'firmware: write the version as a string, e.g. firmware: "4.1"'):
        load_profile(tmp_path / "bad.yaml")
    # the sim vehicle reports 0.1.0: a profile naming its roll_P per version, pinned to 0.2 or to 0.1
    sim = write_profile(tmp_path / "sim", shared_vehicle.port).read_text()
    one = "  - {gene: roll_P, param: PID_RLL_P, min: 0, max: 1145.92, scale: 1, offset: 0, unit: 'PWM/rad'}\n"
    assert one in sim
    per_version = ("  - {gene: roll_P, unit: 'PWM/rad', versions: {'0.0': {param: PID_RLL_P, min: 0, max: 1145.92, "
                   "scale: 1, offset: 0}, '0.2': {param: PID_RLL_X, min: 0, max: 1145.92, scale: 1, offset: 0}}}\n")
    for pinned, ok in (("0.2", False), ("0.1", True)):
        path = tmp_path / f"sim{pinned}.yaml"
        path.write_text(sim.replace(one, per_version) + f'firmware: "{pinned}"\n')
        rig = MavlinkRig.from_profile(load_yaml(path))
        assert rig.gain_space.names[0] == ("PID_RLL_X" if pinned == "0.2" else "PID_RLL_P")
        rig.set_run_context(RunContext(tmp_path / f"run{pinned}"))
        try:
            if ok:
                rig.connect(1, np.array([0]), flies=False)
                assert rig.gain_space.names[0] == "PID_RLL_P" and rig.tunables[0][0] == "PID_RLL_P"
            else:
                with pytest.raises(RigError, match=r"runs firmware 0\.1\.0, the profile's gain space is named for "
                                                   r"firmware 0\.2: PID_RLL_P where the profile says PID_RLL_X"):
                    rig.connect(1, np.array([0]), flies=False)
        finally:
            rig.close()
        assert (tmp_path / f"run{pinned}" / ORIGINALS).is_file() == ok  # refused before anything was read


def test_profile_errors_are_located(tmp_path: Path) -> None:
    bad = write_profile(tmp_path, 5760, termination="explode", telemetry_rat="{}")
    with pytest.raises(EsmError) as err:
        load_profile(bad)
    text = str(err.value)
    assert f"{bad}:" in text and "termination" in text and "unknown key 'telemetry_rat'" in text


def _rig(profile: Path) -> MavlinkRig:
    return MavlinkRig.from_profile(load_yaml(profile))


def test_profile_keys_change_what_the_rig_does(shared_vehicle: Vehicle, run_dir: Path, tmp_path: Path) -> None:
    port = shared_vehicle.port
    # a tunable the vehicle does not have: a clear preflight error naming it
    text = write_profile(tmp_path / "a", port).read_text().replace("param: PID_YAW_D", "param: PID_YAW_DD")
    (tmp_path / "a" / "missing.yaml").write_text(text)
    rig = _rig(tmp_path / "a" / "missing.yaml")
    rig.set_run_context(RunContext(run_dir))
    with pytest.raises(RigError, match="the vehicle has no parameter PID_YAW_DD"):
        rig.connect(1, np.zeros(1))
    rig.close()
    # system_id: nobody answers as system 7
    rig = _rig(write_profile(tmp_path / "b", port, system_id="7", link="{connect_timeout: 1 s}"))
    rig.set_run_context(RunContext(run_dir))
    with pytest.raises(RigError, match="no heartbeat from system 7"):
        rig.connect(1, np.zeros(1))
    rig.close()
    # allowed_modes: the vehicle boots in STABILIZE, which this profile does not allow
    rig = _rig(write_profile(tmp_path / "c", port, allowed_modes="[GUIDED, LAND]"))
    rig.set_run_context(RunContext(tmp_path / "c" / "run"))
    rig.connect(1, np.zeros(1))
    try:
        problems = rig.preflight()
    finally:
        rig.close()
    assert any(p.startswith("mode allowed:") for p in problems) and len(problems) <= 2
    # telemetry_rates: an interval request for each, acknowledged
    log = (tmp_path / "c" / "run" / "rig.log").read_text()
    assert "message intervals: ok (ATTITUDE 250 Hz, LOCAL_POSITION_NED 250 Hz" in log


def test_termination_action_kill_vs_land(shared_vehicle: Vehicle, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from esm.control.gains import HAND_TUNED
    from esm.engine.batch import run_batch
    from esm.mission.load import load_mission

    logs = {}
    for action in ("land", "kill"):
        folder = tmp_path / action
        rig = _rig(write_profile(folder, shared_vehicle.port, termination=action))
        run_batch(load_mission(ROOT / "missions" / "acceptance.yaml"), rig, 1, gains=np.array(HAND_TUNED)[None],
                  seeds=[3], context=RunContext(folder / "run"))
        logs[action] = (folder / "run" / "rig.log").read_text()
    assert "Mode LAND" in logs["land"] and "forced" not in logs["land"]
    assert "termination: forced disarm (kill)" in logs["kill"] and "Disarming motors (forced)" in logs["kill"]


def test_rig_check_table_and_exit_codes(shared_vehicle: Vehicle, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    good = write_profile(tmp_path, shared_vehicle.port)
    assert main(["rig", "check", str(good), "--out", str(tmp_path / "check")]) == 0
    out = capsys.readouterr().out
    for row in ("heartbeat", "autopilot version", "message intervals", "estimator ready", "battery",
                "tunables readable", "mode allowed", "disarmed on the floor"):
        assert row in out
    assert "FAIL" not in out and (tmp_path / "check" / ORIGINALS).is_file()
    nobody = write_profile(tmp_path / "x", 1, link="{connect_timeout: 0.5 s}")  # nothing listens on port 1
    assert main(["rig", "check", str(nobody), "--out", str(tmp_path / "x" / "run")]) == 3
    assert "cannot connect" in capsys.readouterr().err
    bad = write_profile(tmp_path / "y", shared_vehicle.port, clock="sundial")
    assert main(["rig", "check", str(bad)]) == 2
    assert "clock" in capsys.readouterr().err


def test_rig_check_over_a_serial_line(shared_vehicle: Vehicle, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    # a real serial device (a pseudo-terminal, opened by pymavlink through pyserial at 115200 baud),
    # its other end relayed byte for byte to the sim vehicle's TCP port: a telemetry radio's path
    import pty
    import select
    import socket
    import threading
    import tty

    master, slave = pty.openpty()
    tty.setraw(slave)
    device = os.ttyname(slave)
    sock = socket.create_connection(("127.0.0.1", shared_vehicle.port))
    stop = threading.Event()

    def relay() -> None:
        while not stop.is_set():
            ready, _, _ = select.select([master, sock], [], [], 0.05)
            for fd in ready:
                try:
                    if fd is sock:
                        data = sock.recv(65536)
                        os.write(master, data)
                    else:
                        sock.sendall(os.read(master, 65536))
                except OSError:
                    return

    thread = threading.Thread(target=relay, daemon=True)
    thread.start()
    try:
        profile = write_profile(tmp_path, shared_vehicle.port)
        profile.write_text(profile.read_text().replace(f"tcp:127.0.0.1:{shared_vehicle.port}", f"{device},115200"))
        assert main(["rig", "check", str(profile), "--out", str(tmp_path / "check")]) == 0
        out = capsys.readouterr().out
        assert "FAIL" not in out and f"{device},115200" in out
    finally:
        stop.set()
        thread.join(timeout=5)
        sock.close()
        os.close(master)
        os.close(slave)
    for text, words in (("carrier-pigeon", "expected tcp:HOST:PORT"), ("tcp:127.0.0.1", "expected tcp:HOST:PORT")):
        bad = write_profile(tmp_path / text.replace(":", "_"), 1, connection=text)
        assert main(["rig", "check", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert words in err and "connection" in err and "\n" not in err and err.startswith(str(bad))


def test_rig_restore_writes_the_saved_originals_back(shared_vehicle: Vehicle, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    profile = write_profile(tmp_path, shared_vehicle.port)
    (folder / "rig.yaml").write_text(profile.read_text())
    originals = {"PID_RLL_P": 481.25, "PID_H_I": 222.5}
    (folder / ORIGINALS).write_text(json.dumps({"params": originals}))
    assert main(["rig", "restore", str(folder)]) == 0
    assert "restored 2 parameters" in capsys.readouterr().out
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{shared_vehicle.port}", source_system=251, retries=0)
    assert c.wait_heartbeat(timeout=10) is not None
    for name, value in originals.items():
        c.mav.param_request_read_send(1, 1, name.encode(), -1)
        m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert m is not None and m.param_id == name and m.param_value == pytest.approx(value)
    from esm.control.gains import HAND_TUNED

    c.mav.param_set_send(1, 1, b"PID_RLL_P", HAND_TUNED[0], 9)  # leave the shared vehicle as it was
    c.mav.param_set_send(1, 1, b"PID_H_I", HAND_TUNED[10], 9)
    c.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
    c.close()
    assert main(["rig", "restore", str(tmp_path)]) == 2  # not a run folder with originals


def test_rig_commands_find_profiles_as_missions_do(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`esm rig check NAME` / `esm sim-vehicle --rig NAME` outside the checkout: the name is found
    like a mission's rig (./rigs first, then the shipped profiles); the default
    `sim-hexacopter` and a `rigs/NAME.yaml` that is not a file here resolve the same way."""
    from esm.errors import EsmError
    from esm.rigs.mavlink.cli import resolve_profile
    from esm.rigs.profiles import shipped_dir

    monkeypatch.chdir(tmp_path)
    shipped = shipped_dir()
    assert shipped is not None
    assert resolve_profile("mavlink-sim") == shipped / "mavlink-sim.yaml"
    assert resolve_profile("rigs/sim-hexacopter.yaml") == shipped / "sim-hexacopter.yaml"
    (tmp_path / "rigs").mkdir()
    mine = tmp_path / "rigs" / "mavlink-sim.yaml"
    mine.write_text((shipped / "mavlink-sim.yaml").read_text())
    assert resolve_profile("mavlink-sim").resolve() == mine.resolve()  # the local one wins
    with pytest.raises(EsmError, match="rig profile 'nosuch' not found"):
        resolve_profile("nosuch")
