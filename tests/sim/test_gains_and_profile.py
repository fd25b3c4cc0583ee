"""Gain genome, initialisation bounds and rig profiles."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from esm.control.gains import (
    GAIN_NAMES,
    HAND_TUNED,
    UPPER_BOUNDS,
    gain_unit,
    gains_from_dict,
    gains_to_dict,
    random_gains,
)
from esm.rigs.sim.profile import SimProfile, load_profile
from esm.units import UnitError

HEX = "rigs/sim-hexacopter.yaml"
QUAD = "rigs/sim-quadrotor.yaml"


def test_genome_order_is_dof_major_pid_minor():
    assert len(GAIN_NAMES) == 18
    assert GAIN_NAMES[:4] == ("roll_P", "roll_I", "roll_D", "pitch_P")
    assert GAIN_NAMES[-1] == "e_D"
    assert gain_unit("h_D") == "PWM*s/m"
    assert gain_unit("n_P") == "rad/m"


def test_init_bounds_are_lcmd_over_lerr():
    b = dict(zip(GAIN_NAMES, UPPER_BOUNDS, strict=True))
    assert b["roll_P"] == pytest.approx(300 / math.radians(15))
    assert b["yaw_D"] == pytest.approx(300 / math.radians(15))
    assert b["h_I"] == pytest.approx(3000.0)
    assert b["n_P"] == pytest.approx(math.radians(20) / 0.15)


def test_random_gains_lie_in_the_half_open_range():
    g = random_gains(np.random.default_rng(0), 500)
    assert g.shape == (500, 18)
    assert np.all(g > 0) and np.all(g <= UPPER_BOUNDS)


def test_hand_tuned_is_inside_the_bounds_and_round_trips():
    assert np.all(HAND_TUNED > 0) and np.all(HAND_TUNED <= UPPER_BOUNDS)
    np.testing.assert_array_equal(gains_from_dict(gains_to_dict(HAND_TUNED)), HAND_TUNED)
    with pytest.raises(KeyError):
        gains_from_dict({"roll_P": 1.0})


@pytest.mark.parametrize("path", [HEX, QUAD])
def test_profiles_hover_near_mid_pwm(path):
    p = load_profile(path)
    mid = 0.5 * (p.motors.pwm_min + p.motors.pwm_max)
    assert p.motors.pwm_min == 1090 and p.motors.pwm_max == 1950
    assert abs(p.hover_pwm() - mid) < 40
    params, motors = p.to_arrays()
    assert np.all(np.isfinite(params))
    # mixer columns sum to zero: roll/pitch/yaw commands do not change the collective
    n = p.n_motors
    assert np.allclose(motors[:n, 3:].sum(axis=0), 0.0, atol=1e-12)


def test_hexacopter_airframe_is_below_800_mm():
    p = load_profile(HEX)
    assert p.n_motors == 6
    assert 2 * p.airframe.arm_length < 0.8
    assert p.airframe.mass == pytest.approx(1.7)
    assert p.sensors.camera_latency == pytest.approx(0.032)


def test_profile_rejects_unknown_fields_and_wrong_units(tmp_path):
    import yaml
    with open(HEX) as fh:
        text = fh.read()
    data = yaml.safe_load(text)
    data["airframe"]["wingspan"] = "1 m"
    with pytest.raises(ValidationError, match="wingspan"):
        SimProfile.model_validate(data)
    data = yaml.safe_load(text)
    data["airframe"]["mass"] = "1.7 m"
    with pytest.raises((ValidationError, UnitError)):
        SimProfile.model_validate(data)
