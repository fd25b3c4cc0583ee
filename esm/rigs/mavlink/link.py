"""The ground-station end of the link: one pymavlink `mavutil` connection to one vehicle.

`VehicleLink` keeps what the vehicle's autopilot last said (only messages from the profile's
system and component id: a gimbal or companion computer on the same system is ignored, as its
clock and heartbeat are not the autopilot's) (telemetry by message type with its wall-clock
arrival, the vehicle's clock from `time_boot_ms`, mode and armed state from HEARTBEAT, every
STATUSTEXT), sends the GCS heartbeat (1 Hz of wall time, and at least once per second of vehicle
time so that a sped-up vehicle's GCS failsafe does not fire), and offers the blocking exchanges
the rig needs: a COMMAND_LONG and its COMMAND_ACK, a PARAM_SET confirmed by its PARAM_VALUE echo,
a parameter read. A TCP connection that the vehicle closed (it restarted) is re-opened, at most
once a second; a vehicle whose `time_boot_ms` goes backwards has rebooted (`reboots` counts it).

`pump(timeout_s)` reads everything that has arrived (waiting up to `timeout_s` for the first
byte) and applies it; every blocking call pumps, so telemetry is never left unread.
`pump_until(t_ms, timeout_s)` is the vehicle clock's read: messages are applied strictly in the
order they came, up to and including the first ATTITUDE stamped `t_ms` or later, and what came
after it waits in the inbox for the next tick. So a tick sees the telemetry of its own vehicle
time however far ahead the vehicle has run (`newest_ms` says how far: the lag), and a flight's
records do not depend on how the host happened to split the stream into reads. Times are
`time.perf_counter()` seconds unless named `*_ms` (vehicle milliseconds).
"""

from __future__ import annotations

import contextlib
import functools
import select
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from esm.errors import RigError
from esm.rigs.mavlink.codec import speed_up
from esm.rigs.mavlink.wire import FORCE_MAGIC, POSITION_YAW_MASK, CopterMode, mav, mavutil


def _command_long(m: Any, *, sysid: int, compid: int, command: int, confirmation: int,
                  params: list[float]) -> None:
    m.command_long_send(sysid, compid, command, confirmation, *params)


class _Buffer:
    """pymavlink's `MAVLink.send` writes here; `VehicleLink.flush` sends it in one write."""

    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


