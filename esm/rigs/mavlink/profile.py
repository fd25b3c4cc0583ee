"""Rig profile of a MAVLink vehicle (`rigs/mavlink-*.yaml`, `plugin: mavlink`), validated.

Keys (units written out, as in every profile; `MavlinkProfile` below is the authority):
  connection        pymavlink connection string (`tcp:127.0.0.1:5760`, `udpin:0.0.0.0:14550`,
                    `/dev/ttyACM0,115200`); loopback by default
  mavlink           2 (MAVLink 2 only: signing and the messages used need it)
  system_id, component_id           the vehicle's ids (the autopilot's component: messages from
                    any other component of the system are ignored); gcs_system_id /
                    gcs_component_id ours
  signing_key_file  optional file with the MAVLink 2 signing key (never printed or logged)
  clock             `realtime` (the mission's control rate on the wall clock) or `vehicle`
                    (ticks follow the vehicle's time_boot_ms: a sped-up SITL runs faster)
  lockstep          with clock: vehicle, grant the vehicle each tick (SYSTEM_TIME; `esm
                    sim-vehicle --lockstep`): the same records at any speedup and host load
  scheduling        optional: real-time scheduling of the rig's control loop while connected
                    (policy other | fifo | rr, priority 1..99, cpus, lock_memory, cpu_latency_us;
                    esm.scheduling);
                    `esm run --sched` replaces it
  seed_param        a vehicle parameter that restarts a simulated vehicle from a seed
                    (SIM_SEED of `esm sim-vehicle`): set to each flight's seed mod 2^24
  telemetry_rates   message name -> rate, requested with MAV_CMD_SET_MESSAGE_INTERVAL
  link              heartbeat_timeout, telemetry_timeout (older -> `link` 0, event link_lost),
                    connect_timeout
  params            timeout and retries of each confirmed PARAM_SET
  arena_origin      [x, y, z] of the mission's floor centre in the vehicle's local NED
  termination       what the rig does when the mission stops a flight: land | disarm | kill
  start_tolerance   how far from the start pose the rig still arms (and reset ends)
  takeoff_height, reset_height      heights of the take-off command and of the reset flight
                    (inside the geofence above the start pose on every stage's tether: checked
                    at configure_stage; a take-off elsewhere is clamped into the fence)
  reset_with_originals  the reset flight uses the vehicle's original gains (a candidate that
                    just failed may not fly it back); the candidate's are re-loaded before it arms
  geofence          n, e, h ranges no setpoint may leave; tether_margin (>= 0): setpoints stay
                    this far inside the tether's reach (box and reach must meet on each stage)
  tether_params     optional vehicle parameters for the tether length / attachment (the sim
                    vehicle's SIM_TETHER_LEN / SIM_TETHER_OFS); without them the operator fits it
  saturation_value  NAMED_VALUE_FLOAT name carrying the saturated-PID-output count (f_l), or none
  allowed_modes     modes the vehicle may be in when the rig takes it (anything else: refuse)
  vision_position   optional: forward the overhead camera's LED position to the vehicle as
                    VISION_POSITION_ESTIMATE (source rendered | camera index | video file | URL,
                    calibration, rate, lost_after_frames, recover_after_frames, led_above_centre,
                    position_std; esm.rigs.mavlink.vision)
  tunables          the gain space: one entry per gene in genome order (esm.control.gains),
                    its autopilot parameter, unit and bounds per firmware version
  firmware          the firmware version the run's gain space is named for (e.g. "4.6"):
                    needed when the tunables name parameters per version (the gain space is
                    stored with the run before any vehicle is connected); connect refuses a
                    vehicle whose reported version maps to other parameters, or none
A gene g in the genome box (0, upper] becomes the parameter value `offset + scale * g`;
without explicit scale/offset the box maps linearly onto [min, max] of the parameter.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from esm.control.gains import GAIN_NAMES, PAPER_GAIN_SPACE, GainSpace
from esm.errors import EsmError, Problem, did_you_mean
from esm.quantity import Quantity
from esm.rigs.mavlink.vision import VisionProfile
from esm.rigs.mavlink.wire import CopterMode, FirmwareVersion
from esm.scheduling import DEFAULT_PRIORITY, Policy, Scheduling
from esm.units import FREQUENCY, LENGTH, TIME

Length = Annotated[float, Quantity(LENGTH)]
Time = Annotated[float, Quantity(TIME, positive=True)]
Rate = Annotated[float, Quantity(FREQUENCY)]

_MESSAGES = ("ATTITUDE", "LOCAL_POSITION_NED", "SYS_STATUS", "BATTERY_STATUS", "EKF_STATUS_REPORT",
             "EXTENDED_SYS_STATE", "NAV_CONTROLLER_OUTPUT", "NAMED_VALUE_FLOAT")


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Link(_M):
    heartbeat_timeout: Time = 3.0
    telemetry_timeout: Time = 0.5
    connect_timeout: Time = 10.0


class SchedulingKey(_M):
    """`scheduling:` -- the control loop's policy while the rig is connected (esm.scheduling)."""

    policy: Literal["other", "fifo", "rr"] = "other"
    priority: int | None = Field(default=None, ge=0, le=99)  # None: 50 with fifo/rr (DEFAULT_PRIORITY)
    cpus: tuple[Annotated[int, Field(ge=0)], ...] | None = None
    lock_memory: bool = False
    cpu_latency_us: int | None = Field(default=None, ge=0)  # 0: idle CPUs poll (/dev/cpu_dma_latency)

    def spec(self) -> Scheduling:
        policy = Policy(self.policy)
        prio = self.priority if self.priority is not None else (0 if policy is Policy.OTHER else DEFAULT_PRIORITY)
        return Scheduling(policy, prio, self.cpus, self.lock_memory, self.cpu_latency_us)

    @model_validator(mode="after")
    def _check(self) -> SchedulingKey:
        self.spec()  # ValueError: a priority without fifo/rr, or 0 with them
        return self


