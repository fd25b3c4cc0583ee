"""Real-time scheduling (`esm.scheduling`, `esm run --sched`): the policy is in force in a real
process and read back from outside (os.sched_getscheduler), the clock's stats report it, a host
that refuses gives one line naming the key and what is needed, and nothing is left changed."""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import resource
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from esm.cli import main
from esm.scheduling import Policy, Scheduling, SchedulingError, apply, in_force, parse_cpus, restore

ROOT = Path(__file__).parent.parent.parent
RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)
#: <linux/prctl.h>, <linux/capability.h>
PR_CAPBSET_DROP, CAP_IPC_LOCK, CAP_SYS_NICE = 24, 14, 23


def may_use_fifo() -> bool:
    """Whether this host lets a process ask for SCHED_FIFO (root, or an rtprio limit)."""
    return os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 20


needs_fifo = pytest.mark.skipif(not may_use_fifo(), reason="needs CAP_SYS_NICE or rtprio (root here, on CI)")


def without_privilege() -> None:
    """`preexec_fn`: the child (and what it executes) has no CAP_SYS_NICE / CAP_IPC_LOCK and
    limits of 0, as an ordinary user without rtprio/memlock grants."""
    libc = ctypes.CDLL(None, use_errno=True)
    if os.geteuid() == 0:
        for cap in (CAP_SYS_NICE, CAP_IPC_LOCK):
            assert libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) == 0, os.strerror(ctypes.get_errno())
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    resource.setrlimit(resource.RLIMIT_MEMLOCK, (64 * 1024, 64 * 1024))


@contextlib.contextmanager
def fifo_competitor(spin_s: float = 0.06) -> Iterator[subprocess.Popen[bytes]]:
    """Pin this thread to one CPU and start a process at SCHED_FIFO 1 on it that sleeps 20 ms and
    then spins `spin_s`: a thread of the normal policy there is runnable but waits on the run
    queue meanwhile (real preemption). Yields the process; waits for it and un-pins afterwards."""
    before = os.sched_getaffinity(0)
    cpu = min(before)

    def competitor() -> None:
        os.sched_setaffinity(0, {cpu})
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))

    spin = (f"import time\ntime.sleep(0.02)\nend = time.perf_counter() + {spin_s}\n"
            "while time.perf_counter() < end: pass\n")
    os.sched_setaffinity(0, {cpu})
    try:
        proc = subprocess.Popen([sys.executable, "-S", "-c", spin], preexec_fn=competitor)
        try:
            yield proc
        finally:
            proc.wait(10)
    finally:
        os.sched_setaffinity(0, before)


def esm(*args: str, preexec: Callable[[], None] | None = None, cwd: Path = ROOT) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "esm.cli", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=preexec,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})


def watch_policy(proc: subprocess.Popen[str], timeout_s: float = 60.0) -> set[tuple[int, int]]:
    """(policy, priority) pairs seen from outside while `proc` runs (os.sched_getscheduler)."""
    seen: set[tuple[int, int]] = set()
    deadline = time.monotonic() + timeout_s
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                seen.add((os.sched_getscheduler(proc.pid), os.sched_getparam(proc.pid).sched_priority))
            except OSError:  # exited meanwhile
                break
            time.sleep(0.005)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
    return seen


def test_parse_the_command_line_forms() -> None:
    assert Scheduling.parse("fifo") == Scheduling(Policy.FIFO, 50)
    assert Scheduling.parse("RR:7", "0,2-3", True) == Scheduling(Policy.RR, 7, (0, 2, 3), True)
    assert Scheduling.parse("other") == Scheduling()
    assert not Scheduling.parse("other").changes_anything
    assert parse_cpus("1") == (1,)
    for bad in ("fast", "fifo:x", "fifo:0", "fifo:100", "other:5"):
        with pytest.raises(ValueError):
            Scheduling.parse(bad)
    with pytest.raises(ValueError, match="CPU numbers"):
        parse_cpus("a-b")


