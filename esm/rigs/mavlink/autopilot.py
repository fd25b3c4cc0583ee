"""The simulated testbed as an autopilot: ArduCopter's ground-station face over the sim kernel.

`SimAutopilot` owns one `esm.rigs.sim.rig.SimRig` vehicle (batch of one, stepped tick by tick on
the per-vehicle Python path: `SimRig.step`) and behaves towards a ground station the way
ArduCopter does: the sim's nested PID gains are parameters (`PARAM_NAMES`, stable names), modes
are ArduCopter's custom modes (STABILIZE at boot, GUIDED, LAND), arming needs a healthy
estimator and a landed vehicle (forced arming/disarming with param2 = 21196), NAV_TAKEOFF and
SET_POSITION_TARGET_LOCAL_NED act in GUIDED only, LAND descends and disarms on touchdown, an armed
vehicle that never takes off disarms after DISARM_DELAY, and a vehicle in the air that hears no
ground-station heartbeat for FS_GCS_TIMEOUT lands (the GCS failsafe). Telemetry streams at the
rates a GCS sets with MAV_CMD_SET_MESSAGE_INTERVAL (sim-time intervals; defaults `DEFAULT_RATES_HZ`).

What it reports comes from the sim's sensors and estimators (what the autopilot believes), not
from the truth: LOCAL_POSITION_NED from the camera/height-filter estimates, ATTITUDE from the
IMU, EKF_STATUS_REPORT loses its horizontal position flags while the camera does not see the LED
(the sim's camera-dropout fault), NAV_CONTROLLER_OUTPUT carries the position loop's attitude
setpoints, and NAMED_VALUE_FLOAT `PIDSAT` the number of PID outputs at their limit this tick
(ArduCopter has no such message; a Lua script could send one) -- at its stream's rate only when
the count changed, and at least once a second, so a ground station holding the last value sees
every tick's count with one message per change instead of one per tick. Time: `time_boot_ms` is sim time.
The local NED origin is the floor centre (the tether anchor), z = -h. Simulator parameters
(as SITL's SIM_*): SIM_SEED (setting it, disarmed, restarts the vehicle from that seed at the
start pose: noise streams, fan phase and start yaw, as the sim rig does per flight),
SIM_TETHER_LEN / SIM_TETHER_OFS (the fitted tether and its attachment below the centre, m).

Life cycle: `SimAutopilot(rig, seed)` -> per tick `tick()`; for every message received
`handle(msg)`; replies and telemetry accumulate in `outbox` (the server sends them): pymavlink
messages, and for the telemetry streamed every tick (ATTITUDE, LOCAL_POSITION_NED,
NAV_CONTROLLER_OUTPUT) `(message class, fields in its constructor's order)`, which the codec
encodes without building a message object (`esm.rigs.mavlink.codec.FastMAVLink.send_fields`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from esm.control.gains import GAIN_NAMES, HAND_TUNED
from esm.fitness.appendix_a import DEFAULT_LIMITS
from esm.rigs.base import Activity, Commands
from esm.rigs.mavlink.extnav import ExternalNav, sim_state_message
from esm.rigs.mavlink.wire import FORCE_MAGIC, CopterMode, FirmwareVersion, mav
from esm.rigs.sim import layout as L
from esm.rigs.sim.rig import SimRig
from esm.signals import INDEX, N_SIGNALS

_I = INDEX
_N, _E, _H, _VN, _VE, _VV = _I["n"], _I["e"], _I["h"], _I["vn"], _I["ve"], _I["vv"]
_ROLL, _PITCH, _YAW, _P, _Q, _R = _I["roll"], _I["pitch"], _I["yaw"], _I["p"], _I["q"], _I["r"]
_ROLL_SP, _PITCH_SP = _I["roll_sp"], _I["pitch_sp"]
_DOF_CODE = {"roll": "RLL", "pitch": "PIT", "yaw": "YAW", "h": "H", "n": "N", "e": "E"}
#: the sim's 18 gains as parameters, in genome order (esm.control.gains): PID_RLL_P ... PID_E_D
PARAM_NAMES: tuple[str, ...] = tuple(f"PID_{_DOF_CODE[g.split('_')[0]]}_{g.split('_')[1]}" for g in GAIN_NAMES)
#: what AUTOPILOT_VERSION reports (the esm package version; profiles map names per version)
VERSION = FirmwareVersion(0, 1, 0)
#: default telemetry rates [Hz of sim time] before a ground station asks for others
DEFAULT_RATES_HZ: dict[int, float] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0, mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0, mav.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0, mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 1.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0, mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 4.0,
    mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 0.0,
    mav.MAVLINK_MSG_ID_SIM_STATE: 0.0,  # the simulator's truth (SITL's message): for a rendered camera
}
_STREAMABLE = frozenset(DEFAULT_RATES_HZ)
#: SIM_SEED takes 0 .. 2^24 - 1 (integers a float32 parameter holds exactly; the rig sends seed mod 2^24)
SEED_LIMIT = 1 << 24
_EKF_GOOD = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL
             | mav.EKF_POS_VERT_ABS | mav.EKF_POS_VERT_AGL | mav.EKF_PRED_POS_HORIZ_REL)
_EKF_NO_POSITION = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_VERT | mav.EKF_POS_VERT_ABS | mav.EKF_POS_VERT_AGL
                    | mav.EKF_CONST_POS_MODE)
_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION | mav.MAV_SYS_STATUS_SENSOR_LASER_POSITION
            | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mav.MAV_SYS_STATUS_SENSOR_BATTERY
            | mav.MAV_SYS_STATUS_AHRS)
_SUPPLY_MV = 24000  # the testbed's 24 V power tether (paper: Testbed)
_ACCEPTED, _DENIED, _TEMP, _UNSUPPORTED, _FAILED = (
    mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED, mav.MAV_RESULT_TEMPORARILY_REJECTED,
    mav.MAV_RESULT_UNSUPPORTED, mav.MAV_RESULT_FAILED)


class SimAutopilot:
    """One simulated vehicle behind ArduCopter's ground-station protocol (module docstring)."""

    def __init__(self, rig: SimRig, seed: int = 0, *, sysid: int = 1, compid: int = 1,
                 gains: np.ndarray | None = None, posxy_source: int = 0):
        self.rig = rig
        self.sysid, self.compid = sysid, compid
        self.dt_s = rig.dt_s
        rig.connect(1, np.array([seed], dtype=np.int64))
        self.extnav = ExternalNav(rig)  # EK3_SRC1_POSXY = 6: VISION_POSITION_ESTIMATE is the position
        self.params: dict[str, float] = {n: float(np.float32(v)) for n, v in zip(  # float32, as on the wire
            PARAM_NAMES, HAND_TUNED if gains is None else gains, strict=True)}
        self.params.update({"SIM_SEED": float(seed % SEED_LIMIT), "SIM_TETHER_LEN": 0.22, "SIM_TETHER_OFS": 0.08,
                            "DISARM_DELAY": 10.0,
                            "FS_GCS_TIMEOUT": 5.0, "LAND_DISARM_S": 0.5, "EK3_SRC1_POSXY": float(posxy_source)})
        self._order = list(self.params)
        self._apply_params()
        self.signals = np.zeros((N_SIGNALS, 1))
        self.commands = Commands(activity=np.zeros(1, np.int8), setpoint=np.zeros((4, 1)),
                                 scoring=np.zeros(1, bool), running=np.ones(1, bool))
        self.ticks = 0
        self._t_ms = 0  # time_boot_ms of `ticks`
        self._phase0 = 0  # the tick the telemetry schedule counts from (a SIM_SEED restart resets it)
        self.mode = CopterMode.STABILIZE
        self.armed = False
        self.airborne_cmd = False  # a takeoff was accepted and the vehicle has not landed since
        # timers in ticks (integers): a difference of ticks is exact at any absolute time
        self._armed_at = 0
        self._landed_since: int | None = None
        self._last_gcs = -(1 << 40)
        self._failsafe = False
        self.outbox: list[Any] = []
        self.bad_messages = 0  # messages a handler raised on (logged, answered, ignored: `handle`)
        self.log: Callable[[str], None] = _stderr
        self._intervals = {m: self._ticks_for(hz) for m, hz in DEFAULT_RATES_HZ.items()}
        self._pidsat, self._pidsat_at = math.nan, 0  # PIDSAT as last sent, and when (ticks)
        self._refresh = self._ticks_for(1.0)
        self.rig.step(self.commands, self.signals, self.dt_s)  # sensors of the start pose

    # ------------------------------------------------------------------ time and state
    @property
    def now_s(self) -> float:
        return self.ticks * self.dt_s

    @property
    def time_boot_ms(self) -> int:
        return self._t_ms  # round(self.ticks * self.dt_s * 1000.0), set where `ticks` changes

    @property
    def link_up(self) -> bool:
        """False while the sim's link-drop fault holds (the vehicle then neither hears nor talks)."""
        return self.signals[_I["link"], 0] == 1.0

    def _ticks_for(self, hz: float) -> int:
        return 0 if hz <= 0 else max(1, round(1.0 / (hz * self.dt_s)))

    def _apply_params(self) -> None:
        gains = np.array([self.params[n] for n in PARAM_NAMES])
        self.rig.load(np.array([0]), gains[None, :])
        self.rig.configure_stage(max(self.params["SIM_TETHER_LEN"], 1e-3), max(self.params["SIM_TETHER_OFS"], 0.0),
                                 np.array(DEFAULT_LIMITS))
        self.extnav.set_source(self.params["EK3_SRC1_POSXY"])

    def _activity(self) -> Activity:
        if not self.armed:
            return Activity.IDLE
        if self.mode is CopterMode.LAND:
            return Activity.LAND
        if self.mode is CopterMode.GUIDED and self.airborne_cmd:
            return Activity.TRACK
        return Activity.ARM

    # ------------------------------------------------------------------ one tick
    def tick(self) -> None:
        """Advance the sim one control tick and queue the telemetry that is due."""
        self.commands.activity[0] = self._activity()
        self.extnav.apply(self.now_s)
        self.rig.step(self.commands, self.signals, self.dt_s)
        self.ticks += 1
        self._t_ms = round(self.ticks * self.dt_s * 1000.0)
        self._supervise()
        k = self.ticks - self._phase0
        for msg_id, every in self._intervals.items():  # ATTITUDE last: it closes the tick (lockstep)
            if every and k % every == 0 and msg_id != mav.MAVLINK_MSG_ID_ATTITUDE:
                self._stream(msg_id, periodic=True)
        every = self._intervals[mav.MAVLINK_MSG_ID_ATTITUDE]
        if every and k % every == 0:
            self._stream(mav.MAVLINK_MSG_ID_ATTITUDE, periodic=True)

    def _supervise(self) -> None:
        """Land detector, auto-disarm, GCS failsafe (ArduCopter's behaviour, simplified)."""
        now, landed = self.ticks, self.signals[_I["landed"], 0] == 1.0
        dt = self.dt_s
        if landed and self.airborne_cmd and self.mode is not CopterMode.GUIDED:
            self.airborne_cmd = False
        if landed and self.mode is CopterMode.LAND and self.armed:
            self._landed_since = now if self._landed_since is None else self._landed_since
            if (now - self._landed_since) * dt >= self.params["LAND_DISARM_S"]:
                self._disarm("Disarming: landed")
        else:
            self._landed_since = None
        if self.armed and not self.airborne_cmd and self.mode is not CopterMode.LAND \
                and (now - self._armed_at) * dt >= self.params["DISARM_DELAY"]:
            self._disarm("Disarming: no takeoff")
        timeout = self.params["FS_GCS_TIMEOUT"]
        if self.armed and not landed and timeout > 0 and (now - self._last_gcs) * dt > timeout and not self._failsafe:
            self._failsafe = True
            self.mode = CopterMode.LAND
            self.text(mav.MAV_SEVERITY_CRITICAL, "GCS Failsafe: landing")

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.airborne_cmd = False
        self._failsafe = False
        self.text(mav.MAV_SEVERITY_INFO, why)

    # ------------------------------------------------------------------ telemetry
    def new_listener(self) -> None:
        """A ground station (re)connected: values sent only on change go out at their next turn."""
        self._pidsat = math.nan

    def _stream(self, msg_id: int, periodic: bool = False) -> None:
        """Queue one `msg_id` now (`periodic`: its stream's turn; PIDSAT then goes only when its
        value changed or a second has passed since it last went)."""
        s, t = self.signals[:, 0], self._t_ms
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            self.outbox.append(self.heartbeat())
        elif msg_id == mav.MAVLINK_MSG_ID_ATTITUDE:
            self.outbox.append((mav.MAVLink_attitude_message, (t, s[_ROLL], s[_PITCH], s[_YAW], s[_P], s[_Q], s[_R])))
        elif msg_id == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self.outbox.append((mav.MAVLink_local_position_ned_message,
                                (t, s[_N], s[_E], -s[_H], s[_VN], s[_VE], -s[_VV])))
        elif msg_id == mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT:
            self.outbox.append((mav.MAVLink_nav_controller_output_message,
                                (math.degrees(s[_ROLL_SP]), math.degrees(s[_PITCH_SP]), 0, 0, 0, 0.0, 0.0, 0.0)))
        elif msg_id == mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            nsat = float(self.rig.state[L.S_NSAT, 0])  # = rig.telemetry(...)["n_saturated"][0], without the copy
            if not periodic or nsat != self._pidsat or self.ticks - self._pidsat_at >= self._refresh:
                self._pidsat, self._pidsat_at = nsat, self.ticks
                self.outbox.append(mav.MAVLink_named_value_float_message(t, b"PIDSAT", nsat))
        elif msg_id in (mav.MAVLINK_MSG_ID_SYS_STATUS, mav.MAVLINK_MSG_ID_BATTERY_STATUS):
            current_ca = round(s[_I["current"]] * 100.0)
            if msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
                self.outbox.append(mav.MAVLink_sys_status_message(
                    _SENSORS, _SENSORS, _SENSORS, 100, _SUPPLY_MV, current_ca, 100, 0, 0, 0, 0, 0, 0))
            else:
                cells = [_SUPPLY_MV] + [65535] * 9
                self.outbox.append(mav.MAVLink_battery_status_message(
                    0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_UNKNOWN, 32767, cells, current_ca,
                    -1, -1, 100))
        elif msg_id == mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            flags = _EKF_GOOD if self._position_ok() else _EKF_NO_POSITION
            self.outbox.append(mav.MAVLink_ekf_status_report_message(flags, 0.01, 0.01, 0.01, 0.0, 0.0))
        elif msg_id == mav.MAVLINK_MSG_ID_SIM_STATE:
            self.outbox.append(sim_state_message(self.rig.truth[:, 0]))
        elif msg_id == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            # ArduCopter's land detector (land_detector.cpp): "if disarmed, always landed" -- the
            # gear's contact flag may flicker on the tick a touchdown disarms
            landed = s[_I["landed"]] == 1.0 or not self.armed
            state = mav.MAV_LANDED_STATE_ON_GROUND if landed else (
                mav.MAV_LANDED_STATE_LANDING if self.mode is CopterMode.LAND else mav.MAV_LANDED_STATE_IN_AIR)
            self.outbox.append(mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, state))
        elif msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
            self.outbox.append(mav.MAVLink_autopilot_version_message(
                caps, VERSION.encode(), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0))

    def _position_ok(self) -> bool:
        """The estimator has a horizontal position: fresh vision (ExternalNav) or the sim's camera."""
        return self.extnav.healthy(self.now_s) if self.extnav.enabled else self.signals[_I["tracking"], 0] == 1.0

    def heartbeat(self) -> Any:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        if self.mode is CopterMode.GUIDED:
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        kind = mav.MAV_TYPE_HEXAROTOR if int(self.rig.params[L.P_NMOT]) == 6 else mav.MAV_TYPE_QUADROTOR
        status = mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(kind, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(self.mode), status, 3)

    def text(self, severity: int, text: str) -> None:
        self.outbox.append(mav.MAVLink_statustext_message(severity, text.encode()[:50]))

    # ------------------------------------------------------------------ messages from a GCS
    def handle(self, msg: Any) -> None:
        """Act on one message from a ground station. A message the vehicle cannot act on never stops
        it: whatever it raises is logged as one line (`log`, stderr by default), counted in
        `bad_messages`, answered with STATUSTEXT (and a COMMAND_ACK FAILED for a command), and the
        vehicle flies on."""
        try:
            self._handle(msg)
        except Exception as exc:  # one bad message is reported, never fatal
            self.bad_messages += 1
            kind = msg.get_type()
            self.log(f"esm sim-vehicle: ignored a {kind} from {msg.get_srcSystem()}/{msg.get_srcComponent()}: "
                     f"{type(exc).__name__}: {exc}")
            self.text(mav.MAV_SEVERITY_WARNING, f"{kind} ignored: {type(exc).__name__}")
            if kind == "COMMAND_LONG":
                self.outbox.append(mav.MAVLink_command_ack_message(
                    msg.command, _FAILED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target not in (None, 0, self.sysid):
            return
        if kind == "HEARTBEAT":
            if msg.type == mav.MAV_TYPE_GCS:
                self._last_gcs = self.ticks
        elif kind == "PARAM_REQUEST_LIST":
            for i in range(len(self._order)):
                self._param_value(i)
        elif kind == "PARAM_REQUEST_READ":
            name = _param_id(msg.param_id)
            if msg.param_index >= 0 and msg.param_index < len(self._order):
                self._param_value(msg.param_index)
            elif name in self.params:
                self._param_value(self._order.index(name))
        elif kind == "PARAM_SET":
            self._param_set(_param_id(msg.param_id), float(msg.param_value))
        elif kind == "COMMAND_LONG":
            result = self._command(msg)
            self.outbox.append(mav.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        elif kind == "SET_MODE":
            self._set_mode(int(msg.custom_mode))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._position_target(msg)
        elif kind == "VISION_POSITION_ESTIMATE":
            self.extnav.receive(msg, self.now_s)

    def _param_value(self, index: int) -> None:
        name = self._order[index]
        self.outbox.append(mav.MAVLink_param_value_message(
            name.encode(), self.params[name], mav.MAV_PARAM_TYPE_REAL32, len(self._order), index))

    def _param_set(self, name: str, value: float) -> None:
        """Set one parameter and echo it; a refused value (not finite, SIM_SEED outside its range
        or armed) is answered with STATUSTEXT and the current value's echo (MAVLink's parameter
        protocol: a failed write returns the value the vehicle kept)."""
        if name not in self.params:
            self.text(mav.MAV_SEVERITY_WARNING, f"Param set refused: {name}")
            return
        if not math.isfinite(value):
            self.text(mav.MAV_SEVERITY_WARNING, f"Param set refused: {name} not finite")
            self._param_value(self._order.index(name))
            return
        if name == "SIM_SEED":
            if self.armed or not 0 <= value < SEED_LIMIT:
                self.text(mav.MAV_SEVERITY_WARNING, "SIM_SEED: disarm first" if self.armed else
                          f"SIM_SEED: expected 0 to {SEED_LIMIT - 1}")
                self._param_value(self._order.index(name))
                return
            self.rig.connect(1, np.array([int(value)], dtype=np.int64))  # a fresh vehicle at the start pose
            self.commands.activity[0] = Activity.IDLE
            self.extnav.restart(self.now_s)
            self.rig.step(self.commands, self.signals, self.dt_s)
            self.mode, self.airborne_cmd = CopterMode.STABILIZE, False
            self._phase0 = self.ticks
            self._last_gcs = self.ticks
            self._pidsat = math.nan
        before, self.params[name] = self.params[name], float(np.float32(value))  # float32 on the wire
        try:
            self._apply_params()
        except ValueError as exc:  # a value the simulator cannot take (e.g. SIM_TETHER_LEN)
            self.params[name] = before
            self._apply_params()
            self.text(mav.MAV_SEVERITY_WARNING, f"Param set refused: {name}: {exc}")
        self._param_value(self._order.index(name))

    def _command(self, msg: Any) -> int:
        """One COMMAND_LONG's MAV_RESULT. A parameter that is not finite (MAVLink's "unset", which
        some ground stations send for the reserved ones) counts as unset where it is optional
        (ARM_DISARM's force code) and makes the command DENIED where it is needed (arm or
        disarm, the take-off altitude, a mode, a message id or interval), as ArduPilot's
        equality tests on them do."""
        c = msg.command
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(msg.param1):
                return _DENIED
            forced = math.isfinite(msg.param2) and round(msg.param2) == FORCE_MAGIC
            return self._arm(forced) if msg.param1 >= 0.5 else self._disarm_cmd(forced)
        if c == mav.MAV_CMD_NAV_TAKEOFF:
            if self.mode is not CopterMode.GUIDED or not self.armed or not math.isfinite(msg.param7):
                return _DENIED
            if self.airborne_cmd:
                return _FAILED  # ArduCopter: "already flying"
            s = self.signals[:, 0]
            self.commands.setpoint[:, 0] = (s[_I["n"]], s[_I["e"]], max(float(msg.param7), 0.0), s[_I["yaw"]])
            self.airborne_cmd = True
            self.text(mav.MAV_SEVERITY_INFO, f"Takeoff to {msg.param7:.2f} m")
            return _ACCEPTED
        if c == mav.MAV_CMD_NAV_LAND:
            self._set_mode(int(CopterMode.LAND))
            return _ACCEPTED
        if c == mav.MAV_CMD_DO_SET_MODE:
            return _ACCEPTED if math.isfinite(msg.param2) and self._set_mode(int(msg.param2)) else _DENIED
        if c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(msg.param1) and math.isfinite(msg.param2)):
                return _DENIED
            msg_id, interval_us = int(msg.param1), float(msg.param2)
            if msg_id not in _STREAMABLE:
                return _UNSUPPORTED
            hz = DEFAULT_RATES_HZ[msg_id] if interval_us == 0 else (0.0 if interval_us < 0 else 1e6 / interval_us)
            self._intervals[msg_id] = self._ticks_for(hz)
            return _ACCEPTED
        if c in (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            if c == mav.MAV_CMD_REQUEST_MESSAGE and not math.isfinite(msg.param1):
                return _DENIED
            msg_id = int(msg.param1) if c == mav.MAV_CMD_REQUEST_MESSAGE else mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            if msg_id not in _STREAMABLE | {mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION}:
                return _UNSUPPORTED
            self._stream(msg_id)
            return _ACCEPTED
        return _UNSUPPORTED

    def _arm(self, forced: bool) -> int:
        s = self.signals[:, 0]
        if self.armed:
            return _ACCEPTED
        if not forced:
            if self.mode not in (CopterMode.GUIDED, CopterMode.STABILIZE):
                self.text(mav.MAV_SEVERITY_CRITICAL, f"Arm: mode {self.mode.name} not armable")
                return _DENIED
            if not self._position_ok() or s[_I["landed"]] != 1.0:
                self.text(mav.MAV_SEVERITY_CRITICAL, "PreArm: EKF position not ready or not landed")
                return _DENIED
        self.armed = True
        self._armed_at = self.ticks
        self.airborne_cmd = False
        self.text(mav.MAV_SEVERITY_INFO, "Arming motors" + (" (forced)" if forced else ""))
        return _ACCEPTED

    def _disarm_cmd(self, forced: bool) -> int:
        if not self.armed:
            return _ACCEPTED
        if not forced and self.signals[_I["landed"], 0] != 1.0:
            self.text(mav.MAV_SEVERITY_CRITICAL, "Disarm refused: flying")
            return _DENIED
        self._disarm("Disarming motors" + (" (forced)" if forced else ""))
        return _ACCEPTED

    def _set_mode(self, custom_mode: int) -> bool:
        try:
            mode = CopterMode(custom_mode)
        except ValueError:
            return False
        if mode not in (CopterMode.STABILIZE, CopterMode.GUIDED, CopterMode.LAND):
            self.text(mav.MAV_SEVERITY_WARNING, f"Mode {mode.name} not available in the sim")
            return False
        if mode is not self.mode:
            if mode is CopterMode.GUIDED and self.airborne_cmd is False and self.signals[_I["landed"], 0] != 1.0:
                self.airborne_cmd = True  # GUIDED entered in the air holds the current position
                s = self.signals[:, 0]
                self.commands.setpoint[:, 0] = (s[_I["n"]], s[_I["e"]], s[_I["h"]], s[_I["yaw"]])
            self.mode = mode
            self.text(mav.MAV_SEVERITY_INFO, f"Mode {mode.name}")
        return True

    def _position_target(self, msg: Any) -> None:
        if self.mode is not CopterMode.GUIDED or not self.airborne_cmd:
            return
        if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            return
        sp = self.commands.setpoint[:, 0]
        mask = int(msg.type_mask)
        if not mask & 0b111:  # position used; one not finite: the target is ignored (ArduCopter's sanity check)
            if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z)):
                return
            sp[0], sp[1], sp[2] = msg.x, msg.y, -msg.z
        if not mask & (1 << 10) and math.isfinite(msg.yaw):  # yaw used (not finite: keep the current one)
            sp[3] = math.remainder(msg.yaw, 2.0 * math.pi)


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _param_id(raw: Any) -> str:
    text = raw.decode(errors="replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\x00", 1)[0]
