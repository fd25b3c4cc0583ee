"""Real-time scheduling of a control loop: policy and priority, CPU affinity, memory locking.

A control loop at 250 Hz has 4 ms per tick. Under Linux's default policy (`SCHED_OTHER`, the
fair scheduler) any runnable process on its CPU can delay its wake-up by a scheduler slice
(milliseconds; tens of ms on a loaded host); under `SCHED_FIFO` / `SCHED_RR` the loop preempts
every normal process the moment its sleep ends (what is left: interrupts, kernel threads of
higher real-time priority, and -- on a VM -- the hypervisor taking the virtual CPU: steal time,
`/proc/stat`). This is what real-time robotics stacks do for their control threads (ros2_control's
controller manager, PX4's and ArduPilot's SITL on Linux): a `SCHED_FIFO` priority, optionally a
CPU of its own and `mlockall` so that no page fault stalls a tick.

`Scheduling` says what to ask for; `scheduled(spec, key)` applies it to the calling thread (the
policy and affinity are per thread on Linux -- the control loop is the thread that runs the
engine) and to the process (memory locking), and puts back what was in force when it ends. The
policy carries `SCHED_RESET_ON_FORK`: threads and processes started meanwhile (a camera thread,
a subprocess) start under the normal policy, so nothing else inherits the real-time priority.
`in_force()` reads back what the calling thread runs under (`os.sched_getscheduler` and
friends, `VmLck` of /proc/self/status); the clocks put it in their stats.

Permission: `SCHED_FIFO`/`SCHED_RR` need `CAP_SYS_NICE` (root) or an `RLIMIT_RTPRIO` at least
the priority (`ulimit -r`, /etc/security/limits.conf); `mlockall` needs `CAP_IPC_LOCK` or a
memlock limit above the process's size (`ulimit -l`). Without it, `apply` raises a one-line
`SchedulingError` naming the key that asked (`--sched`, the profile's `scheduling.policy`) and
what is needed -- never a silent fall-back to the normal policy: an operator who asked for a
real-time loop and did not get one would read its missed deadlines as esm's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import os
import struct
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import Enum
from typing import Any

from esm.errors import EsmError

#: mlockall(2) flags (<sys/mman.h>): lock what is mapped now and what gets mapped later
MCL_CURRENT, MCL_FUTURE = 1, 2
#: the PM QoS CPU latency device: a request [us, int32] holds while the file is open
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


class Policy(Enum):
    """The scheduling policies esm asks for (sched(7))."""

    OTHER = "other"  # the normal, fair policy (no priority)
    FIFO = "fifo"  # real-time: runs until it blocks or a higher priority wants the CPU
    RR = "rr"  # real-time, round-robin among equal priorities

    @property
    def os_value(self) -> int:
        return {Policy.OTHER: os.SCHED_OTHER, Policy.FIFO: os.SCHED_FIFO, Policy.RR: os.SCHED_RR}[self]


#: default real-time priority (1..99): 50 is where PREEMPT_RT kernels run threaded interrupt
#: handlers and what ros2_control uses for its control thread; above 50 a control loop would
#: delay the interrupt threads that bring its own telemetry in
DEFAULT_PRIORITY = 50


class SchedulingError(EsmError):
    """The scheduling asked for is not available (permission, CPUs); one line, naming the key."""


@dataclass(frozen=True)
class Scheduling:
    """What a control loop asks for. `priority` 1..99 with fifo/rr, 0 with other; `cpus` the CPUs
    the loop may run on (None: unchanged); `lock_memory`: mlockall(MCL_CURRENT | MCL_FUTURE);
    `cpu_latency_us`: a PM QoS request on /dev/cpu_dma_latency held while in force -- 0 keeps idle
    CPUs polling instead of halting, so a timer wakes the loop without an idle-exit (on a VM:
    without the host having to schedule a halted virtual CPU again); what cyclictest does by
    default. System-wide while held; None: no request."""

    policy: Policy = Policy.OTHER
    priority: int = 0
    cpus: tuple[int, ...] | None = None
    lock_memory: bool = False
    cpu_latency_us: int | None = None

    def __post_init__(self) -> None:
        if self.policy is Policy.OTHER and self.priority != 0:
            raise ValueError(f"priority {self.priority} needs policy fifo or rr (other has none)")
        if self.policy is not Policy.OTHER and not 1 <= self.priority <= 99:
            raise ValueError(f"{self.policy.value}: expected a priority 1..99, got {self.priority}")
        if self.cpus is not None and (not self.cpus or any(c < 0 for c in self.cpus)):
            raise ValueError(f"cpus: expected CPU numbers >= 0, got {list(self.cpus)}")
        if self.cpu_latency_us is not None and not 0 <= self.cpu_latency_us <= 2_000_000_000:
            raise ValueError(f"cpu_latency_us: expected 0 or more microseconds, got {self.cpu_latency_us}")

    @property
    def changes_anything(self) -> bool:
        return self.policy is not Policy.OTHER or self.cpus is not None or self.lock_memory or \
            self.cpu_latency_us is not None

    def describe(self) -> str:
        parts = [f"SCHED_{self.policy.name}" + (f" priority {self.priority}" if self.priority else "")]
        if self.cpus is not None:
            parts.append(f"CPUs {','.join(map(str, self.cpus))}")
        if self.lock_memory:
            parts.append("memory locked")
        if self.cpu_latency_us is not None:
            parts.append(f"CPU latency {self.cpu_latency_us} us")
        return ", ".join(parts)

    @classmethod
    def parse(cls, text: str, cpus: str | None = None, lock_memory: bool = False,
              cpu_latency_us: int | None = None) -> Scheduling:
        """The command line's form: `fifo`, `fifo:50`, `rr:20`, `other`; `cpus` as `0`, `0,1` or `2-3`."""
        name, _, prio = text.strip().lower().partition(":")
        try:
            policy = Policy(name)
        except ValueError:
            raise ValueError(f"expected other, fifo[:PRIORITY] or rr[:PRIORITY], got {text!r}") from None
        if prio and not prio.isdigit():
            raise ValueError(f"expected an integer priority 1..99 after '{name}:', got {prio!r}")
        priority = int(prio) if prio else (0 if policy is Policy.OTHER else DEFAULT_PRIORITY)
        return cls(policy, priority, parse_cpus(cpus) if cpus is not None else None, lock_memory, cpu_latency_us)


