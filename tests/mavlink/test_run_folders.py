"""Run folders of MAVLink runs restore and resume from anywhere, and bad input is one line:
- `esm rig restore RUN_DIR` and `esm run ... --resume RUN_DIR` from another working directory, for
  a run started with `--rig prof/signed.yaml` whose `signing_key_file: keys/sim.key` is relative
  (the profile's folder; recorded as absolute paths when the run starts);
- a damaged `vehicle-params-original.json`: one located line, exit 2, for restore and resume;
- `esm sim-vehicle --seed` beyond 2**63-1 and a profile's `connection` port beyond 65535: one line,
  exit 2 (were tracebacks); `esm sim-vehicle` on a port in use: one line naming the port, exit 2;
- `esm rig check` of a profile naming a parameter the vehicle lacks still prints its table."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from esm.cli import main
from esm.rigs.mavlink.originals import ORIGINALS
from tests.mavlink.conftest import ROOT, Vehicle, write_profile
from tests.mavlink.test_experiment_over_mavlink import TINY


def _esm(argv: list[str], cwd: Path, kill_at: str | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("ESM_KILL_AT", None)
    if kill_at:
        env["ESM_KILL_AT"] = kill_at
    return subprocess.run([sys.executable, "-m", "esm.cli", *argv], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


def _one_line(text: str) -> str:
    text = text.strip()
    assert "\n" not in text and "Traceback" not in text, text
    return text


DAMAGED = [("cut short", '{"params": {"PID_RLL_P": 48', "not JSON"),
           ("no params", '{"profile": "x"}', "no 'params'"),
           ("a string value", '{"params": {"PID_RLL_P": "abc"}}', "params.PID_RLL_P: expected a finite number"),
           ("not an object", "[1, 2]", "got a list")]


def test_a_run_started_with_relative_paths_restores_and_resumes_from_elsewhere(tmp_path: Path) -> None:
    work, elsewhere = tmp_path / "work", tmp_path / "elsewhere"
    missions = work / "missions"
    shutil.copytree(ROOT / "missions" / "library", missions / "library")
    shutil.copy(ROOT / "missions" / "acceptance.yaml", missions / "acceptance.yaml")
    (missions / "tiny.yaml").write_text(TINY)
    elsewhere.mkdir()
    key = work / "prof" / "keys" / "sim.key"
    key.parent.mkdir(parents=True)
    key.write_text("a passphrase for the test vehicle\n")
    vehicle = Vehicle("--signing-key", str(key))
    try:
        write_profile(work / "prof", vehicle.port, name="signed", signing_key_file="keys/sim.key")
        # started from `work` with relative paths, killed after its first flight (the vehicle disarmed)
        proc = _esm(["run", "missions/tiny.yaml", "--rig", "prof/signed.yaml", "--out", "sk", "--seed", "1",
                     "--quiet"], work, kill_at="commit:1")
        assert proc.returncode == -9, proc.stderr[-3000:]
        run = work / "sk"
        saved = json.loads((run / ORIGINALS).read_text())
        assert saved["profile_path"] == str((work / "prof" / "signed.yaml").resolve())

        # before: "sk/rig.yaml:13:19 signing_key_file: signing key file sk/keys/sim.key: cannot read it"
        proc = _esm(["rig", "restore", str(run)], elsewhere)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert f"from {run / ORIGINALS}" in proc.stdout

        # a damaged originals file: one line, exit 2, nothing flown or written (restore and resume)
        for what, text, words in DAMAGED:
            bad = tmp_path / f"bad-{what.replace(' ', '-')}"
            shutil.copytree(run, bad, ignore=shutil.ignore_patterns("run.lock"))
            (bad / ORIGINALS).write_text(text)
            proc = _esm(["rig", "restore", str(bad)], elsewhere)
            line = _one_line(proc.stderr)
            assert proc.returncode == 2 and words in line and str(bad / ORIGINALS) in line, (what, line)
            if what == "cut short":
                proc = _esm(["run", str(missions / "tiny.yaml"), "--resume", str(bad), "--quiet"], elsewhere)
                assert proc.returncode == 2, proc.stderr[-3000:]
                assert "damaged originals file" in proc.stderr and "Traceback" not in proc.stderr
                assert (bad / ORIGINALS).read_text() == text  # never replaced by what the vehicle holds now

        # before: "rig profile 'prof/signed.yaml' not found"
        proc = _esm(["run", str(missions / "tiny.yaml"), "--resume", str(run), "--quiet"], elsewhere)
        assert proc.returncode == 0, proc.stderr[-3000:]
    finally:
        vehicle.stop()
    assert not list(elsewhere.iterdir())  # nothing written where the commands ran
    summary = json.loads((run / "summary.json").read_text())
    assert summary["evaluations"] == 4 and summary["status"] in ("budget", "converged")
    # before: "tiny.yaml changed since trial N was flown" (the stored hash includes the --rig override)
    proc = _esm(["replay", str(run), "--best"], elsewhere)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "is not simulated" in line and "changed" not in line and "rig.log" in line


def test_sim_vehicle_seed_and_connection_port_out_of_range_are_one_line(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    # before: OverflowError from the simulator's RNG
    assert main(["sim-vehicle", "--seed", "99999999999999999999", "--listen", "tcp:127.0.0.1:0"]) == 2
    assert "--seed: expected a seed in 0..2**63-1" in _one_line(capsys.readouterr().err)
    bad = write_profile(tmp_path, 99999)  # before: accepted, then OverflowError "port must be 0-65535"
    assert main(["rig", "check", str(bad)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert line.startswith(str(bad)) and "connection" in line and "port 99999" in line and "0..65535" in line


def test_port_in_use_and_a_missing_tunable(vehicle: Vehicle, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    # before: exit 1, "Address already in use; hint: check the path, its permissions and free disk space"
    assert main(["sim-vehicle", "--listen", f"tcp:127.0.0.1:{vehicle.port}"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"tcp:127.0.0.1:{vehicle.port}" in line and "in use" in line and "another program listens" in line
    assert "disk" not in line
    # before: only the one-line RigError, no table
    profile = write_profile(tmp_path, vehicle.port)
    profile.write_text(profile.read_text().replace("PID_RLL_P", "PID_NOPE_P"))
    assert main(["rig", "check", str(profile), "--out", str(tmp_path / "check")]) == 3
    out = capsys.readouterr().out
    rows = {line.split("  ")[0]: line for line in out.splitlines()[1:]}
    tunables = rows["tunables readable"]
    assert "FAIL" in tunables and "not read: the vehicle has no parameter PID_NOPE_P" in tunables
    for ok in ("heartbeat", "autopilot version", "message intervals", "estimator ready", "battery", "mode allowed",
               "disarmed on the floor"):
        assert rows[ok].split()[len(ok.split())] == "ok", rows[ok]
