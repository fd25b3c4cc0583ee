"""VISION_POSITION_ESTIMATE forwarding through `esm sim-vehicle --vision`, over real sockets: a
flight on the rendered camera, an occlusion mid-flight (erroneous, retried), a video file the test
writes tracked into the vehicle's position and its end making the vehicle's estimator unhealthy,
and the profile section's keys and errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from esm.control.gains import HAND_TUNED
from esm.engine.batch import run_batch
from esm.engine.records import Outcome
from esm.errors import EsmError
from esm.mission.load import load_mission
from esm.mission.yamlsrc import load_yaml
from esm.rigs.base import Commands, RunContext
from esm.rigs.mavlink.profile import load_profile
from esm.rigs.mavlink.rig import MavlinkRig
from esm.rigs.mavlink.wire import mav
from esm.signals import INDEX, N_SIGNALS
from esm.tracking.calibration import CameraCalibration
from esm.tracking.render import Renderer
from esm.tracking.sources import write_video
from tests.mavlink.conftest import ROOT, OnEnter, Vehicle, write_profile


def _summary(v: Vehicle) -> dict[str, float]:
    """The vehicle's own account of what it received (printed by esm sim-vehicle on exit)."""
    v.stop()
    assert v.proc.stderr is not None
    text = v.proc.stderr.read()
    found = re.search(r"(\d+) VISION_POSITION_ESTIMATE used, (\d+) ignored, rate ([\d.na]+) Hz, age median "
                      r"([\d.na]+) ms max ([\d.na]+) ms, position std ([\d.na]+) mm", text)
    assert found, text
    keys = ("received", "ignored", "rate_hz", "age_ms_median", "age_ms_max", "std_mm")
    return {k: float(x) for k, x in zip(keys, found.groups(), strict=True)}


def test_flight_on_the_rendered_camera_reaches_the_vehicle(run_dir: Path, tmp_path: Path, missions: Path) -> None:
    v = Vehicle("--vision")
    assert "position vision (EK3_SRC1_POSXY 6)" in v.banner
    try:
        profile = write_profile(tmp_path, v.port, vision_position="{source: rendered, rate: 50 Hz, position_std: 2 mm}")
        rig = MavlinkRig.from_profile(load_yaml(profile))
        rec = run_batch(load_mission(missions / "short.yaml"), rig, 1, gains=np.array(HAND_TUNED)[None], seeds=[1],
                        context=RunContext(run_dir))[0]
    finally:
        got = _summary(v)
    assert [a.outcome for a in rec.attempts] == [Outcome.COMPLETED], rec.attempts
    log = (run_dir / "rig.log").read_text()
    assert "preflight vision position: ok" in log and "EK3_SRC1_POSXY 6" in log
    sent = int(re.search(r"vision: (\d+) VISION_POSITION_ESTIMATE sent", log).group(1))  # type: ignore[union-attr]
    # every message used by the vehicle: the rig hangs up only after a round trip (`MavlinkRig`'s
    # close), so the last one and the last permit have been handled before the vehicle is stopped
    # (270 of 271 in 2 of 13 runs before: the vehicle stopped with them unread in its socket)
    assert sent > 200 and sent == got["received"] and got["ignored"] == 0, (sent, got)
    assert got["rate_hz"] == pytest.approx(50.0, abs=0.5)  # `rate`, on the vehicle's clock
    assert got["std_mm"] == pytest.approx(2.0, abs=1e-3)  # `position_std`, through the covariance
    assert got["age_ms_max"] <= 8.0  # lockstep: a frame is used at the vehicle's next tick or the one after


def test_occlusion_mid_flight_is_erroneous_and_retried(run_dir: Path, tmp_path: Path, missions: Path) -> None:
    v = Vehicle("--vision")
    try:
        profile = write_profile(tmp_path, v.port,
                                vision_position="{source: rendered, lost_after_frames: 5, recover_after_frames: 4}")
        rig = MavlinkRig.from_profile(load_yaml(profile))
        assert rig.vision is not None
        vision = rig.vision
        # 0.6 s of the vehicle's time from the tick the flight reaches its second waypoint: a
        # moment of the flight, the same on any host (not a wall-clock moment after take-off)
        hide = OnEnter("flight/legs/leg2", lambda: vision.occlude(0.6))
        rec = run_batch(load_mission(missions / "short.yaml"), rig, 1, gains=np.array(HAND_TUNED)[None], seeds=[1],
                        context=RunContext(run_dir), observers=(hide,))[0]
    finally:
        got = _summary(v)
    assert hide.t_s is not None
    # the default 60 Hz although frames fall on the 4 ms tick grid (16 or 20 ms apart)
    assert got["rate_hz"] == pytest.approx(60.0, abs=0.5)
    outcomes = [a.outcome for a in rec.attempts]
    assert outcomes[0] is Outcome.ERRONEOUS and not rec.attempts[0].scored, rec.attempts
    assert outcomes[-1] in (Outcome.COMPLETED, Outcome.TERMINATED) and rec.final_state == "done", rec.attempts
    assert any(name == "tracking_lost" for _, name in rec.events)
    log = (run_dir / "rig.log").read_text()
    hidden = int(re.search(r"vision: the LED hidden from frame (\d+)", log).group(1))  # type: ignore[union-attr]
    lost = int(re.search(r"vision: tracking_lost at frame (\d+)", log).group(1))  # type: ignore[union-attr]
    assert lost - hidden == 5 - 1  # `lost_after_frames`: the fifth hidden frame declares the loss
    visible = int(re.search(r"vision: the LED visible again from frame (\d+)", log).group(1))  # type: ignore[union-attr]
    again = int(re.search(r"vision: tracking again at frame (\d+)", log).group(1))  # type: ignore[union-attr]
    assert again - visible == 4 - 1  # `recover_after_frames`: the fourth good frame


