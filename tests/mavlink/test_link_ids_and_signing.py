"""Who the link listens to and talks as, over real sockets: only the autopilot's component of the
vehicle's system (a gimbal on the same system id is ignored), the profile keys component_id,
gcs_system_id, gcs_component_id, params.timeout and params.retries each changed and seen on the
wire, and signing mismatches reported as what they are (no key for a signing vehicle, a wrong
key, a key for a vehicle that does not sign)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from esm.errors import RigError
from esm.mission.yamlsrc import load_yaml
from esm.rigs.base import RunContext
from esm.rigs.mavlink.link import VehicleLink
from esm.rigs.mavlink.rig import MavlinkRig
from esm.rigs.mavlink.wire import mav
from tests.mavlink.conftest import Vehicle, write_profile

FAST_LINK = "{heartbeat_timeout: 3 s, telemetry_timeout: 0.25 s, connect_timeout: 3 s}"


class _Sink:
    def __init__(self) -> None:
        self.buf = b""

    def write(self, b: bytes) -> None:
        self.buf += b


def test_a_gimbal_on_the_vehicles_system_is_not_the_autopilot() -> None:
    """A vehicle (system 1) whose gimbal (component 154) streams its own HEARTBEAT (armed flag set),
    a clock 49 s behind the autopilot's, a PARAM_VALUE and a COMMAND_ACK: the link keeps the
    autopilot's state only (before: 40 false reboots in 0.8 s, the clock at the gimbal's, the
    gimbal's heartbeat as the vehicle's)."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    done = threading.Event()

    def vehicle() -> None:
        conn, _ = server.accept()
        ap, gimbal = mav.MAVLink(_Sink(), srcSystem=1, srcComponent=1), mav.MAVLink(_Sink(), srcSystem=1,
                                                                                     srcComponent=154)
        for k in range(40):
            ap.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 4, 4)
            ap.attitude_send(50_000 + 100 * k, 0, 0, 0, 0, 0, 0)
            gimbal.heartbeat_send(mav.MAV_TYPE_GIMBAL, mav.MAV_AUTOPILOT_INVALID, mav.MAV_MODE_FLAG_SAFETY_ARMED,
                                  0, 4)
            gimbal.attitude_send(1000 + 100 * k, 1, 1, 1, 0, 0, 0)
            gimbal.param_value_send(b"PID_RLL_P", 7.0, mav.MAV_PARAM_TYPE_REAL32, 1, 0)
            gimbal.command_ack_send(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_RESULT_DENIED, 0, 0, 255, 190)
            conn.sendall(ap.file.buf + gimbal.file.buf)
            ap.file.buf = gimbal.file.buf = b""
            time.sleep(0.01)
        done.wait(10)
        conn.close()

    thread = threading.Thread(target=vehicle, daemon=True)
    thread.start()
    lines: list[str] = []
    link = VehicleLink(f"tcp:127.0.0.1:{port}", sysid=1, compid=1, gcs_sysid=255, gcs_compid=190,
                       signing_key=None, log=lines.append, rig_name="t")
    try:
        link.open(5)
        deadline = time.perf_counter() + 10
        while link.vehicle_ms < 50_000 + 3900 and time.perf_counter() < deadline:
            link.pump(0.02)
    finally:
        done.set()
        link.close()
        thread.join(5)
        server.close()
    assert link.reboots == 0 and link.vehicle_ms == 53_900
    assert link.last["HEARTBEAT"].type == mav.MAV_TYPE_QUADROTOR and not link.armed
    assert link.last["ATTITUDE"].roll == 0 and "PID_RLL_P" not in link.param_values and not link.acks
    assert link.other_components == {154}
    assert lines == ["ignoring messages from component 154 of system 1 (the autopilot is component 1)"]


def _rig(folder: Path, port: int, **changes: str) -> MavlinkRig:
    rig = MavlinkRig.from_profile(load_yaml(write_profile(folder, port, **changes)))
    rig.set_run_context(RunContext(folder / "run"))
    return rig


@pytest.fixture(scope="module")
def ids_vehicle() -> Iterator[Vehicle]:
    v = Vehicle()
    yield v
    v.stop()


def test_component_id_names_the_autopilot(ids_vehicle: Vehicle, tmp_path: Path) -> None:
    """component_id 2 against a vehicle whose autopilot is component 1: no heartbeat from it, and
    the error names the component that did talk."""
    rig = _rig(tmp_path, ids_vehicle.port, component_id="2", link=FAST_LINK)
    try:
        with pytest.raises(RigError, match=r"no heartbeat from system 1 component 2 .* within 3 s.*"
                                           r"system 1 talks from component 1: set the profile's component_id"):
            rig.connect(1, np.array([0]))
    finally:
        rig.close()


