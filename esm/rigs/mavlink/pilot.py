"""What the MAVLink rig tells the vehicle to do for each engine activity (`esm.rigs.base.Activity`).

`Pilot.drive(activity, setpoint)` runs once per tick and never blocks: it compares what the
vehicle reports (mode, armed, landed) with what the activity needs and sends the next command
(each repeated at most every `RESEND_S` of wall time until the vehicle shows the change):
- IDLE: disarmed on the floor (disarm when landed; land first when in the air).
- ARM: GUIDED, then arm -- refused (RigError) when the vehicle is in a mode the profile does not
  allow (a pilot took over) or is farther than `start_tolerance` from the start pose.
- CLIMB, TRACK: NAV_TAKEOFF once (to max(setpoint h, takeoff_height), clamped into the fence
  above where the vehicle stands), then every tick SET_POSITION_TARGET_LOCAL_NED of the fenced
  setpoint (`esm.rigs.mavlink.geofence`).
- LAND, and MOTORS_OFF in the air: the profile's termination action: `land` (LAND mode, the
  autopilot disarms on touchdown), `disarm` (a normal disarm, which an autopilot refuses in the
  air: then land), `kill` (forced disarm: the motors stop where the vehicle is).
- MOTORS_OFF on the floor: disarm.
- RESET: fly to the start pose (take off to `reset_height`, fenced, if landed elsewhere), land, disarm --
  on the vehicle's original gains when it starts disarmed away from the start pose
  (`reset_with_originals`; the candidate's are loaded again before the next attempt arms; a
  vehicle already on the floor at the start pose flies nothing and keeps the candidate's gains);
  `reset_finished` turns true once the vehicle is disarmed on the floor within the tolerance.
`make_safe` (abort) applies the termination action and waits until the vehicle is disarmed.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from esm.errors import RigError
from esm.rigs.base import Activity
from esm.rigs.mavlink.wire import CopterMode, mav
from esm.signals import INDEX

_I = INDEX
RESEND_S = 0.25
#: the reset flight lands once the vehicle is within _RESET_ARRIVE_M of the start pose [m] and
#: slower than _RESET_STILL_MS horizontally [m/s]. Assumed (not measured): a fifth of
#: mavlink-sim's start_tolerance (5 cm, as the mission's reset guard), leaving the descent's
#: drift the rest, so that the next attempt may arm; 3 cm/s: holding there, not passing through
#: (at 3 cm/s it covers the 1 cm in a third of a second). A vehicle that cannot hold 1 cm (gusts,
#: a noisy position source) waits for a calmer moment, up to the reset timeout.
#: Not verified on a real vehicle: with a real tracker in the fan this may need loosening.
_RESET_ARRIVE_M = 0.01
_RESET_STILL_MS = 0.03


class Pilot:
    def __init__(self, rig: Any, link: Any):
        self.rig = rig
        self.link = link
        self.profile = rig.profile
        self._sent: dict[str, float] = {}
        self._takeoff = False
        self._last_activity: Activity | None = None
        self.reset_finished = False
        self._reset_phase = "start"

    # ------------------------------------------------------------------ helpers
    def _due(self, key: str) -> bool:
        """Resend `key` at most every RESEND_S: of vehicle time (integer ms: exact at any absolute
        time) with `clock: vehicle`, else of wall time."""
        if self.profile.clock == "vehicle":
            now: float = max(self.link.vehicle_ms, 0)
            every: float = round(RESEND_S * 1000)
        else:
            now, every = time.perf_counter(), RESEND_S
        if now - self._sent.get(key, -1e12) >= every:
            self._sent[key] = now
            return True
        return False

    def _state(self) -> tuple[float, float, float, float, bool]:
        pos, att, ext = (self.link.last.get(k) for k in ("LOCAL_POSITION_NED", "ATTITUDE", "EXTENDED_SYS_STATE"))
        n, e, h = self.rig.origin.from_ned(pos.x, pos.y, pos.z) if pos is not None else (math.nan,) * 3
        yaw = att.yaw if att is not None else 0.0
        landed = ext.landed_state == mav.MAV_LANDED_STATE_ON_GROUND if ext is not None else not self.link.armed
        return n, e, h, yaw, landed

    def _target(self, n: float, e: float, h: float, yaw: float) -> None:
        n, e, h = self.rig.fence.clamp(n, e, h)
        x, y, z = self.rig.origin.to_ned(n, e, h)
        self.link.position_target(x, y, z, yaw)

    def _takeoff_m(self, n: float, e: float, h_m: float) -> float:
        """The NAV_TAKEOFF altitude for a climb to `h_m` from (n, e): it climbs straight up, so
        the height is clamped into the fence above (n, e) (the fence's nearest point when no
        height there is fenced, or the position is unknown)."""
        span = self.rig.fence.heights_at(n, e)
        got = min(max(h_m, span[0]), span[1]) if span is not None else self.rig.fence.clamp(n, e, h_m)[2]
        if got != h_m:
            self.rig.log(f"take-off to {h_m:.3f} m: {got:.3f} m, the geofence's limit")
        return got

    def _mode(self, mode: CopterMode) -> bool:
        if self.link.mode is mode:
            return True
        if self._due(f"mode{int(mode)}"):
            self.link.set_mode(mode)
        return False

    def _terminate(self, landed: bool) -> None:
        action = self.profile.termination
        if not self.link.armed:
            return
        if action == "kill":
            if self._due("kill"):
                self.link.disarm(force=True)
                self.rig.log("termination: forced disarm (kill)")
        elif action == "disarm" and (landed or self.link.acks.get(mav.MAV_CMD_COMPONENT_ARM_DISARM) is None):
            if self._due("disarm"):
                self.link.disarm()
            if not landed and self.link.acks.get(mav.MAV_CMD_COMPONENT_ARM_DISARM) == mav.MAV_RESULT_DENIED:
                self._mode(CopterMode.LAND)
        else:
            self._mode(CopterMode.LAND)

    # ------------------------------------------------------------------ per tick
    def drive(self, activity: Activity, setpoint: np.ndarray | None) -> None:
        if activity is not self._last_activity:
            self._enter(activity)
        n, e, h, yaw, landed = self._state()
        link = self.link
        if activity is Activity.IDLE:
            if link.armed:
                if landed and self._due("disarm"):
                    link.disarm()
                elif not landed:
                    self._mode(CopterMode.LAND)
        elif activity is Activity.ARM or (activity in (Activity.CLIMB, Activity.TRACK) and not link.armed
                                          and not self._takeoff):
            if not link.armed and self._mode(CopterMode.GUIDED) and self._due("arm"):
                link.arm()
        elif activity in (Activity.CLIMB, Activity.TRACK):
            assert setpoint is not None
            if not self._takeoff:
                if link.mode is CopterMode.GUIDED and self._due("takeoff"):
                    alt = self._takeoff_m(n, e, max(float(setpoint[2]), self.profile.takeoff_height))
                    link.command_nowait(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt)
                if link.acks.get(mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_ACCEPTED:
                    self._takeoff = True
            if self._takeoff:
                self._target(float(setpoint[0]), float(setpoint[1]), float(setpoint[2]), float(setpoint[3]))
        elif activity is Activity.LAND:
            self._terminate(landed)
        elif activity is Activity.MOTORS_OFF:
            if link.armed and landed and self._due("disarm"):
                link.disarm()
            elif link.armed and not landed:
                self._terminate(landed)
        elif activity is Activity.RESET:
            self._reset(n, e, h, yaw, landed)

    def _enter(self, activity: Activity) -> None:
        p = self.profile
        if activity is Activity.ARM:
            n, e, _h, _yaw, landed = self._state()
            mode = self.link.mode
            name = mode.name if isinstance(mode, CopterMode) else str(mode)
            if name not in p.allowed_modes:
                raise RigError(f"refusing to arm: the vehicle is in mode {name} (allowed: "
                               f"{', '.join(p.allowed_modes)})", rig=self.rig.name,
                               hint="someone else commands the vehicle; take it back to an allowed mode")
            off = math.hypot(n, e) if math.isfinite(n) else math.inf
            if off > p.start_tolerance or not landed:
                raise RigError(f"refusing to arm: the vehicle is {off:.3f} m from the start pose"
                               + ("" if landed else " and not on the floor")
                               + f" (tolerance {p.start_tolerance:.3f} m)", rig=self.rig.name,
                               hint="the reset did not bring it back; check the position source")
        if activity is Activity.RESET:
            self.begin_reset()
        if activity in (Activity.ARM, Activity.IDLE):
            self._takeoff = False
        self._last_activity = activity
        self._sent.clear()
        self.link.acks.pop(mav.MAV_CMD_NAV_TAKEOFF, None)
        self.link.acks.pop(mav.MAV_CMD_COMPONENT_ARM_DISARM, None)

    # ------------------------------------------------------------------ reset flight
    def begin_reset(self) -> None:
        self._reset_phase = "start"
        self.reset_finished = False
        self._takeoff = False

    def _reset(self, n: float, e: float, h: float, yaw: float, landed: bool) -> None:
        if self.reset_finished or not math.isfinite(n):
            return
        p, link = self.profile, self.link
        if not self.rig.position_healthy():
            # a stale or untracked position (the LED hidden, the link just back) says nothing of
            # where the vehicle is: land where it is, and judge the start pose once it is tracked
            if link.armed and not landed:
                self._mode(CopterMode.LAND)
            return
        off = math.hypot(n, e)
        yaw_sp = 0.0
        phase = self._reset_phase
        if phase == "start":
            at_start = landed and off <= p.start_tolerance / 2
            if p.reset_with_originals and landed and not at_start and not link.armed and self.rig.candidate_loaded():
                self.rig.restore()  # the reset flies on the vehicle's own gains, not the candidate's
                self.rig.mark_dirty()
            if at_start:  # nothing to fly: the candidate's gains stay on the vehicle
                phase = "disarm"
            elif landed:
                phase = "takeoff"
                link.acks.pop(mav.MAV_CMD_NAV_TAKEOFF, None)  # only this take-off's answer counts
            else:
                phase = "goto"
        if phase == "takeoff":
            if not link.armed:
                if self._mode(CopterMode.GUIDED) and self._due("arm"):
                    link.arm()
            elif self._mode(CopterMode.GUIDED) and self._due("takeoff"):
                link.command_nowait(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, self._takeoff_m(n, e, p.reset_height))
            if link.acks.get(mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_ACCEPTED:
                phase = "goto"
        if phase == "goto":
            if self._mode(CopterMode.GUIDED):
                self._target(0.0, 0.0, p.reset_height, yaw_sp)
            pos = link.last.get("LOCAL_POSITION_NED")
            speed = math.hypot(pos.vx, pos.vy) if pos is not None else math.inf
            if off <= _RESET_ARRIVE_M and speed < _RESET_STILL_MS:
                phase = "land"
        if phase == "land":
            if landed and not link.armed:
                phase = "disarm"
            elif not landed or link.armed:
                self._mode(CopterMode.LAND)
                if landed and link.armed and self._due("disarm"):
                    link.disarm()
        if phase == "disarm":
            if link.armed:
                if self._due("disarm"):
                    link.disarm()
            elif landed:
                phase = "start" if off > p.start_tolerance else "done"
                if phase == "done":
                    self.reset_finished = True
        self._reset_phase = phase

    # ------------------------------------------------------------------ abort
    def make_safe(self, timeout_s: float) -> None:
        """The termination action until the vehicle is disarmed (or `timeout_s` of wall time).

        With lockstep the vehicle runs one tick per turn, and each turn grants the tick after the
        latest one granted (`VehicleLink.permit_ms`), never "the vehicle's time as last read plus
        one tick": telemetry can be lost on the way in (a Ctrl-C that lands in the link's read
        drops what that read took off the socket), and a vehicle already run as far as it was
        granted would then be granted, turn after turn, a tick it has run -- its clock would
        stop, in the air, until the timeout (the make_safe hang under load, see
        docs/real-vehicles.md). A turn waits for the granted tick's telemetry (any message stamped
        that late: ATTITUDE may stream slower than the ticks) for at most 1 s of wall time."""
        link = self.link
        deadline = time.perf_counter() + timeout_s
        self._sent.clear()
        step_ms = round(1000.0 * self.rig.tick_s)
        granted = link.permit_ms
        while link.armed and link.connected and time.perf_counter() < deadline:
            _n, _e, _h, _yaw, landed = self._state()
            if landed and self._due("disarm"):
                link.disarm()
            else:
                self._terminate(landed)
            if self.profile.lockstep:  # one tick at a time, as in flight
                granted = max(granted, link.vehicle_ms) + step_ms
                link.permit(granted)
                turn = time.perf_counter() + 1.0
                while link.vehicle_ms < granted and link.connected and time.perf_counter() < turn:
                    link.pump(0.005)
            else:
                link.pump(0.01)
        if link.armed:
            self.rig.log("make safe: the vehicle is still armed (no link, or it did not land in time)")
