"""The MAVLink rig's per-tick signals: telemetry -> the engine's signal rows, link and tracking
health, the tether distance and Appendix A fitness accumulated on the host (a mixin of
`esm.rigs.mavlink.rig.MavlinkRig`, which owns the state these methods read: `link`, `pacer`,
`profile`, `parts`, `table`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from esm.fitness.appendix_a import COMPONENT_NAMES, accumulate
from esm.rigs.base import Activity, Commands, RigEvent
from esm.rigs.mavlink.wire import mav
from esm.signals import INDEX

_I = INDEX
_N, _E, _H, _YAW, _ROLL, _PITCH = _I["n"], _I["e"], _I["h"], _I["yaw"], _I["roll"], _I["pitch"]
_VN, _VE, _VV, _P, _Q = _I["vn"], _I["ve"], _I["vv"], _I["p"], _I["q"]
_ROLL_SP, _PITCH_SP, _FITNESS = _I["roll_sp"], _I["pitch_sp"], _I["fitness"]


class TelemetrySignals:
    """Signals, health and fitness of `MavlinkRig` (mixin; see the module docstring)."""

    # state owned by MavlinkRig (set in its __init__ / connect)
    link: Any
    pacer: Any
    profile: Any
    vision: Any
    origin: Any
    parts: np.ndarray
    table: np.ndarray
    attach_m: float
    _flags: Any
    _scoring: bool
    _reboots: int
    log: Callable[[str], None]

    def _signals(self, signals: np.ndarray, commands: Commands, activity: Activity) -> list[RigEvent]:
        link = self.link
        assert link is not None
        s = signals[:, 0]
        events: list[RigEvent] = []
        att, pos = link.last.get("ATTITUDE"), link.last.get("LOCAL_POSITION_NED")
        fresh = self._link_fresh()
        if link.reboots != self._reboots:
            self._reboots = link.reboots
            self._params_dirty = True
            fresh = False
            self._flags["link"] = 1.0  # report the loss even if the link came back within the tick
        if not fresh:  # a lost (or just re-opened) link: the last good state stands, the event says why
            att = pos = None
        if att is not None:
            s[_I["roll"]], s[_I["pitch"]], s[_I["yaw"]] = att.roll, att.pitch, att.yaw
            s[_I["p"]], s[_I["q"]], s[_I["r"]] = att.rollspeed, att.pitchspeed, att.yawspeed
        if pos is not None:
            s[_I["n"]], s[_I["e"]], s[_I["h"]] = self.origin.from_ned(pos.x, pos.y, pos.z)
            s[_I["vn"]], s[_I["ve"]], s[_I["vv"]] = pos.vx, pos.vy, -pos.vz
        bat, sys_ = link.last.get("BATTERY_STATUS"), link.last.get("SYS_STATUS")
        current_ca = bat.current_battery if bat is not None and bat.current_battery >= 0 else (
            sys_.current_battery if sys_ is not None and sys_.current_battery >= 0 else 0)
        s[_I["current"]] = current_ca / 100.0
        s[_I["tether_distance"]] = self._tether_distance(s)
        s[_I["tether_tension"]] = 0.0  # not measured on a real vehicle
        tracking = 1.0 if (fresh and self._position_ok(pos)) else 0.0
        ext = link.last.get("EXTENDED_SYS_STATE")
        s[_I["landed"]] = 1.0 if (ext.landed_state == mav.MAV_LANDED_STATE_ON_GROUND if ext is not None
                                  else not link.armed) else 0.0
        s[_I["armed"]] = 1.0 if link.armed else 0.0
        nav = link.last.get("NAV_CONTROLLER_OUTPUT")
        if nav is not None:
            s[_I["roll_sp"]], s[_I["pitch_sp"]] = math.radians(nav.nav_roll), math.radians(nav.nav_pitch)
        link_flag = 1.0 if fresh else 0.0
        for name, now in (("link", link_flag), ("tracking", tracking)):
            if self._flags[name] == 1.0 and now == 0.0:
                events.append(RigEvent(0, f"{name}_lost" if name == "tracking" else "link_lost",
                                       "vehicle heartbeat/telemetry stale" if name == "link"
                                       else self._tracking_lost_reason(pos)))
                self.log(f"event {name}_lost")
            self._flags[name] = now
        s[_I["link"]], s[_I["tracking"]] = link_flag, tracking
        self._fitness(s, commands, activity)
        return events

    def _tracking_lost_reason(self, pos: Any) -> str:
        """Why `_position_ok` failed: the tracker, old position telemetry, or the EKF's flags."""
        if self.vision is not None and not self.vision.healthy:
            return f"vision position: {self.vision.reason}"
        if not self._recent(pos, "LOCAL_POSITION_NED"):
            return (f"position telemetry older than telemetry_timeout "
                    f"({self.profile.link.telemetry_timeout:g} s)")
        return "the EKF lost the horizontal position"

    def _position_ok(self, pos: Any) -> bool:
        """The horizontal position `pos` (LOCAL_POSITION_NED) is recent and its source healthy:
        the EKF's relative horizontal position good (not constant-position mode) and, when the
        rig forwards vision, the tracker tracking."""
        assert self.link is not None
        ekf = self.link.last.get("EKF_STATUS_REPORT")
        ekf_ok = ekf is not None and bool(ekf.flags & mav.EKF_POS_HORIZ_REL) and not ekf.flags & mav.EKF_CONST_POS_MODE
        vision_ok = self.vision is None or self.vision.healthy
        return ekf_ok and vision_ok and self._recent(pos, "LOCAL_POSITION_NED")

    def position_healthy(self) -> bool:
        """The vehicle's position can be trusted now (the `tracking` signal's test, read live):
        the link fresh and `_position_ok`. The reset judges where the vehicle is only then."""
        link = self.link
        if link is None:
            return False
        return self._link_fresh() and self._position_ok(link.last.get("LOCAL_POSITION_NED"))

    def _link_fresh(self) -> bool:
        """The `link` signal's test: connected, the heartbeat and the latest ATTITUDE recent."""
        link = self.link
        assert link is not None
        return link.connected and self._heartbeat_fresh() and self._recent(link.last.get("ATTITUDE"), "ATTITUDE")

    def _heartbeat_fresh(self) -> bool:
        """The vehicle's heartbeat younger than `heartbeat_timeout`: on the vehicle's clock with
        `clock: vehicle` (a lockstep vehicle that runs slower than real time on a loaded host is
        not lost, and the answer is the same on any host), else on the wall clock."""
        link, limit_s = self.link, self.profile.link.heartbeat_timeout
        assert link is not None
        if self.profile.clock == "vehicle" and self.pacer is not None and link.heartbeat_ms >= 0:
            lag_ms = self.pacer.age_ms(link.heartbeat_ms)
            if math.isfinite(lag_ms):
                return lag_ms <= limit_s * 1000.0 and not self.pacer.stalled
        return link.age_s("HEARTBEAT") < limit_s

    def _recent(self, msg: Any, kind: str) -> bool:
        """Telemetry younger than `telemetry_timeout`: on the vehicle's clock with `clock: vehicle`
        (the tick's time_boot_ms), else on the wall clock."""
        if msg is None:
            return False
        limit_s = self.profile.link.telemetry_timeout
        if self.profile.clock == "vehicle" and self.pacer is not None:
            lag_ms = self.pacer.age_ms(msg.time_boot_ms)
            if math.isfinite(lag_ms):
                return lag_ms <= limit_s * 1000.0 and not self.pacer.stalled
        return self.link is not None and self.link.age_s(kind) < limit_s

    def _tether_distance(self, s: np.ndarray) -> float:
        """|anchor -> attachment|: the attachment `attach_m` below the centre along body down."""
        cr, sr = math.cos(s[_I["roll"]]), math.sin(s[_I["roll"]])
        cp, sp_ = math.cos(s[_I["pitch"]]), math.sin(s[_I["pitch"]])
        cy, sy = math.cos(s[_I["yaw"]]), math.sin(s[_I["yaw"]])
        a = self.attach_m  # body z axis in NED: third column of R(yaw) R(pitch) R(roll)
        bz = (cy * sp_ * cr + sy * sr, sy * sp_ * cr - cy * sr, cp * cr)
        n, e, h = s[_I["n"]] + a * bz[0], s[_I["e"]] + a * bz[1], s[_I["h"]] - a * bz[2]
        return math.sqrt(n * n + e * e + h * h)

    def _fitness(self, s: np.ndarray, commands: Commands, activity: Activity) -> None:
        scoring = bool(commands.scoring[0]) and activity is not Activity.RESET
        if scoring and not self._scoring:
            self.parts[:] = 0.0
            self._total = 0.0
        self._scoring = scoring
        if scoring:
            sp = commands.setpoint[:, 0]
            nsat = self.link.named.get(self.profile.saturation_value or "", 0.0) if self.link else 0.0
            self._total = accumulate(self.parts, sp[0] - s[_N], sp[1] - s[_E], sp[2] - s[_H], sp[3] - s[_YAW],
                                     s[_ROLL_SP] - s[_ROLL], s[_PITCH_SP] - s[_PITCH], s[_VN], s[_VE], s[_VV],
                                     s[_P], s[_Q], float(nsat), self.table)
        s[_FITNESS] = self._total  # = self.parts.sum() (esm.fitness.appendix_a.accumulate)

    def fitness_components(self, vehicle: int) -> dict[str, float]:
        return {n: float(v) for n, v in zip(COMPONENT_NAMES, self.parts, strict=True)}

    def clock_stats(self) -> dict[str, Any]:
        return self.pacer.stats() if self.pacer is not None else {}
