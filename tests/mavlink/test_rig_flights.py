"""The MAVLink rig flying missions through `esm sim-vehicle` end to end, over real sockets:
parameters set, verified and restored; completed, criterion-terminated and erroneous attempts;
a link cut and a vehicle restart mid-flight; Ctrl-C mid-flight; the same records at any speedup."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from esm.control.gains import HAND_TUNED, gains_to_dict
from esm.engine.batch import run_batch
from esm.engine.records import Outcome
from esm.mission.load import load_mission
from esm.mission.yamlsrc import load_yaml
from esm.rigs.base import RunContext
from esm.rigs.mavlink.autopilot import PARAM_NAMES
from esm.rigs.mavlink.link import VehicleLink
from esm.rigs.mavlink.originals import ORIGINALS
from esm.rigs.mavlink.pacing import CATCH_UP_TICKS
from esm.rigs.mavlink.rig import MavlinkRig
from tests.mavlink.conftest import FREE_SPEEDUP, ROOT, OnEnter, Proxy, Vehicle, sigint_default, write_profile


def _rig(profile: Path) -> MavlinkRig:
    return MavlinkRig.from_profile(load_yaml(profile))


def _fly(mission: Path, profile: Path, gains: np.ndarray, run_dir: Path, seed: int = 1,  # type: ignore[no-untyped-def]
         observers: tuple[OnEnter, ...] = ()):
    rig = _rig(profile)
    rec = run_batch(load_mission(mission), rig, 1, gains=gains[None, :], seeds=[seed],
                    context=RunContext(run_dir), observers=observers)[0]
    return rec, rig


def _log(run_dir: Path) -> str:
    return (run_dir / "rig.log").read_text()


def test_ose_end_to_end_completed_params_verified_and_restored(shared_vehicle: Vehicle, run_dir: Path,
                                                               tmp_path: Path) -> None:
    profile = write_profile(tmp_path, shared_vehicle.port)
    gains = np.array(HAND_TUNED)
    rec, rig = _fly(ROOT / "missions" / "ose.yaml", profile, gains, run_dir, seed=1)
    assert [a.outcome for a in rec.attempts] == [Outcome.COMPLETED]
    assert rec.final_state == "done" and 100_000 < rec.attempts[0].fitness < 150_000
    assert sum(rec.attempts[0].components.values()) == pytest.approx(rec.attempts[0].fitness)
    assert [p for _, p in rec.entered].count("flight/legs/leg6") == 1
    originals = json.loads((run_dir / ORIGINALS).read_text())["params"]
    assert set(PARAM_NAMES) <= set(originals)
    log = _log(run_dir)
    assert f"loaded PID_RLL_P={HAND_TUNED[0]:.6g}" in log and "restored the original parameters" in log
    assert "STATUSTEXT [6] Arming motors" in log and "Takeoff to" in log  # the vehicle's words, logged
    stats = rig.clock_stats()
    assert stats["ticks"] > 15_000 and stats["stale_samples"] <= 2  # lockstep: a fresh sample every tick


def test_vehicle_clock_free_running_reads_each_ticks_own_telemetry(run_dir: Path, tmp_path: Path,
                                                                   missions: Path) -> None:
    v = Vehicle(lockstep=False, speedup=FREE_SPEEDUP)  # free-running: the vehicle does not wait for the rig
    try:
        rec, rig = _fly(missions / "short.yaml", write_profile(tmp_path, v.port, lockstep="false"),
                        np.array(HAND_TUNED), run_dir)
    finally:
        v.stop()
    stats = rig.clock_stats()
    assert [a.outcome for a in rec.attempts] == [Outcome.COMPLETED], rec.attempts
    # every tick applied the telemetry up to the ATTITUDE of its own time, however far ahead the vehicle ran
    assert stats["ticks"] > 1000 and stats["stale_samples"] == 0
    # a tick's lag (how far the vehicle had run ahead) is bounded: beyond CATCH_UP_TICKS the rig catches up
    assert 0.0 <= stats["lag_median_ms"] <= stats["lag_max_ms"] <= CATCH_UP_TICKS * 4.0


def test_attitude_slower_than_the_ticks_is_stale_not_a_stall(shared_vehicle: Vehicle, run_dir: Path,
                                                             tmp_path: Path, missions: Path) -> None:
    rates = ("{ATTITUDE: 125 Hz, LOCAL_POSITION_NED: 250 Hz, NAV_CONTROLLER_OUTPUT: 250 Hz, NAMED_VALUE_FLOAT: 250 Hz,"
             " EXTENDED_SYS_STATE: 50 Hz, EKF_STATUS_REPORT: 50 Hz, SYS_STATUS: 10 Hz, BATTERY_STATUS: 10 Hz}")
    rec, rig = _fly(missions / "short.yaml", write_profile(tmp_path, shared_vehicle.port, telemetry_rates=rates),
                    np.array(HAND_TUNED), run_dir)
    stats = rig.clock_stats()
    assert [a.outcome for a in rec.attempts] == [Outcome.COMPLETED], rec.attempts
    # a tick whose time the last ATTITUDE already covers reads on (a stale sample), it does not wait
    assert stats["stalls"] == 0 and 0.4 < stats["stale_samples"] / stats["ticks"] < 0.6


def test_hand_tuned_flies_on_the_sim_vehicle_and_is_refused_for_an_autopilots_gains(
        shared_vehicle: Vehicle, tmp_path: Path, missions: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    # the README's quick start, `esm run MISSION --rig mavlink-sim --gains hand_tuned`: the sim
    # vehicle's parameters are the paper's gains unscaled, so the hand-tuned set applies
    from esm.cli import main
    from esm.rigs.mavlink.profile import load_profile

    profile = write_profile(tmp_path, shared_vehicle.port)
    monkeypatch.chdir(tmp_path)  # the rig's run folder: runs/<profile>-<time> in the cwd
    assert main(["run", str(missions / "short.yaml"), "--rig", str(profile), "--gains", "hand_tuned", "--json"]) == 0
    (record,) = json.loads(capsys.readouterr().out)
    attempt = record["attempts"][-1]  # short.yaml's 0.5 s holds: completed or ended by a criterion
    assert attempt["scored"] and attempt["outcome"] in ("completed", "terminated") and attempt["fitness"] > 0, attempt
    log = _log(sorted((tmp_path / "runs").glob("mavlink-test-*"))[0])
    assert f"loaded PID_RLL_P={HAND_TUNED[0]:.6g}" in log
    # ArduCopter's parameters are the genes scaled into its own boxes: no hand-tuned set there
    assert load_profile(ROOT / "rigs" / "mavlink-sim.yaml").gain_space().paper_genes
    from esm.rigs.mavlink.wire import FirmwareVersion

    assert not load_profile(ROOT / "rigs" / "mavlink-arducopter.yaml").gain_space(FirmwareVersion(4, 7, 0)).paper_genes
    from esm.cli import _gains
    from esm.errors import EsmError

    with pytest.raises(EsmError, match="not the paper's gains unscaled"):
        _gains("hand_tuned",
               load_profile(ROOT / "rigs" / "mavlink-arducopter.yaml").gain_space(FirmwareVersion(4, 7, 0)))


def test_criterion_terminated_attempt_and_out_of_box_gains_refused(shared_vehicle: Vehicle, run_dir: Path,
                                                                   tmp_path: Path, missions: Path) -> None:
    profile = write_profile(tmp_path, shared_vehicle.port)
    weak = np.array(HAND_TUNED)
    weak[9:12] = 1.0  # h_P, h_I, h_D: it cannot leave the floor
    rec, _ = _fly(missions / "short.yaml", profile, weak, run_dir)
    criteria = load_mission(missions / "short.yaml").mission.criteria
    assert [a.outcome for a in rec.attempts] == [Outcome.TERMINATED] and rec.attempts[0].reason in criteria
    assert rec.final_state == "done"
    too_big = np.array(HAND_TUNED)
    too_big[0] = 5000.0  # roll_P beyond the box (0, 1145.9]
    from esm.errors import RigError

    with pytest.raises(RigError, match=r"refusing PID_RLL_P = 5000: outside the profile's box \[0, 1145.92\]"):
        _fly(missions / "short.yaml", profile, too_big, run_dir)


def test_same_records_at_any_speedup(run_dir: Path, tmp_path: Path, missions: Path) -> None:
    records = []
    for speedup in (4.0, 1000.0):
        v = Vehicle(speedup=speedup)
        try:
            rec, _ = _fly(missions / "acceptance.yaml", write_profile(tmp_path / str(speedup), v.port),
                          np.array(HAND_TUNED), run_dir, seed=3)
        finally:
            v.stop()
        records.append((rec.entered, [(a.outcome, a.reason, a.fitness, a.end_s) for a in rec.attempts]))
    assert records[0] == records[1]


def test_link_cut_mid_flight_is_erroneous_and_retried(run_dir: Path, tmp_path: Path, missions: Path) -> None:
    """The link cut both ways as the flight reaches its second waypoint (a moment of the flight,
    not of the wall clock: the same on any host), and back once the rig has called the attempt
    erroneous. The lockstep vehicle, granted nothing meanwhile, waits in the air."""
    vehicle = Vehicle()
    proxy = Proxy(vehicle.port)
    cut, back = OnEnter("flight/legs/leg2", proxy.cut), OnEnter("retry/settle", proxy.restore)
    try:
        profile = write_profile(tmp_path, proxy.port)
        rec, _ = _fly(missions / "short.yaml", profile, np.array(HAND_TUNED), run_dir, observers=(cut, back))
    finally:
        proxy.stop()
        vehicle.stop()
    assert cut.t_s is not None and back.t_s is not None and cut.t_s < back.t_s
    outcomes = [a.outcome for a in rec.attempts]
    assert outcomes[0] is Outcome.ERRONEOUS and not rec.attempts[0].scored, rec.attempts
    assert len(outcomes) >= 2 and outcomes[-1] in (Outcome.COMPLETED, Outcome.TERMINATED), rec.attempts
    assert any(name == "link_lost" for _, name in rec.events)
    assert any(p == "retry/recover" for _, p in rec.entered) and rec.final_state == "done"
    assert "event link_lost" in _log(run_dir)


def test_vehicle_restart_mid_flight_reconnects_and_flies_again(run_dir: Path, tmp_path: Path,
                                                                missions: Path) -> None:
    """The vehicle process killed as the flight reaches its second waypoint (a moment of the
    flight, the same on any host) and a new one started on the same port."""
    first = Vehicle()
    port = first.port
    box: dict[str, Vehicle] = {}

    def restart() -> None:  # on the engine's thread, at that tick: the rig reads no further meanwhile
        first.proc.kill()
        first.proc.wait()
        box["second"] = Vehicle(port=port)

    kill = OnEnter("flight/legs/leg2", restart)
    try:
        rec, _ = _fly(missions / "short.yaml", write_profile(tmp_path, port), np.array(HAND_TUNED), run_dir,
                      observers=(kill,))
    finally:
        first.stop()
        if "second" in box:
            box["second"].stop()
    assert kill.t_s is not None
    assert rec.attempts[0].outcome is Outcome.ERRONEOUS  # the link went down with the vehicle
    assert any(name == "link_lost" for _, name in rec.events)
    log = _log(run_dir)
    # the new vehicle listens before the rig's next tick: it reconnects, writes the candidate's
    # gains into the new vehicle and flies the attempt again (a rig that cannot reconnect ends
    # the candidate `gave_up` after the mission's timeouts instead)
    assert rec.final_state == "done", (rec.attempts, log[-2000:])
    assert "rebooted" in log and "re-loading the candidate's gains" in log
    assert rec.attempts[-1].outcome in (Outcome.COMPLETED, Outcome.TERMINATED)


class _ReadLostToCtrlC(VehicleLink):
    """The rig's link, with a Ctrl-C that lands inside a read once the vehicle is airborne (h >
    0.15 m, climbing to the first waypoint's 0.2 m): what that read took off the socket is lost,
    as when a KeyboardInterrupt arrives while `_receive` parses. On a loaded host the rig reads
    late, so that one read can hold the telemetry of every tick the vehicle was granted (seen
    under load: the rig's clock stuck at 5456 ms, no later telemetry ever read); that read is made
    here by reading on until the newest grant's telemetry is in. Deterministic: the vehicle runs
    only what the rig grants."""

    fired = False

    def _receive(self, timeout_s: float) -> int:
        n = super()._receive(timeout_s)
        pos = self.last.get("LOCAL_POSITION_NED")
        if not _ReadLostToCtrlC.fired and pos is not None and pos.z < -0.15:
            _ReadLostToCtrlC.fired = True
            end = time.perf_counter() + 5.0
            while self.newest_ms < self.permit_ms and time.perf_counter() < end:
                super()._receive(0.05)
            assert self.newest_ms >= self.permit_ms, "the vehicle did not run its granted tick"
            self._inbox.clear()  # read, never applied: the interrupt came first
            raise KeyboardInterrupt
        return n


def test_ctrl_c_that_loses_a_read_still_lands_and_disarms(run_dir: Path, tmp_path: Path, missions: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """make_safe after a Ctrl-C whose read lost the telemetry of the vehicle's newest granted tick.
    make_safe used to grant "the vehicle's time as last read + 1 tick", a tick the vehicle had
    already run: the vehicle's clock stopped in the air and make_safe pumped until its 60 s
    timeout (the Ctrl-C test's hang under load). It must grant the tick after its latest grant."""
    vehicle = Vehicle()
    monkeypatch.setattr("esm.rigs.mavlink.rig.VehicleLink", _ReadLostToCtrlC)
    monkeypatch.setattr(_ReadLostToCtrlC, "fired", False)
    try:
        profile = write_profile(tmp_path, vehicle.port)
        with pytest.raises(KeyboardInterrupt):
            _fly(missions / "short.yaml", profile, np.array(HAND_TUNED), run_dir)
        assert _ReadLostToCtrlC.fired
        log = _log(run_dir)
        assert "still armed" not in log and "restored the original parameters" in log, log[-2000:]
        _assert_safe_and_restored(vehicle.port, run_dir, ("PID_RLL_P",))
    finally:
        vehicle.stop()


@pytest.mark.parametrize(("sig", "code", "again"), [(signal.SIGINT, 130, None), (signal.SIGTERM, 143, None),
                                                    (signal.SIGINT, 130, signal.SIGTERM)])
def test_ctrl_c_mid_flight_lands_disarms_and_restores(tmp_path: Path, sig: int, code: int,
                                                      again: int | None) -> None:
    """Ctrl-C (exit 130) or SIGTERM (the esm command's handler: exit 143, not the rig's own); a
    second signal while the rig lands the vehicle is held until it is safe (`held_signals`). The
    signal comes 1 s of the vehicle's time after its take-off (read from the relayed stream by
    `Proxy`): mid-flight however fast the host runs the lockstep flight (it was 0.3 s of wall
    time after "Takeoff to" in the log, after the landing once the flight took 0.8 s)."""
    vehicle = Vehicle()
    try:
        _ctrl_c_mid_flight(vehicle, tmp_path, ROOT / "missions" / "ose.yaml", sig, code, again)
    finally:
        vehicle.stop()


def _ctrl_c_mid_flight(vehicle: Vehicle, tmp_path: Path, mission: Path, sig: int, code: int,
                       again: int | None = None) -> None:
    proxy = Proxy(vehicle.port)
    try:
        _interrupt_mid_flight(vehicle, proxy, tmp_path, mission, sig, code, again)
    finally:
        proxy.stop()


def _interrupt_mid_flight(vehicle: Vehicle, proxy: Proxy, tmp_path: Path, mission: Path, sig: int, code: int,
                          again: int | None) -> None:
    profile = write_profile(tmp_path / "rigs", proxy.port)
    gains_file = tmp_path / "gains.yaml"
    changed = dict(gains_to_dict(HAND_TUNED), roll_P=600.0, h_I=300.0)
    gains_file.write_text("".join(f"{k}: {v}\n" for k, v in changed.items()))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONFAULTHANDLER": "1"}
    esm = Path(sys.executable).parent / "esm"  # the installed command (as a user runs it)
    proc = subprocess.Popen([str(esm), "run", str(mission), "--rig",
                             str(profile), "--gains", str(gains_file)], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    sent = threading.Event()

    def interrupt() -> None:
        proc.send_signal(sig)
        sent.set()

    proxy.at_vehicle_ms(1000, interrupt)
    deadline = time.time() + 60
    if not sent.wait(60):
        proc.kill()
        raise AssertionError(f"no take-off within 60 s:\n{proc.communicate()[1][-3000:]}")
    found = sorted((tmp_path / "runs").glob("mavlink-test-*"))  # outside an experiment: runs/<profile>-<time>
    run_dir = found[0] if found else tmp_path / "missing"
    if again is not None:  # while the rig makes the vehicle safe
        while time.time() < deadline and "termination" not in _log(run_dir) and "Mode LAND" not in _log(run_dir):
            time.sleep(0.005)
        proc.send_signal(again)
    try:
        _out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:  # say where it hung: every thread's stack (faulthandler on SIGABRT),
        proc.send_signal(signal.SIGABRT)  # the command's output and the rig's log
        try:
            _out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _out, err = proc.communicate()
        log = _log(run_dir) if (run_dir / "rig.log").is_file() else "(no rig.log)"
        raise AssertionError(f"esm still running 60 s after signal {sig}:\n{err[-3000:]}\n--- rig.log\n"
                             f"{log[-3000:]}") from None
    assert proc.returncode in ((code, 128 + again) if again is not None else (code,)), err[-2000:]
    log = _log(run_dir)
    assert "loaded PID_RLL_P=600" in log and "restored the original parameters" in log
    assert "STATUSTEXT [6] Mode LAND" in log  # the signal came in the air: the rig landed the vehicle
    if again is not None and f"signal {signal.Signals(again).name} held" in log:  # it came during the landing
        assert proc.returncode == code, err[-2000:]  # held, and not delivered after abort(): the first one's code
    _assert_safe_and_restored(vehicle.port, run_dir, ("PID_RLL_P", "PID_H_I"))


def _assert_safe_and_restored(port: int, run_dir: Path, names: tuple[str, ...]) -> None:
    """Ask the vehicle itself: disarmed, on the floor, the parameters `names` back to the originals."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250, retries=0)
    hb = c.wait_heartbeat(timeout=10)
    assert hb is not None and not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    c.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                            mavutil.mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0, 0, 0, 0, 0, 0)
    ext = c.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=5)
    assert ext is not None and ext.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND
    originals = json.loads((run_dir / ORIGINALS).read_text())["params"]
    for name in names:
        c.mav.param_request_read_send(1, 1, name.encode(), -1)
        m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        assert m is not None and m.param_id == name and m.param_value == pytest.approx(originals[name], rel=1e-6)
    c.close()