def parse_cpus(text: str) -> tuple[int, ...]:
    """`0`, `0,1`, `2-3`, `0,2-3` -> sorted CPU numbers (ValueError on anything else)."""
    out: set[int] = set()
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        if not lo.isdigit() or (dash and not hi.isdigit()):
            raise ValueError(f"expected CPU numbers like 0, 0,1 or 2-3, got {text!r}")
        out.update(range(int(lo), int(hi if dash else lo) + 1))
    return tuple(sorted(out))


def _libc() -> Any:
    import ctypes

    return ctypes.CDLL(None, use_errno=True)


class ThreadSchedStat:
    """The calling thread's scheduler accounting (/proc/thread-self/schedstat, opened once; ~1 µs
    a read): `read()` -> (time on a CPU, time runnable but waiting for one) [s] so far. The
    second says whether a late tick was *preempted* -- the OS ran something else first, what a
    real-time policy removes -- or woke late without waiting (the timer reached it late: on a VM,
    the virtual CPU was not running). (0, 0) where the file is missing (schedstats off, not Linux)."""

    def __init__(self) -> None:
        try:
            self._fd: int | None = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        except OSError:
            self._fd = None

    def read(self) -> tuple[float, float]:
        if self._fd is None:
            return 0.0, 0.0
        try:
            run_ns, wait_ns = os.pread(self._fd, 96, 0).split()[:2]
            return int(run_ns) * 1e-9, int(wait_ns) * 1e-9
        except (OSError, ValueError):
            return 0.0, 0.0

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __del__(self) -> None:
        self.close()


