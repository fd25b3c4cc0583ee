"""Real-time scheduling of the MAVLink loops, read back from outside the processes
(os.sched_getscheduler): `esm sim-vehicle --sched/--cpus/--lock-memory`, the rig profile's
`scheduling:` key (in force while the rig is connected, reported in the clock's stats, logged in
rig.log), `esm run --sched` replacing it, and the key's validation at file:line."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from esm.cli import main
from esm.scheduling import cpu_latency_us
from tests.mavlink.conftest import Vehicle, write_profile
from tests.reliability.test_scheduling import RESET_ON_FORK, esm, needs_fifo, watch_policy


def _vm_locked_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmLck:"))


@needs_fifo
def test_sim_vehicle_sched_flags_are_in_force() -> None:
    latency_before = cpu_latency_us()
    fifo = Vehicle("--sched", "fifo:22", "--cpus", "0", "--lock-memory", "--cpu-latency", "0")
    plain = Vehicle()
    try:
        assert "SCHED_FIFO priority 22, CPUs 0, memory locked, CPU latency 0 us" in fifo.banner
        assert cpu_latency_us() == 0  # the PM QoS request is held while the vehicle runs
        pid = fifo.proc.pid
        assert os.sched_getscheduler(pid) == os.SCHED_FIFO | RESET_ON_FORK
        assert os.sched_getparam(pid).sched_priority == 22
        assert os.sched_getaffinity(pid) == {0}
        assert _vm_locked_kb(pid) > 0
        assert os.sched_getscheduler(plain.proc.pid) == os.SCHED_OTHER and _vm_locked_kb(plain.proc.pid) == 0
    finally:
        fifo.stop()
        plain.stop()
    assert fifo.proc.returncode == 0 and plain.proc.returncode == 0
    assert cpu_latency_us() == latency_before  # and withdrawn when it stops


latency_default = cpu_latency_us()


def _stats(err: str) -> dict:  # type: ignore[type-arg]
    return json.loads([line for line in err.splitlines() if '"stale_samples"' in line][-1])


@needs_fifo
@pytest.mark.parametrize(("flags", "policy", "priority"), [([], os.SCHED_FIFO, 23),  # the profile's key
                                                           (["--sched", "rr:24"], os.SCHED_RR, 24)])  # replaced
def test_profile_scheduling_key_is_in_force_while_connected(tmp_path: Path, missions: Path, flags: list[str],
                                                            policy: int, priority: int) -> None:
    vehicle = Vehicle()
    try:
        profile = write_profile(tmp_path / "rigs", vehicle.port,
                                scheduling="{policy: fifo, priority: 23, cpu_latency_us: 0}")
        proc = esm("run", str(missions / "short.yaml"), "--rig", str(profile), "--gains", "hand_tuned", *flags,
                   cwd=tmp_path)
        seen = watch_policy(proc, timeout_s=120)
        err = proc.stderr.read() if proc.stderr else ""
    finally:
        vehicle.stop()
    assert proc.returncode == 0, err
    assert (policy | RESET_ON_FORK, priority) in seen, seen
    assert (os.SCHED_OTHER, 0) in seen  # before connect: the key acts while the rig is connected
    stats = _stats(err)
    assert stats["scheduling"]["policy"] == ("fifo" if policy == os.SCHED_FIFO else "rr")
    assert stats["scheduling"]["priority"] == priority
    assert stats["scheduling"]["cpu_latency_us"] == (0 if not flags else latency_default)  # --sched replaces it all
    log = next((tmp_path / "runs").glob("mavlink-test-*/rig.log")).read_text()
    assert f"scheduling: SCHED_{'FIFO' if policy == os.SCHED_FIFO else 'RR'} priority {priority}" in log


@pytest.mark.parametrize(("value", "words"), [
    ("{policy: fifo, priority: 0}", "fifo: expected a priority 1..99, got 0"),
    ("{policy: other, priority: 5}", "priority 5 needs policy fifo or rr"),
    ("{policy: deadline}", "scheduling.policy: Input should be 'other', 'fifo' or 'rr'"),
    ("{policy: fifo, cpu: [0]}", "unknown key 'cpu'"),
])
def test_bad_scheduling_key_is_one_line_at_the_profile(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       value: str, words: str) -> None:
    path = write_profile(tmp_path, 5760, scheduling=value)
    assert main(["rig", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{path}:") and words in err and "\n" not in err, err


def test_a_refused_key_names_it_at_the_profile(tmp_path: Path) -> None:
    """CPUs the host lacks: refused at connect (before anything changed), naming scheduling.cpus."""
    from esm.mission.yamlsrc import load_yaml
    from esm.rigs.mavlink.rig import MavlinkRig
    from esm.scheduling import SchedulingError, in_force

    path = write_profile(tmp_path, 5760, scheduling="{policy: fifo, priority: 10, cpus: [4096]}")
    rig = MavlinkRig.from_profile(load_yaml(path))
    before = in_force()
    with pytest.raises(SchedulingError) as exc:
        rig._schedule()
    assert str(exc.value).startswith(f"{path}:") and "scheduling.cpus: cannot run on CPUs [4096]" in str(exc.value)
    assert in_force() == before