class VehicleLink:
    """One vehicle over one connection (module docstring)."""

    def __init__(self, connection: str, *, sysid: int, compid: int, gcs_sysid: int, gcs_compid: int,
                 signing_key: bytes | None, log: Callable[[str], None], rig_name: str = "mavlink"):
        self.connection = connection
        self.sysid, self.compid = sysid, compid
        self.gcs_sysid, self.gcs_compid = gcs_sysid, gcs_compid
        self._key = signing_key
        self.log = log
        self.rig_name = rig_name
        self.conn: Any = None
        self._dead = True
        self._next_open = 0.0
        self.last: dict[str, Any] = {}
        self.arrival: dict[str, float] = {}
        self.vehicle_ms = -1  # the vehicle's clock: the latest time_boot_ms applied
        self.attitude_ms = -1  # time_boot_ms of the latest ATTITUDE applied
        self.newest_ms = -1  # the latest time_boot_ms received (applied or waiting in the inbox)
        self._inbox: deque[Any] = deque()  # received, not applied yet (`pump_until`)
        self.permit_ms = -1.0  # lockstep: the latest time_boot_ms granted (`permit`)
        self.heartbeat_at = -1e9
        self.heartbeat_ms = -1  # the vehicle's clock (vehicle_ms) when its latest heartbeat came
        self.mode: CopterMode | int | None = None
        self.armed = False
        self.reboots = 0
        self.opens = 0
        self.acks: dict[int, int] = {}
        self.param_values: dict[str, float] = {}
        self.statustexts: list[tuple[float, int, str]] = []
        self.version: int | None = None
        self.named: dict[str, float] = {}
        self._hb_wall = 0.0
        self._hb_vehicle_ms = -10**9
        self.received = 0  # messages read from the vehicle (every kind), and sent to it
        self.sent = 0
        self._asked: dict[int, float] = {}  # command -> what it asked for (mode / armed), for its ACK
        self._out = _Buffer()
        #: components of the vehicle's system heard besides the autopilot's (`compid`): ignored
        self.other_components: set[int] = set()
        self.unsigned_rejected = 0  # unsigned frames dropped because we sign (`signing_problem`)
        #: called after every read (`pump`): the vision forwarder sends what its camera has seen
        self.on_pump: Callable[[], None] | None = None

    # ------------------------------------------------------------------ connection
    def open(self, timeout_s: float) -> None:
        """Connect and wait for the vehicle's heartbeat; RigError when none comes."""
        deadline = time.perf_counter() + timeout_s
        while True:
            self._try_open()
            if not self._dead:
                self.pump(0.05)
                if self.heartbeat_at > 0:
                    return
                problem = self.signing_problem() if self._key is not None else None
                if problem is not None:  # at once: every message fails the check, waiting changes nothing
                    raise RigError(problem, rig=self.rig_name, hint="the profile's signing_key_file must hold "
                                   "the key the vehicle was set up with")
            if time.perf_counter() > deadline:
                what = "no heartbeat" if not self._dead else "cannot connect"
                others = ", ".join(str(c) for c in sorted(self.other_components))
                raise RigError(f"{what} from system {self.sysid} component {self.compid} on {self.connection} "
                               f"within {timeout_s:g} s", rig=self.rig_name,
                               hint=f"system {self.sysid} talks from component {others}: set the profile's "
                                    "component_id to the autopilot's" if others else
                               "is the vehicle (or esm sim-vehicle) running there?")
            time.sleep(0.05)

    def _try_open(self) -> None:
        now = time.perf_counter()
        if not self._dead or now < self._next_open:
            return
        self._next_open = now + 1.0
        self._close_conn()
        try:
            conn = mavutil.mavlink_connection(self.connection, source_system=self.gcs_sysid,
                                              source_component=self.gcs_compid, retries=0, robust_parsing=True)
        except (OSError, ValueError):
            return
        except ImportError as exc:  # pymavlink opens a serial device through pyserial
            raise RigError(f"cannot open {self.connection}: {exc}", rig=self.rig_name,
                           hint="serial connections need pyserial (pip install pyserial)") from None
        conn.handle_eof = self._on_eof  # mavtcp would print and try to reconnect in place
        conn.handle_disconnect = self._on_eof
        if self._key is not None:
            conn.setup_signing(self._key, sign_outgoing=True, allow_unsigned_callback=None)
        conn.mav.file = self._out  # messages are packed (numbered, signed) into one write per flush
        speed_up(conn.mav)  # the tick's messages through the faster codec (esm.rigs.mavlink.codec)
        self.conn = conn
        self._dead = False
        self.unsigned_rejected = 0  # counted per connection, as pymavlink's signing counters
        self.opens += 1
        self.permit_ms = -1.0  # a vehicle withdraws what an earlier connection granted and it has not run
        self._hb_wall = 0.0
        self._gcs_heartbeat(force=True)
        # the vehicle's clock at once (a paused lockstep vehicle streams nothing): reveals a reboot
        self.send(lambda m: m.command_long_send(self.sysid, self.compid, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                                float(mav.MAVLINK_MSG_ID_ATTITUDE), 0, 0, 0, 0, 0, 0))

    def signing_problem(self) -> str | None:
        """What pymavlink's signing counters of this connection say is wrong, if anything: the
        vehicle signs and we have no key; its signatures fail our key; it does not sign and we
        reject its unsigned messages (None while any signed message has passed the check)."""
        if self.conn is None:
            return None
        sig = self.conn.mav.signing
        if self._key is None:
            return ("the vehicle signs its messages (MAVLink 2 signing) and does not answer unsigned ones: "
                    "set signing_key_file in the profile to its key") if sig.sig_count else None
        if sig.goodsig_count:
            return None
        if sig.badsig_count:
            return (f"wrong signing key: {sig.badsig_count} signed messages from the vehicle failed the check with "
                    "the key of signing_key_file (or the vehicle's signing clock is over a minute behind ours)")
        if self.unsigned_rejected:
            return (f"the vehicle does not sign its messages ({self.unsigned_rejected} unsigned ones rejected): "
                    "set up signing on it, or remove signing_key_file from the profile")
        return None

    def _on_eof(self) -> None:
        self._dead = True

    def _close_conn(self) -> None:
        if self.conn is not None:
            with contextlib.suppress(OSError):
                self.conn.close()
        self.conn = None

    def close(self) -> None:
        self._close_conn()
        self._dead = True

    @property
    def connected(self) -> bool:
        return not self._dead

    # ------------------------------------------------------------------ reading
    def pump(self, timeout_s: float = 0.0) -> int:
        """Read every message that has arrived (waiting up to `timeout_s` for data) and apply it,
        with whatever waited in the inbox first; return how many were read."""
        n = self._receive(timeout_s)
        inbox = self._inbox
        while inbox:
            self._handle(inbox.popleft())
        self._after_read()
        return n

    def pump_until(self, t_ms: float, timeout_s: float) -> bool:
        """Apply messages in arrival order up to and including the first ATTITUDE stamped `t_ms`
        or later, reading the socket while none is in (at most `timeout_s` of wall time); the rest
        stays in the inbox. When an ATTITUDE that late is already applied (the vehicle streams it
        slower than the ticks come), only what waits up to the first message stamped later than
        `t_ms` is applied. True when the tick's ATTITUDE is in; False after `timeout_s`, or at once
        when the vehicle's clock went back (it rebooted)."""
        inbox, deadline, reboots = self._inbox, time.perf_counter() + timeout_s, self.reboots
        if self.attitude_ms >= t_ms:
            while inbox and getattr(inbox[0], "time_boot_ms", -1) <= t_ms:
                self._handle(inbox.popleft())
            self._after_read()
            return True
        while True:
            while inbox:
                msg = inbox.popleft()
                self._handle(msg)
                if (self.attitude_ms >= t_ms and msg.get_type() == "ATTITUDE") or self.reboots != reboots:
                    self._after_read()
                    return self.reboots == reboots
            left = deadline - time.perf_counter()
            if left <= 0 or self._dead:
                self._receive(0.0)
                if not inbox:
                    self._after_read()
                    return False
            else:
                self._receive(left)

    def _receive(self, timeout_s: float) -> int:
        """Read what has arrived (waiting up to `timeout_s` for the first byte) into the inbox."""
        if self._dead:
            self._try_open()
            if self._dead:
                if timeout_s > 0:
                    time.sleep(timeout_s)
                return 0
        if timeout_s > 0:
            try:
                if not select.select([self.conn.fd], [], [], timeout_s)[0]:
                    return 0
            except (OSError, ValueError):
                self._dead = True
                return 0
        n = 0
        for _ in range(64):  # bounded: a vehicle that talks faster than we read cannot hold us here
            try:
                data = self.conn.recv(65536)
            except OSError:
                self._dead = True
                break
            if not data:
                break
            for msg in self.conn.mav.parse_buffer(data) or ():
                n += 1
                if msg.get_type() == "BAD_DATA":
                    self._bad_data(msg)
                elif msg.get_srcSystem() == self.sysid:
                    if msg.get_srcComponent() != self.compid:  # a gimbal, a companion: not the autopilot
                        self._other_component(msg.get_srcComponent())
                        continue
                    t_ms = getattr(msg, "time_boot_ms", None)
                    if t_ms is not None:
                        self.newest_ms = t_ms if t_ms + 1000 < self.newest_ms else max(self.newest_ms, t_ms)
                    self._inbox.append(msg)
            if len(data) < 65536:
                break
        self.received += n
        return n

    def _bad_data(self, msg: Any) -> None:
        """Count the unsigned MAVLink 2 frames our key rejected (pymavlink counts only signed ones)."""
        data = msg.data
        if msg.reason == "Invalid signature" and len(data) > 2 and data[0] == 0xFD and not data[2] & 1:
            self.unsigned_rejected += 1

    def _other_component(self, compid: int) -> None:
        if compid not in self.other_components:
            self.other_components.add(compid)
            self.log(f"ignoring messages from component {compid} of system {self.sysid} (the autopilot is "
                     f"component {self.compid})")

    def _after_read(self) -> None:
        self._gcs_heartbeat()
        if self.on_pump is not None:
            self.on_pump()

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        now = time.perf_counter()
        self.last[kind] = msg
        self.arrival[kind] = now
        t_ms = getattr(msg, "time_boot_ms", None)
        if t_ms is not None:
            if self.vehicle_ms >= 0 and t_ms + 1000 < self.vehicle_ms:
                self.reboots += 1
                self.log(f"vehicle clock went back from {self.vehicle_ms} ms to {t_ms} ms: the vehicle rebooted")
                self.vehicle_ms = t_ms
                self._hb_vehicle_ms = -10**9
                self.heartbeat_ms = -1
                self.permit_ms = -1.0
            self.vehicle_ms = max(self.vehicle_ms, t_ms)
            if kind == "ATTITUDE":
                self.attitude_ms = t_ms
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() != self.compid:
                return
            self.heartbeat_at = now
            self.heartbeat_ms = self.vehicle_ms
            try:
                self.mode = CopterMode(msg.custom_mode)
            except ValueError:
                self.mode = int(msg.custom_mode)
            self.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
            asked = self._asked.pop(msg.command, None)
            if asked is not None and msg.result == mav.MAV_RESULT_ACCEPTED:  # done, before the next heartbeat
                if msg.command == mav.MAV_CMD_DO_SET_MODE:
                    try:
                        self.mode = CopterMode(int(asked))
                    except ValueError:
                        self.mode = int(asked)
                else:
                    self.armed = asked >= 0.5
        elif kind == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            self.param_values[name.split("\x00", 1)[0]] = float(msg.param_value)
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.statustexts.append((now, int(msg.severity), text))
            self.log(f"STATUSTEXT [{msg.severity}] {text}")
        elif kind == "AUTOPILOT_VERSION":
            self.version = int(msg.flight_sw_version)
        elif kind == "NAMED_VALUE_FLOAT":
            name = msg.name if isinstance(msg.name, str) else msg.name.decode(errors="replace")
            self.named[name.split("\x00", 1)[0]] = float(msg.value)

    def age_s(self, kind: str) -> float:
        """Wall seconds since `kind` last arrived (inf if never)."""
        t = self.arrival.get(kind)
        return float("inf") if t is None else time.perf_counter() - t

    # ------------------------------------------------------------------ writing
    def send(self, build: Callable[[Any], Any], *, flush: bool = True) -> None:
        """`build(conn.mav)` queues one message (e.g. `lambda m: m.heartbeat_send(...)`); written at
        once unless `flush=False` (then with the next flush: one write per tick)."""
        if self._dead:
            return
        build(self.conn.mav)
        self.sent += 1
        if flush:
            self.flush()

    def send_fields(self, cls: Any, *fields: Any, flush: bool = True) -> None:
        """Queue one message of pymavlink class `cls` from its fields (the constructor's order)
        through the codec's `send_fields`, which builds no message object; written at once unless
        `flush=False`."""
        if self._dead:
            return
        self.conn.mav.send_fields(cls, *fields)
        self.sent += 1
        if flush:
            self.flush()

    def flush(self) -> None:
        if self._dead or not self._out.data:
            self._out.data.clear()
            return
        data = bytes(self._out.data)
        self._out.data.clear()
        try:
            self.conn.write(data)
        except OSError:
            self._dead = True

    def _gcs_heartbeat(self, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - self._hb_wall >= 1.0 or self.vehicle_ms - self._hb_vehicle_ms >= 1000:
            self._hb_wall, self._hb_vehicle_ms = now, self.vehicle_ms
            self.send(lambda m: m.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                 mav.MAV_STATE_ACTIVE))

    def command(self, command: int, *params: float, timeout_s: float = 1.0, retries: int = 2) -> int | None:
        """COMMAND_LONG and wait for its COMMAND_ACK; the MAV_RESULT, or None when none came."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            self.acks.pop(command, None)
            self.send(functools.partial(_command_long, sysid=self.sysid, compid=self.compid, command=command,
                                        confirmation=attempt, params=p))
            deadline = time.perf_counter() + timeout_s
            while time.perf_counter() < deadline:
                self.pump(min(0.01, timeout_s))
                if command in self.acks:
                    return self.acks.pop(command)
        return None

    def command_nowait(self, command: int, *params: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.acks.pop(command, None)
        if command == mav.MAV_CMD_DO_SET_MODE:
            self._asked[command] = p[1]
        elif command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            self._asked[command] = p[0]
        self.send(lambda m: m.command_long_send(self.sysid, self.compid, command, 0, *p))

    def permit(self, time_boot_ms: float) -> None:
        """Lockstep: let a `esm sim-vehicle --lockstep` run up to `time_boot_ms` (SYSTEM_TIME with
        no Unix time, which ArduPilot ignores); `permit_ms` keeps the latest grant."""
        self.permit_ms = max(self.permit_ms, float(time_boot_ms))
        self.send_fields(mav.MAVLink_system_time_message, 0, round(time_boot_ms))

    def set_mode(self, mode: CopterMode, *, wait: bool = False) -> int | None:
        args = (mav.MAV_CMD_DO_SET_MODE, float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mode))
        if wait:
            return self.command(*args)
        self.command_nowait(*args)
        return None

    def arm(self, *, force: bool = False, wait: bool = False) -> int | None:
        args = (mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, float(FORCE_MAGIC) if force else 0.0)
        if wait:
            return self.command(*args)
        self.command_nowait(*args)
        return None

    def disarm(self, *, force: bool = False, wait: bool = False) -> int | None:
        args = (mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, float(FORCE_MAGIC) if force else 0.0)
        if wait:
            return self.command(*args)
        self.command_nowait(*args)
        return None

    def position_target(self, x_m: float, y_m: float, z_m: float, yaw_rad: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (position and yaw) stamped with the vehicle's clock."""
        self.send_fields(mav.MAVLink_set_position_target_local_ned_message, max(self.vehicle_ms, 0), self.sysid,
                         self.compid, mav.MAV_FRAME_LOCAL_NED, POSITION_YAW_MASK, x_m, y_m, z_m, 0, 0, 0, 0, 0, 0,
                         yaw_rad, 0, flush=False)

    # ------------------------------------------------------------------ parameters
    def param_read(self, name: str, timeout_s: float, retries: int) -> float | None:
        for _ in range(retries + 1):
            self.param_values.pop(name, None)
            self.send(lambda m: m.param_request_read_send(self.sysid, self.compid, name.encode(), -1))
            deadline = time.perf_counter() + timeout_s
            while time.perf_counter() < deadline:
                self.pump(0.01)
                if name in self.param_values:
                    return self.param_values[name]
        return None

    def param_set(self, name: str, value: float, timeout_s: float, retries: int) -> float | None:
        """PARAM_SET until the PARAM_VALUE echo carries `value` (as float32); the echoed value, or
        None when no matching echo came after `retries` retries."""
        want = float(np.float32(value))
        for _ in range(retries + 1):
            self.param_values.pop(name, None)
            self.send(lambda m: m.param_set_send(self.sysid, self.compid, name.encode(), want,
                                                 mav.MAV_PARAM_TYPE_REAL32))
            deadline = time.perf_counter() + timeout_s
            while time.perf_counter() < deadline:
                self.pump(0.01)
                got = self.param_values.get(name)
                if got is not None and float(np.float32(got)) == want:
                    return got
        return None

    def request_heartbeat(self, timeout_s: float) -> bool:
        """A HEARTBEAT now (mode and armed state as they are), asked for with MAV_CMD_REQUEST_MESSAGE."""
        self.last.pop("HEARTBEAT", None)
        self.command(mav.MAV_CMD_REQUEST_MESSAGE, float(mav.MAVLINK_MSG_ID_HEARTBEAT), timeout_s=timeout_s)
        deadline = time.perf_counter() + timeout_s
        while "HEARTBEAT" not in self.last and time.perf_counter() < deadline:
            self.pump(0.01)
        return "HEARTBEAT" in self.last

    def request_time(self, timeout_s: float) -> int:
        """The vehicle's time_boot_ms now (an ATTITUDE asked for with MAV_CMD_REQUEST_MESSAGE)."""
        self.last.pop("ATTITUDE", None)
        self.command(mav.MAV_CMD_REQUEST_MESSAGE, float(mav.MAVLINK_MSG_ID_ATTITUDE), timeout_s=timeout_s)
        deadline = time.perf_counter() + timeout_s
        while "ATTITUDE" not in self.last and time.perf_counter() < deadline:
            self.pump(0.01)
        return self.vehicle_ms

    def request_version(self, timeout_s: float) -> int | None:
        self.version = None
        res = self.command(mav.MAV_CMD_REQUEST_MESSAGE, float(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
                           timeout_s=timeout_s)
        deadline = time.perf_counter() + timeout_s
        while self.version is None and time.perf_counter() < deadline:
            self.pump(0.01)
        if self.version is None and res != mav.MAV_RESULT_ACCEPTED:
            self.command(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0, timeout_s=timeout_s)
            deadline = time.perf_counter() + timeout_s
            while self.version is None and time.perf_counter() < deadline:
                self.pump(0.01)
        return self.version
