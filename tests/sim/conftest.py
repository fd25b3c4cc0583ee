import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from esm.rigs.base import Activity, Commands
from esm.rigs.sim.profile import SimProfile, load_profile
from esm.rigs.sim.rig import SimRig
from esm.signals import N_SIGNALS


@pytest.fixture(scope="session")
def hex_profile() -> SimProfile:
    return load_profile("rigs/sim-hexacopter.yaml")


@pytest.fixture(scope="session")
def calm_profile(hex_profile: SimProfile) -> SimProfile:
    """No fan, no drag: for checks against closed-form physics."""
    return hex_profile.with_changes(
        fan={"speed": 0.0},
        aero={"drag_linear": 0.0, "drag_quadratic": 0.0, "rotational_damping": 0.0})


def make_rig(profile: SimProfile, n: int = 1, tether: float = 0.22, gains=None,
             seeds=None) -> SimRig:
    rig = SimRig(profile, tether_length_m=tether)
    rig.connect(n, np.arange(n) if seeds is None else np.asarray(seeds))
    if gains is not None:
        rig.load(np.arange(n), np.broadcast_to(gains, (n, 18)))
    return rig


def commands(n: int, activity: Activity, h: float = 0.2, yaw: float = 0.0) -> Commands:
    sp = np.zeros((4, n))
    sp[2], sp[3] = h, yaw
    return Commands(np.full(n, activity, dtype=np.int64), sp, np.ones(n, bool), np.ones(n, bool))


def signals(n: int) -> np.ndarray:
    return np.zeros((N_SIGNALS, n))