def test_gcs_ids_are_what_the_vehicle_answers_to(ids_vehicle: Vehicle, tmp_path: Path) -> None:
    """gcs_system_id / gcs_component_id are the ids our messages carry: the vehicle's COMMAND_ACKs
    come addressed to them."""
    for sysid, compid in ((255, 190), (77, 42)):
        rig = _rig(tmp_path / str(sysid), ids_vehicle.port, gcs_system_id=str(sysid), gcs_component_id=str(compid))
        try:
            rig.connect(1, np.array([0]))
            assert rig.link is not None
            assert rig.link.command(mav.MAV_CMD_REQUEST_MESSAGE, float(mav.MAVLINK_MSG_ID_HEARTBEAT)) == 0
            ack = rig.link.last["COMMAND_ACK"]
        finally:
            rig.close()
        assert (ack.target_system, ack.target_component) == (sysid, compid)


class _CountingRelay:
    """127.0.0.1 relay to the vehicle that parses what the ground station sends and notes the wall
    time of every PARAM_SET and PARAM_REQUEST_READ per parameter name."""

    def __init__(self, target_port: int):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.target = target_port
        self.seen: dict[tuple[str, str], list[float]] = {}
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        import select

        client, _ = self.server.accept()
        upstream = socket.create_connection(("127.0.0.1", self.target))
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        while self.running:
            readable, _, _ = select.select([client, upstream], [], [], 0.05)
            for s in readable:
                data = s.recv(65536)
                if not data:
                    self.running = False
                    break
                (upstream if s is client else client).sendall(data)
                if s is client:
                    for m in parser.parse_buffer(data) or ():
                        if m.get_type() in ("PARAM_SET", "PARAM_REQUEST_READ"):
                            name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
                            self.seen.setdefault((m.get_type(), name), []).append(time.perf_counter())
        client.close()
        upstream.close()

    def stop(self) -> None:
        self.running = False
        self.thread.join(3)
        self.server.close()


@pytest.mark.parametrize(("timeout_s", "retries"), [(0.2, 1), (0.4, 3)])
def test_params_timeout_and_retries_on_the_wire(ids_vehicle: Vehicle, tmp_path: Path, timeout_s: float,
                                                retries: int) -> None:
    """A PARAM_SET the vehicle refuses (SIM_SEED 2^24: it echoes the value it kept) is sent
    retries + 1 times, each after timeout seconds without the wanted echo, then a RigError."""
    relay = _CountingRelay(ids_vehicle.port)
    rig = _rig(tmp_path, relay.port, params=f"{{timeout: {timeout_s} s, retries: {retries}}}", seed_param="null")
    try:
        rig.connect(1, np.array([0]))
        with pytest.raises(RigError, match=rf"PARAM_SET SIM_SEED = 1\.67772e\+07 not confirmed by the vehicle "
                                           rf"after {retries + 1} tries"):
            rig._set_param("SIM_SEED", float(1 << 24))
    finally:
        rig.close()
        relay.stop()
    sent = relay.seen[("PARAM_SET", "SIM_SEED")]
    assert len(sent) == retries + 1
    assert min(np.diff(sent)) >= 0.9 * timeout_s  # each retry only after `timeout` without the echo


@pytest.fixture(scope="module")
def signing_vehicle(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Vehicle]:
    key = tmp_path_factory.mktemp("key") / "sim.key"
    key.write_text("correct horse battery staple\n")
    v = Vehicle("--signing-key", str(key))
    yield v
    v.stop()


@pytest.mark.parametrize(("key", "signing", "expected"), [
    (None, True, r"the vehicle signs its messages \(MAVLink 2 signing\) and does not answer unsigned ones: set "
                 r"signing_key_file"),
    ("a wrong passphrase", True, r"wrong signing key: \d+ signed messages from the vehicle failed the check"),
    ("correct horse battery staple", False, r"the vehicle does not sign its messages \(\d+ unsigned ones "
                                            r"rejected\): set up signing on it, or remove signing_key_file"),
])
def test_signing_mismatches_say_what_they_are(signing_vehicle: Vehicle, ids_vehicle: Vehicle, tmp_path: Path,
                                              key: str | None, signing: bool, expected: str) -> None:
    """Before: no key took ~48 s of parameter reads, then "the vehicle has no parameter PID_RLL_P
    ..."; a wrong key waited connect_timeout, then "no heartbeat"."""
    changes = {"link": "{heartbeat_timeout: 3 s, telemetry_timeout: 0.25 s, connect_timeout: 30 s}"}
    if key is not None:
        (tmp_path / "vehicle.key").write_text(key + "\n")
        changes["signing_key_file"] = "vehicle.key"
    rig = _rig(tmp_path, (signing_vehicle if signing else ids_vehicle).port, **changes)
    t0 = time.perf_counter()
    try:
        with pytest.raises(RigError, match=expected):
            rig.connect(1, np.array([0]))
    finally:
        rig.close()
    assert time.perf_counter() - t0 < 30  # not the connect timeout, nor a parameter read per tunable