class Params(_M):
    timeout: Time = 1.0
    retries: int = Field(default=3, ge=0, le=20)


class Fence(_M):
    n: tuple[Length, Length] = (-1.3, 1.3)
    e: tuple[Length, Length] = (-1.3, 1.3)
    h: tuple[Length, Length] = (0.0, 1.7)

    @model_validator(mode="after")
    def _ordered(self) -> Fence:
        for axis in ("n", "e", "h"):
            lo, hi = getattr(self, axis)
            if not lo < hi:
                raise ValueError(f"geofence.{axis}: expected [low, high] with low < high, got [{lo}, {hi}]")
        return self


class TetherParams(_M):
    length: str
    attach_below_centre: str | None = None


class ParamSpec(_M):
    param: str = Field(min_length=1, max_length=16)
    min: float
    max: float
    scale: float | None = None
    offset: float | None = None

    @model_validator(mode="after")
    def _box(self) -> ParamSpec:
        if not self.min <= self.max:
            raise ValueError(f"{self.param}: min {self.min} > max {self.max}")
        return self


class Tunable(_M):
    """One gene: its parameter (the same in every firmware version) or `versions`, a map from the
    first firmware version with that name to its spec; `source` cites where the bounds come from."""

    gene: str
    unit: str = ""
    source: str = ""
    param: str | None = Field(None, min_length=1, max_length=16)
    min: float | None = None
    max: float | None = None
    scale: float | None = None
    offset: float | None = None
    versions: dict[str, ParamSpec] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> Tunable:
        if self.gene not in GAIN_NAMES:
            raise ValueError(f"unknown gene '{self.gene}'{did_you_mean(self.gene, GAIN_NAMES)}")
        if (self.versions is None) == (self.param is None):
            raise ValueError(f"{self.gene}: give either param/min/max or versions")
        if self.param is not None and (self.min is None or self.max is None):
            raise ValueError(f"{self.gene}: param {self.param} needs min and max")
        for v in self.versions or {}:
            FirmwareVersion.parse(v)
        return self

    def spec(self, version: FirmwareVersion | None) -> ParamSpec:
        """The spec for a firmware version: the newest `versions` entry not newer than it."""
        if self.versions is None:
            assert self.param is not None and self.min is not None and self.max is not None
            return ParamSpec(param=self.param, min=self.min, max=self.max, scale=self.scale, offset=self.offset)
        usable = sorted((FirmwareVersion.parse(k), s) for k, s in self.versions.items()
                        if version is None or FirmwareVersion.parse(k) <= version)
        if not usable:
            oldest = min(self.versions, key=FirmwareVersion.parse)
            raise EsmError(f"tunable {self.gene}: firmware {version} is older than any version the profile maps "
                           f"(oldest: {oldest})")
        return usable[-1][1]


_NETWORK = re.compile(r"(tcp|tcpin|udp|udpin|udpout|udpbcast):[^:\s]+:\d{1,5}")
_SERIAL = re.compile(r"(/dev/\S+|COM\d+)(,\d+)?")


