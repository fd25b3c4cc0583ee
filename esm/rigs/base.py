"""The rig plugin protocol: what the engine needs from a simulated or real testbed.

Lifecycle (one `Rig` serves a batch of N vehicles stepped in lockstep; `esm.engine.batch.run_batch`
calls them in this order and nothing else calls them):

  connect(batch, seeds)   open the rig for `batch` vehicles (batch <= capabilities.max_batch);
                          may block (a link, a vehicle's heartbeat); a rig failure is a RigError
  preflight()             check readiness without moving anything; return problems (a list of
                          one-line texts, empty when ready); never raises for a problem it can name
  configure_stage(...)    the stage's tether and Appendix A limits; before any `load`/`step`
  load(vehicles, gains)   write controllers while disarmed (a real rig confirms each parameter)
  reset(vehicles)         put vehicles at the start pose, landed and disarmed
  step(commands, signals, dt_s)   one control tick for the whole batch (a real rig blocks until
                          its next control period); writes the rig rows of `signals`, returns
                          the rare events (`RigEvent`, names from `esm.vocabulary.RIG_EVENTS`
                          and declared in `capabilities.events`)
  close()                 release the rig (links, files); after `close` only `abort` may follow

`abort()` may be called at any point of that sequence, from any exit path (an exception, Ctrl-C,
SIGTERM, a criterion whose action is to stop): it makes every vehicle safe (stop, land or disarm,
whatever the rig's profile says), restores what the rig changed where it can, and is idempotent —
a second call, or a call before `connect` or after `close`, does nothing. `run_batch` calls it
whenever the flight did not end normally, before `close`. Rig failures (no link, a parameter not
confirmed) raise `esm.errors.RigError`; bad input raises `esm.errors.EsmError`.

Optional capabilities are Protocols of their own, tested with `isinstance` (never `hasattr`):
`CompiledRig` (the sim: many ticks per call through a compiled pipeline), `TruthRig` (reports
true state beside the estimate, for telemetry), `ScoredRig` (Appendix A component totals),
`DrawableRig` (airframe and scene geometry for the viewer), `InternalsRig` (controller
internals for logging), `RateRig` (a fixed-tick rig that can step at the mission's control rate;
`run_batch` sets it before `connect`), `RunFolderRig` (a rig that keeps files of its own in the
run's folder: the experiment hands it a `RunContext` before `connect`; a rig flown outside an
experiment gets none and picks its own folder).
The contract every rig must meet is tests/rigs/contract.py (`RigContract`, inherited per rig).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from esm.tracking.calibration import CameraCalibration

from esm.control.gains import GainSpace
from esm.mission.program import CompiledProgram
from esm.vocabulary import RIG_EVENTS, Activity

__all__ = [
    "RIG_EVENTS",
    "Activity",
    "Commands",
    "CompiledRig",
    "DrawableRig",
    "InternalsRig",
    "PipelineArrays",
    "RateRig",
    "Rig",
    "RigCapabilities",
    "RigEvent",
    "RunContext",
    "RunFolderRig",
    "ScoredRig",
    "TruthRig",
]


@dataclass
class Commands:
    """Per-vehicle commands for one tick (N = batch size).

    activity: (N,) int8 `Activity` values; setpoint: (4, N) float64 rows n_sp, e_sp, h_sp [m] and
    yaw_sp [rad] (already rate limited); scoring: (N,) bool, fitness accumulates where true and
    restarts from zero where it turns true (a new attempt);
    running: (N,) bool, false for vehicles whose run has ended (the rig may skip them).
    """

    activity: np.ndarray
    setpoint: np.ndarray
    scoring: np.ndarray
    running: np.ndarray


@dataclass(frozen=True)
class RigEvent:
    vehicle: int
    name: str
    detail: str = ""


@dataclass(frozen=True)
class RigCapabilities:
    """What a rig can do, read by the engine: `max_batch` vehicles per batch (`run_batch`
    refuses more); `realtime` rigs fly on the wall clock (the engine's default clock is then a
    `RealTimeClock`, else a `SimClock`); `events`: the rig events it may raise (an undeclared
    event is a RigError); `self_paced`: the rig's `step` itself waits for the next tick (on the
    wall clock or the vehicle's own clock, as the MAVLink rig does), so the engine only counts
    ticks (a `SimClock`) and never sleeps on top of it."""

    max_batch: int
    realtime: bool
    events: tuple[str, ...] = field(default_factory=tuple)
    self_paced: bool = False

    @property
    def exclusive(self) -> bool:
        """One vehicle (`max_batch` 1) or the wall clock (`realtime`): the rig is flown from one
        process at a time -- experiments and studies refuse a pool executor for it (two processes
        would fly one vehicle at once)."""
        return self.max_batch == 1 or self.realtime


@runtime_checkable
class Rig(Protocol):
    capabilities: RigCapabilities
    #: the tunable parameters `load` takes (names, units, initialisation box): the optimiser, the
    #: store, `--gains` files and export take them from here
    gain_space: GainSpace

    def connect(self, batch: int, seeds: np.ndarray) -> None:
        """Open the rig for `batch` vehicles; `seeds: (batch,) int64` fix each noise stream."""

    def preflight(self) -> list[str]:
        """Check the rig is ready; return problems (empty when ready)."""

    def configure_stage(self, tether_length_m: float, attach_below_centre_m: float,
                        fitness_limits: np.ndarray) -> None:
        """Set the active tether and the Appendix A limits `(14,)` float64 (order of
        `esm.mission.schema.FitnessLimits`) before a stage is flown."""

    def load(self, vehicles: np.ndarray, gains: np.ndarray) -> None:
        """Load controllers: `vehicles: (M,) int`, `gains: (M, len(gain_space)) float64` in the
        order of `gain_space.names` (see esm.control.gains)."""

    def reset(self, vehicles: np.ndarray) -> None:
        """Put `vehicles` back at the start pose, landed and disarmed."""

    def step(self, commands: Commands, signals: np.ndarray, dt_s: float) -> list[RigEvent]:
        """Advance one tick; write rig rows of `signals: (N_SIGNALS, N)`; return events."""

    def abort(self) -> None:
        """Make every vehicle safe now (stop, land or disarm); idempotent; safe before `connect`."""

    def close(self) -> None:
        """Release the rig."""


@dataclass
class PipelineArrays:
    """The engine's arrays a compiled pipeline reads and writes in place (N vehicles, D nesting
    depths, K sampled vehicles, T ticks per lockstep chunk):

    commands: the tick's `Commands`; values: (N_SIGNALS, N) signal rows; target: (4, N) waypoint
    target n, e, h [m], yaw [rad]; slew: (4,) max setpoint step per tick; entered_at: (N, D) [s]
    when each depth's state was entered; attempt_start: (N,) [s]; leaf: (N,) int64 current leaf;
    vticks: (N,) int64 ticks each vehicle has done (updated); fired: (N,) int64 out: the local
    transition id that holds, or -1; sample_vehicles: (K,) int64; samples: (T, N_SIGNALS, K) and
    sample_truth: (T, N_TRUTH, K) out: per-tick samples in lockstep mode."""

    commands: Commands
    values: np.ndarray
    target: np.ndarray
    slew: np.ndarray
    entered_at: np.ndarray
    attempt_start: np.ndarray
    leaf: np.ndarray
    vticks: np.ndarray
    fired: np.ndarray
    sample_vehicles: np.ndarray
    samples: np.ndarray
    sample_truth: np.ndarray


@runtime_checkable
class CompiledRig(Rig, Protocol):
    """A rig whose physics, sensing, control, fitness, the engine's numeric tick and the guards
    run compiled over many ticks per call (the sim). The engine uses it with a simulated clock."""

    #: event name -> bit of the compiled event mask
    event_bits: dict[str, int]

    def run_mission_ticks(self, arrays: PipelineArrays, program: CompiledProgram, limit_ticks: int,
                          lockstep: bool) -> tuple[int, list[RigEvent]]:
        """Advance until a transition holds or an event is raised (lockstep: after the first such
        tick, at most `len(arrays.samples)` ticks; else each vehicle to its own) or
        `limit_ticks`; return (ticks done, events)."""


@runtime_checkable
class TruthRig(Rig, Protocol):
    """A rig that reports true state beside the estimate: `truth: (N_TRUTH, N)` as of the last
    tick, rows named by `truth_names` (the engine hands observers its samples)."""

    truth: np.ndarray
    truth_names: tuple[str, ...]


@runtime_checkable
class ScoredRig(Rig, Protocol):
    """A rig that reports the Appendix A component totals of the running attempt."""

    def fitness_components(self, vehicle: int) -> dict[str, float]:
        """Component name -> total so far (their sum is the `fitness` signal)."""


@runtime_checkable
class DrawableRig(Rig, Protocol):
    """Geometry for the viewer (`esm.telemetry`)."""

    def airframe(self) -> dict[str, Any]:
        """motors `(n_motors, 3)` x forward, y right [m] and spin; rotor_radius [m]; tether_attach [m]."""

    def fan(self) -> dict[str, float] | None:
        """Fan position n, e [m], azimuth and sweep [rad], speed [m/s]; None: no fan."""


@runtime_checkable
class CameraRig(Rig, Protocol):
    """A rig whose position comes from camera frames it can show observers (the sim's rendered
    camera): `set_frame_observer(fn)` calls `fn(vehicle, frame, record)` per frame (an
    `esm.tracking` Frame and TrackRecord; None removes it); `camera_record_every` is the profile's
    wish for images in a recording (every Nth frame, 0: none); `calibration` is the camera's
    `esm.tracking.calibration.CameraCalibration` (the viewer draws the floor grid through it)."""

    camera_record_every: int
    calibration: CameraCalibration

    def set_frame_observer(self, observer: Any) -> None:
        """Call `observer(vehicle, frame, record)` for every frame (None: stop)."""


@dataclass(frozen=True)
class RunContext:
    """What the experiment tells a rig about the run it flies for: `run_dir`, the run's folder
    (the store, the summary), where a rig may keep files of its own (a real vehicle's saved
    original parameters and its log)."""

    run_dir: Path


@runtime_checkable
class RunFolderRig(Rig, Protocol):
    """A rig that keeps files in the run's folder; `esm.engine.batch.run_batch(context=...)` calls
    `set_run_context` before `connect` (the experiment passes its `RunContext`). Without one the
    rig chooses its own folder."""

    def set_run_context(self, context: RunContext) -> None:
        """Keep the rig's files in `context.run_dir` from the next `connect` on."""


@runtime_checkable
class RateRig(Rig, Protocol):
    """A rig with a fixed control tick `dt_s` [s] that can be set to another control rate (the
    sim: physics substeps as needed). `set_control_rate` runs before `connect`; a rate the rig
    cannot step at raises ValueError naming the limit."""

    dt_s: float

    def set_control_rate(self, rate_hz: float) -> None:
        """Step at `rate_hz` [Hz] from the next `connect` on."""


@runtime_checkable
class InternalsRig(Rig, Protocol):
    """A rig that exposes controller internals for logging, as of the last tick."""

    def telemetry(self, vehicles: np.ndarray) -> dict[str, np.ndarray]:
        """Read-only arrays for `vehicles` (K,): e.g. pid (4, K), pwm (n_motors, K) [PWM]."""
