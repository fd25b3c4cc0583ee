"""`MavlinkRig`: the `esm.rigs.base.Rig` protocol for one ArduPilot-class vehicle over MAVLink 2.

Lifecycle (the engine's order, a batch of one): `MavlinkRig.from_profile(source)` ->
connect(1, seeds) (open the link, save the vehicle's original tunables into the run folder
before anything is changed) -> preflight() (`esm.rigs.mavlink.preflight`) -> configure_stage ->
load(gains) (PARAM_SET while disarmed, each confirmed by its echo) -> reset() (fly to the start
pose, land, disarm) -> step() per tick -> close() (make safe, restore the originals, hang up).
`abort()` (any exit path: exceptions, Ctrl-C, SIGTERM -- the esm command's handler, or, in a
script that has none, one that connect installs and that unwinds like Ctrl-C) makes the
vehicle safe with the profile's termination action and restores the originals; it is
idempotent. A vehicle's seed means nothing: `seeds` are ignored.

Per tick (`step`): act on the engine's command (`esm.rigs.mavlink.pilot.Pilot`: mode, arm,
take-off, the fenced SET_POSITION_TARGET_LOCAL_NED, land, disarm, the reset flight), wait for
the next tick (`esm.rigs.mavlink.pacing`: the wall clock at the control rate, or the vehicle's
time_boot_ms), read the telemetry, write the rig signals and accumulate Appendix A fitness on the
host with the sim's own code (`esm.fitness.appendix_a.components`). Events: `link_lost` (vehicle
heartbeat or telemetry older than the profile's limits, a closed connection, or a reboot of the
vehicle), `tracking_lost` (the EKF lost its horizontal position), `reset_done`.

The run folder is the experiment's (`set_run_context`, an `esm.rigs.base.RunFolderRig`: the
experiment passes its `RunContext` through `run_batch` before `connect`) or, outside an
experiment, `runs/<profile>-<time>` (fixed at the first `connect`); the rig
writes `vehicle-params-original.json` there (once: a later process keeps the first copy) and
appends STATUSTEXT and rig messages to `rig.log`. The signing key is never written anywhere.

Who commands the vehicle (`esm.rigs.mavlink.custody`): the rig takes the vehicle with its first
command that changes it (a PARAM_SET, or the first tick or reset it flies); only then do close and
abort apply the termination action and restore the originals -- a vehicle it never took is left
as it was. The host records the taking until the vehicle is handed back; a run folder that died
holding it owns it on --resume (made safe, originals back, a fresh connection), and every other
connection is refused until `esm rig restore` of that folder.
"""

from __future__ import annotations

import gc
import math
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from esm.errors import EsmError, Problem, RigError
from esm.fitness.appendix_a import COMPONENT_NAMES, DEFAULT_LIMITS, N_LIMITS, accumulate, fitness_table
from esm.rigs.base import Activity, Commands, RigCapabilities, RigEvent, RunContext
from esm.rigs.mavlink import custody
from esm.rigs.mavlink.geofence import Fence
from esm.rigs.mavlink.held_signals import deliver, holding_signals
from esm.rigs.mavlink.link import VehicleLink
from esm.rigs.mavlink.pacing import Pacer
from esm.rigs.mavlink.pilot import Pilot
from esm.rigs.mavlink.profile import MavlinkProfile, profile_from_source
from esm.rigs.mavlink.rig_params import ParameterCustody, TunablesError
from esm.rigs.mavlink.rig_signals import TelemetrySignals
from esm.rigs.mavlink.vision import VisionForwarder
from esm.rigs.mavlink.wire import ArenaOrigin, FirmwareVersion, mav, read_signing_key
from esm.scheduling import Scheduling
from esm.scheduling import apply as apply_scheduling
from esm.scheduling import in_force as scheduling_in_force
from esm.scheduling import restore as restore_scheduling
from esm.signals import INDEX