def test_video_file_becomes_the_vehicles_position_and_its_end_the_estimators_loss(
        run_dir: Path, tmp_path: Path) -> None:
    # a camera 2.4 m up (not the default 2 m): the tracker must use the profile's calibration
    cal = CameraCalibration.overhead(camera_h_m=2.4)
    cal.save(tmp_path / "camera.yaml")
    led = np.array([0.03, -0.02, 0.07 + 0.04])  # the LED over a landed vehicle (rest height 7 cm)
    rng = np.random.default_rng(5)
    frames = [Renderer(cal).render(led, rng) for _ in range(15)]
    write_video(tmp_path / "led.mkv", frames, fps=30.0)  # 0.5 s of video (cv2.VideoWriter, FFV1)
    v = Vehicle("--vision")
    try:
        profile = write_profile(tmp_path, v.port, vision_position="{source: led.mkv, calibration: camera.yaml}")
        rig = MavlinkRig.from_profile(load_yaml(profile))
        rig.set_run_context(RunContext(run_dir))
        rig.connect(1, np.zeros(1))
        try:
            problems = rig.preflight()
            signals = np.zeros((N_SIGNALS, 1))
            cmd = Commands(np.zeros(1, np.int8), np.zeros((4, 1)), np.zeros(1, bool), np.ones(1, bool))
            seen, events = [], []
            for _ in range(250):  # 1 s of the vehicle's clock, landed and disarmed
                events += [e.name for e in rig.step(cmd, signals, 0.004)]
                seen.append((signals[INDEX["n"], 0], signals[INDEX["e"], 0], signals[INDEX["tracking"], 0]))
            ekf = rig.link.last["EKF_STATUS_REPORT"]  # type: ignore[union-attr]
        finally:
            rig.close()
        # `led_above_centre` 30 cm for an LED 4 cm above the centre: the parallax correction at the
        # wrong height puts the vehicle at n * (2.4 - 0.37) / (2.4 - 0.11) (a ray from the camera)
        wrong = write_profile(tmp_path / "w", v.port, vision_position=(
            f"{{source: {tmp_path / 'led.mkv'}, calibration: {tmp_path / 'camera.yaml'}, led_above_centre: 30 cm}}"))
        rig = MavlinkRig.from_profile(load_yaml(wrong))
        rig.set_run_context(RunContext(run_dir / "w"))
        rig.connect(1, np.zeros(1))
        try:
            for _ in range(60):  # 0.24 s of the file: frames at 0, 33, ..., 233 ms
                rig.step(cmd, signals, 0.004)
            n_wrong = signals[INDEX["n"], 0]
        finally:
            rig.close()
    finally:
        got = _summary(v)
    assert problems == []
    n, e, tracking = np.array(seen).T
    assert tracking[50] == 1.0 and abs(n[50] - 0.03) < 1.5e-3 and abs(e[50] + 0.02) < 1.5e-3
    assert tracking[-1] == 0.0 and events == ["tracking_lost"]
    assert not ekf.flags & mav.EKF_POS_HORIZ_REL  # the vehicle itself: no position once vision stopped
    assert n_wrong == pytest.approx(0.03 * (2.4 - 0.37) / (2.4 - 0.11), abs=1.5e-3) and abs(n_wrong - 0.03) > 2.5e-3
    assert got["received"] == 15 + 8 and got["rate_hz"] == pytest.approx(30.0, abs=0.1)
    log = (run_dir / "rig.log").read_text()
    assert "vision: vision source ended after 15 frames" in log


def test_vision_profile_keys_are_checked_with_located_errors(tmp_path: Path) -> None:
    bad = write_profile(tmp_path, 5760, vision_position="{source: rendered, rate: -5 Hz, lost_after: 3}")
    with pytest.raises(EsmError) as err:
        load_profile(bad)
    text = str(err.value)
    assert re.search(rf"{re.escape(str(bad))}:\d+:\d+ vision_position.rate: ", text), text
    assert "unknown key 'lost_after'" in text
    missing = write_profile(tmp_path / "b", 5760, vision_position="{source: 0, calibration: nowhere.yaml}")
    with pytest.raises(EsmError, match=r"mavlink-test.yaml:\d+:\d+ vision_position.calibration: .*nowhere.yaml"):
        MavlinkRig.from_profile(load_yaml(missing))
    no_file = write_profile(tmp_path / "c", 5760, vision_position="{source: gone.mkv}")
    with pytest.raises(EsmError, match=r"mavlink-test.yaml:\d+:\d+ vision_position.source: no such video file"):
        MavlinkRig.from_profile(load_yaml(no_file))


def test_no_shipped_mission_reads_the_tether_tension() -> None:
    """Over MAVLink `tether_tension` is 0 (no sensor): the paper's tether criterion is
    `tether_pull` on `tether_distance`, which the rig derives from position and the anchor."""
    texts = {p: p.read_text() for p in (ROOT / "missions").rglob("*.yaml")}
    assert texts and not [p for p, t in texts.items() if "tether_tension" in t]
    assert any("tether_distance" in t for t in texts.values())
