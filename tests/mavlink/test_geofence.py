"""The setpoint fence on any box and tether (a property test: a point inside both, or a
ValueError when they do not meet), its profile checks (tether_margin >= 0; take-off and reset
heights inside the fence at configure_stage, a located error), and the take-off altitude clamped
into it over a real socket (the vehicle's STATUSTEXT says where it climbs to)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esm.errors import EsmError
from esm.fitness.appendix_a import DEFAULT_LIMITS
from esm.mission.yamlsrc import load_yaml
from esm.rigs.base import Activity
from esm.rigs.mavlink.geofence import Fence
from esm.rigs.mavlink.rig import MavlinkRig
from tests.mavlink.conftest import ROOT, Vehicle, write_profile
from tests.mavlink.test_profile_keys import _connect, _log, _ticks

LIMITS = np.array(DEFAULT_LIMITS)
span = st.tuples(st.floats(-3, 3), st.floats(0.01, 3)).map(lambda t: (t[0], t[0] + t[1]))


@settings(max_examples=400, deadline=None)
@given(n_m=span, e_m=span, h_m=span, tether=st.floats(0.05, 3.0), attach=st.floats(0.0, 0.3),
       margin=st.floats(0.0, 0.04), p=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50)))
def test_any_fence_either_holds_its_setpoints_or_refuses_to_exist(
        n_m: tuple[float, float], e_m: tuple[float, float], h_m: tuple[float, float], tether: float,
        attach: float, margin: float, p: tuple[float, float, float]) -> None:
    """Boxes anywhere (most do not contain the anchor column): where the box and the tether ball
    meet, every clamped point is in both; where they do not, the fence cannot be built (before,
    `clamp` returned the box-clipped ball centre, outside the ball)."""
    # the box point nearest the ball's centre (0, 0, attach): the two meet iff it is within reach
    near = (min(max(0.0, n_m[0]), n_m[1]), min(max(0.0, e_m[0]), e_m[1]), min(max(attach, h_m[0]), h_m[1]))
    apart_m = math.dist(near, (0.0, 0.0, attach))
    if apart_m > tether - margin + 1e-12:
        with pytest.raises(ValueError, match="do not meet"):
            Fence(n_m, e_m, h_m, tether, attach, margin)
        return
    if apart_m > tether - margin - 1e-12:
        return  # touching to rounding: either answer is right
    fence = Fence(n_m, e_m, h_m, tether, attach, margin)
    got = fence.clamp(*p)
    assert fence.contains(*got), (got, fence)
    if fence.contains(*p, tol=0.0):
        assert got == p


def test_the_reviewers_fences() -> None:
    """A box north of the short tether's reach, and a negative margin: refused."""
    with pytest.raises(ValueError, match=r"do not meet \(0\.42 m apart\)"):
        Fence((-1.3, 1.3), (-1.3, 1.3), (0.5, 1.7), 0.22, 0.08)
    with pytest.raises(ValueError, match="do not meet"):
        Fence((0.6, 1.3), (-1.3, 1.3), (0.0, 1.7), 0.22, 0.08)
    with pytest.raises(ValueError, match=r"tether_margin: expected a length >= 0.*got -0\.05 m"):
        Fence((-1.3, 1.3), (-1.3, 1.3), (0.0, 1.7), 0.22, 0.08, -0.05)
    fence = Fence((-1.3, 1.3), (-1.3, 1.3), (0.0, 1.7), 0.22, 0.08, 0.02)
    assert fence.heights_at(0.0, 0.0) == pytest.approx((0.0, 0.28))
    assert fence.heights_at(0.2, 0.0) == pytest.approx((0.08, 0.08))
    assert fence.heights_at(0.21, 0.0) is None


def _rig(tmp_path: Path, **changes: str) -> MavlinkRig:
    return MavlinkRig.from_profile(load_yaml(write_profile(tmp_path, 5760, **changes)))


def test_profile_fence_errors_are_located(tmp_path: Path) -> None:
    path = write_profile(tmp_path, 5760, tether_margin="-5 cm")
    with pytest.raises(EsmError, match=r"mavlink-test\.yaml:\d+:\d+ tether_margin: expected a length >= 0"):
        MavlinkRig.from_profile(load_yaml(path))
    rig = _rig(tmp_path / "a", takeoff_height="3 m", reset_height="35 cm")
    with pytest.raises(EsmError) as err:
        rig.configure_stage(0.22, 0.08, LIMITS)  # the OSE tether: heights 0 to 0.3 m above the start pose
    lines = str(err.value).splitlines()
    assert len(lines) == 2
    assert lines[0].split(" ", 1)[1].startswith("takeoff_height: 3 m is outside the geofence above the start "
                                                "pose on this stage's tether (0.22 m, attached 0.08 m below the "
                                                "centre, tether_margin 0 m): expected a height from 0 m to 0.3 m")
    assert "reset_height: 0.35 m is outside" in lines[1]
    text = (tmp_path / "a" / "mavlink-test.yaml").read_text().splitlines()
    for line, key in zip(lines, ("takeoff_height", "reset_height"), strict=True):
        row = int(line.split(":")[1])  # file:line:column
        assert text[row - 1].startswith(f"{key}:"), (line, text[row - 1])
    rig = _rig(tmp_path / "b", geofence="{n: [-1.3 m, 1.3 m], e: [-1.3 m, 1.3 m], h: [50 cm, 1.7 m]}")
    with pytest.raises(EsmError, match=r"mavlink-test\.yaml:\d+:\d+ geofence: the geofence box .* do not meet"):
        rig.configure_stage(0.22, 0.08, LIMITS)


def test_the_shipped_profiles_fit_the_shortest_tether() -> None:
    """mavlink-arducopter's reset_height was 30 cm: outside the OSE fence (22 cm tether, 8 cm
    attachment, 2 cm margin: 28 cm)."""
    for name in ("mavlink-arducopter", "mavlink-sim"):
        rig = MavlinkRig.from_profile(load_yaml(ROOT / "rigs" / f"{name}.yaml"))
        rig.configure_stage(0.22, 0.08, LIMITS)
        assert rig.fence.contains(0.0, 0.0, rig.profile.reset_height)


@pytest.fixture(scope="module")
def fence_vehicle() -> Iterator[Vehicle]:
    v = Vehicle()
    yield v
    v.stop()


def test_the_take_off_altitude_is_clamped_into_the_fence(fence_vehicle: Vehicle, tmp_path: Path) -> None:
    """A climb to 0.6 m on a 30 cm tether attached 5 cm below the centre: NAV_TAKEOFF asks for
    0.35 m, the fence's top above the start pose (before: 0.60 m, past the tether)."""
    rig = _connect(tmp_path, fence_vehicle.port)
    try:
        rig.configure_stage(0.30, 0.05, LIMITS)
        _ticks(rig, Activity.IDLE, 25)
        _ticks(rig, Activity.ARM, 500, until="armed")
        assert rig.link is not None and rig.link.armed
        _ticks(rig, Activity.CLIMB, 150, h_m=0.6)
        _ticks(rig, Activity.LAND, 400)
    finally:
        rig.close()
    log = _log(tmp_path)
    assert "Takeoff to 0.35 m" in log and "Takeoff to 0.60 m" not in log
    assert "take-off to 0.600 m: 0.350 m, the geofence's limit" in log