_I = INDEX
_N, _E, _H, _YAW, _ROLL, _PITCH = _I["n"], _I["e"], _I["h"], _I["yaw"], _I["roll"], _I["pitch"]
_VN, _VE, _VV, _P, _Q = _I["vn"], _I["ve"], _I["vv"], _I["p"], _I["q"]
_ROLL_SP, _PITCH_SP, _FITNESS = _I["roll_sp"], _I["pitch_sp"], _I["fitness"]
#: wall time the blocking `reset()` (the flight to the start pose before `esm run --gains` flies)
#: may take [s]. Assumed, a bound for a stuck reset, not a tuning value: the longest reset in the
#: paper's arena -- take-off to reset_height, 1.8 m from a fence corner to the centre at a few
#: dm/s, a LAND descent from 0.3 m at ArduCopter's LAND_SPEED default (50 cm/s) and the land
#: detector's ~1 s -- takes well under 20 s; 120 s leaves a slow (lockstep on a loaded host)
#: vehicle 6x that. The mission's own reset timeout bounds the resets between attempts.
RESET_DEADLINE_S = 120.0
#: wall time `abort()`/`close()` keep applying the termination action until the vehicle reports
#: disarmed [s]. Assumed: landing from the top of mavlink-sim's fence (1.7 m) at LAND_SPEED 50 cm/s
#: is ~3.4 s, plus ~1 s for the land detector and the disarm; 60 s is over 10x that for a vehicle
#: slowed by lockstep on a loaded host, and still ends an exit path whose vehicle cannot land
#: (then its own failsafes act; the originals are not restored while it is armed).
MAKE_SAFE_TIMEOUT_S = 60.0


def default_run_dir(profile_name: str) -> Path:
    """Where a rig flown outside an experiment keeps its files."""
    return Path("runs") / f"{profile_name}-{time.strftime('%Y%m%d-%H%M%S')}"