class MavlinkProfile(_M):
    plugin: Literal["mavlink"] = "mavlink"
    name: str
    doc: str = ""
    connection: str = "tcp:127.0.0.1:5760"
    mavlink: Literal[2] = 2

    @field_validator("connection")
    @classmethod
    def _connection(cls, value: str) -> str:
        """The pymavlink forms the rig opens: a network endpoint, or a serial device (pyserial)."""
        if _NETWORK.fullmatch(value):
            port = int(value.rpartition(":")[2])
            if not 0 <= port <= 65535:
                raise ValueError(f"port {port} of {value!r}: expected a TCP/UDP port 0..65535")
            return value
        if _SERIAL.fullmatch(value):
            return value
        raise ValueError(f"expected tcp:HOST:PORT, tcpin:, udp:, udpin:, udpout: or udpbcast:HOST:PORT, or a serial "
                         f"device with its baud rate (/dev/ttyACM0,115200; COM3,57600), got {value!r}")

    system_id: int = Field(default=1, ge=1, le=255)
    component_id: int = Field(default=1, ge=1, le=255)  # 0 is MAVLink's broadcast, never a sender
    gcs_system_id: int = Field(default=255, ge=1, le=255)
    gcs_component_id: int = Field(default=190, ge=0, le=255)
    signing_key_file: str | None = None
    clock: Literal["realtime", "vehicle"] = "realtime"
    lockstep: bool = False
    scheduling: SchedulingKey | None = None
    seed_param: str | None = None
    telemetry_rates: dict[str, Rate] = Field(default_factory=dict)
    link: Link = Field(default_factory=Link)
    params: Params = Field(default_factory=Params)
    arena_origin: tuple[Length, Length, Length] = (0.0, 0.0, 0.0)
    termination: Literal["land", "disarm", "kill"] = "land"
    start_tolerance: Length = 0.10
    reset_with_originals: bool = True
    takeoff_height: Length = 0.12
    reset_height: Length = 0.20
    geofence: Fence = Field(default_factory=Fence)
    tether_margin: Length = 0.0
    tether_params: TetherParams | None = None
    saturation_value: str | None = None
    allowed_modes: tuple[str, ...] = ("STABILIZE", "ALT_HOLD", "LOITER", "GUIDED", "LAND")
    vision_position: VisionProfile | None = None  # esm.rigs.mavlink.vision: VISION_POSITION_ESTIMATE forwarding
    tunables: list[Tunable]
    firmware: str | None = None

    @field_validator("firmware", mode="before")
    @classmethod
    def _firmware(cls, value: Any) -> Any:
        if isinstance(value, int | float) and not isinstance(value, bool):
            raise ValueError(f'write the version as a string, e.g. firmware: "{value}" (unquoted, 4.10 reads as 4.1)')
        if isinstance(value, str):
            try:
                FirmwareVersion.parse(value)
            except ValueError:
                raise ValueError(f"expected a version such as \"4.7\" or \"4.6.2\", got {value!r}") from None
        return value

    @field_validator("tether_margin")
    @classmethod
    def _margin(cls, value: float) -> float:
        if not value >= 0.0:
            raise ValueError(f"expected a length >= 0 (setpoints stay this far inside the tether's reach; a negative "
                             f"margin would move them beyond it), got {value:g} m")
        return value

    @model_validator(mode="after")
    def _check(self) -> MavlinkProfile:
        genes = [t.gene for t in self.tunables]
        if tuple(genes) != GAIN_NAMES:
            raise ValueError("tunables: expected one entry per gene in genome order "
                             f"({', '.join(GAIN_NAMES)}), got {', '.join(genes)}")
        unknown = [m for m in self.telemetry_rates if m not in _MESSAGES]
        if unknown:
            raise ValueError(f"telemetry_rates: unknown message {unknown[0]}; known: {', '.join(_MESSAGES)}")
        bad = [m for m in self.allowed_modes if m not in CopterMode.__members__]
        if bad:
            raise ValueError(f"allowed_modes: unknown mode {bad[0]}; known: {', '.join(CopterMode.__members__)}")
        if self.lockstep and self.clock != "vehicle":
            raise ValueError("lockstep: true needs clock: vehicle (the vehicle's clock is what steps in lockstep)")
        return self

    def resolved(self, version: FirmwareVersion | None) -> list[tuple[str, float, float, float, float]]:
        """Per gene (genome order): (param, min, max, scale, offset) for this firmware version."""
        out = []
        for k, t in enumerate(self.tunables):
            s = t.spec(version)
            upper = PAPER_GAIN_SPACE.upper[k]
            scale = s.scale if s.scale is not None else (s.max - s.min) / upper
            offset = s.offset if s.offset is not None else s.min
            out.append((s.param, s.min, s.max, scale, offset))
        return out

    def per_version(self) -> bool:
        """Some tunable names its parameter per firmware version."""
        return any(t.versions is not None for t in self.tunables)

    def named_for(self) -> FirmwareVersion | None:
        """The version a gain space without a connected vehicle is named for: `firmware`; None
        when every tunable has one parameter; EsmError when the names depend on the version and
        `firmware` is not given (never the newest mapping by default)."""
        if self.firmware is not None:
            return FirmwareVersion.parse(self.firmware)
        if self.per_version():
            raise EsmError(f"rig profile {self.name}: its tunables name parameters per firmware version, so the "
                           "run's gain space depends on the vehicle's; set `firmware:` to the vehicle's version "
                           "(esm rig check prints it)")
        return None

    def for_vehicle(self, version: FirmwareVersion | None) -> list[tuple[str, float, float, float, float]]:
        """`resolved` for the vehicle's reported `version`, which must map every tunable as
        `firmware` does (the run's gain space is named for it); EsmError otherwise, and when a
        per-version profile's vehicle reports no version."""
        if version is None and self.per_version():
            raise EsmError("the vehicle reported no firmware version (no AUTOPILOT_VERSION answer), and the "
                           "profile's tunables name parameters per version")
        got = self.resolved(version)
        if self.per_version() and self.firmware is not None:
            named = self.resolved(FirmwareVersion.parse(self.firmware))
            differ = [(a[0], b[0]) for a, b in zip(named, got, strict=True) if a != b]
            if differ:
                raise EsmError(f"the vehicle runs firmware {version}, the profile's gain space is named for firmware "
                               f"{self.firmware}: {differ[0][1]} where the profile says {differ[0][0]} ({len(differ)} "
                               f'tunables differ in name or bounds); set firmware: "{version}" for a new run')
        return got

    def gain_space(self, version: FirmwareVersion | None = None) -> GainSpace:
        """The genome box (gene units) named by the vehicle's parameters, for `version` (None:
        `named_for()`)."""
        res = self.resolved(version if version is not None else self.named_for())
        lower = tuple(max(0.0, (lo - off) / sc) if sc > 0 else 0.0 for _, lo, _, sc, off in res)
        upper = tuple((hi - off) / sc if sc > 0 else 0.0 for _, _, hi, sc, off in res)
        # parameter = gene (scale 1, offset 0, the genes in genome order): the vehicle runs the
        # paper's controller (esm sim-vehicle), and the paper's hand-tuned set applies to it
        identity = all(sc == 1.0 and off == 0.0 for *_, sc, off in res) and \
            tuple(t.gene for t in self.tunables) == GAIN_NAMES
        return GainSpace(names=tuple(p for p, *_ in res), units=tuple(t.unit for t in self.tunables),
                         lower=lower, upper=upper, paper_genes=identity)


def profile_from_source(source: Any) -> MavlinkProfile:
    """Validate a located YAML source; each problem at its file:line:column."""
    data = source.data
    if not isinstance(data, dict):
        raise EsmError(Problem(source.where(()), "", "a rig profile is a mapping"))
    try:
        return MavlinkProfile.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors(include_url=False):
            path: list[str | int] = []
            node: Any = data
            for part in err["loc"]:
                if (isinstance(node, dict) and part in node) or (
                        isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)):
                    node = node[part]  # type: ignore[index]
                    path.append(part)
                else:
                    break
            msg = err["msg"].removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                key = str(err["loc"][-1])
                problems.append(Problem(source.where([*path, key], key=True), ".".join(map(str, path)),
                                        f"unknown key '{key}'"))
                continue
            if err["type"] not in ("value_error", "assertion_error", "missing"):
                msg += f", got {err.get('input')!r}"
            problems.append(Problem(source.where(path), ".".join(map(str, err["loc"])), msg))
        raise EsmError(problems) from None


def load_profile(path: str | Path) -> MavlinkProfile:
    from esm.mission.yamlsrc import load_yaml

    return profile_from_source(load_yaml(Path(path)))
