"""Rig profile of the simulated testbed: vehicle, motors, aerodynamics, sensors, fan, power, faults.

A profile is YAML (`rigs/sim-hexacopter.yaml`) whose quantities carry units (`1.6 kg`, `22 cm`,
`5 m/s`); they are parsed with `esm.units.parse_quantity` against the expected dimension and
stored in SI (radians). `SimProfile.to_arrays()` packs it for the kernel (`layout.P_*`, `M_*`).
Frames: body FRD (x forward, y right, z down); motor angles are measured from the nose,
clockwise seen from above; spin +1 is clockwise seen from above.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from esm.errors import EsmError, Problem, did_you_mean
from esm.quantity import Quantity
from esm.rigs.sim import layout as L
from esm.units import (
    ACCELERATION,
    ANGLE,
    ANGULAR_RATE,
    CURRENT,
    DIMENSIONLESS,
    FORCE,
    FREQUENCY,
    LENGTH,
    MASS,
    TIME,
    VELOCITY,
)

Length = Annotated[float, Quantity(LENGTH)]
Mass = Annotated[float, Quantity(MASS)]
Time = Annotated[float, Quantity(TIME)]
Angle = Annotated[float, Quantity(ANGLE)]
Rate = Annotated[float, Quantity(ANGULAR_RATE)]
Speed = Annotated[float, Quantity(VELOCITY)]
Accel = Annotated[float, Quantity(ACCELERATION)]
Current = Annotated[float, Quantity(CURRENT)]
Freq = Annotated[float, Quantity(FREQUENCY)]
Ratio = Annotated[float, Quantity(DIMENSIONLESS)]
Inertia = Annotated[float, Quantity(MASS * LENGTH**2)]
ThrustCoef = Annotated[float, Quantity(FORCE * TIME**2 / ANGLE**2)]
TorqueCoef = Annotated[float, Quantity(FORCE * LENGTH * TIME**2 / ANGLE**2)]
LinDrag = Annotated[float, Quantity(FORCE / VELOCITY)]
QuadDrag = Annotated[float, Quantity(FORCE / VELOCITY**2)]
RotDrag = Annotated[float, Quantity(FORCE * LENGTH / ANGULAR_RATE)]


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Airframe(_M):
    mass: Mass
    inertia: tuple[Inertia, Inertia, Inertia]  # Ixx, Iyy, Izz (body FRD)
    arm_length: Length
    rest_height: Length  # height of the centre above the floor when landed
    rotor_height: Length  # rotor plane above the centre (for ground effect)
    tether_offset: Length  # tether attachment below the centre


class Motors(_M):
    angles: list[Angle]
    spin: list[int]
    time_constant: Time
    thrust_coefficient: ThrustCoef  # T = k_T w^2
    torque_coefficient: TorqueCoef  # Q = k_Q w^2
    omega_max: Rate
    omega_idle: Rate
    pwm_min: float = 1090.0
    pwm_max: float = 1950.0
    rotor_radius: Length
    ground_effect_cap: Ratio

    @model_validator(mode="after")
    def _check(self) -> Motors:
        if len(self.angles) != len(self.spin):
            raise ValueError(f"motors: {len(self.angles)} angles but {len(self.spin)} spins")
        if not 3 <= len(self.angles) <= L.MAX_MOTORS:
            raise ValueError(f"motors: expected 3..{L.MAX_MOTORS} motors, got {len(self.angles)}")
        if any(s not in (-1, 1) for s in self.spin):
            raise ValueError(f"motors.spin: expected +1/-1 per motor, got {self.spin}")
        if self.ground_effect_cap < 1.0:
            raise ValueError("motors.ground_effect_cap: expected >= 1")
        return self


class Aero(_M):
    drag_linear: LinDrag
    drag_quadratic: QuadDrag
    rotational_damping: RotDrag


class Controller(_M):
    collective_trim_pwm: float
    delta_limit_pwm: float = 300.0
    error_limit_h: Length
    error_limit_attitude: Angle
    error_limit_position: Length
    tilt_setpoint_limit: Angle
    reset_yaw: Angle  # reset puts yaw uniformly within +-this


class Sensors(_M):
    imu_rate: Freq
    imu_attitude_noise: Angle
    accel_noise: Accel
    rangefinder_rate: Freq
    rangefinder_noise: Length
    complementary_k_position: Ratio
    complementary_k_velocity: Freq
    camera_rate: Freq
    camera_latency: Time
    camera_noise: Length


class Fan(_M):
    north: Length
    east: Length
    azimuth: Angle  # direction the fan blows at the centre of its sweep (from north, clockwise)
    sweep: Angle  # total traversal angle
    period: Time
    speed: Speed
    beam_width: Angle  # 1-sigma angular half-width of the jet
    turbulence: Ratio  # turbulence std as a fraction of the local wind speed
    turbulence_time: Time


class Power(_M):
    idle_current: Current  # per armed motor
    hover_current: Current  # total, at hover thrust (current ~ thrust^1.5)


class Faults(_M):
    camera_dropout_rate: Freq = 0.0
    camera_dropout_duration: Time = 0.5
    link_drop_rate: Freq = 0.0
    link_drop_duration: Time = 0.5
    rangefinder_spike_probability: Ratio = 0.0
    rangefinder_spike: Length = 0.5
    rangefinder_reject: Length = 0.3


class Simulation(_M):
    control_rate: Freq
    substeps: int = Field(ge=1, le=32)
    gravity: Accel


class SimProfile(_M):
    name: str
    airframe: Airframe
    motors: Motors
    aero: Aero
    controller: Controller
    sensors: Sensors
    fan: Fan
    power: Power
    faults: Faults = Faults()
    simulation: Simulation

    @model_validator(mode="after")
    def _check(self) -> SimProfile:
        if abs(self.sensors.imu_rate - self.simulation.control_rate) > 1e-9:
            raise ValueError("sensors.imu_rate: the kernel samples the IMU every control tick")
        lat_ticks = self.sensors.camera_latency * self.simulation.control_rate
        if lat_ticks > L.RING - 2:
            raise ValueError(f"sensors.camera_latency: at most {L.RING - 2} control ticks")
        return self

    @property
    def n_motors(self) -> int:
        return len(self.motors.angles)

    def hover_pwm(self) -> float:
        """PWM at which the motors together carry the weight (no ground effect)."""
        m = self.motors
        weight = self.airframe.mass * self.simulation.gravity
        w = math.sqrt(weight / (self.n_motors * m.thrust_coefficient))
        frac = (w - m.omega_idle) / (m.omega_max - m.omega_idle)
        return m.pwm_min + frac * (m.pwm_max - m.pwm_min)

    def to_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """`(params (N_PARAMS,), motors (MAX_MOTORS, N_MCOLS))` float64 for the kernel."""
        a, m, s, f = self.airframe, self.motors, self.sensors, self.fan
        c, fl = self.controller, self.faults
        p = np.zeros(L.N_PARAMS)
        p[L.P_MASS] = a.mass
        p[L.P_IXX], p[L.P_IYY], p[L.P_IZZ] = a.inertia
        p[L.P_G] = self.simulation.gravity
        p[L.P_NMOT] = self.n_motors
        p[L.P_TAU_MOT] = m.time_constant
        p[L.P_KT], p[L.P_KQ] = m.thrust_coefficient, m.torque_coefficient
        p[L.P_WMAX], p[L.P_WIDLE] = m.omega_max, m.omega_idle
        p[L.P_PWM_MIN], p[L.P_PWM_MAX] = m.pwm_min, m.pwm_max
        p[L.P_PWM_TRIM], p[L.P_DELTA_LIM] = c.collective_trim_pwm, c.delta_limit_pwm
        p[L.P_ROTOR_R], p[L.P_ROTOR_DZ] = m.rotor_radius, a.rotor_height
        p[L.P_GE_CAP] = m.ground_effect_cap
        p[L.P_DRAG_LIN], p[L.P_DRAG_QUAD] = self.aero.drag_linear, self.aero.drag_quadratic
        p[L.P_DRAG_ROT] = self.aero.rotational_damping
        p[L.P_H_REST], p[L.P_TETHER_DZ] = a.rest_height, a.tether_offset
        p[L.P_DT] = 1.0 / self.simulation.control_rate
        p[L.P_NSUB] = self.simulation.substeps
        p[L.P_IMU_SIGMA], p[L.P_ACC_SIGMA] = s.imu_attitude_noise, s.accel_noise
        p[L.P_RF_RATE], p[L.P_RF_SIGMA] = s.rangefinder_rate, s.rangefinder_noise
        p[L.P_CF_K1], p[L.P_CF_K2] = s.complementary_k_position, s.complementary_k_velocity
        p[L.P_CAM_RATE], p[L.P_CAM_SIGMA] = s.camera_rate, s.camera_noise
        p[L.P_CAM_LAT] = round(s.camera_latency * self.simulation.control_rate)
        p[L.P_FAN_N], p[L.P_FAN_E], p[L.P_FAN_AZ0] = f.north, f.east, f.azimuth
        p[L.P_FAN_SWEEP], p[L.P_FAN_PERIOD], p[L.P_FAN_SPEED] = f.sweep, f.period, f.speed
        p[L.P_FAN_BEAM] = f.beam_width
        p[L.P_TURB_SIGMA], p[L.P_TURB_TAU] = f.turbulence, f.turbulence_time
        p[L.P_I_IDLE], p[L.P_I_HOVER] = self.power.idle_current, self.power.hover_current
        p[L.P_T_HOVER] = a.mass * self.simulation.gravity / self.n_motors
        p[L.P_DROP_RATE], p[L.P_DROP_DUR] = fl.camera_dropout_rate, fl.camera_dropout_duration
        p[L.P_LINK_RATE], p[L.P_LINK_DUR] = fl.link_drop_rate, fl.link_drop_duration
        p[L.P_SPIKE_PROB], p[L.P_SPIKE_MAG] = fl.rangefinder_spike_probability, fl.rangefinder_spike
        p[L.P_SPIKE_REJECT] = fl.rangefinder_reject
        p[L.P_ERR_H], p[L.P_ERR_ATT] = c.error_limit_h, c.error_limit_attitude
        p[L.P_ERR_POS], p[L.P_TILT_SP] = c.error_limit_position, c.tilt_setpoint_limit
        p[L.P_RESET_YAW] = c.reset_yaw
        advance = 2.0 * math.pi * p[L.P_DT] / f.period
        p[L.P_FAN_ROT_C], p[L.P_FAN_ROT_S] = math.cos(advance), math.sin(advance)
        mot = np.zeros((L.MAX_MOTORS, L.N_MCOLS))
        for i, (ang, spin) in enumerate(zip(m.angles, m.spin, strict=True)):
            mot[i, L.M_X] = a.arm_length * math.cos(ang)
            mot[i, L.M_Y] = a.arm_length * math.sin(ang)
            mot[i, L.M_SPIN] = spin
            # mixer: +delta_phi rolls right (raise the left, y<0, motors); +delta_theta pitches
            # nose up (raise the front motors); +delta_psi yaws clockwise (speed up the
            # counter-clockwise motors, whose reaction torque is clockwise)
            mot[i, L.M_ROLL] = -math.sin(ang)
            mot[i, L.M_PITCH] = math.cos(ang)
            mot[i, L.M_YAW] = -spin
        return p, mot

    def with_changes(self, **sections: dict[str, Any]) -> SimProfile:
        """A copy with some fields of some sections replaced (SI values), e.g.
        `profile.with_changes(faults={'camera_dropout_rate': 1.0})`."""
        update = {sec: getattr(self, sec).model_copy(update=vals) for sec, vals in sections.items()}
        return self.model_copy(update=update)


def profile_from_source(source: Any) -> SimProfile:
    """`SimProfile` from a located YAML `esm.mission.yamlsrc.Source`; the rig-profile key
    `plugin` is dropped. Every invalid field becomes one `Problem` at its file:line:column."""
    data = source.data
    if not isinstance(data, dict):
        raise EsmError(Problem(source.where(()), "", "a rig profile is a mapping of sections"))
    data = {k: v for k, v in data.items() if k != "plugin"}
    try:
        return SimProfile.model_validate(data)
    except ValidationError as exc:
        raise EsmError(_problems(exc, source, data)) from None


def _problems(exc: ValidationError, source: Any, data: dict[str, Any]) -> list[Problem]:
    out: list[Problem] = []
    for err in exc.errors(include_url=False):
        path: list[str | int] = []
        node: Any = data
        model: Any = SimProfile
        for part in err["loc"]:
            in_map = isinstance(node, dict) and part in node
            if in_map or (isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)):
                node = node[part]
            else:
                break
            path.append(part)
            field = getattr(model, "model_fields", {}).get(part) if isinstance(part, str) else None
            model = field.annotation if field is not None else None
        dotted = ".".join(str(p) for p in path)
        kind = err["type"]
        if kind == "extra_forbidden" and path:
            key = str(path[-1])
            parent = ".".join(str(p) for p in path[:-1])
            owner: Any = SimProfile
            for part in path[:-1]:
                f = getattr(owner, "model_fields", {}).get(part)
                owner = f.annotation if f is not None else None
            known = list(getattr(owner, "model_fields", {}))
            hint = did_you_mean(key, known) or (f"; expected one of: {', '.join(known)}" if known else "")
            out.append(Problem(source.where(path, key=True), parent, f"unknown key '{key}'{hint}"))
        elif kind == "missing":
            out.append(Problem(source.where(path), dotted, f"missing required key '{err['loc'][-1]}'"))
        else:
            msg = err["msg"].removeprefix("Value error, ")
            if kind not in ("value_error", "assertion_error"):
                msg += f", got {err.get('input')!r}"
            out.append(Problem(source.where(path), dotted, msg))
    return out


def load_profile(path: str | Path) -> SimProfile:
    """Read a rig profile YAML with the located loader (`esm.mission.yamlsrc.load_yaml`)."""
    from esm.mission.yamlsrc import load_yaml

    return profile_from_source(load_yaml(Path(path)))