class MavlinkRig(TelemetrySignals, ParameterCustody):
    """One MAVLink vehicle as an esm rig (module docstring)."""

    def __init__(self, profile: MavlinkProfile, profile_path: Path | None = None, where: Any = None):
        self.profile = profile
        self.name = profile.name
        self._at: Any = where or (lambda path: None)  # a profile key's file:line:column (located errors)
        self.profile_path = profile_path  # recorded with the originals (esm.rigs.mavlink.originals)
        base = profile_path.parent if profile_path is not None else Path.cwd()
        key_file = profile.signing_key_file
        self._key_path = (base / key_file) if key_file and not Path(key_file).is_absolute() else (
            Path(key_file) if key_file else None)
        if self._key_path is not None:  # a missing or empty key file is bad input, at the profile's key
            try:
                read_signing_key(self._key_path)  # read again at connect; the key is kept nowhere
            except ValueError as exc:
                raise EsmError(Problem(self._at(["signing_key_file"]), "signing_key_file", str(exc))) from None
        self.capabilities = RigCapabilities(max_batch=1, realtime=True, self_paced=True,  # esm.rigs.mavlink.pacing
                                            events=("tracking_lost", "link_lost", "reset_done"))
        self.origin = ArenaOrigin(*profile.arena_origin)
        self.link: VehicleLink | None = None
        self.run_dir: Path | None = None
        self.version: FirmwareVersion | None = None
        self.tunables: list[tuple[str, float, float, float, float]] = [] \
            if profile.per_version() and profile.firmware is None else profile.resolved(profile.named_for())
        self.originals: dict[str, float] | None = None
        self.on_vehicle: dict[str, float] = {}
        self.tether_m, self.attach_m = math.inf, 0.0
        self.table = fitness_table(np.array(DEFAULT_LIMITS))
        self.fence = self._fence()
        self.parts = np.zeros(len(COMPONENT_NAMES))
        self._total = 0.0  # self.parts.sum()
        self.pacer: Pacer | None = None
        self.pilot: Pilot | None = None
        self._scoring = False
        self._flags = {"link": 0.0, "tracking": 0.0}
        self._reboots = 0
        self._params_dirty = False
        self._loaded: dict[str, float] = {}
        self._aborted = True  # nothing to make safe before connect
        self._took = False  # this process changed the vehicle (esm.rigs.mavlink.custody): it makes it safe
        self._flies = True
        self._old_sigterm: Any = None
        self._log_file: Any = None
        self.vision: VisionForwarder | None = None
        if profile.vision_position is not None:
            at = where or (lambda path: None)
            vp = profile.vision_position
            self.vision = VisionForwarder(vp, vp.load_calibration(base, at), self.origin, self.log,
                                          vp.resolved_source(base, at))
        self._gc_was_enabled = False
        #: the control loop's scheduling while connected (the profile's `scheduling:`; `esm run --sched`
        #: replaces both); applied at connect, put back at close (esm.scheduling)
        self.scheduling: Scheduling | None = profile.scheduling.spec() if profile.scheduling is not None else None
        at = where or (lambda path: None)
        #: how a refusal names the key: the profile's scheduling.policy / .cpus / .lock_memory at file:line
        self.scheduling_keys = tuple(
            f"{at(['scheduling', k]) or at(['scheduling']) or 'rig profile'} scheduling.{k}".lstrip()
            for k in ("policy", "cpus", "lock_memory", "cpu_latency_us")) if profile.scheduling is not None else ()
        self._sched_before: Any = None
        self.tick_s = 0.004  # the engine's control period (each step says; 250 Hz until the first)

    @classmethod
    def from_profile(cls, source: Any, files_from: Path | None = None) -> MavlinkRig:
        """The rig of a loaded profile; its relative files (`signing_key_file`, the vision
        calibration and source) resolve against the profile's folder, or the profile file
        `files_from` names (`esm rig restore` of a run folder's `rig.yaml` copy: the original's)."""
        return cls(profile_from_source(source), Path(files_from or source.path), source.where)

    @property
    def gain_space(self) -> Any:
        return self.profile.gain_space(self.version)

    # ------------------------------------------------------------------ logging
    def log(self, text: str) -> None:
        if self._log_file is not None:
            self._log_file.write(f"{time.strftime('%H:%M:%S')} {text}\n")
            self._log_file.flush()

    # ------------------------------------------------------------------ protocol
    def connect(self, batch: int, seeds: np.ndarray, *, flies: bool = True) -> None:
        """Open the link and save the originals. `flies` False: a connection that flies nothing
        (`esm rig check`, `esm rig restore`): no restart from a seed, and a vehicle this process
        did not arm is never commanded. Refused (RigError, before the link opens) when another run
        folder took the vehicle and never handed it back (`esm.rigs.mavlink.custody`); a run
        resumed in the folder that holds it makes an armed vehicle safe first, then flies on."""
        if batch != 1:
            raise RigError(f"a MAVLink rig flies one vehicle, not a batch of {batch}", rig=self.name,
                           hint="run with --batch 1 (experiments split batches for it)")
        p = self.profile
        if self.run_dir is None:
            self.run_dir = default_run_dir(p.name)
        held = custody.holder(p.connection, p.system_id)
        if held is not None and held.run_dir != str(self.run_dir.resolve()):
            raise RigError(custody.refusal(held, custody.record_path(p.connection, p.system_id)), rig=self.name)
        self._flies = flies
        self._took = held is not None and flies  # a resumed run: it still has the vehicle
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._log_file = open(self.run_dir / "rig.log", "a", encoding="utf-8")  # noqa: SIM115
        self.log(f"connect {p.connection} system {p.system_id} (signing {'on' if self._key_path else 'off'})")
        key = None
        if self._key_path is not None:
            try:
                key = read_signing_key(self._key_path)
            except ValueError as exc:
                raise RigError(str(exc), rig=self.name) from None
        self._aborted = False
        self._install_sigterm()
        self.link = self._open_link(key)
        self._check_signing()
        raw = self.link.request_version(p.params.timeout)
        self.version = FirmwareVersion.decode(raw) if raw is not None else None
        self.log(f"autopilot version {self.version}")
        self.link.request_time(p.params.timeout)
        try:  # the ones the run's gain space is named for, or refused before anything is read or written
            self.tunables = p.for_vehicle(self.version)
        except Exception as exc:
            raise TunablesError(str(exc), rig=self.name) from None
        resumed = self._took
        if resumed and self.link.armed:  # this folder flew it when its process died: land it first
            self.log("resuming: this run folder took the vehicle and never handed it back, and it is armed: "
                     f"the termination action ({p.termination}) first")
            assert self.pilot is not None
            self.pilot.make_safe(timeout_s=MAKE_SAFE_TIMEOUT_S)
            self._require_disarmed("resume")
            self.link.close()  # and fly on from a fresh connection, as every flight starts (a flight's
            self.link = self._open_link(key)  # numbers do not depend on what the link saw before it)
            self.link.request_time(p.params.timeout)
        if self.vision is not None:  # the camera's position to the vehicle from now on, at every link read
            self.vision.start(self.link, int(np.asarray(seeds).reshape(-1)[0]) if np.size(seeds) else 0)
            self.link.on_pump = self.vision.service
            self.link.pump(0.05)
        self._reboots = self.link.reboots
        self._opens = self.link.opens
        self.on_vehicle = {}  # what the vehicle holds is unknown until we write it (another process may have)
        self._params_dirty = False
        self._loaded = {}
        self._scoring = False
        self._flags = {"link": 0.0, "tracking": 0.0}
        self._save_originals()
        if resumed:  # what the dead process's abort would have done: the vehicle's own gains back
            failed = self.restore()
            if failed:
                raise RigError(f"resuming: the originals {', '.join(failed)} not confirmed by the vehicle",
                               rig=self.name, hint="link quality; or restore by hand: esm rig restore RUN_DIR")
        self.pacer = Pacer(p.clock, self.link, lockstep=p.lockstep, patience_s=p.link.telemetry_timeout)
        self._quiet_gc()
        self._schedule()
        self._seeds = [int(x) for x in np.asarray(seeds).reshape(-1)]
        if p.seed_param and flies:  # a simulated vehicle starts the flight from its seed, at the start pose
            self._require_disarmed("restart the simulated vehicle from its seed")
            self._set_param(p.seed_param, float(self._seeds[0] % (1 << 24)))
            self.link.request_heartbeat(p.params.timeout)  # its mode after the restart

    def _check_signing(self) -> None:
        """A vehicle heard signing while the profile has no key: one request, and when it goes
        unanswered (the vehicle ignores unsigned messages) a RigError that says so -- not the
        parameter reads' timeouts, then a missing parameter (`VehicleLink.signing_problem`)."""
        assert self.link is not None
        problem = self.link.signing_problem()
        if problem is None or self._key_path is not None:
            return
        if self.link.command(mav.MAV_CMD_REQUEST_MESSAGE, float(mav.MAVLINK_MSG_ID_HEARTBEAT),
                             timeout_s=self.profile.params.timeout, retries=0) is None:
            raise RigError(problem, rig=self.name, hint="MAVLink 2 signing: the key is a 32-byte file, 64 hex "
                                                        "digits or a passphrase (docs/real-vehicles.md)")

    def _open_link(self, key: bytes | None) -> VehicleLink:
        """A new connection to the vehicle (opened: its heartbeat heard) and a pilot for it."""
        p = self.profile
        link = VehicleLink(p.connection, sysid=p.system_id, compid=p.component_id, gcs_sysid=p.gcs_system_id,
                           gcs_compid=p.gcs_component_id, signing_key=key, log=self.log, rig_name=self.name)
        self.link = link  # closed by close() even if it never opens
        link.open(p.link.connect_timeout)
        self.pilot = Pilot(self, link)
        return link

    def set_run_context(self, context: RunContext) -> None:
        """Keep the saved originals and `rig.log` in the run's folder (`esm.rigs.base.RunFolderRig`)."""
        self.run_dir = Path(context.run_dir)

    def preflight(self) -> list[str]:
        from esm.rigs.mavlink.preflight import run_checks

        return [f"{row.name}: {row.detail}" for row in run_checks(self) if not row.ok]

    def configure_stage(self, tether_length_m: float, attach_below_centre_m: float,
                        fitness_limits: np.ndarray) -> None:
        lim = np.asarray(fitness_limits, dtype=np.float64)
        if lim.shape != (N_LIMITS,):
            raise ValueError(f"fitness_limits: expected shape ({N_LIMITS},), got {lim.shape}")
        self.table = fitness_table(lim)
        accumulate(np.zeros(len(COMPONENT_NAMES)), *([0.0] * 12), self.table)  # compiled or loaded now, not
        # at the first scored tick
        self.tether_m, self.attach_m = float(tether_length_m), float(attach_below_centre_m)
        self.fence = self._fence()
        self._check_heights()
        tp = self.profile.tether_params
        if tp is not None and self.link is not None:
            self._require_disarmed("set the tether parameters")
            for name, value in ((tp.length, self.tether_m), (tp.attach_below_centre, self.attach_m)):
                if name is not None:
                    self._set_param(name, value)
        elif self.link is not None:
            self.log(f"stage tether {self.tether_m:.3f} m: the operator fits it (no tether_params in the profile)")

    def _fence(self) -> Fence:
        """The profile's box and margin around this stage's tether; a located error when they
        leave no point to fly to (`esm.rigs.mavlink.geofence`)."""
        g = self.profile.geofence
        try:
            return Fence(g.n, g.e, g.h, self.tether_m, self.attach_m, self.profile.tether_margin)
        except ValueError as exc:
            raise EsmError(Problem(self._at(["geofence"]), "geofence", f"{exc} on this stage's tether")) from None

    def _check_heights(self) -> None:
        """takeoff_height and reset_height lie in the fence above the start pose (the floor centre),
        on this stage's tether: a located error before anything flies, not a take-off the fence
        would have to cut short."""
        span = self.fence.heights_at(0.0, 0.0)
        problems = []
        for key in ("takeoff_height", "reset_height"):
            h_m = float(getattr(self.profile, key))
            if span is None or not span[0] <= h_m <= span[1]:
                allowed = "none" if span is None else f"{span[0]:.3g} m to {span[1]:.3g} m"
                problems.append(Problem(self._at([key]), key, (
                    f"{h_m:.3g} m is outside the geofence above the start pose on this stage's tether "
                    f"({self.tether_m:g} m, attached {self.attach_m:g} m below the centre, tether_margin "
                    f"{self.profile.tether_margin:g} m): expected a height from {allowed}")))
        if problems:
            raise EsmError(problems)

    def load(self, vehicles: np.ndarray, gains: np.ndarray) -> None:
        gains = np.asarray(gains, dtype=np.float64).reshape(-1)
        if len(gains) != len(self.tunables):
            raise RigError(f"expected {len(self.tunables)} gains, got {len(gains)}", rig=self.name)
        values = {}
        for g, (param, lo, hi, scale, offset) in zip(gains, self.tunables, strict=True):
            v = offset + scale * float(g)
            if not (math.isfinite(v) and lo - 1e-9 * max(1.0, abs(hi)) <= v <= hi + 1e-9 * max(1.0, abs(hi))):
                raise RigError(f"refusing {param} = {v:.6g}: outside the profile's box [{lo:g}, {hi:g}]",
                               rig=self.name, hint="the gain space of the rig profile bounds every tunable")
            values[param] = min(max(v, lo), hi)
        self._require_disarmed("load gains")
        for param, v in values.items():
            if self.on_vehicle.get(param) != float(np.float32(v)):
                self._set_param(param, v)
        self._params_dirty = False
        self.log("loaded " + ", ".join(f"{k}={v:.6g}" for k, v in values.items()))
        self._loaded = values

    def reset(self, vehicles: np.ndarray) -> None:
        """Fly back to the start pose, land and disarm (blocking; RigError after RESET_DEADLINE_S)."""
        assert self.pilot is not None and self.pacer is not None
        self._take()
        self.pilot.begin_reset()
        deadline = time.perf_counter() + RESET_DEADLINE_S
        self.pacer.label = "reset"
        while not self.pilot.reset_finished:
            self.pilot.drive(Activity.RESET, None)
            self.pacer.wait(self.tick_s)  # which reads the tick's telemetry
            if time.perf_counter() > deadline:
                raise RigError(f"the vehicle did not get back to the start pose within {RESET_DEADLINE_S:g} s",
                               rig=self.name)
        self.pilot.reset_finished = False
        self.pacer.restart()

    def step(self, commands: Commands, signals: np.ndarray, dt_s: float) -> list[RigEvent]:
        assert self.pilot is not None and self.pacer is not None and self.link is not None
        if not self._took:
            self._take()
        activity = Activity(int(commands.activity[0]))
        sp = commands.setpoint[:, 0]
        self.tick_s = dt_s
        if self.link.opens != self._opens and self.link.connected:  # a new connection: ask for the streams again
            self._opens = self.link.opens
            self.log("reconnected: requesting the telemetry rates again")
            from esm.rigs.mavlink.preflight import request_rates

            request_rates(self.link, self.profile, wait=False)
            if self.vision is not None:
                self.vision.request_truth()
        if self._params_dirty and not self.link.armed and activity in (Activity.ARM, Activity.IDLE) \
                and self._flags["link"] == 1.0:
            self.log("re-loading the candidate's gains (after a reset on the originals, or a reboot)")
            self.load(np.zeros(1), self._genome_of(self._loaded))
        self.pilot.drive(activity, sp)
        self.pacer.label = activity.name
        self.pacer.wait(dt_s)  # which reads the tick's telemetry (esm.rigs.mavlink.pacing)
        events = self._signals(signals, commands, activity)
        if self.pilot.reset_finished:
            self.pilot.reset_finished = False
            events.append(RigEvent(0, "reset_done", "vehicle landed and disarmed at the start pose"))
        return events

    def candidate_loaded(self) -> bool:
        """The candidate's gains are on the vehicle (not the originals)."""
        return bool(self._loaded) and not self._params_dirty

    def mark_dirty(self) -> None:
        """The vehicle no longer holds the candidate's gains: load them again before arming."""
        self._params_dirty = True

    def _genome_of(self, values: dict[str, float]) -> np.ndarray:
        return np.array([(values[p] - off) / sc if sc else 0.0 for p, _, _, sc, off in self.tunables])

    # ------------------------------------------------------------------ ending
    def abort(self) -> None:
        """Make the vehicle safe (the termination action until disarmed) and restore its
        parameters, with Ctrl-C/SIGTERM/SIGHUP held meanwhile (`held_signals`). abort() is the
        way out of a failure or an interrupt already under way: a signal held here is logged, not
        delivered again (the command stops anyway, with the first one's exit code)."""
        self._make_safe()

    def _make_safe(self) -> list[int]:
        """The termination action and the originals -- only for a vehicle this process took: one
        it never armed nor changed (someone else's, or `esm rig check`'s) is left as it is."""
        if self._aborted or self.link is None:
            return []
        self._aborted = True
        if not self._took:
            self.log("hang up: this process did not take the vehicle; nothing commanded")
            return []
        with holding_signals(self.log) as held:
            try:
                if self.pilot is not None:
                    self.pilot.make_safe(timeout_s=MAKE_SAFE_TIMEOUT_S)
                if not self.restore() and not self.link.armed:
                    self.hand_back()
            except Exception as exc:  # abort runs on exit paths: report, never mask the first error
                self.log(f"abort: {type(exc).__name__}: {exc}")
        return held

    def close(self) -> None:
        """The normal end (the vehicle made safe first if it was not): a signal held meanwhile is
        delivered once the link and the log are closed."""
        held = self._make_safe()
        try:
            self._close()
        finally:
            deliver(held)

    def _close(self) -> None:
        if self.vision is not None:
            self.vision.stop()
        if self.link is not None:
            self.link.on_pump = None
            self._hang_up()
            self.link.close()
        self.link = None
        if self.pacer is not None:
            self.pacer.close()
        self._restore_gc()
        if self._sched_before is not None:
            before, self._sched_before = self._sched_before, None
            restore_scheduling(before)
        self._uninstall_sigterm()
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def _hang_up(self) -> None:
        """One round trip before the link closes (MAV_CMD_REQUEST_MESSAGE of a HEARTBEAT, answered
        by COMMAND_ACK): the vehicle handles a connection's messages in order (a lockstep sim
        vehicle once it has run the ticks it was granted), so when the answer is in, everything
        sent before -- the last VISION_POSITION_ESTIMATE, setpoint and permit, none of which is
        answered -- has been handled, and a vehicle stopped as soon as the run ends has seen it
        all (without it `esm sim-vehicle` stopped at once counted 270 of 271 estimates, 1 run in
        6: the last one and the last permit still unread in its socket)."""
        link = self.link
        assert link is not None
        if link.connected and link.command(mav.MAV_CMD_REQUEST_MESSAGE, float(mav.MAVLINK_MSG_ID_HEARTBEAT),
                                           timeout_s=self.profile.params.timeout, retries=0) is None:
            self.log("hang-up: no answer from the vehicle; the last messages sent may not have reached it")

    def _quiet_gc(self) -> None:
        """Keep the garbage collector out of the ticks: what exists now (modules, numba, the
        mission) is frozen out of later collections, and on the wall clock (`clock: realtime`)
        automatic collection is off until `close()` -- a full collection of a process that has
        imported numpy, numba and pymavlink takes ~0.1 s, 25 missed ticks at 250 Hz. A flight's
        garbage is acyclic (telemetry messages, floats) and goes with its last reference anyway."""
        if self.profile.clock == "realtime":
            gc.collect()
        gc.freeze()
        if self.profile.clock == "realtime" and gc.isenabled():
            gc.disable()
            self._gc_was_enabled = True

    def _schedule(self) -> None:
        """The control loop's real-time scheduling from now until close (esm.scheduling): a
        SchedulingError (one line, naming the key and what is needed) when the host refuses."""
        if self.scheduling is None or not self.scheduling.changes_anything or self._sched_before is not None:
            return
        self._sched_before = apply_scheduling(self.scheduling, *(self.scheduling_keys or (
            "--sched", "--cpus", "--lock-memory", "--cpu-latency")))
        self.log(f"scheduling: {self.scheduling.describe()} (in force: {scheduling_in_force()})")

    def _restore_gc(self) -> None:
        if self._gc_was_enabled:
            self._gc_was_enabled = False
            gc.enable()
        gc.unfreeze()

    def _install_sigterm(self) -> None:
        """Outside the esm command (a script using the rig), SIGTERM unwinds like Ctrl-C so that
        `abort()` runs; under the command its own handler (`esm.cli_checks`: exit 143) stays."""
        if threading.current_thread() is not threading.main_thread() or \
                signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
            return

        def on_term(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt("SIGTERM")

        self._old_sigterm = signal.signal(signal.SIGTERM, on_term)

    def _uninstall_sigterm(self) -> None:
        if self._old_sigterm is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._old_sigterm)
        self._old_sigterm = None
