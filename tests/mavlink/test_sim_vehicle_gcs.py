"""`esm sim-vehicle` seen by ground stations that are not esm: pymavlink's own `mavutil` (as a GCS
script would use it) and, where installed, MAVSDK-Python. Real sockets, a real subprocess."""

from __future__ import annotations

import importlib.util
import os
import time
from pathlib import Path

import pytest

from esm.control.gains import HAND_TUNED
from tests.mavlink.conftest import Vehicle

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

M = mavutil.mavlink


def _gcs(port: int, key: bytes | None = None) -> mavutil.mavfile:
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190, retries=0)
    if key is not None:
        c.setup_signing(key, sign_outgoing=True)
    assert c.wait_heartbeat(timeout=10) is not None
    return c


def _beat(c: mavutil.mavfile) -> None:
    c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def _ack(c: mavutil.mavfile, command: int, timeout_s: float = 5.0) -> int:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if m is not None and m.command == command:
            return int(m.result)
    raise AssertionError(f"no COMMAND_ACK for {command}")


def _param(c: mavutil.mavfile, name: str, timeout_s: float = 3.0) -> float | None:
    c.mav.param_request_read_send(1, 1, name.encode(), -1)
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is not None and m.param_id == name:
            return float(m.param_value)
    return None


def test_pymavlink_gcs_param_list_arm_takeoff_and_guided_goto() -> None:
    v = Vehicle(lockstep=False, speedup=10)
    try:
        c = _gcs(v.port)
        c.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                0, 0, 0, 0, 0, 0)
        ver = c.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=5)
        assert ver is not None and ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        # parameter protocol: the whole list, indexed, then a set echoed by PARAM_VALUE
        c.mav.param_request_list_send(1, 1)
        seen: dict[str, float] = {}
        count = None
        while count is None or len(seen) < count:
            m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
            assert m is not None, f"param list stopped after {len(seen)}"
            seen[m.param_id] = m.param_value
            count = m.param_count
        assert {"PID_RLL_P", "PID_H_I", "PID_E_D", "SIM_SEED"} <= set(seen)
        c.mav.param_set_send(1, 1, b"PID_RLL_P", 555.5, M.MAV_PARAM_TYPE_REAL32)
        echo = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert echo is not None and echo.param_id == "PID_RLL_P" and echo.param_value == pytest.approx(555.5)
        # message interval: LOCAL_POSITION_NED at 50 Hz of vehicle time
        c.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                20000, 0, 0, 0, 0, 0)
        assert _ack(c, M.MAV_CMD_SET_MESSAGE_INTERVAL) == M.MAV_RESULT_ACCEPTED
        # takeoff is refused before GUIDED + armed; disarm in the air refused unless forced
        c.mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0.3)
        assert _ack(c, M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_DENIED
        c.set_mode("GUIDED")
        _beat(c)
        c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert _ack(c, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED
        c.mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0.3)
        assert _ack(c, M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        target = (0.05, -0.04, -0.30)
        deadline = time.time() + 30
        pos = None
        while time.time() < deadline:  # GUIDED goto: fly to the target and hold it
            _beat(c)
            c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000100111111000, *target,
                                                     0, 0, 0, 0, 0, 0, 0.0, 0)
            pos = c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
            if pos is not None and pos.time_boot_ms > 20_000 and abs(pos.x - target[0]) < 0.02 \
                    and abs(pos.y - target[1]) < 0.02 and abs(pos.z - target[2]) < 0.03:
                break
        else:
            raise AssertionError(f"did not reach {target}: {pos}")
        hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.custom_mode == 4 and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # GUIDED, armed
        c.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        assert _ack(c, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_DENIED  # flying
        c.mav.command_long_send(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0)
        assert _ack(c, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        deadline = time.time() + 30
        while time.time() < deadline:  # lands, then disarms by itself
            _beat(c)
            hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
                break
        else:
            raise AssertionError("did not disarm after landing")
        c.close()
    finally:
        v.stop()
    assert v.proc.stderr is not None
    assert "external navigation" not in v.proc.stderr.read()  # no vision in play: no summary of it


def test_signing_rejects_unsigned_param_set(tmp_path: Path) -> None:
    key_file = tmp_path / "sim.key"
    key_file.write_text("correct horse battery staple\n")
    from esm.rigs.mavlink.wire import read_signing_key

    key = read_signing_key(key_file)
    v = Vehicle("--signing-key", str(key_file))
    try:
        assert "signing on" in v.banner and "staple" not in v.banner
        unsigned = _gcs(v.port)  # heartbeats come signed; pymavlink accepts them unverified
        unsigned.mav.param_set_send(1, 1, b"PID_RLL_P", 1.0, M.MAV_PARAM_TYPE_REAL32)
        assert unsigned.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0) is None  # ignored
        unsigned.close()
        signed = _gcs(v.port, key)
        assert _param(signed, "PID_RLL_P") == pytest.approx(HAND_TUNED[0], rel=1e-6)  # unchanged
        signed.mav.param_set_send(1, 1, b"PID_RLL_P", 2.0, M.MAV_PARAM_TYPE_REAL32)
        echo = signed.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert echo is not None and echo.param_value == pytest.approx(2.0)
        wrong = mavutil.mavlink_connection(f"tcp:127.0.0.1:{v.port}", source_system=254, retries=0)
        wrong.setup_signing(b"\x01" * 32, sign_outgoing=True)  # a wrong key is no key
        wrong.mav.param_set_send(1, 1, b"PID_RLL_P", 3.0, M.MAV_PARAM_TYPE_REAL32)
        time.sleep(0.5)
        wrong.close()
        signed.close()
        signed = _gcs(v.port, key)
        assert _param(signed, "PID_RLL_P") == pytest.approx(2.0)
        signed.close()
    finally:
        v.stop()


@pytest.mark.skipif(importlib.util.find_spec("mavsdk") is None,
                    reason="MAVSDK-Python not installed (optional extra: pip install 'esm[gcs]')")
def test_mavsdk_finds_the_autopilot_and_reads_parameters() -> None:
    """MAVSDK 4 (the native binding) as a ground station: discovery (needs AUTOPILOT_VERSION),
    version, parameter read and write through its param plugin."""
    import asyncio

    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.info import InfoAsync
    from mavsdk.asyncio.plugins.param import ParamAsync

    v = Vehicle(lockstep=False, speedup=2)

    async def session() -> tuple[float, float, object]:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(f"tcpout://127.0.0.1:{v.port}")
            system = await sdk.first_autopilot(timeout_s=20.0)
            assert system is not None
            version = await InfoAsync(system).get_version()
            param = ParamAsync(system)
            before = await param.get_param_float("PID_RLL_P")
            await param.set_param_float("PID_RLL_P", 432.0)
            after = await param.get_param_float("PID_RLL_P")
            return before, after, version

    try:
        before, after, version = asyncio.run(asyncio.wait_for(session(), 90))
    finally:
        v.stop()
    assert before == pytest.approx(HAND_TUNED[0], rel=1e-6) and after == pytest.approx(432.0)
    assert getattr(version, "flight_sw_minor", None) == 1


def test_a_ground_station_that_reads_nothing_is_dropped_and_the_next_one_is_served(monkeypatch) -> None:
    """The vehicle writes without blocking (`SimVehicle._send`): a ground station that takes
    nothing for SEND_TIMEOUT_S loses its connection, the vehicle ticks on and serves the next."""
    import socket
    import threading

    from esm.mission.yamlsrc import load_yaml
    from esm.rigs.mavlink import vehicle as sim_vehicle
    from esm.rigs.mavlink.autopilot import SimAutopilot
    from esm.rigs.sim.profile import profile_from_source
    from esm.rigs.sim.rig import SimRig

    monkeypatch.setattr(sim_vehicle, "SEND_TIMEOUT_S", 0.3)
    rig = SimRig(profile_from_source(load_yaml(Path(__file__).parent.parent.parent / "rigs/sim-hexacopter.yaml")))
    served = sim_vehicle.SimVehicle(SimAutopilot(rig, 0), "127.0.0.1", 0, speedup=20.0)
    thread = threading.Thread(target=served.run, daemon=True)
    thread.start()
    mute = socket.socket()
    try:
        mute.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        mute.connect((served.host, served.port))
        deadline = time.time() + 30
        while served.client is None and time.time() < deadline:
            time.sleep(0.01)
        # small kernel buffers on both ends (no autotuning), so that what follows cannot fit in them
        served.client.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        ask = M.MAVLink(None, srcSystem=255, srcComponent=190)
        mute.sendall(ask.param_request_list_encode(1, 1).pack(ask) * 1000)  # ~25k PARAM_VALUE replies, unread
        while served.client is not None and time.time() < deadline:
            time.sleep(0.05)
        assert served.client is None, "the vehicle kept a ground station that reads nothing"
        ticks = served.ap.ticks
        gcs = _gcs(served.port)  # a heartbeat comes: the vehicle serves the next ground station
        gcs.close()
        while served.ap.ticks <= ticks and time.time() < deadline:  # and its clock runs on
            time.sleep(0.01)
        assert served.ap.ticks > ticks and thread.is_alive()
    finally:
        mute.close()
        served.stop()
        thread.join(5)
        served.close()
