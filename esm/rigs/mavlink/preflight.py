"""Preflight of a MAVLink vehicle, `esm rig check PROFILE` and `esm rig restore RUN_DIR`.

`run_checks(rig)` (the rig's `preflight()`, after `connect`) returns one `Check` per item:
heartbeat, autopilot version, every telemetry rate requested with MAV_CMD_SET_MESSAGE_INTERVAL
and acknowledged, estimator (EKF) ready, battery/supply reported, every tunable readable with
its original value saved in the run folder (done by `connect`, before anything is changed), the
vehicle's mode allowed by the profile, the vehicle disarmed on the floor.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from esm.errors import EsmError, ExitCode, RigError
from esm.rigs.base import RunContext
from esm.rigs.mavlink.wire import CopterMode, mav

_MSG_IDS = {
    "ATTITUDE": mav.MAVLINK_MSG_ID_ATTITUDE, "LOCAL_POSITION_NED": mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "SYS_STATUS": mav.MAVLINK_MSG_ID_SYS_STATUS, "BATTERY_STATUS": mav.MAVLINK_MSG_ID_BATTERY_STATUS,
    "EKF_STATUS_REPORT": mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    "EXTENDED_SYS_STATE": mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "NAV_CONTROLLER_OUTPUT": mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
    "NAMED_VALUE_FLOAT": mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
}
#: the least battery the preflight lets a session start with [% of capacity, BATTERY_STATUS
#: battery_remaining]. Assumed: the common LiPo practice of not discharging a pack below ~20 % of
#: its capacity (the "80 % rule"); a trial lasts about a minute, so this only refuses to start on
#: a nearly flat pack -- in flight the autopilot's own battery failsafes (BATT_LOW_*, BATT_CRT_*)
#: act. A vehicle that reports no percentage (-1; a bench supply) passes.
BATTERY_MIN_PERCENT = 20
_EKF_NEEDED = mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_POS_HORIZ_REL | mav.EKF_POS_VERT_ABS


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    detail: str


def _wait_for(link: Any, kind: str, timeout_s: float) -> Any:
    """The latest `kind`, asked for with MAV_CMD_REQUEST_MESSAGE (a paused vehicle streams nothing)."""
    link.last.pop(kind, None)
    link.command(mav.MAV_CMD_REQUEST_MESSAGE, float(_MSG_IDS[kind]), timeout_s=min(timeout_s, 1.0), retries=0)
    deadline = time.perf_counter() + timeout_s
    while kind not in link.last and time.perf_counter() < deadline:
        link.pump(0.01)
    return link.last.get(kind)


def request_rates(link: Any, p: Any, wait: bool) -> list[str]:
    """MAV_CMD_SET_MESSAGE_INTERVAL for every profile rate; with `wait`, the refused ones."""
    failed = []
    for name, hz in p.telemetry_rates.items():
        interval_us = 1e6 / hz if hz > 0 else -1.0
        if not wait:
            link.command_nowait(mav.MAV_CMD_SET_MESSAGE_INTERVAL, float(_MSG_IDS[name]), interval_us)
            continue
        res = link.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, float(_MSG_IDS[name]), interval_us,
                           timeout_s=p.params.timeout)
        if res != mav.MAV_RESULT_ACCEPTED:
            failed.append(f"{name} ({'no answer' if res is None else f'result {res}'})")
    link.flush()
    return failed


def run_checks(rig: Any, connect_problem: str | None = None) -> list[Check]:
    """One `Check` per item (module docstring). `connect_problem`: why `connect` stopped after the
    link was open (a tunable the vehicle does not have, a firmware older than the profile maps):
    `esm rig check` still shows every other row, and this one in "tunables readable"."""
    link, p = rig.link, rig.profile
    if link is None:
        return [Check("connection", False, "not connected (call connect first)")]
    rows = []
    hb = link.last.get("HEARTBEAT")
    mode = link.mode.name if isinstance(link.mode, CopterMode) else str(link.mode)
    rows.append(Check("heartbeat", hb is not None and link.age_s("HEARTBEAT") < p.link.heartbeat_timeout,
                      f"system {p.system_id}/{p.component_id} on {p.connection}, mode {mode}"
                      + (f", type {hb.type}, autopilot {hb.autopilot}" if hb is not None else "")))
    rows.append(Check("autopilot version", rig.version is not None,
                      f"firmware {rig.version}" if rig.version is not None else "no AUTOPILOT_VERSION answer"))
    failed = request_rates(link, p, wait=True)
    rows.append(Check("message intervals", not failed,
                      "refused: " + ", ".join(failed) if failed else
                      ", ".join(f"{k} {v:g} Hz" for k, v in p.telemetry_rates.items()) or "none requested"))
    ekf = _wait_for(link, "EKF_STATUS_REPORT", 3.0)
    ekf_ok = ekf is not None and (ekf.flags & _EKF_NEEDED) == _EKF_NEEDED and not ekf.flags & mav.EKF_CONST_POS_MODE
    rows.append(Check("estimator ready", ekf_ok,
                      "no EKF_STATUS_REPORT" if ekf is None else f"EKF flags 0x{ekf.flags:x}"))
    bat = _wait_for(link, "BATTERY_STATUS", 2.0) or link.last.get("SYS_STATUS")
    remaining = getattr(bat, "battery_remaining", -1) if bat is not None else None
    enough = remaining is None or remaining < 0 or remaining >= BATTERY_MIN_PERCENT
    rows.append(Check("battery", bat is not None and enough,
                      "no BATTERY_STATUS/SYS_STATUS" if bat is None else
                      f"remaining {remaining} %" if remaining is not None and remaining >= 0 else "remaining unknown"))
    n_orig = len(rig.originals or {})
    rows.append(Check("tunables readable", rig.originals is not None and n_orig >= len(rig.tunables),
                      f"{n_orig} parameters read, originals saved to {rig.run_dir / 'vehicle-params-original.json'}"
                      if rig.originals is not None else f"not read: {connect_problem or 'not connected'}"))
    rows.append(Check("mode allowed", mode in p.allowed_modes, f"{mode} (allowed: {', '.join(p.allowed_modes)})"))
    ext = _wait_for(link, "EXTENDED_SYS_STATE", 2.0)
    on_floor = ext is not None and ext.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    rows.append(Check("disarmed on the floor", not link.armed and on_floor,
                      f"{'armed' if link.armed else 'disarmed'}, "
                      f"{'landed' if on_floor else 'not reported landed'}"))
    if rig.vision is not None:
        src = link.param_read("EK3_SRC1_POSXY", p.params.timeout, p.params.retries)
        extnav = src is not None and round(src) == 6
        rows.append(Check("vision position", rig.vision.healthy and extnav,
                          f"{rig.vision.sent} VISION_POSITION_ESTIMATE sent ({rig.vision.reason or 'tracking'}); "
                          f"EK3_SRC1_POSXY {'not readable' if src is None else f'{src:g}'} (expected 6, ExternalNav)"))
    for row in rows:
        rig.log(f"preflight {row.name}: {'ok' if row.ok else 'FAIL'} ({row.detail})")
    return rows


def _open(profile_path: Path, files_from: Path | None = None) -> Any:
    """The MAVLink rig of the profile file; `files_from`: the profile file whose folder its relative
    files resolve against (default: its own)."""
    from esm.mission.yamlsrc import load_yaml
    from esm.plugins import RIGS, load_plugin

    source = load_yaml(profile_path)
    plugin = source.data.get("plugin") if isinstance(source.data, dict) else None
    if plugin != "mavlink":
        raise EsmError(f"{profile_path}: `esm rig` works on MAVLink profiles (plugin: mavlink), got plugin {plugin!r}")
    return load_plugin(RIGS, "mavlink").from_profile(source, files_from)


def check_command(profile_path: Path, out: Path | None) -> int:
    from esm.rigs.mavlink.rig_params import TunablesError

    name = profile_path.stem
    folder = out or Path("runs") / f"rig-check-{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    rig = _open(profile_path)
    rig.set_run_context(RunContext(folder))
    try:
        problem = None
        try:
            rig.connect(1, [0], flies=False)  # looks only: a vehicle found armed is left as it is
        except TunablesError as exc:  # stopped after the link opened: the table still shows every row
            problem = str(exc).removeprefix(f"rig {rig.name}: ")
        rows = run_checks(rig, problem)
    finally:
        rig.close()
    width = max(len(r.name) for r in rows)
    print(f"{'check':<{width}}  result  detail")
    for r in rows:
        print(f"{r.name:<{width}}  {'ok    ' if r.ok else 'FAIL  '}  {r.detail}")
    bad = [r.name for r in rows if not r.ok]
    if bad:
        print(f"rig {name}: not ready ({', '.join(bad)})", file=sys.stderr)
        return ExitCode.RIG_FAILURE
    print(f"rig {name}: ready", file=sys.stderr)
    return ExitCode.OK


def restore_command(folder: Path, profile_path: Path | None) -> int:
    """`esm rig restore RUN_DIR [--profile P]`: the profile is P, else the run folder's copy
    `rig.yaml` (the text the run flew), whose relative files resolve against the folder of the
    profile the run was started from (recorded with the originals: a run folder restores from any
    working directory, and after it was moved)."""
    from esm.rigs.mavlink.originals import ORIGINALS, read_originals

    if not (folder / ORIGINALS).is_file():
        raise EsmError(f"{folder}: no {ORIGINALS} (the MAVLink rig saves the originals there before it changes "
                       "anything)")
    saved = read_originals(folder / ORIGINALS)  # a damaged file: one line, before anything is opened
    path = profile_path or folder / "rig.yaml"
    if not path.is_file():
        raise EsmError(f"{folder}: no rig.yaml; give the profile with --profile PROFILE")
    original = saved.get("profile_path")
    rig = _open(path, Path(original) if profile_path is None and isinstance(original, str) else None)
    rig.set_run_context(RunContext(folder))
    try:
        rig.connect(1, [0], flies=False)  # nothing written yet, and nothing commanded on close
        if rig.link.armed:
            raise RigError("the vehicle is armed: land and disarm it before restoring parameters (nothing was "
                           "changed)", rig=rig.name)
        rig.on_vehicle = {}
        failed = rig.restore()
        if not failed:
            rig.hand_back()
    finally:
        rig.close()
    if failed:
        raise RigError(f"not confirmed: {', '.join(failed)}", rig=rig.name)
    print(f"restored {len(rig.originals)} parameters from {folder / ORIGINALS}")
    return ExitCode.OK