def test_a_refusal_names_the_key_and_changes_nothing() -> None:
    """CPUs the host lacks: refused before anything changed (the test process keeps its policy)."""
    before = in_force()
    with pytest.raises(SchedulingError, match=r"^scheduling\.cpus: cannot run on CPUs \[4096\]"):
        apply(Scheduling(Policy.FIFO, 10, (4096,)), "scheduling.policy", "scheduling.cpus")
    assert in_force() == before
    restore(apply(Scheduling(), "--sched"))  # nothing asked: nothing done
    assert in_force() == before


@needs_fifo
def test_realtime_sim_run_under_fifo_reports_it_and_is_seen_from_outside(tmp_path: Path) -> None:
    """`esm run --realtime --sched fifo:21 --lock-memory` on the sim rig: the process is SCHED_FIFO
    priority 21 while it flies (read from outside), the clock's stats say so, and the run ends."""
    shutil.copytree(ROOT / "missions" / "library", tmp_path / "library")
    mission = tmp_path / "one_second.yaml"
    mission.write_text("extends: library/paper.yaml\nname: one_second\nmax_duration: 1.5 s\n")
    proc = esm("run", str(mission), "--gains", "hand_tuned", "--realtime", "--sched", "fifo:21", "--lock-memory",
               cwd=tmp_path)
    seen = watch_policy(proc)
    err = proc.stderr.read() if proc.stderr else ""
    assert proc.returncode == 0, err
    assert (os.SCHED_FIFO | RESET_ON_FORK, 21) in seen, seen
    stats = json.loads([line for line in err.splitlines() if '"deadline_misses"' in line][-1])
    assert stats["scheduling"]["policy"] == "fifo" and stats["scheduling"]["priority"] == 21
    assert stats["scheduling"]["reset_on_fork"] and stats["scheduling"]["memory_locked_kb"] > 0
    assert stats["ticks"] >= 300


def test_without_privilege_fifo_is_one_line_naming_the_flag(tmp_path: Path) -> None:
    proc = esm("run", str(ROOT / "missions" / "ose.yaml"), "--gains", "hand_tuned", "--realtime",
               "--sched", "fifo:30", preexec=without_privilege, cwd=tmp_path)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert err.strip().count("\n") == 0, err
    assert err.startswith("--sched: SCHED_FIFO priority 30 refused (EPERM): needs CAP_SYS_NICE"), err


def test_without_privilege_lock_memory_names_its_flag(tmp_path: Path) -> None:
    proc = esm("sim-vehicle", "--listen", "tcp:127.0.0.1:0", "--sched", "other", "--lock-memory",
               preexec=without_privilege, cwd=tmp_path)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert err.strip().count("\n") == 0 and err.startswith("--lock-memory: mlockall failed"), err
    assert "CAP_IPC_LOCK" in err


@pytest.mark.parametrize(("extra", "message"), [
    (["--sched", "fifo"], "--sched: schedules a paced control loop; add --realtime"),
    (["--realtime", "--cpus", "0"], "--cpus, --lock-memory, --cpu-latency: only with --sched"),
    (["--realtime", "--sched", "fast"], "--sched fast: expected other, fifo[:PRIORITY] or rr[:PRIORITY]"),
])
def test_bad_options_are_one_line(extra: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(ROOT / "missions" / "ose.yaml"), "--gains", "hand_tuned", *extra]) == 2
    assert message in capsys.readouterr().err


def test_sched_is_for_one_evaluation(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(ROOT / "missions" / "ose.yaml"), "--sched", "fifo"]) == 2
    assert "--sched: only with --gains" in capsys.readouterr().err


@needs_fifo
def test_the_realtime_clock_counts_a_preempted_tick() -> None:
    """The sim's RealTimeClock under the normal policy, a real SCHED_FIFO competitor on its CPU: a
    late wake-up that waited on the run queue is `preempted`."""
    from esm.engine.clock import RealTimeClock

    clock = RealTimeClock(0.004)
    clock.tick()
    with fifo_competitor() as proc:
        end = time.perf_counter() + 10.0  # until the competitor is gone, however slowly it started
        while proc.poll() is None and time.perf_counter() < end:
            clock.tick()
        for _ in range(3):
            clock.tick()
    st = clock.stats()
    assert st["preempted"] >= 1 and st["late_wakeups"] >= st["preempted"], st
