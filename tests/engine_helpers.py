"""Shared helpers for engine tests: write small trajectories for the scripted rig."""

from __future__ import annotations

from pathlib import Path

import yaml

NOMINAL = Path(__file__).parent.parent / "missions/trajectories/nominal.yaml"


def tilt_trajectory(tmp_path: Path, at_s: float, name: str = "tilt") -> Path:
    """The nominal OSE flight, but rolling to 75 deg over 0.5 s from `at_s`."""
    spec = yaml.safe_load(NOMINAL.read_text())
    rows = [r for r in spec["rows"] if r[0] < at_s]
    before = rows[-1]
    rows.append([at_s, *before[1:]])
    rows.append([at_s + 0.5, before[1], before[2], before[3], 75, 0, before[6], before[7]])
    rows.append([at_s + 2.0, 0, 0, 0, 0, 0, 20, 0])  # back on the floor, yaw inside the reset band
    rows.append([at_s + 80.0, 0, 0, 0, 0, 0, 20, 0])
    spec["rows"] = rows
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path