def memory_locked_kb() -> int:
    """This process's locked memory [kB] (`VmLck` of /proc/self/status; 0 where unknown)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmLck:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def in_force() -> dict[str, Any]:
    """What the calling thread runs under now: policy, priority, CPUs, memory locked (a JSON dict)."""
    if not sys.platform.startswith("linux"):
        return {"policy": "unknown"}
    raw = os.sched_getscheduler(0)
    base = raw & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
    names = {p.os_value: p.value for p in Policy}
    return {"policy": names.get(base, str(base)), "priority": os.sched_getparam(0).sched_priority,
            "reset_on_fork": bool(raw & getattr(os, "SCHED_RESET_ON_FORK", 0)),
            "cpus": sorted(os.sched_getaffinity(0)), "memory_locked_kb": memory_locked_kb(),
            "cpu_latency_us": cpu_latency_us()}


def cpu_latency_us() -> int | None:
    """The system's PM QoS CPU latency target now [us] (/dev/cpu_dma_latency; 2e9: no request;
    None where it cannot be read, e.g. without root)."""
    try:
        with open(CPU_LATENCY_DEVICE, "rb") as f:
            return int(struct.unpack("i", f.read(4))[0])
    except (OSError, struct.error):
        return None


@dataclass(frozen=True)
class _Before:
    policy: int
    priority: int
    cpus: set[int] | None
    unlock: bool
    qos_fd: int | None = None  # the /dev/cpu_dma_latency request, held open while in force


def _need(spec: Scheduling) -> str:
    return (f"needs CAP_SYS_NICE (run as root, or `setcap cap_sys_nice+ep` on the Python binary) or a real-time "
            f"priority limit of at least {spec.priority} (`ulimit -r`; rtprio in /etc/security/limits.conf)")


def apply(spec: Scheduling, key: str, cpus_key: str | None = None, memory_key: str | None = None,
          latency_key: str | None = None) -> _Before:
    """Apply `spec` to the calling thread and process; SchedulingError (naming `key`, or
    `cpus_key` / `memory_key` for those parts) when the OS refuses. Returns what to put back
    (`restore`)."""
    if not spec.changes_anything:
        return _Before(-1, 0, None, False)
    if not sys.platform.startswith("linux"):
        raise SchedulingError(f"{key}: real-time scheduling ({spec.describe()}) is implemented for Linux only, "
                              f"not {sys.platform}")
    before = _Before(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority,
                     set(os.sched_getaffinity(0)) if spec.cpus is not None else None, spec.lock_memory)
    if spec.cpus is not None:
        try:
            os.sched_setaffinity(0, spec.cpus)
        except OSError as exc:
            raise SchedulingError(f"{cpus_key or key}: cannot run on CPUs {list(spec.cpus)} ({exc.strerror}); this "
                                  f"host offers {sorted(os.sched_getaffinity(0))}") from None
    if spec.lock_memory and int(_libc().mlockall(MCL_CURRENT | MCL_FUTURE)) != 0:
        err = _errno()
        _put_back(before, policy=False, unlock=False)
        raise SchedulingError(f"{memory_key or key}: mlockall failed ({os.strerror(err)}): locking memory needs "
                              f"CAP_IPC_LOCK (root) or a memlock limit above the process's size (`ulimit -l`)")
    if spec.policy is not Policy.OTHER or before.policy != os.SCHED_OTHER:
        flag = getattr(os, "SCHED_RESET_ON_FORK", 0) if spec.policy is not Policy.OTHER else 0
        try:
            os.sched_setscheduler(0, spec.policy.os_value | flag, os.sched_param(spec.priority))
        except OSError as exc:
            _put_back(before, policy=False, unlock=spec.lock_memory)
            why = _need(spec) if exc.errno == errno.EPERM else f"{exc.strerror}"
            raise SchedulingError(f"{key}: SCHED_{spec.policy.name} priority {spec.priority} refused "
                                  f"({errno.errorcode.get(exc.errno or 0, exc.errno)}): {why}") from None
    if spec.cpu_latency_us is not None:
        try:
            fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
            os.write(fd, struct.pack("i", spec.cpu_latency_us))
        except OSError as exc:
            _put_back(before, unlock=spec.lock_memory)
            raise SchedulingError(f"{latency_key or key}: cannot hold a CPU latency request of "
                                  f"{spec.cpu_latency_us} us ({exc.strerror}): needs write access to "
                                  f"{CPU_LATENCY_DEVICE} (root)") from None
        before = dataclasses.replace(before, qos_fd=fd)
    return before


def _errno() -> int:
    import ctypes

    return ctypes.get_errno()


def _put_back(before: _Before, policy: bool = True, unlock: bool = True) -> None:
    if policy and before.policy >= 0:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, before.policy, os.sched_param(before.priority))
    if before.cpus is not None:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, before.cpus)
    if unlock and before.unlock:
        _libc().munlockall()
    if before.qos_fd is not None:  # closing the device withdraws the request
        with contextlib.suppress(OSError):
            os.close(before.qos_fd)


def restore(before: _Before) -> None:
    """Put back what `apply` changed (policy, priority, CPUs; unlock memory it locked)."""
    _put_back(before)


@contextlib.contextmanager
def scheduled(spec: Scheduling | None, key: str, cpus_key: str | None = None, memory_key: str | None = None,
              latency_key: str | None = None, log: Callable[[str], None] | None = None) -> Iterator[None]:
    """`apply` for the block, `restore` after it (on any exit)."""
    if spec is None or not spec.changes_anything:
        yield
        return
    before = apply(spec, key, cpus_key, memory_key, latency_key)
    if log is not None:
        log(f"scheduling: {spec.describe()} ({key})")
    try:
        yield
    finally:
        restore(before)
