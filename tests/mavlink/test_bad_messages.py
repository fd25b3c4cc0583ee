"""A ground station cannot stop `esm sim-vehicle` with one message: non-finite COMMAND_LONG
parameters (MAVLink's "unset", which MAVSDK sends for the reserved ones), a NaN setpoint, a
SIM_SEED no float32 parameter holds -- raw pymavlink messages over a real socket to a real
subprocess; each is answered (ACK, STATUSTEXT, the kept value's echo) and the vehicle flies on.
Whatever a handler raises is logged and answered, never fatal (the last test, in process)."""

from __future__ import annotations

import math
import os
import time

import numpy as np

from tests.mavlink.conftest import ROOT, Vehicle

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

M = mavutil.mavlink
NAN = math.nan


def _gcs(port: int) -> mavutil.mavfile:
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190, retries=0)
    assert c.wait_heartbeat(timeout=10) is not None
    return c


def _command(c: mavutil.mavfile, command: int, *params: float) -> int:
    """COMMAND_LONG and its COMMAND_ACK's result (the GCS heartbeat goes with it: no failsafe)."""
    c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    c.mav.command_long_send(1, 1, command, 0, *params, *([0.0] * (7 - len(params))))
    deadline = time.time() + 10
    while time.time() < deadline:
        m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if m is not None and m.command == command:
            return int(m.result)
    raise AssertionError(f"no COMMAND_ACK for {command}: the vehicle stopped answering")


def _param_set(c: mavutil.mavfile, name: str, value: float) -> tuple[float, list[str]]:
    """PARAM_SET; the echoed value and the STATUSTEXTs that came with it."""
    c.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    texts: list[str] = []
    deadline = time.time() + 10
    while time.time() < deadline:
        m = c.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=0.5)
        if m is not None and m.get_type() == "STATUSTEXT":
            texts.append(m.text)
        elif m is not None and m.param_id == name:
            return float(m.param_value), texts
    raise AssertionError(f"no PARAM_VALUE echo for {name}")


def _height(c: mavutil.mavfile, after_ms: int) -> tuple[float, int]:
    deadline = time.time() + 10
    while time.time() < deadline:
        c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m = c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.5)
        if m is not None and m.time_boot_ms > after_ms:
            return -float(m.z), int(m.time_boot_ms)
    raise AssertionError("no LOCAL_POSITION_NED")


def test_non_finite_parameters_and_setpoints_are_refused_and_the_vehicle_flies_on() -> None:
    v = Vehicle(lockstep=False, speedup=4)
    try:
        c = _gcs(v.port)
        # unset parameters where they are needed: DENIED (before: "cannot convert float NaN to integer", exit 2)
        assert _command(c, M.MAV_CMD_REQUEST_MESSAGE, NAN, NAN, NAN, NAN, NAN, NAN, NAN) == M.MAV_RESULT_DENIED
        assert _command(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, NAN, 1e5) == M.MAV_RESULT_DENIED
        assert _command(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, NAN) == M.MAV_RESULT_DENIED
        assert _command(c, M.MAV_CMD_DO_SET_MODE, 1, NAN) == M.MAV_RESULT_DENIED
        assert _command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, NAN, NAN) == M.MAV_RESULT_DENIED
        # SIM_SEED outside 0 .. 2^24 - 1, or not finite: refused, the kept value echoed (before: OverflowError)
        for bad in (1e30, -1.0, math.inf, NAN):
            kept, texts = _param_set(c, "SIM_SEED", bad)
            assert kept == 0.0, bad
            assert any("SIM_SEED" in t or "not finite" in t for t in texts), (bad, texts)
        assert _param_set(c, "SIM_SEED", 12.0)[0] == 12.0  # a good one restarts the vehicle from seed 12
        # arm as MAVSDK does, the reserved parameters NaN: the force code unset, a normal arm
        assert _command(c, M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED  # GUIDED
        assert _command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN, NAN, NAN, NAN, NAN, NAN) == M.MAV_RESULT_ACCEPTED
        assert _command(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN) == M.MAV_RESULT_DENIED
        assert _command(c, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 0.3) == M.MAV_RESULT_ACCEPTED
        h_m, t_ms = _height(c, 0)
        while h_m < 0.25:
            h_m, t_ms = _height(c, t_ms)
        # a setpoint with a NaN position is ignored (the vehicle holds 0.3 m); NaN yaw keeps the yaw
        for _ in range(20):
            c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000100111111000,
                                                     NAN, 0.0, -1.0, 0, 0, 0, 0, 0, 0, NAN, 0)
        c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000100111111000,
                                                 0.0, 0.0, -0.3, 0, 0, 0, 0, 0, 0, NAN, 0)
        for _ in range(10):  # 1 s of vehicle time at the 10 Hz default
            h_m, t_ms = _height(c, t_ms)
            assert math.isfinite(h_m) and abs(h_m - 0.3) < 0.05, h_m
        assert _command(c, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        c.close()
        assert v.proc.poll() is None  # still serving
    finally:
        v.stop()
    assert v.proc.stderr is not None
    assert "Traceback" not in v.proc.stderr.read()


def test_a_message_a_handler_raises_on_is_logged_and_answered() -> None:
    """Defence in depth: an exception in any handler costs that message only."""
    from esm.mission.yamlsrc import load_yaml
    from esm.rigs.mavlink.autopilot import SimAutopilot
    from esm.rigs.sim.profile import profile_from_source
    from esm.rigs.sim.rig import SimRig

    ap = SimAutopilot(SimRig(profile_from_source(load_yaml(ROOT / "rigs" / "sim-hexacopter.yaml"))), 3)
    lines: list[str] = []
    ap.log = lines.append

    def broken(msg: object) -> int:
        raise ZeroDivisionError("float division by zero")

    ap._command = broken  # type: ignore[method-assign]
    msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0.3)
    msg._header = M.MAVLink_header(msg.id, srcSystem=255, srcComponent=190)
    ap.handle(msg)
    ap.tick()
    assert ap.bad_messages == 1 and ap.ticks == 1
    assert lines == ["esm sim-vehicle: ignored a COMMAND_LONG from 255/190: ZeroDivisionError: float division by zero"]
    acks = [m for m in ap.outbox if getattr(m, "get_type", lambda: "")() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(M.MAV_CMD_NAV_TAKEOFF, M.MAV_RESULT_FAILED)]
    texts = [m.text for m in ap.outbox if getattr(m, "get_type", lambda: "")() == "STATUSTEXT"]
    assert any(str(t).startswith("COMMAND_LONG ignored") for t in texts), texts
    assert np.isfinite(ap.signals).all()
